"""Centerline benchmark: speed and accuracy of fiberlab.centerline vs a skeleton baseline.

Run from the repository root::

    python benchmarks/centerline.py            # full table (a few minutes)
    python benchmarks/centerline.py --quick    # fewer settings and repeats

For each case a 3000 × 800 px photo with one fiber (chord 2800 px) is rendered by
fiberlab.synth.images, written as an 8-bit PNG, and measured from the file:
read_image → detect_fibers → refine_centerline → fiber_modes ("load → modes", one core).
Reported per setting:

* time: median wall time of load → modes over the repeats (one thread);
* rms: RMS perpendicular distance of the interior points to the true centerline (px), and
  its ratio to the Cramér–Rao bound of a 1-px strip fit (synth.images.cramer_rao_px);
* T(λ): amplitude transfer a_meas/a_true of single modes of wavelength λ on a second image;
* 5 %: fraction of the PLD fiber's modes with |a_true| ≥ 60 × noise that are within 5 %.

The baseline is skimage.morphology.skeletonize of the same detection mask + longest path
through the skeleton, its pixel centres used directly as the centerline.
"""

from __future__ import annotations

import os

# one core, as the target says (must precede numpy's import)
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from fiberlab import centerline as cl  # noqa: E402
from fiberlab import shapes  # noqa: E402
from fiberlab.io.images import read_image  # noqa: E402
from fiberlab.modes import clamped_roots  # noqa: E402
from fiberlab.synth import images as si  # noqa: E402

SHAPE = (800, 3000)
LENGTH = 2800.0
ANGLE = 0.12  # tilted: no axis-aligned shortcut
PIX = 5e-6
WAVELENGTHS = (12.0, 16.0, 24.0, 48.0)

CASES = {
    # name: (width, blur, profile, contrast, full well, read noise)
    "thin w=2.5 SNR≈15": (2.5, 0.8, "cylinder", 0.3, 3000.0, 8.0),
    "thick w=8 SNR≈15": (8.0, 0.7, "cylinder", 0.3, 3000.0, 8.0),
    "thick w=8 SNR≈60": (8.0, 0.7, "cylinder", 0.5, 20000.0, 10.0),
}


def _render(case, amplitudes_px=None, seed=0):
    width, blur, profile, contrast, fw, rn = CASES[case]
    kw = dict(blur_px=blur, profile=profile, contrast=contrast, full_well_e=fw, read_noise_e=rn)
    return si.synth_image(shape=SHAPE, length_px=LENGTH, width_px=width, alpha=3.0,
                          amplitudes_px=amplitudes_px, angle_rad=ANGLE, seed=seed,
                          pixel_size_m=PIX, **kw)  # fmt: skip


def _transfer_amplitudes():
    """Single modes at the chosen wavelengths, each with rms slope ≈ 0.02."""
    beta = clamped_roots(2000)
    amps = np.zeros(2000)
    ks = []
    for lam in WAVELENGTHS:
        k = int(np.argmin(np.abs(2 * np.pi * LENGTH / beta - lam)))
        amps[k] = 0.02 * LENGTH / beta[k]
        ks.append(k)
    return amps[: max(ks) + 1], ks


def ours(path, knobs):
    image, _ = read_image(path)
    cls, det = cl.extract_centerlines(image, **knobs)
    c = cls[0]
    fm = shapes.fiber_modes(c.points_px, c.sigma_px, PIX)
    return c.points_px, fm


def baseline(path):
    image, _ = read_image(path)
    det = cl.detect_fibers(image)
    cand = det.fibers[0]
    x0, y0, x1, y1 = cand.bbox
    mask = det.labels[y0:y1, x0:x1] == cand.label
    path_px, _, _ = cl.skeleton_longest_path(mask)  # skimage.morphology.skeletonize inside
    pts = path_px + np.array([x0, y0], float)
    # skeleton pixels are not single-valued along x on a staircase: keep one per chord step
    x, _, _, _, rev = shapes.chord_frame(pts, 1.0)
    if rev:
        pts = pts[::-1]
    keep = np.r_[True, np.diff(np.maximum.accumulate(x)) > 0]
    pts = pts[keep]
    fm = shapes.fiber_modes(pts, np.full(len(pts), 1 / np.sqrt(12)), PIX)
    return pts, fm


