"""Tests of fiberlab.stretching against an independent forward model of the stretching
experiment: the discrete extensible elastica of :mod:`fiberlab.synth.elastica` (exact
geometry: no small-slope expansion, no mode sums, no tension matrix).  The model itself is
checked first (derivatives, minimum, limits, convergence)."""

from __future__ import annotations

import numpy as np
import pytest

from fiberlab.modes import clamped_roots
from fiberlab.stretching import (
    ReferenceShape,
    fit_stretching,
    stretching_curve,
)
from fiberlab.synth.elastica import DiscreteElastica, elastica_stretching_log
from fiberlab.synth.recordings import random_reference_shape

KAPPA = 3e-12  # J·m, a PP fiber of the paper's Table 1
MU0 = 1.0  # N
CHORD = 0.03  # m


def _fiber(seed=3, rms_slope=0.08, n_modes=20, n_segments=300):
    shape = random_reference_shape(chord_m=CHORD, n_modes=n_modes, rms_slope=rms_slope, seed=seed)
    el = DiscreteElastica(shape.a_m, CHORD, kappa_J_m=KAPPA, mu0_N=MU0, n_segments=n_segments)
    return shape, el


def _forces(n=60, f_max=0.03):
    # from far below the floppy crossover κ q1² (≈ 7e-8 N) to a 3 % strain
    return np.concatenate([[0.0], np.geomspace(1e-10, f_max, n)])


def test_gradient_matches_finite_differences():
    _, el = _fiber(n_segments=40)
    rng = np.random.default_rng(0)
    lengths = el.l0 * (1 + 1e-3 * rng.standard_normal(el.N))
    phi = el.phi0 + 1e-2 * rng.standard_normal(el.N)
    lam, f = 2e-6, 1e-5

    def lagr(lv, pv, lm):
        return el.energy(lv, pv, f) + lm * np.sum(lv * np.sin(pv))

    gl, gp, gc = el.gradient(lengths, phi, lam, f)
    for i in (0, 7, el.N - 1):
        h = 1e-7 * el.l0[i]
        e = np.zeros(el.N)
        e[i] = h
        num = (lagr(lengths + e, phi, lam) - lagr(lengths - e, phi, lam)) / (2 * h)
        assert num == pytest.approx(gl[i], rel=1e-5, abs=1e-12)
        e[i] = 1e-6
        num = (lagr(lengths, phi + e, lam) - lagr(lengths, phi - e, lam)) / 2e-6
        assert num == pytest.approx(gp[i], rel=1e-5, abs=1e-14)
    assert gc == pytest.approx(np.sum(lengths * np.sin(phi)))


def test_hessian_matches_finite_differences_of_gradient():
    _, el = _fiber(n_segments=30)
    rng = np.random.default_rng(1)
    lengths = el.l0 * (1 + 1e-3 * rng.standard_normal(el.N))
    phi = el.phi0 + 1e-2 * rng.standard_normal(el.N)
    lam, f = 1e-6, 1e-5
    H = el.kkt_matrix(lengths, phi, lam, f)

    def grad_vec(z):
        gl, gp, gc = el.gradient(z[0:-1:2], z[1:-1:2], z[-1], f)
        out = np.empty_like(z)
        out[0:-1:2], out[1:-1:2], out[-1] = gl, gp, gc
        return out

    z = np.empty(2 * el.N + 1)
    z[0:-1:2], z[1:-1:2], z[-1] = lengths, phi, lam
    for j in (0, 1, 10, 11, 2 * el.N - 1, 2 * el.N):
        h = 1e-9 if j % 2 == 0 and j < 2 * el.N else 1e-7
        e = np.zeros_like(z)
        e[j] = h
        col = (grad_vec(z + e) - grad_vec(z - e)) / (2 * h)
        np.testing.assert_allclose(col, H[:, j], rtol=1e-4, atol=1e-6 * np.abs(H[:, j]).max())


def test_rest_state_is_the_solution_at_zero_force():
    shape, el = _fiber()
    res = el.solve([0.0])
    lengths, phi, lam = res["states"][0]
    np.testing.assert_allclose(lengths, el.l0, rtol=1e-12)
    np.testing.assert_allclose(phi, el.phi0, atol=1e-10)
    assert res["length_m"][0] == pytest.approx(CHORD, rel=1e-9)
    # the discrete rest contour converges to the continuous one
    assert el.contour_length == pytest.approx(shape.contour_length_m, rel=1e-5)


def test_straight_fiber_stretches_linearly():
    el = DiscreteElastica(np.zeros(5), CHORD, kappa_J_m=KAPPA, mu0_N=MU0, n_segments=50)
    f = np.array([0.0, 1e-3, 1e-2, 5e-2])
    res = el.solve(f)
    np.testing.assert_allclose(res["length_m"] / el.contour_length, 1 + f / MU0, rtol=1e-12)


def test_solution_is_a_constrained_minimum():
    # a KKT point with one equality constraint is a minimum iff the KKT matrix has exactly
    # one negative eigenvalue (reduced Hessian positive definite)
    _, el = _fiber(n_segments=120)
    res = el.solve(_forces(30))
    for k in (5, 15, 30):
        lengths, phi, lam = res["states"][k]
        ev = np.linalg.eigvalsh(el.kkt_matrix(lengths, phi, lam, res["force_N"][k]))
        assert np.count_nonzero(ev < 0) == 1


