"""Peak memory of the photo analysis of ONE image versus its size → the pixel budget.

For each size, a synthetic fiber photo is rendered (``fiberlab.synth.images.synth_image``, in its
own process) and written as a PNG; then a fresh process warms up (imports, numba JIT on a small
image), takes its resident set as the baseline, resets the peak (``/proc/self/clear_refs``) and
runs what the pipeline runs on one photo::

    read_image → extract_centerlines(passes=2) → fiber_modes per centerline
               → qc_overlay(max_side_px=1600) → PNG encode

The peak resident set (``VmHWM``) minus the baseline is the working memory of that image; its
slope over the sizes is the bytes per pixel that sets ``DEFAULT_MAX_MEGAPIXELS`` in
``fiberlab.io.images``.  Real scans given with ``--real`` are measured the same way.

    python benchmarks/image_memory.py                       # 2, 8, 16, 32 MP + real scans
    python benchmarks/image_memory.py --sizes 1 2 4 --colour16 4

Linux only (``/proc/self/status``).  Needs ~the measured peak of free memory for the largest
size (about 4 GB at 32 MP).
"""

from __future__ import annotations

import argparse
import gc
import glob
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_REAL = sorted(glob.glob("/work/shared/realdata/images/*.tif*"))


def _status_kib(field: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"{field} not in /proc/self/status")


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # resets VmHWM to the current RSS (Linux ≥ 4.0)
        return True
    except OSError:
        return False


def synth(megapixels: float, out: str, colour16: bool = False) -> None:
    """Render one photo of ``megapixels`` (4:3, three fibers ~0.6 × the width) to ``out``."""
    import cv2
    import numpy as np

    from fiberlab.synth.images import synth_image

    w = int(round((megapixels * 1e6 * 4 / 3) ** 0.5))
    h = int(round(megapixels * 1e6 / w))
    kw = {"bit_depth": 16, "colour": True} if colour16 else {}
    s = synth_image(shape=(h, w), n_fibers=3, length_px=(0.5 * w, 0.65 * w), width_px=5.0,
                    max_tilt_rad=0.3, seed=1, **kw)  # fmt: skip
    img = s.image
    if colour16 and img.ndim == 2:
        img = np.dstack([img, (img * 0.9).astype(img.dtype), (img * 0.8).astype(img.dtype)])
    if not cv2.imwrite(out, img):
        raise RuntimeError(f"could not write {out}")


def measure(path: str, polarity: str) -> dict:
    """Run the one-photo analysis on ``path`` in this (fresh) process; peak memory and times."""
    import cv2

    from fiberlab.centerline import extract_centerlines, qc_overlay
    from fiberlab.io.images import read_image
    from fiberlab.shapes import fiber_modes
    from fiberlab.synth.images import synth_image

    pixel = 5e-6
    # warm-up: imports done, numba kernels compiled, OpenCV / BLAS pools started
    warm = synth_image(shape=(300, 500), length_px=380.0, seed=0).image
    wl, wd = extract_centerlines(warm / 255.0, passes=2)
    for c in wl:
        fiber_modes(c.points_px, c.sigma_px, pixel)
    cv2.imencode(".png", qc_overlay(warm / 255.0, wl, wd, max_side_px=1600))
    del warm, wl, wd
    gc.collect()
    base = _status_kib("VmRSS")
    reset = _reset_peak()
    start_hwm = _status_kib("VmHWM")
    peaks, times = {}, {}

    t = time.perf_counter()
    img, meta = read_image(path, max_megapixels=None)
    times["read"], peaks["read"] = time.perf_counter() - t, _status_kib("VmHWM")
    t = time.perf_counter()
    lines, det = extract_centerlines(img, polarity=polarity, passes=2)
    times["centerlines"], peaks["centerlines"] = time.perf_counter() - t, _status_kib("VmHWM")
    t = time.perf_counter()
    n_modes = 0
    for c in lines:
        try:
            fiber_modes(c.points_px, c.sigma_px, pixel)
            n_modes += 1
        except ValueError:
            pass
    times["modes"], peaks["modes"] = time.perf_counter() - t, _status_kib("VmHWM")
    t = time.perf_counter()
    ok, _buf = cv2.imencode(".png", qc_overlay(img, lines, det, max_side_px=1600))
    times["overlay"], peaks["overlay"] = time.perf_counter() - t, _status_kib("VmHWM")
    del _buf
    gc.collect()
    retained = _status_kib("VmRSS")  # image, centerlines and detection still held
    return {
        "path": path,
        "width": int(img.shape[1]),
        "height": int(img.shape[0]),
        "native": f"{meta.dtype}×{meta.channels}",
        "fibers": len(lines),
        "measured": n_modes,
        "baseline_kib": base,
        "hwm_reset": reset,
        "start_hwm_kib": start_hwm,
        "peak_kib": peaks,
        "retained_kib": retained,
        "times_s": times,
    }


