"""The two shape descriptors against slope: chord-frame α and intrinsic α, with known truth.

    python benchmarks/slopes.py [--alphas 2 3 4] [--slopes 0.05 0.3 0.6] [--fibers 40] [--seeds 3]

Two populations per row, both PLD with exponent α in clamped modes up to beyond the optical
limit (so that no fit range runs into a cut-off of the truth):

* **bent**: a shape Z(u) over the arc length u, bent for real through the tangent angle
  θ(u) = Z'(u), i.e. the curve (∫cos θ, ∫sin θ), one point per pixel of arc, 0.05 px noise.
  Its intrinsic profile (fiberlab.intrinsic) is Z exactly, at any slope; its chord-frame
  ζ0(x) is a different function once the slopes are large (and does not exist once it folds
  back).  Columns: the intrinsic α − truth, and the chord-frame α of the same fibers − truth
  (over the fibers that are single-valued along their chord).
* **graph**: a chord-frame profile ζ0(x) drawn directly, at the same rms slope: its
  chord-frame α is exact at any slope (the descriptor has no small-slope error).

Also: the median largest slope max|ζ0'| of the bent fibers, the median ratio of the exact to
the small-slope bending energy of the graph fibers (fiberlab.intrinsic.bending_energy_ratio:
how far the theory's energy is from the fiber's there), and the chord − intrinsic difference
of the bent fibers in units of the larger error.  Errors are the bootstrap errors, averaged
over seeds (the mean Δα's error is that / √seeds).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fiberlab.intrinsic import bending_energy_ratio, intrinsic_modes
from fiberlab.modes import clamped_modes
from fiberlab.shapes import fiber_modes, fit_spectrum, modes_table
from fiberlab.spectra import pld_spectrum, random_pld_amplitudes
from fiberlab.synth.images import chord_shape_px

PIXEL_M = 1e-5
LENGTH_PX = 1500.0
N_MODES = 330  # beyond the 311 modes fiber_modes computes for 1500 px at 12 px
SIGMA_PX = 0.05


def bent_fiber(a_px, rng, sigma_px=SIGMA_PX):
    """Points (px) of the curve whose tangent angle is Z'(u) for Z = Σ a_k Φ_k(u/ℓ)."""
    u = np.linspace(0.0, LENGTH_PX, int(4 * LENGTH_PX) + 1)
    theta = a_px @ clamped_modes(u / LENGTH_PX, a_px.size, derivative=1) / LENGTH_PX
    mid = 0.5 * (theta[1:] + theta[:-1])
    step = u[1] - u[0]
    x = np.r_[0.0, np.cumsum(np.cos(mid) * step)]
    y = np.r_[0.0, np.cumsum(-np.sin(mid) * step)]
    pts = np.column_stack([x, y])[::4]  # one point per pixel of arc length
    return pts + rng.normal(0.0, sigma_px, pts.shape)


def graph_fiber(a_px, rng, sigma_px=SIGMA_PX):
    x, zeta = chord_shape_px(a_px, LENGTH_PX, step_px=1.0)
    pts = np.column_stack([x, -zeta])
    return pts + rng.normal(0.0, sigma_px, pts.shape)


def _fit(fibers, seed):
    if len(fibers) < 3:
        return None
    return fit_spectrum(modes_table([("f", i, fm) for i, fm in enumerate(fibers)]), n_boot=50,
                        rng=seed)  # fmt: skip


def run(alpha, slope_rms, n_fibers, seed):
    rng = np.random.default_rng(seed)
    q, z = pld_spectrum(LENGTH_PX, 1.0, alpha, 0, N_MODES - 1)
    z *= slope_rms**2 / np.sum(z * q * q)
    amps = random_pld_amplitudes(z, n_fibers, rng)
    chord, arc, graph, slopes, energy = [], [], [], [], []
    for a in amps:
        pts = bent_fiber(a, rng)
        sig = np.full(len(pts), SIGMA_PX)
        arc.append(intrinsic_modes(pts, sig, PIXEL_M))
        try:
            fm = fiber_modes(pts, sig, PIXEL_M)
            chord.append(fm)
            slopes.append(fm.max_slope)
        except ValueError:  # folds back along its chord
            slopes.append(np.inf)
        g = graph_fiber(a, rng)
        graph.append(fiber_modes(g, np.full(len(g), SIGMA_PX), PIXEL_M))
        energy.append(bending_energy_ratio(a * PIXEL_M, LENGTH_PX * PIXEL_M))
    return (_fit(arc, seed), _fit(chord, seed), _fit(graph, seed), float(np.median(slopes)),
            len(chord), float(np.median(energy)))  # fmt: skip


def _d(fits, alpha):
    fits = [f for f in fits if f is not None and f.ok]
    if not fits:
        return "      –       –", None
    d = np.mean([f.alpha for f in fits]) - alpha
    err = np.sqrt(np.mean([f.alpha_stderr**2 for f in fits]))
    return f"{d:+7.3f} {err:7.3f}", fits


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alphas", type=float, nargs="+", default=[2.0, 3.0, 4.0])
    ap.add_argument("--slopes", type=float, nargs="+",
                    default=[0.02, 0.05, 0.1, 0.2, 0.3, 0.45, 0.6])  # fmt: skip
    ap.add_argument("--fibers", type=int, default=40)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print("alpha  rms_slope  med_max|z0'|  single-valued  E_exact/E_small |"
          "  intrinsic: d_alpha err | chord (bent): d_alpha err | chord-intr/err |"
          "  graph chord: d_alpha err")
    for alpha in args.alphas:
        for s in args.slopes:
            runs = [run(alpha, s, args.fibers, seed) for seed in range(args.seeds)]
            arc, fa = _d([r[0] for r in runs], alpha)
            chord, fc = _d([r[1] for r in runs], alpha)
            graph, _ = _d([r[2] for r in runs], alpha)
            pairs = [(r[0], r[1]) for r in runs if r[0] is not None and r[1] is not None
                     and r[0].ok and r[1].ok]  # fmt: skip
            sep = (np.mean([abs(a.alpha - c.alpha) / max(a.alpha_stderr, c.alpha_stderr)
                            for a, c in pairs]) if pairs else np.nan)  # fmt: skip
            med = np.median([r[3] for r in runs])
            nv = np.mean([r[4] for r in runs])
            en = np.median([r[5] for r in runs])
            print(f"{alpha:5.1f}  {s:9.2f}  {med:12.3f}  {nv:8.1f}/{args.fibers:<4d}  {en:14.3f} |"
                  f"  {arc:>22} | {chord:>25} | {sep:14.2f} |  {graph:>22}", flush=True)
    print(f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
