"""Render a written report as a person sees it: HTML in headless Chromium, PDF with pdftoppm.

    python pipelines/look_at_report.py reports/sample_images [--out DIR]

Writes ``html.png`` (full-page screenshot) and ``pdf-<n>.png`` (one per page) and prints
their paths; needs ``chromium`` and ``pdftoppm`` (Debian: ``apt-get install chromium
poppler-utils``).  Used before releases to look at the pictures, not by the test suite.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report_dir")
    ap.add_argument("--out", default=None)
    ap.add_argument("--height", type=int, default=6000)
    args = ap.parse_args(argv)
    rep = Path(args.report_dir).resolve()
    out = Path(args.out or rep.with_name(rep.name + "-screens"))  # not inside the report
    out.mkdir(parents=True, exist_ok=True)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None or shutil.which("pdftoppm") is None:
        sys.exit("needs chromium and pdftoppm on PATH")
    subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            f"--screenshot={out / 'html.png'}",
            f"--window-size=1200,{args.height}",
            (rep / "report.html").as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    subprocess.run(
        ["pdftoppm", "-png", "-r", "60", str(rep / "report.pdf"), str(out / "pdf")],
        check=True,
        timeout=120,
    )
    for p in sorted(out.glob("*.png")):
        print(p)


if __name__ == "__main__":
    main()
