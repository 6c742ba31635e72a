"""Time and peak memory of the table reader on a huge instrument export.

    python benchmarks/tables.py [--rows 10000000] [--dir DIR]

Writes a 3-column export (``Time (s),Extension (mm),Load (N)``, ~33 bytes a row: 10 M rows
≈ 330 MB) into DIR (a temporary folder by default; a file already there with the same
number of rows is reused), then reads it with :func:`fiberlab.io.tables.read_log` in a fresh
process and reports the wall time and the peak resident memory (``resource.getrusage``,
``ru_maxrss``) of that process, next to its memory after the imports. It then appends one
bad cell on the last line and times the error path, which must name that line exactly.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HEADER = "Time (s),Extension (mm),Load (N)\n"


def write_export(path: Path, rows: int, chunk: int = 500_000) -> None:
    """A Bluehill-like export written chunk by chunk (little memory)."""
    rng = np.random.default_rng(0)
    with open(path, "w", newline="") as fh:
        fh.write('"Specimen label","1A"\n"Rate","1 mm/min"\n\n' + HEADER)
        for start in range(0, rows, chunk):
            i = np.arange(start, min(rows, start + chunk))
            t = i * 1e-3
            x = 0.2 + t * 1e-3 + 1e-4 * rng.standard_normal(i.size)
            f = 10.0 + 50.0 * x + 0.01 * rng.standard_normal(i.size)
            block = np.column_stack([t, x, f])
            np.savetxt(fh, block, fmt=("%.6f", "%.7f", "%.6f"), delimiter=",")


def _count_rows(path: Path) -> int:
    with open(path, "rb") as fh:
        return sum(buf.count(b"\n") for buf in iter(lambda: fh.read(1 << 24), b"")) - 4


def read_child(path: str) -> None:
    """Run in a fresh process: import, read, report seconds and memory as JSON."""
    from fiberlab.errors import InputError
    from fiberlab.io.tables import read_log

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    out = {"error": None}
    try:
        table = read_log(path, ["time", "displacement", "force"], required=["displacement"])
        out["rows"] = table.n_rows
        out["last_line"] = int(table.lines[-1])
        out["describe"] = list(table.describe())
    except InputError as exc:
        out["error"] = exc.reason
    out["seconds"] = time.perf_counter() - t0
    out["rss_after_imports_MiB"] = before / 1024
    out["peak_rss_MiB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def _run(path: Path) -> dict:
    cmd = [sys.executable, __file__, "--read-child", str(path)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=10_000_000)
    ap.add_argument("--dir", type=Path, default=None, help="where the export is written/kept")
    ap.add_argument("--read-child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.read_child:
        return read_child(args.read_child)
    tmp = None
    folder = args.dir
    if folder is None:
        tmp = tempfile.TemporaryDirectory()
        folder = Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"export_{args.rows}.csv"
    try:
        if not (path.exists() and _count_rows(path) == args.rows):
            t0 = time.perf_counter()
            write_export(path, args.rows)
            print(f"wrote {path} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        size = path.stat().st_size
        good = _run(path)
        bad_path = folder / f"export_{args.rows}_bad.csv"
        shutil.copyfile(path, bad_path)
        with open(bad_path, "a") as fh:
            fh.write("1.0,SECRET,2.0\n")
        bad = _run(bad_path)
        bad_path.unlink()
        print(f"{args.rows:,} rows, {size / 1e6:.0f} MB, {os.cpu_count()} CPUs\n")
        print("| case | wall (s) | peak RSS (MiB) | RSS after imports (MiB) | result |")
        print("|---|---|---|---|---|")
        print(
            f"| read | {good['seconds']:.1f} | {good['peak_rss_MiB']:.0f} | "
            f"{good['rss_after_imports_MiB']:.0f} | {good.get('rows', 0):,} rows, last line "
            f"{good.get('last_line')} |"
        )
        print(
            f"| bad cell on the last line | {bad['seconds']:.1f} | {bad['peak_rss_MiB']:.0f} | "
            f"{bad['rss_after_imports_MiB']:.0f} | {bad['error']} |"
        )
        if good["error"]:
            print(f"\nread failed: {good['error']}")
        else:
            print("\n" + "\n".join(good["describe"]))
    finally:
        if tmp is not None:
            tmp.cleanup()


if __name__ == "__main__":
    main()