def _child(args: list[str]) -> tuple[dict | None, int, str]:
    """Run this script with ``args`` in a fresh interpreter: (its JSON line or None, its own
    ru_maxrss in KiB from ``os.wait4`` — not the max over all children — and an error line)."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(
            [sys.executable, __file__, *args],
            stdout=out,
            stderr=err,
            text=True,
            env={**os.environ, "OPENCV_LOG_LEVEL": "ERROR"},
        )
        _pid, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        text, etext = out.read().strip(), err.read().strip()
    if proc.returncode != 0:
        return None, 0, etext.splitlines()[-1] if etext else f"exit {proc.returncode}"
    return json.loads(text.splitlines()[-1] if text else "null"), usage.ru_maxrss, ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=float, nargs="*", default=[2, 8, 16, 32],
                    help="synthetic photo sizes in megapixels (8-bit grey PNG)")  # fmt: skip
    ap.add_argument(
        "--colour16",
        type=float,
        nargs="*",
        default=[8, 32],
        help="sizes of extra 16-bit colour photos (the largest read_image input)",
    )
    ap.add_argument("--real", nargs="*", default=DEFAULT_REAL, help="real scans to measure")
    ap.add_argument("--real-polarity", default="dark")
    ap.add_argument("--budget-gb", type=float, default=2.0, help="memory per image to allow")
    ap.add_argument("--json", help="write the raw results here")
    ap.add_argument("--_synth", nargs=3, help=argparse.SUPPRESS)
    ap.add_argument("--_measure", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._synth:
        synth(float(a._synth[0]), a._synth[1], a._synth[2] == "1")
        return 0
    if a._measure:
        print(json.dumps(measure(*a._measure)))
        return 0

    jobs = [(mp, False) for mp in a.sizes] + [(mp, True) for mp in a.colour16]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        inputs = []
        for mp, c16 in jobs:
            p = str(Path(tmp) / f"synth_{mp:g}mp{'_c16' if c16 else ''}.png")
            res, _, err = _child(["--_synth", str(mp), p, "1" if c16 else "0"])
            if err:
                print(f"synth {mp:g} MP failed: {err}", file=sys.stderr)
                continue
            inputs.append((f"synthetic {'16-bit colour' if c16 else '8-bit grey'}", p, "dark"))
        inputs += [(f"real scan {Path(p).name}", p, a.real_polarity) for p in a.real]
        for label, p, pol in inputs:
            res, maxrss, err = _child(["--_measure", p, pol])
            if err:
                print(f"{label}: failed: {err}", file=sys.stderr)
                continue
            res["label"] = label
            res["ru_maxrss_kib"] = maxrss
            res["file_bytes"] = os.path.getsize(p)
            rows.append(res)
            _print_row(res)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    _summary(rows, a.budget_gb)
    return 0


_HEADER = (
    "| image | pixels | MP | file | fibers | peak − baseline (MB) after read / centerlines / "
    "modes / overlay | peak bytes/px | held at the end (MB) | time (s) |\n"
    "|---|---|---|---|---|---|---|---|---|"
)


def _print_row(r: dict, header=[True]) -> None:  # noqa: B006 - print the header once
    if header[0]:
        print(_HEADER)
        header[0] = False
    px = r["width"] * r["height"]
    base = r["baseline_kib"]
    stages = [max(0, r["peak_kib"][k] - base) * 1024 / 1e6 for k in
              ("read", "centerlines", "modes", "overlay")]  # fmt: skip
    total = sum(r["times_s"].values())
    print(
        f"| {r['label']} ({r['native']}) | {r['width']}×{r['height']} | {px / 1e6:.1f} | "
        f"{r['file_bytes'] / 1e6:.1f} MB | {r['measured']}/{r['fibers']} | "
        + " / ".join(f"{s:,.0f}" for s in stages)
        + f" | {stages[-1] * 1e6 / px:.0f} | {(r['retained_kib'] - base) * 1024 / 1e6:,.0f}"
        f" | {total:.1f} |",
        flush=True,
    )


def _summary(rows: list[dict], budget_gb: float) -> None:
    import numpy as np

    if not rows:
        return
    print()
    for label in sorted({r["label"] for r in rows if r["label"].startswith("synthetic")}):
        sel = [r for r in rows if r["label"] == label]
        if len(sel) < 2:
            continue
        px = np.array([r["width"] * r["height"] for r in sel], float)
        mem = np.array([(r["peak_kib"]["overlay"] - r["baseline_kib"]) * 1024 for r in sel])
        slope, icpt = np.polyfit(px, mem, 1)
        fit_mp = (budget_gb * 1e9 - icpt) / slope / 1e6
        print(f"{label}: peak = {slope:.1f} bytes/px × pixels + {icpt / 1e6:.0f} MB "
              f"→ {budget_gb:g} GB at {fit_mp:.1f} MP")  # fmt: skip
    worst = max((r["peak_kib"]["overlay"] - r["baseline_kib"]) * 1024 / (r["width"] * r["height"])
                for r in rows)  # fmt: skip
    base_mb = np.mean([r["baseline_kib"] for r in rows]) * 1024 / 1e6
    print(
        f"largest peak per pixel of any image: {worst:.1f} bytes/px → {budget_gb:g} GB at "
        f"{budget_gb * 1e9 / worst / 1e6:.1f} MP; interpreter after warm-up: {base_mb:.0f} MB"
    )


if __name__ == "__main__":
    sys.exit(main())