def _time(fn, reps):
    out, times = None, []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, float(np.median(times))


def _truth_canonical(f):
    c, s = np.cos(f.angle_rad), np.sin(f.angle_rad)
    flip = c < -1e-12 or (abs(c) <= 1e-12 and s < 0)
    return shapes.reverse_amplitudes(f.amplitudes_m) if flip else f.amplitudes_m


def run(quick=False):
    reps = 3 if quick else 7
    settings = [
        ("ours", dict(passes=2)),
        ("ours", dict(passes=1)),
        ("ours", dict(passes=3)),
        ("ours", dict(passes=2, half_width_px="auto+4")),
        ("ours", dict(passes=2, spacing_px=2.0)),
        ("skeleton", None),
    ]
    if quick:
        settings = [settings[0], settings[1], settings[-1]]
    cases = list(CASES) if not quick else list(CASES)[:2]
    amps_t, ks = _transfer_amplitudes()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            pld = _render(case, seed=1)
            tr = _render(case, amplitudes_px=amps_t, seed=2)
            p_pld = pld.save(Path(tmp) / "pld.png")
            p_tr = tr.save(Path(tmp) / "transfer.png")
            width, blur, profile, contrast, fw, rn = CASES[case]
            f = pld.fibers[0]
            crb = si.cramer_rao_px(
                width, blur, contrast=contrast, full_well_e=fw, read_noise_e=rn,
                profile=profile, angle_rad=f.angle_rad,
            )  # fmt: skip
            # warm the numba cache / imports once
            ours(p_pld, {})
            for name, knobs in settings:
                if name == "ours":
                    kn = dict(knobs)
                    if kn.get("half_width_px") == "auto+4":
                        # 4 px wider than the automatic half width of this image
                        auto = cl.extract_centerlines(read_image(p_pld)[0])[0][0]
                        kn["half_width_px"] = round(auto.half_width_px + 4.0, 1)
                    (pts, fm), dt = _time(lambda kn=kn, p=p_pld: ours(p, kn), reps)
                    (pts_t, fm_t) = ours(p_tr, kn)
                    label = ", ".join(f"{k}={v:g}" for k, v in kn.items())
                else:
                    (pts, fm), dt = _time(lambda p=p_pld: baseline(p), reps)
                    pts_t, fm_t = baseline(p_tr)
                    label = "skeletonize + longest path"
                d = f.perpendicular_distance(pts[1:-1])
                rms = float(np.sqrt(np.mean(d**2)))
                ft = tr.fibers[0]
                a_t = _truth_canonical(ft)
                trans = [fm_t.amplitude_m[k] / a_t[k] for k in ks]
                a_true = _truth_canonical(f)
                n = min(a_true.size, fm.k.size)
                strong = np.abs(a_true[:n]) >= 60 * np.sqrt(fm.floor_m2[:n])
                within = np.abs(fm.amplitude_m[:n] - a_true[:n]) <= 0.05 * np.abs(a_true[:n])
                frac = float(np.mean(within[strong])) if strong.any() else float("nan")
                rows.append((case, name, label, dt, rms, crb, rms / crb, trans, frac,
                             int(strong.sum()), fm.k_max_resolved))  # fmt: skip
                print(_fmt(rows[-1]), flush=True)
    return rows


def _fmt(r):
    case, name, label, dt, rms, crb, ratio, trans, frac, nstrong, kres = r
    t = " | ".join(f"{v:.3f}" for v in trans)
    return (f"| {case} | {name}: {label} | {dt:.3f} | {rms:.4f} | {crb:.4f} | {ratio:.2f} | {t} "
            f"| {frac:.2f} ({nstrong}) | {kres} |")  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer settings and repeats")
    args = ap.parse_args(argv)
    lam = " | ".join(f"T({v:g} px)" for v in WAVELENGTHS)
    print(f"| case | method: knobs | load→modes (s) | rms ⊥ (px) | CRB (px) | rms/CRB | {lam} "
          "| within 5 % (n strong) | k resolved |")  # fmt: skip
    print("|" + "---|" * (10 + len(WAVELENGTHS) - 1))
    run(quick=args.quick)


if __name__ == "__main__":
    main()