def test_converged_in_the_number_of_segments():
    f = _forces(25)
    shape = random_reference_shape(chord_m=CHORD, n_modes=20, rms_slope=0.08, seed=3)
    ratios = []
    for n in (150, 300):
        el = DiscreteElastica(shape.a_m, CHORD, kappa_J_m=KAPPA, mu0_N=MU0, n_segments=n)
        ratios.append(el.solve(f)["length_m"] / el.contour_length)
    # (L/L0 changes by ~1e-3 in the floppy regime: this is better than 1 % of that)
    np.testing.assert_allclose(ratios[0], ratios[1], atol=5e-6)


def test_matrix_law_matches_elastica_diagonal_does_not():
    shape, el = _fiber()
    f = _forces()
    exact = el.solve(f)["length_m"] / el.contour_length
    deficit = 1 - exact[0]
    matrix = stretching_curve(f, kappa_J_m=KAPPA, mu0_N=MU0, shape=shape, method="matrix")
    diagonal = stretching_curve(f, kappa_J_m=KAPPA, mu0_N=MU0, shape=shape, method="diagonal")
    # the small-slope matrix law is exact to O(slope⁴): a few % of the deficit at this slope
    assert np.max(np.abs(matrix - exact)) < 0.02 * deficit
    # the diagonal law misses the mode coupling of the tension term by far more
    assert np.max(np.abs(diagonal - exact)) > 0.1 * deficit


def _uniform_length_forces(el, n=50, max_strain=0.03):
    """Forces at which the elastica's lengths are evenly spaced (a length-controlled run)."""
    dense = _forces(200, max_strain * MU0 * 1.5)
    L = el.solve(dense)["length_m"] / el.contour_length
    targets = np.linspace(L[1], 1 + max_strain, n)
    return np.exp(np.interp(targets, L[1:], np.log(dense[1:])))


@pytest.mark.parametrize("seed", [3, 11])
@pytest.mark.parametrize("sampling", ["log-force", "uniform-length"])
def test_fit_recovers_kappa_and_mu0_from_the_elastica(seed, sampling):
    shape, el = _fiber(seed=seed)
    f = _forces()[1:] if sampling == "log-force" else _uniform_length_forces(el)
    L = el.solve(f)["length_m"]
    # the fit sees what the image stage would give: contour length and amplitudes
    ref = ReferenceShape(el.contour_length, clamped_roots(20) / CHORD, shape.a_m)
    fit = fit_stretching(L, f, shape=ref)
    assert fit.method == "matrix"
    assert fit.kappa_J_m == pytest.approx(KAPPA, rel=0.15)
    assert fit.mu0_N == pytest.approx(MU0, rel=0.08)


def test_fit_with_noise_and_a_misplaced_length_zero():
    shape, el = _fiber(seed=5)
    f = _uniform_length_forces(el, n=60)
    L = el.solve(f)["length_m"]
    rng = np.random.default_rng(2)
    zero = 0.4e-3  # the stage's zero is 0.4 mm off
    L_meas = L + zero + rng.normal(0, 2e-6, L.size)
    f_meas = f * (1 + rng.normal(0, 0.02, f.size))
    fit = fit_stretching(
        L_meas, f_meas, shape=ReferenceShape(el.contour_length, shape.q_per_m, shape.a_m)
    )
    assert fit.kappa_J_m == pytest.approx(KAPPA, rel=0.15)
    assert fit.mu0_N == pytest.approx(MU0, rel=0.08)
    assert fit.length_offset_m == pytest.approx(-zero, abs=5e-6)


def test_matrix_fit_beats_diagonal_fit_on_elastica_data():
    shape, el = _fiber(seed=3)
    f = _forces()[1:]
    L = el.solve(f)["length_m"]
    ref = ReferenceShape(el.contour_length, shape.q_per_m, shape.a_m)
    err = {
        m: abs(fit_stretching(L, f, shape=ref, method=m).kappa_J_m / KAPPA - 1)
        for m in ("matrix", "diagonal")
    }
    assert err["matrix"] < 0.05
    assert err["diagonal"] > 2 * err["matrix"]


def test_elastica_stretching_log_reads_the_solver_with_noise_clipped_at_zero():
    shape = random_reference_shape(chord_m=CHORD, n_modes=10, rms_slope=0.05, seed=4)
    f = np.array([0.0, 1e-7, 1e-5, 1e-3, 1e-2])
    log = elastica_stretching_log(shape.a_m, CHORD, kappa_J_m=KAPPA, mu0_N=MU0, force_N=f,
                                  force_noise_N=1e-3, length_noise_m=1e-6, seed=1)  # fmt: skip
    el = DiscreteElastica(shape.a_m, CHORD, kappa_J_m=KAPPA, mu0_N=MU0, n_segments=300)
    np.testing.assert_array_equal(log["length_true_m"], el.solve(f)["length_m"])
    np.testing.assert_array_equal(log["force_true_N"], f)
    assert log.attrs["contour_length_m"] == el.contour_length
    # a load cell reads a slack fiber's noise as 0 N, never below
    assert np.all(log["force_N"] >= 0) and np.any(log["force_N"] == 0)
    assert np.all(np.abs(log["length_m"] - log["length_true_m"]) < 6e-6)
    with pytest.raises(ValueError, match="force_noise_N"):
        elastica_stretching_log(shape.a_m, CHORD, kappa_J_m=KAPPA, mu0_N=MU0, force_N=f,
                                force_noise_N=-1.0)  # fmt: skip
