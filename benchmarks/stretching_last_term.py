"""Which prefactor of the stretching law's last term the exact elastica supports (issue 15, item 5).

    python benchmarks/stretching_last_term.py

L/L0 = 1 + f/μ0 − c (1 + 2f/μ0) S2 + c' (κ/μ0) S1, orthonormal clamped amplitudes, c = 1/2.
fiberlab uses c' = 1/2; physics.md proposes c' = 1.  The independent discrete extensible
elastica (fiberlab.synth.elastica, exact geometry) decides: for a demo-like fiber (chord 5 mm,
κ = 7.4e-9 J·m, μ0 = 2 N, so κ/μ0 is large enough for the term to show) this prints L/L0 − 1
at zero force and the largest deviation from the elastica over the force range, relative to the
length deficit, for c' = 0, 1/2 and 1.
"""

from __future__ import annotations

import numpy as np

from fiberlab.stretching import stretching_curve
from fiberlab.synth.elastica import DiscreteElastica
from fiberlab.synth.recordings import random_reference_shape


def main():
    chord, kappa, mu0 = 0.005, 7.4e-9, 2.0
    f = np.concatenate([[0.0], np.geomspace(1e-8, 0.05, 40)])
    print("seed  c'   L/L0-1 at f=0   exact at f=0   max|law-exact|/deficit")
    for seed in (3, 11):
        shape = random_reference_shape(chord_m=chord, n_modes=20, rms_slope=0.05, seed=seed)
        el = DiscreteElastica(shape.a_m, chord, kappa_J_m=kappa, mu0_N=mu0, n_segments=300)
        exact = el.solve(f)["length_m"] / el.contour_length
        law = stretching_curve(f, kappa_J_m=kappa, mu0_N=mu0, shape=shape, method="matrix")
        # the law as shipped has c' = 1/2; its last term alone is what c' scales
        no_last = stretching_curve(f, kappa_J_m=kappa, mu0_N=1e30, shape=shape, method="matrix")
        stretch = f / mu0 - 2 * f / mu0 * (1 - no_last)  # the f/μ0 terms c' leaves alone
        last_half = law - no_last - stretch  # (κ/(2μ0)) S1
        deficit = 1 - exact[0]
        for cp in (0.0, 0.5, 1.0):
            curve = no_last + stretch + last_half * (cp / 0.5)
            dev = np.max(np.abs(curve - exact)) / deficit
            print(f"{seed:4d}  {cp:3.1f}  {curve[0] - 1:+.4e}     {exact[0] - 1:+.4e}    {dev:.3f}")


if __name__ == "__main__":
    main()
