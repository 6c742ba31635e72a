"""Speed–accuracy benchmark of the equation-of-state solvers (a script, not a timed test).

    python benchmarks/theory.py            # full table (≈ 1 min)
    python benchmarks/theory.py --quick    # fewer repeats

For each quality preset of ``p_self_2d``: wall time of one full EOS (200 points, 300 modes,
d/d0 from 1e-3 to 0.999, one thread) and its maximum relative error against the slow,
independent ODE reference in ``fiberlab/synth/reference.py``; the same for the SMD integral
against a 40-digit mpmath quadrature.  Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from fiberlab.spectra import pld_spectrum  # noqa: E402
from fiberlab.synth.reference import ReferenceEOS, smd_mpmath  # noqa: E402
from fiberlab.theory import (  # noqa: E402
    QUALITY_PRESETS,
    p_self_2d,
    p_smd_normalised,
    self_consistent_eos,
)


def best_time(fn, repeats):
    fn()  # warm (numba compilation, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), float(np.median(times))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    repeats = 10 if args.quick else 50
    kappa, d0, n_modes = 1e-9, 3e-4, 300
    d = d0 * np.geomspace(1e-3, 0.999, 200)
    print(f"## p_self_2d: 200 points x {n_modes} modes, d/d0 = 1e-3 … 0.999, one thread\n")
    print(
        "| quality | nodes/panel | panel width | α | time min (ms) | time median (ms) "
        "| max rel. error vs ODE reference |"
    )
    print("|---|---|---|---|---|---|---|")
    for alpha in (2.0, 3.5, 5.0):
        q, z = pld_spectrum(0.01, 1e-4, alpha, 0, n_modes - 1)
        eos = self_consistent_eos(q, z, kappa=kappa, d0=d0, quality="precise")
        t0 = time.perf_counter()
        ref = ReferenceEOS(q, z, kappa, d0, (0.5 * eos.B0, 2 * eos.B0))
        P_ref = ref.pressure(d)
        t_ref = time.perf_counter() - t0
        for quality, preset in QUALITY_PRESETS.items():

            def run(quality=quality, q=q, z=z):
                return p_self_2d(d, q=q, z=z, kappa=kappa, d0=d0, quality=quality)

            t_min, t_med = best_time(run, repeats)
            err = np.max(np.abs(run() / P_ref - 1))
            print(
                f"| {quality} | {preset['nodes']} | {preset['panel_width']} | {alpha} | "
                f"{t_min * 1e3:.2f} | {t_med * 1e3:.2f} | {err:.1e} |"
            )
        print(
            f"| reference (ODE, DOP853 rtol 1e-13) | – | – | {alpha} | {t_ref * 1e3:.0f} | – | – |"
        )
    r = np.concatenate([np.geomspace(1e-12, 1.0, 100), 2 - np.geomspace(1e-4, 1.0, 100)[::-1]])
    t_min, t_med = best_time(lambda: p_smd_normalised(r), repeats)
    check = r[:: 10 if args.quick else 4]
    err = max(abs(p_smd_normalised(x) / smd_mpmath(x) - 1) for x in check)
    print("\n## p_smd_normalised: 200 points, r = 1e-12 … 1.9999\n")
    print("| time min (ms) | time median (ms) | max rel. error vs mpmath (40 digits) |")
    print("|---|---|---|")
    print(f"| {t_min * 1e3:.2f} | {t_med * 1e3:.2f} | {err:.1e} ({check.size} points) |")


if __name__ == "__main__":
    main()
