"""The stretching law against the exact elastica (issue 15 item 5, issue 31 item 1).

    python benchmarks/stretching_last_term.py

L/L0 = 1 + f/μ0 − c (1 + 2f/μ0) S2(f̂) + c' (κ/μ0) S1(f̂), orthonormal clamped amplitudes,
c = 1/2 (fiberlab.stretching).  The independent discrete extensible elastica
(fiberlab.synth.elastica, exact geometry, 30 segments per mode) decides which form holds,
on fibers where κ/μ0 is large enough for the last term to show: chord 5 mm, κ = 7.4e-9 J·m,
μ0 = 2 N (κ/μ0 = 3.7e-9 m²), 20 modes, rms slope 0.05 (seeds 3 and 11), and a second kind,
chord 10 mm, κ = 2e-9 J·m, μ0 = 1 N, rms slope 0.08 (seed 5).

Part 1 prints the largest deviation of each form from the elastica over 0–0.06 N, relative
to the length deficit: c' = 0, 1/2 (fiberlab before issue 31) and 1 (the paper's print)
with the modes under f, and c' = 0 under f̂ = f (1 + f/μ0) in the chord and the arc frame
(``law="rod"``: the default).  Part 2 fits κ and μ0 to the elastica's exact curve (40
forces 1e-8 – 0.06 N, the true shape) with the length offset fixed and free, for the two
laws fiberlab offers and the rod in the chord frame.
"""

from __future__ import annotations

import numpy as np

from fiberlab.stretching import (
    ReferenceShape,
    _effective_modes,
    _extra,
    fit_stretching,
    stretching_curve,
)
from fiberlab.synth.elastica import elastica_stretching_log
from fiberlab.synth.recordings import random_reference_shape
from fiberlab.theory import _law_core

CASES = (  # chord (m), κ (J·m), μ0 (N), rms slope, seed
    (0.005, 7.4e-9, 2.0, 0.05, 3),
    (0.005, 7.4e-9, 2.0, 0.05, 11),
    (0.010, 2.0e-9, 1.0, 0.08, 5),
)
FORCES = np.geomspace(1e-8, 0.06, 40)


def _case(chord, kappa, mu0, slope, seed):
    shape = random_reference_shape(chord_m=chord, n_modes=20, rms_slope=slope, seed=seed)
    log = elastica_stretching_log(shape.a_m, chord, kappa_J_m=kappa, mu0_N=mu0, force_N=FORCES)
    ref = ReferenceShape(log.attrs["contour_length_m"], shape.q_per_m, shape.a_m)
    exact = np.r_[chord, log["length_true_m"]] / ref.contour_length_m
    return log, ref, exact


def _form(f, kappa, mu0, ref, c_prime, effective_tension, frame):
    q2, w = _effective_modes(ref, "matrix", _extra(ref, None), frame)
    return _law_core(f, kappa, mu0, q2, w, 0.5, c_prime, effective_tension, 0)


def main():
    f = np.r_[0.0, FORCES]
    forms = (("c'=0, f", 0.0, False, "chord"), ("c'=1/2, f", 0.5, False, "chord"),
             ("c'=1, f (paper)", 1.0, False, "chord"), ("c'=0, f̂, chord", 0.0, True, "chord"),
             ("c'=0, f̂, arc (rod)", 0.0, True, "arc"))  # fmt: skip
    cases = [(c, *_case(*c)) for c in CASES]
    print("Part 1: max |law − exact| / deficit over 0–0.06 N\n")
    print("| form | " + " | ".join(f"{c[0] * 1e3:.0f} mm, slope {c[3]}, seed {c[4]}"
                                    for c, *_ in cases) + " |")  # fmt: skip
    print("|---" * (len(cases) + 1) + "|")
    for label, cp, eff, frame in forms:
        devs = []
        for (_, kappa, mu0, _, _), _, ref, exact in cases:
            curve = _form(f, kappa, mu0, ref, cp, eff, frame)
            devs.append(np.max(np.abs(curve - exact)) / (1 - exact[0]))
        print(f"| {label} | " + " | ".join(f"{d:.4f}" for d in devs) + " |")
    # the shipped default must be the rod's form above
    (chord, kappa, mu0, _, _), _, ref, exact = cases[0]
    assert np.allclose(stretching_curve(f, kappa_J_m=kappa, mu0_N=mu0, shape=ref),
                       _form(f, kappa, mu0, ref, 0.0, True, "arc"), rtol=0, atol=1e-15)

    print("\nPart 2: fitted κ/κ_true and μ0/μ0_true, length offset fixed | free\n")
    print("| case | law (frame) | κ, offset fixed | μ0, fixed | κ, offset free | μ0, free |")
    print("|---|---|---|---|---|---|")
    for (chord, kappa, mu0, slope, seed), log, ref, _ in cases:
        for law, frame in (("rod", "arc"), ("rod", "chord"), ("paper", "chord")):
            row = []
            for off in (False, True):
                fit = fit_stretching(log["length_m"], log["force_N"], shape=ref, law=law,
                                     frame=frame, fit_offset=off)  # fmt: skip
                row += [f"{fit.kappa_J_m / kappa:.4f}", f"{fit.mu0_N / mu0:.5f}"]
            print(f"| {chord * 1e3:.0f} mm, slope {slope}, seed {seed} | {law} ({frame}) | "
                  + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
