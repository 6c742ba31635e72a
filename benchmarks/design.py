"""Time of ``fiberlab design`` on a 40-point target, and the EOS evaluations it takes.

    python benchmarks/design.py [--samples 512] [--free alpha zeta_rms_m kappa_J_m]

The target is the EOS of a known design (α = 3.5, ⟨ζ0²⟩^½ = 100 µm, L = 5 cm, k = 1…40,
κ = 1e-9 N·m², N = 10⁴, D0 = 5 mm, L_y = 2 cm, Φ = 1) at 40 compressions D0/D = 1.1…4, with a
5 % tolerance.  Prints, per number of Sobol points: wall time, EOS evaluations, best misfit,
whether the true design lies inside every feasible range, and the ranges.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fiberlab.design import DesignProblem, PhiModel, Target, Variable, design_pressure, solve_design

TRUE = dict(alpha=3.5, zeta_rms_m=1e-4, length_m=0.05, kmin=1, kmax=40, kappa_J_m=1e-9,
            fiber_count=1e4, D0_m=5e-3, Ly_m=0.02)  # fmt: skip
BOUNDS = dict(alpha=(2.0, 5.0), zeta_rms_m=(2e-5, 5e-4), kappa_J_m=(1e-10, 1e-8),
              fiber_count=(1e3, 1e5), D0_m=(2e-3, 1e-2))  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, nargs="+", default=[128, 512])
    ap.add_argument("--free", nargs="+", default=["alpha", "zeta_rms_m", "kappa_J_m"],
                    choices=sorted(BOUNDS))  # fmt: skip
    ap.add_argument("--quality", default="standard", choices=["fast", "standard", "precise"])
    args = ap.parse_args(argv)
    x = np.geomspace(1.1, 4.0, 40)
    target = Target(x=x, P_Pa=design_pressure(x, TRUE, phi=1.0), tolerance=0.05)
    variables = {k: Variable(k, value=float(v)) for k, v in TRUE.items()}
    for k in args.free:
        variables[k] = Variable(k, bounds=BOUNDS[k])
    problem = DesignProblem(target, variables, PhiModel("given", 1.0, 0.0), quality=args.quality)
    print(f"free: {', '.join(args.free)}; 40 target points, tolerance 5 %, quality {args.quality}")
    print("| Sobol points | wall (s) | EOS evaluations | best misfit | truth in every range |")
    print("|---|---|---|---|---|")
    for n in args.samples:
        t0 = time.perf_counter()
        res = solve_design(problem, n_samples=n)
        wall = time.perf_counter() - t0
        inside = all(lo <= TRUE[k] <= hi for k, (lo, hi) in res.ranges.items())
        print(f"| {n} | {wall:.1f} | {res.evaluations} | {res.best_misfit:.2g} | {inside} |")
        for k, (lo, hi) in res.ranges.items():
            print(f"|   {k} | {lo:.4g} – {hi:.4g} (true {TRUE[k]:g}) | | | |")


if __name__ == "__main__":
    main()
