"""Do the stretching stage's stated errors cover the truth? (issue 29 item 7, issue 31 item 1)

    python benchmarks/coverage_stretching.py [--samples 50] [--breakdown]

Each realisation is the polypropylene-like sample of issue 31
(:data:`fiberlab.synth.elastica.PP_LIKE`: κ = 3.2e-12 J·m, μ0 = 1 N, two 40 mm fibers,
reference photos at 20 µm/px, a zero-load row and 25 forces 1e-6 – 0.05 N read with 2e-7 N
of noise, clipped at 0 N, lengths with 1 µm; the truth is the exact discrete elastica).
Every fiber is analysed as ``fiberlab run`` does: its photo rendered and read back, the
centerline extracted, the clamped modes projected (``ReferenceShape.from_modes``), the law
fitted (``fit_stretching`` defaults) and the two fibers combined (``summarize_stretching``).
The table gives, for κ and μ0 of each fiber and of each sample, how often the truth lies
within ±1σ and ±2σ of the stated error (issue 29 asks ≥ 60 % and ≥ 90 %), and the median
and spread of value/truth.

``--breakdown`` refits each fiber with one part of the error removed, to bound each bias
(docs/mechanics.md): the true intrinsic shape instead of the photo's (the photo's noise
and resolved band), the true shape cut to its first half of modes (modes beyond a
narrower band), the true forces (the load cell's noise), the zero-load row dropped.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from fiberlab.centerline import extract_centerlines
from fiberlab.io.images import read_image
from fiberlab.shapes import fiber_modes
from fiberlab.stretching import ReferenceShape, fit_stretching, summarize_stretching
from fiberlab.synth.elastica import PP_LIKE, polypropylene_like_fiber


def reference_from_photo(photo):
    """The reference shape as the pipeline takes it from a photo (written, read back)."""
    with tempfile.TemporaryDirectory() as d:
        image, _ = read_image(photo.save(os.path.join(d, "reference.png")))
    lines, _ = extract_centerlines(image, polarity="dark", passes=2)
    if len(lines) != 1:
        raise RuntimeError(f"expected one fiber in the photo, found {len(lines)}")
    fm = fiber_modes(np.asarray(lines[0].points_px), lines[0].sigma_px, photo.pixel_size_m,
                     ends="clamped")  # fmt: skip
    return ReferenceShape.from_modes(fm)


def _variants(log, ref, truth):
    """The breakdown's refits: name -> (length, force, shape)."""
    L, F = log["length_m"].to_numpy(), log["force_N"].to_numpy()
    half = truth.a_m.size // 2
    cut = ReferenceShape(truth.contour_length_m, truth.q_per_m[:half], truth.a_m[:half])
    return {
        "true shape": (L, F, truth),
        "true shape, first half of modes": (L, F, cut),
        "true forces": (L, log["force_true_N"].to_numpy(), ref),
        "zero-load row dropped": (L[1:], F[1:], ref),
    }


def _coverage(values, errors, truth):
    z = (np.asarray(values) - truth) / np.asarray(errors)
    r = np.asarray(values) / truth
    lo, hi = np.percentile(r, [16, 84])
    return (f"{np.mean(np.abs(z) <= 1):6.0%} {np.mean(np.abs(z) <= 2):6.0%}   "
            f"{np.median(r):.4f}  {lo:.4f}–{hi:.4f}")  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=50, help="realisations of the sample")
    ap.add_argument("--breakdown", action="store_true", help="refit with parts removed")
    args = ap.parse_args(argv)
    k_true, m_true = PP_LIKE["kappa_J_m"], PP_LIKE["mu0_N"]
    fibers, samples, parts = [], [], {}
    t0 = time.perf_counter()
    fit_time = 0.0
    for s in range(args.samples):
        fits = []
        for i in range(2):
            seed = 2 * s + i
            photo, log, truth = polypropylene_like_fiber(seed)
            ref = reference_from_photo(photo)
            t = time.perf_counter()
            fit = fit_stretching(log["length_m"], log["force_N"], shape=ref, name=f"fiber {seed}")
            fit_time += time.perf_counter() - t
            if fit.withheld:
                print(f"fiber {seed}: withheld ({fit.withheld})")
                continue
            fits.append(fit)
            fibers.append((fit.kappa_J_m, fit.kappa_stderr_J_m, fit.mu0_N, fit.mu0_stderr_N))
            if args.breakdown:
                for name, (L, F, shape) in _variants(log, ref, truth).items():
                    v = fit_stretching(L, F, shape=shape)
                    parts.setdefault(name, []).append((v.kappa_J_m / fit.kappa_J_m,
                                                       v.kappa_J_m / k_true))  # fmt: skip
        if fits:
            sm = summarize_stretching(fits)
            samples.append((sm.kappa_J_m, sm.kappa_stderr_J_m, sm.mu0_N, sm.mu0_stderr_N))
    fb, sp = np.array(fibers), np.array(samples)
    print(f"\n{args.samples} samples, {len(fb)} fibers fitted; "
          f"{time.perf_counter() - t0:.0f} s in all, {fit_time / max(len(fb), 1):.2f} s per fit")
    print("\n| quantity | n | truth within ±1σ | within ±2σ | median value/truth | 16–84 % |")
    print("|---|---|---|---|---|---|")
    for label, arr in (("fiber", fb), ("sample", sp)):
        for what, col, truth in (("κ", 0, k_true), ("μ0", 2, m_true)):
            c = _coverage(arr[:, col], arr[:, col + 1], truth).split()
            print(f"| {label} {what} | {len(arr)} | {c[0]} | {c[1]} | {c[2]} | {c[3]} |")
    if parts:
        ratios = fb[:, 0] / k_true
        print(f"\nκ/κ_true as fitted: median {np.median(ratios):.4f}, "
              f"mean {ratios.mean():.4f} ± {ratios.std(ddof=1) / np.sqrt(ratios.size):.4f}")
        print("\n| refit with | κ/κ_true, mean ± its error | change of κ, mean ± its error |")
        print("|---|---|---|")
        for name, v in parts.items():
            v = np.array(v)
            n = len(v)
            print(f"| {name} | {v[:, 1].mean():.4f} ± {v[:, 1].std(ddof=1) / np.sqrt(n):.4f} | "
                  f"{v[:, 0].mean() - 1:+.4f} ± {v[:, 0].std(ddof=1) / np.sqrt(n):.4f} |")


if __name__ == "__main__":
    main()
