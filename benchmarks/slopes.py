"""How far the small-slope (chord-frame) analysis holds: α bias against the fibers' slopes.

    python benchmarks/slopes.py [--alphas 2 3 4] [--fibers 40] [--seeds 3]

Synthetic fibers are drawn *intrinsically*: a PLD shape ζ(u) in clamped modes over the arc
length u, bent for real through the tangent angle φ(u) = ζ'(u), i.e. the curve
(∫cos φ, ∫sin φ) sampled every pixel with 0.05 px of noise.  For small slopes this is the
chord-frame shape the analysis assumes; for large ones the chord-frame ζ0(x) is a distorted
version of it.  Each row: the rms slope asked for, the median over fibers of the measured
largest slope max|ζ0'| (what the pipeline reports per fiber), and the fitted α minus the
truth (mean over seeds, with the bootstrap error).  The small-slope bound in the pipeline
(``[shapes] max_slope``) is the largest max|ζ0'| at which |Δα| stays ≤ 0.05 for every α.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fiberlab.modes import clamped_modes
from fiberlab.shapes import fiber_modes, fit_spectrum, modes_table
from fiberlab.spectra import pld_spectrum, random_pld_amplitudes

PIXEL_M = 1e-5
LENGTH_PX = 1500.0
N_MODES = 150


def bent_fiber(a_px, rng, sigma_px=0.05):
    """Points (px) of the curve whose tangent angle is ζ'(u) for ζ = Σ a_k Φ_k(u/ℓ)."""
    u = np.linspace(0.0, LENGTH_PX, int(4 * LENGTH_PX) + 1)
    dphi = a_px @ clamped_modes(u / LENGTH_PX, a_px.size, derivative=1) / LENGTH_PX
    dx, dy = np.cos(dphi), np.sin(dphi)
    step = u[1] - u[0]
    x = np.r_[0.0, np.cumsum(0.5 * (dx[1:] + dx[:-1]) * step)]
    y = np.r_[0.0, np.cumsum(0.5 * (dy[1:] + dy[:-1]) * step)]
    pts = np.column_stack([x, y])[::4]  # one point per pixel of arc length
    return pts + rng.normal(0.0, sigma_px, pts.shape)


def run(alpha, slope_rms, n_fibers, seed):
    rng = np.random.default_rng(seed)
    q, z = pld_spectrum(LENGTH_PX, 1.0, alpha, 0, N_MODES - 1)
    z *= (slope_rms / np.sqrt(np.sum(z * q * q))) ** 2
    rows, slopes = [], []
    for i, a in enumerate(random_pld_amplitudes(z, n_fibers, rng)):
        pts = bent_fiber(a, rng)
        try:
            fm = fiber_modes(pts, np.full(len(pts), 0.05), PIXEL_M)
        except ValueError:  # folds back along its chord
            slopes.append(np.inf)
            continue
        rows.append(("bent", i, fm))
        slopes.append(fm.max_slope)
    if len(rows) < 3:
        return None, float(np.median(slopes)), len(rows)
    fit = fit_spectrum(modes_table(rows), n_boot=50, rng=seed)
    return fit, float(np.median(slopes)), len(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alphas", type=float, nargs="+", default=[2.0, 3.0, 4.0])
    ap.add_argument("--slopes", type=float, nargs="+",
                    default=[0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.6])  # fmt: skip
    ap.add_argument("--fibers", type=int, default=40)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print("alpha  rms_slope  median_max_slope  fibers  d_alpha   boot_err  verdict")
    for alpha in args.alphas:
        for s in args.slopes:
            fits, med, n = [], [], []
            for seed in range(args.seeds):
                fit, m, k = run(alpha, s, args.fibers, seed)
                fits.append(fit)
                med.append(m)
                n.append(k)
            fits = [f for f in fits if f is not None]
            if not fits:
                print(f"{alpha:5.1f}  {s:9.2f}  {np.median(med):16.3f}  {int(np.mean(n)):6d}"
                      "  (almost every fiber folds back along its chord)")  # fmt: skip
                continue
            d = np.mean([f.alpha for f in fits]) - alpha
            err = np.sqrt(np.mean([f.alpha_stderr**2 for f in fits]) / len(fits))
            verdicts = ",".join(sorted({f.verdict for f in fits}))
            print(f"{alpha:5.1f}  {s:9.2f}  {np.median(med):16.3f}  {int(np.mean(n)):6d}"
                  f"  {d:+7.3f}  {err:9.3f}  {verdicts}")  # fmt: skip
    print(f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
