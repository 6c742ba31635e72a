"""docs/tutorial.md runs: its ```python blocks, in order, in one namespace (issue 17, item 1).

The blocks run in a temporary working directory holding copies of what the tutorial reads
(``sample_images/`` and the committed hair-scan crop), so nothing is written into the
repository.  ``python tests/test_tutorial.py`` runs it the same way and prints each block's
output (to copy the numbers into the text).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.md"
#: what the tutorial reads, relative to the repository root
INPUTS = ("sample_images", "tests/data/hair_027_crop.png")

_BLOCK = re.compile(r"^```python[^\n]*\n(.*?)^```\s*$", re.S | re.M)


def tutorial_blocks(text: str) -> list[str]:
    """The ```python blocks of a Markdown text, in order."""
    return [m.group(1) for m in _BLOCK.finditer(text)]


def run_tutorial(workdir: Path, *, echo=False) -> dict:
    """Copy the inputs into ``workdir``, run every block there; the final namespace."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    for rel in INPUTS:
        src, dst = ROOT / rel, workdir / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_dir():
            shutil.copytree(src, dst)
        else:
            shutil.copy2(src, dst)
    ns: dict = {"__name__": "__tutorial__"}
    here = Path.cwd()
    os.chdir(workdir)
    try:
        for i, code in enumerate(tutorial_blocks(TUTORIAL.read_text(encoding="utf-8"))):
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                exec(compile(code, f"{TUTORIAL.name}, block {i}", "exec"), ns)
            if echo:
                print(f"--- block {i}\n{buf.getvalue()}", end="")
    finally:
        os.chdir(here)
    return ns


def test_tutorial_runs_and_makes_its_figures(tmp_path):
    from matplotlib.figure import Figure

    blocks = tutorial_blocks(TUTORIAL.read_text(encoding="utf-8"))
    assert len(blocks) >= 9
    ns = run_tutorial(tmp_path)
    figs = ns["figures"]
    assert len(figs) == 8 and all(isinstance(f, Figure) for f in figs)
    assert all(f.axes and f.axes[0].has_data() for f in figs)
    # each step's figure is its block's last expression: it shows inline in a notebook
    drawing = [code for code in blocks if "figures.append(" in code]
    assert len(drawing) == 7
    assert all(code.rstrip().splitlines()[-1] in ("fig", "fig2") for code in drawing)
    # the steps' results, as the text describes them
    assert ns["fit"].verdict == "ok"
    assert ns["hair_fit"].verdict == "withheld" and ns["hair_fit"].reasons
    assert len(ns["hair_lines"]) == 3
    assert ns["res"].status == "ok" and ns["res"].compression.phi_exp is not None
    out = ns["out"]
    assert (out / "report.html").is_file() and (out / "results.json").is_file()
    # the figures render headless (what a notebook does with them)
    figs[-1].savefig(tmp_path / "last.png")
    assert (tmp_path / "last.png").stat().st_size > 1000


if __name__ == "__main__":
    import tempfile
    import time

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        run_tutorial(Path(d), echo=True)
    print(f"--- {time.perf_counter() - t0:.1f} s", file=sys.stderr)
