"""Known-answer and property tests of the clamped–clamped basis and the projection."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fiberlab.modes import clamped_modes, clamped_roots, project, wavenumbers


def _gauss_grid(n_panels=300, order=40):
    x, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(0.0, 1.0, n_panels + 1)
    h = np.diff(edges)[:, None]
    s = (edges[:-1, None] + 0.5 * h * (x + 1)).ravel()
    return s, (0.5 * h * w).ravel()


def test_roots_solve_the_characteristic_equation():
    beta = clamped_roots(300)
    np.testing.assert_allclose(
        beta[:4], [4.730040745, 7.853204624, 10.995607838, 14.137165491], rtol=1e-9
    )
    # cos β cosh β = 1 ⇔ cos β = sech β; compare in the form that does not overflow
    sech = 2 * np.exp(-beta) / (1 + np.exp(-2 * beta))
    # the residual is limited by one ulp of β times |sin β|
    assert np.all(np.abs(np.cos(beta) - sech) < 4e-16 * beta)
    assert np.all(np.diff(beta) > 3.1)
    np.testing.assert_allclose(beta[20:], (np.arange(20, 300) + 1.5) * np.pi, rtol=1e-15)


def test_first_300_modes_are_orthonormal_to_1e10():
    s, w = _gauss_grid()
    phi = clamped_modes(s, 300)
    gram = (phi * w) @ phi.T
    assert np.max(np.abs(gram - np.eye(300))) < 1e-10


def test_modes_stay_finite_far_beyond_textbook_overflow():
    # βL > 710 overflows cosh in the textbook form; k = 400 has β ≈ 1261
    phi = clamped_modes(np.linspace(0, 1, 2001), 400)
    assert np.all(np.isfinite(phi))
    rms = np.sqrt(np.mean(phi[-1] ** 2))
    assert 0.95 < rms < 1.05


def test_clamped_boundary_conditions():
    ends = np.array([0.0, 1.0])
    beta = clamped_roots(300)
    val = clamped_modes(ends, 300)
    slope = clamped_modes(ends, 300, derivative=1)
    assert np.max(np.abs(val)) < 1e-12
    assert np.max(np.abs(slope) / beta[:, None]) < 1e-12
    # curvature at the ends is ±2β² for this normalisation (a check that d/ds is right)
    curv = clamped_modes(ends, 300, derivative=2)
    np.testing.assert_allclose(np.abs(curv), np.repeat(2 * beta[:, None] ** 2, 2, 1), rtol=1e-10)


def test_modes_solve_the_beam_equation():
    s = np.linspace(0.05, 0.95, 50)
    beta = clamped_roots(12)[:, None]
    np.testing.assert_allclose(clamped_modes(s, 12, 4) / beta**4, clamped_modes(s, 12), atol=1e-11)


def test_derivative_matches_finite_difference():
    s = np.linspace(0.1, 0.9, 9)
    h = 1e-6
    for m in range(4):
        fd = (clamped_modes(s + h, 8, m) - clamped_modes(s - h, 8, m)) / (2 * h)
        scale = clamped_roots(8)[:, None] ** (m + 1)
        np.testing.assert_allclose(fd / scale, clamped_modes(s, 8, m + 1) / scale, atol=1e-7)


@pytest.mark.parametrize("uneven", [False, True])
def test_projection_recovers_a_known_mode_sum(uneven):
    rng = np.random.default_rng(3)
    K, L = 25, 0.012
    a = rng.normal(size=K) * 1e-5
    lam_min = 2 * np.pi * L / clamped_roots(K)[-1]
    m = int(np.ceil(20 * L / lam_min))  # 20 points per shortest wavelength
    x = np.linspace(0, L, m)
    if uneven:
        x[1:-1] += rng.uniform(-0.3, 0.3, m - 2) * L / (m - 1)
    zeta = a @ clamped_modes(x / L, K)
    got = project(x, zeta, K + 15)
    assert np.max(np.abs(got[:K] - a)) < 1e-6 * np.max(np.abs(a))
    assert np.max(np.abs(got[K:])) < 1e-6 * np.max(np.abs(a))


def test_projection_is_parseval_consistent():
    # (1/L)∫ζ² = Σ a_k² for a shape inside the span of the first K modes
    rng = np.random.default_rng(5)
    a = rng.normal(size=10)
    s, w = _gauss_grid(50, 20)
    zeta = a @ clamped_modes(s, 10)
    assert np.sum(w * zeta**2) == pytest.approx(np.sum(a**2), rel=1e-12)


def test_end_offset_leaks_as_one_over_beta():
    # ζ = 1 (a rigid offset violates ζ(0) = 0): a_k ~ 1/β_k for the even modes
    x = np.linspace(0, 1, 4001)
    a = project(x, np.ones_like(x), 60)
    beta = clamped_roots(60)
    even = np.abs(a[0::2]) * beta[0::2]
    tail = even[10:]
    assert np.ptp(tail) / np.mean(tail) < 0.02  # a_k β_k is constant: 1/β law
    assert np.max(np.abs(a[1::2])) < 1e-9  # odd modes are antisymmetric: no leakage


def test_end_slope_leaks_as_one_over_beta_squared():
    # ζ = s(1 − s) meets ζ = 0 at the ends but not ζ' = 0 (the chord-frame situation)
    x = np.linspace(0, 1, 4001)
    a = project(x, x * (1 - x), 60)
    beta = clamped_roots(60)
    scaled = np.abs(a[0::2]) * beta[0::2] ** 2
    tail = scaled[10:]
    assert np.ptp(tail) / np.mean(tail) < 0.02
    # and not 1/β: the 1/β-scaled sequence keeps falling
    assert np.abs(a[40]) * beta[40] < 0.6 * np.abs(a[20]) * beta[20]


def test_wavenumbers_scale_with_length():
    np.testing.assert_allclose(wavenumbers(0.02, 5) * 0.02, clamped_roots(5))
    with pytest.raises(ValueError):
        wavenumbers(-1.0, 3)


@pytest.mark.parametrize(
    "bad",
    [
        dict(x=[0, 1, 1, 2, 3, 4, 5], zeta=[0] * 7),  # not increasing
        dict(x=[0, 1, 2], zeta=[0, 1, 0]),  # too few points
        dict(x=[0, 1, 2, 3, 4, 5, np.nan], zeta=[0] * 7),
        dict(x=[0, 1, 2, 3, 4, 5, 6], zeta=[0] * 6),
    ],
)
def test_projection_rejects_bad_input(bad):
    with pytest.raises(ValueError):
        project(bad["x"], bad["zeta"], 3)


def test_bad_mode_counts_and_coordinates():
    for n in (0, -1, 2.5, True):
        with pytest.raises(ValueError):
            clamped_roots(n)
    with pytest.raises(ValueError):
        clamped_modes([0.5, 1.5], 3)
    with pytest.raises(ValueError):
        clamped_modes([0.5], 3, derivative=5)


@settings(max_examples=25, deadline=None)
@given(
    shift=st.floats(-5, 5),
    scale=st.floats(0.1, 10),
    c=st.floats(-3, 3),
)
def test_projection_is_linear_and_shift_invariant(shift, scale, c):
    # amplitudes do not depend on where x starts, scale with ζ, and add
    rng = np.random.default_rng(11)
    a1, a2 = rng.normal(size=(2, 8))
    x = np.linspace(0, scale, 400)
    z1 = a1 @ clamped_modes(x / scale, 8)
    z2 = a2 @ clamped_modes(x / scale, 8)
    got = project(x + shift, z1 + c * z2, 8)
    np.testing.assert_allclose(got, a1 + c * a2, atol=1e-8 * (1 + abs(c)))
