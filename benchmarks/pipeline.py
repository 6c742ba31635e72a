"""End-to-end throughput and the speed–accuracy trade of ``--quality`` (a script, not a test).

    python benchmarks/pipeline.py                 # issue-size experiment, all presets
    python benchmarks/pipeline.py --photos 10     # smaller

Builds a synthetic experiment of 3 samples, each with N photos of 3000 × 800 px (one fiber,
~2600 px), two stretching logs with reference photos, three oscillation recordings (one a
200 fps video) and one compression log, generated with known α, κ and Φ_exp (the demo's
generators at full photo size).  Then runs ``fiberlab run --jobs 2`` at each quality preset and
prints wall time, the errors against the truth and the size of the report (report.html,
report.pdf) as a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def build(root: Path, n_photos: int, seed=7):
    from fiberlab.synth.demo import DEMO_SAMPLES, make_demo

    samples = {}
    for name, base in (("A", "PP1"), ("B", "SW1"), ("C", "DEN")):
        samples[name] = dict(DEMO_SAMPLES[base], n_images=n_photos, fibers_per_image=1)
    make_demo(
        root,
        seed=seed,
        samples=samples,
        image_shape=(800, 3000),
        length_px=2600.0,
        mechanics=("stretching", "oscillation"),
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photos", type=int, default=60)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--presets", default="fast,standard,precise")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        exp = Path(tmp) / "experiment"
        t0 = time.perf_counter()
        build(exp, args.photos)
        print(
            f"built {exp} in {time.perf_counter() - t0:.0f} s "
            f"({sum(f.stat().st_size for f in exp.rglob('*') if f.is_file()) / 1e6:.0f} MB)\n"
        )
        print(
            f"| quality | wall time (s), --jobs {args.jobs} | max abs. error α | "
            "max rel. error κ | max rel. error Φ_exp | report.html (MB) | report.pdf (MB) |"
        )
        print("|---|---|---|---|---|---|---|")
        for preset in args.presets.split(","):
            out = Path(tmp) / f"out-{preset}"
            t = time.perf_counter()
            r = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "fiberlab.cli",
                    "run",
                    str(exp),
                    "--out",
                    str(out),
                    "--quality",
                    preset,
                    "--jobs",
                    str(args.jobs),
                    "--quiet",
                ],
                capture_output=True,
                text=True,
            )
            wall = time.perf_counter() - t
            if r.returncode != 0:
                print(r.stdout, r.stderr)
            res = json.loads((out / "results.json").read_text())["samples"]
            ea, ek, ep = [], [], []
            for name, s in res.items():
                truth = json.loads((exp / name / "truth.json").read_text())
                ea.append(abs(s["alpha"] - truth["alpha"]))
                ek.append(abs(s["kappa_J_m"] / truth["kappa_J_m"] - 1))
                ep.append(abs(s["phi_exp"] / truth["phi_exp"] - 1))
            html_mb, pdf_mb = (
                (out / f).stat().st_size / 1e6 for f in ("report.html", "report.pdf")
            )
            print(
                f"| {preset} | {wall:.1f} | {max(ea):.3f} | {max(ek):.3f} | {max(ep):.3f} "
                f"| {html_mb:.1f} | {pdf_mb:.1f} |"
            )
    print(f"\n({args.photos} photos of 3000 × 800 px per sample, 3 samples)")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
