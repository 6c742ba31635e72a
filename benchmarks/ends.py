"""Free ends: α bias against the size of the end slopes, for each way of treating the ends.

    python benchmarks/ends.py [--alphas 2 3 4] [--fibers 30]

Synthetic point sets (2001 px long, 0.05 px noise): a PLD shape on the clamped modes (rms
slope 0.05) plus the cubic that gives it end slopes θ0, θ1 drawn with rms ``ratio`` × 0.05,
as a snippet lying free has.  Each row: ends = clamped (slopes leak as q⁻⁴), free (free–free
modes: they do not) or auto (per fiber, from the end-slope test), how many fibers went
free, the fitted α minus the truth with its bootstrap error, the span of the fit range in q,
and the verdict.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fiberlab.modes import clamped_modes
from fiberlab.shapes import fiber_modes, fit_spectrum, modes_table
from fiberlab.spectra import pld_spectrum, random_pld_amplitudes

PIXEL_M = 1e-6
LENGTH_PX = 2000.0
SLOPE_RMS = 0.05


def table(alpha, n_fibers, ratio, ends, seed, sigma_px=0.05):
    rng = np.random.default_rng(seed)
    x = np.arange(0.0, LENGTH_PX + 1)
    q, z = pld_spectrum(LENGTH_PX, 1.0, alpha, 0, 299)
    z *= (SLOPE_RMS / np.sqrt(np.sum(z * q * q))) ** 2
    basis = clamped_modes(x / LENGTH_PX, 300)
    rows, n_free = [], 0
    for i, a in enumerate(random_pld_amplitudes(z, n_fibers, rng)):
        th0, th1 = rng.normal(0.0, ratio * SLOPE_RMS, 2)
        L = LENGTH_PX
        zeta = a @ basis + th0 * x - (2 * th0 + th1) * x**2 / L + (th0 + th1) * x**3 / L**2
        zeta = zeta + rng.normal(0.0, sigma_px, x.size)
        fm = fiber_modes(np.column_stack([x, -zeta]), np.full(x.size, sigma_px), PIXEL_M,
                         n_modes=300, ends=ends)  # fmt: skip
        rows.append(("synthetic", i, fm))
        n_free += fm.ends == "free"
    return modes_table(rows), n_free


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alphas", type=float, nargs="+", default=[2.0, 3.0, 4.0])
    ap.add_argument("--ratios", type=float, nargs="+", default=[0.0, 0.5, 1.0, 2.0])
    ap.add_argument("--fibers", type=int, default=30)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print("alpha  end/rms slope  ends     free  d_alpha  boot_err   span  verdict")
    for alpha in args.alphas:
        for ratio in args.ratios:
            for ends in ("clamped", "free", "auto"):
                t, n_free = table(alpha, args.fibers, ratio, ends, seed=int(10 * alpha))
                f = fit_spectrum(t, n_boot=50, rng=1)
                span = f.q_max_per_m / f.q_min_per_m if f.n_points else float("nan")
                d = (
                    f"{f.alpha - alpha:+7.3f}  {f.alpha_stderr:8.3f}"
                    if f.n_points
                    else "      –         –"
                )
                print(f"{alpha:5.1f}  {ratio:13.1f}  {ends:7s}  {n_free:4d}  {d}  {span:5.1f}  "
                      f"{f.verdict}")  # fmt: skip
    print(f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
