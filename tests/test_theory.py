"""Known-answer, asymptotic and property tests of the equations of state and mechanics laws."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fiberlab.spectra import pld_spectrum
from fiberlab.synth.reference import ReferenceEOS, smd_mpmath
from fiberlab.theory import (
    CANTILEVER_FACTOR,
    frequency_from_kappa,
    gravity_parameter,
    kappa_from_frequency,
    p_ref_2d,
    p_self_2d,
    p_smd_2d,
    p_smd_normalised,
    p_tot,
    self_consistent_eos,
    stretching_law,
    stretching_law_modes,
)

# ----------------------------------------------------------------------------- P_ref


def test_p_ref_is_linear_and_vanishes_at_contact():
    D0, lam, kappa, d0 = 0.02, 0.01, 2e-9, 4e-4
    D = np.array([0.0, 0.005, 0.01, 0.02, 0.03])
    P = p_ref_2d(D, kappa=kappa, d0=d0, wavelength=lam, D0=D0)
    np.testing.assert_allclose(P, 192 * kappa * d0 / lam**4 * np.array([1, 0.75, 0.5, 0, 0]))


@pytest.mark.parametrize(
    "kw",
    [dict(kappa=-1.0), dict(kappa=np.nan), dict(d0=0.0), dict(wavelength=-1), dict(D0=0)],
)
def test_p_ref_rejects_out_of_domain(kw):
    args = dict(kappa=1e-9, d0=1e-3, wavelength=1e-2, D0=1e-2) | kw
    with pytest.raises(ValueError):
        p_ref_2d([0.001], **args)


# ----------------------------------------------------------------------------- SMD integral


@pytest.mark.parametrize("r", [1e-12, 1e-8, 1e-4, 0.05, 0.3, 1.0, 1.5, 1.9, 1.999, 1.9999])
def test_smd_matches_high_precision_quadrature(r):
    assert p_smd_normalised(r) == pytest.approx(smd_mpmath(r), rel=1e-10)


def test_smd_known_value_and_support():
    assert p_smd_normalised(1.0) == pytest.approx(0.43088, abs=5e-6)
    np.testing.assert_array_equal(p_smd_normalised([2.0, 2.5, 10.0]), 0.0)


def test_smd_asymptotes():
    # the leading term's relative correction is O(√r)
    small = np.array([1e-14, 1e-12, 1e-10])
    rel = p_smd_normalised(small) / (np.pi**3 / (27 * np.sqrt(2 * small))) - 1
    assert np.all(np.abs(rel) < 20 * np.sqrt(small))
    eps = np.array([1e-8, 1e-6])
    np.testing.assert_allclose(
        p_smd_normalised(2 - eps), 2 * np.sqrt(2) / (3 * np.pi) * eps**1.5, rtol=2e-5
    )


@settings(max_examples=50, deadline=None)
@given(st.floats(1e-10, 1.999), st.floats(1e-6, 0.5))
def test_smd_decreases_with_gap(r, dr):
    assert p_smd_normalised(r) > p_smd_normalised(min(r + dr, 2.0))


def test_smd_dimensional_form_and_errors():
    P = p_smd_2d(0.01, kappa=1e-9, wavelength=0.02, D0=0.01)
    assert P == pytest.approx(192e-9 * 0.01 / 0.02**4 * 0.43088, rel=1e-4)
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError):
            p_smd_normalised(bad)


# ----------------------------------------------------------------------------- P_self


@pytest.mark.parametrize("alpha,K", [(2.0, 300), (3.5, 300), (5.0, 300), (2.0, 500)])
def test_p_self_matches_independent_ode_reference(alpha, K):
    q, z = pld_spectrum(0.01, 1e-4, alpha, 0, K - 1)
    kappa, d0 = 1e-9, 3e-4
    eos = self_consistent_eos(q, z, kappa=kappa, d0=d0)
    ref = ReferenceEOS(q, z, kappa, d0, (0.5 * eos.B0, 2.0 * eos.B0))
    d = d0 * np.geomspace(1e-3, 0.999, 25)
    assert eos.B0 == pytest.approx(ref.B0, rel=1e-9)
    np.testing.assert_allclose(eos.pressure(d), ref.pressure(d), rtol=1e-6)


@pytest.mark.parametrize("quality", ["fast", "standard", "precise"])
def test_every_quality_preset_is_accurate_to_its_documented_level(quality):
    q, z = pld_spectrum(0.01, 1e-4, 3.0, 0, 199)
    d0 = 3e-4
    d = d0 * np.geomspace(1e-3, 0.999, 40)
    exact = p_self_2d(d, q=q, z=z, kappa=1e-9, d0=d0, quality="precise")
    rtol = {"fast": 1e-5, "standard": 1e-8, "precise": 1e-12}[quality]
    got = p_self_2d(d, q=q, z=z, kappa=1e-9, d0=d0, quality=quality)
    np.testing.assert_allclose(got, exact, rtol=max(rtol, 1e-12))


def test_p_self_near_contact_is_linear_with_slope_B0():
    q, z = pld_spectrum(0.01, 1e-4, 3.0, 0, 99)
    eos = self_consistent_eos(q, z, kappa=1e-9, d0=2e-4)
    eps = np.array([1e-7, 1e-6, 1e-5])
    ratio = eos.pressure(eos.d0 * (1 - eps)) / (eos.B0 * eos.d0 * eps)
    assert np.all(np.abs(ratio - 1) < 30 * eps)  # corrections are O(d0 − d)
    assert eos.pressure(eos.d0) == 0.0


@pytest.mark.parametrize("K", [1, 3, 10])
def test_p_self_deep_compression_power_law(K):
    q, z = pld_spectrum(1.0, 1.0, 3.0, 0, K - 1)
    eos = self_consistent_eos(q, z, kappa=1.0, d0=1.0, d_min=1e-10)
    d = np.array([1e-9, 2e-9])
    P = eos.pressure(d)
    assert np.log(P[1] / P[0]) / np.log(2) == pytest.approx(-1 / 3, abs=2e-4)


@pytest.mark.parametrize("alpha,d_mid", [(3.0, 0.7), (4.0, 1e-2), (5.0, 1e-3)])
def test_p_self_intermediate_power_law(alpha, d_mid):
    q, z = pld_spectrum(1.0, 1.0, alpha, 0, 2999)
    eos = self_consistent_eos(q, z, kappa=1.0, d0=10.0)
    d = d_mid * np.array([1.0, 1.2])
    P = eos.pressure(d)
    slope = np.log(P[1] / P[0]) / np.log(1.2)
    assert slope == pytest.approx(-(9 - alpha) / (alpha - 1), rel=0.01)


def test_dP_dd_is_minus_B():
    q, z = pld_spectrum(0.01, 1e-4, 2.5, 0, 299)
    eos = self_consistent_eos(q, z, kappa=1e-9, d0=3e-4, quality="precise")
    d = eos.d0 * np.array([0.01, 0.1, 0.5, 0.9])
    h = 1e-5 * d
    dPdd = (eos.pressure(d + h) - eos.pressure(d - h)) / (2 * h)
    np.testing.assert_allclose(dPdd, -eos.modulus(d), rtol=1e-8)


def test_p_self_is_linear_in_kappa():
    q, z = pld_spectrum(0.01, 1e-4, 3.0, 0, 49)
    d = np.geomspace(1e-7, 2.9e-4, 10)
    P1 = p_self_2d(d, q=q, z=z, kappa=1e-9, d0=3e-4)
    P7 = p_self_2d(d, q=q, z=z, kappa=7e-9, d0=3e-4)
    np.testing.assert_allclose(P7, 7 * P1, rtol=1e-12)


spectra = st.builds(
    lambda alpha, K, L: pld_spectrum(L, 1e-4, alpha, 0, K - 1),
    st.floats(2.0, 5.0),
    st.integers(1, 60),
    st.floats(1e-3, 0.1),
)


@settings(max_examples=30, deadline=None)
@given(spectrum=spectra, c=st.floats(1e-3, 1e3), d0_over_rms=st.floats(0.3, 30.0))
def test_p_self_amplitude_scaling(spectrum, c, d0_over_rms):
    # P_self(d; c·z, √c d0) = √c P_self(d/√c; z, d0)
    q, z = spectrum
    d0 = d0_over_rms * np.sqrt(z.sum())
    d = d0 * np.array([1e-3, 0.1, 0.5, 0.99])
    lhs = p_self_2d(np.sqrt(c) * d, q=q, z=c * z, kappa=1e-9, d0=np.sqrt(c) * d0)
    rhs = np.sqrt(c) * p_self_2d(d, q=q, z=z, kappa=1e-9, d0=d0)
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9)


@settings(max_examples=30, deadline=None)
@given(spectrum=spectra, d0_over_rms=st.floats(0.3, 30.0))
def test_p_self_monotone_and_zero_at_contact(spectrum, d0_over_rms):
    q, z = spectrum
    d0 = d0_over_rms * np.sqrt(z.sum())
    d = d0 * np.geomspace(1e-3, 1.0, 60)
    d[-1] = d0
    P, B = p_self_2d(d, q=q, z=z, kappa=1e-9, d0=d0, return_modulus=True)
    assert P[-1] == 0.0
    assert np.all(np.diff(P) < 0)
    assert np.all(B > 0) and np.all(np.diff(B) < 0)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(kappa=-1e-9), "kappa"),
        (dict(kappa=np.nan), "kappa"),
        (dict(q=[], z=[]), "empty"),
        (dict(z=[np.nan, 1e-8]), "NaN"),
        (dict(z=[0.0, 0.0]), "zero"),
        (dict(q=[1.0], z=[1e-8, 2e-8]), "differ"),
        (dict(d=[4e-4]), "d0"),
        (dict(d=[0.0]), "> 0"),
        (dict(d=[np.nan]), "NaN"),
        (dict(quality="ultra"), "quality"),
    ],
)
def test_p_self_rejects_out_of_domain(kw, match):
    args = dict(d=[1e-4], q=[500.0, 800.0], z=[1e-8, 2e-9], kappa=1e-9, d0=3e-4) | kw
    d = args.pop("d")
    with pytest.raises(ValueError, match=match):
        p_self_2d(d, **args)


def test_p_tot_combines_the_laws():
    np.testing.assert_allclose(p_tot([1.0, 2.0], [3.0, 4.0], rho=10.0, phi=2.0), [70.0, 100.0])
    with pytest.raises(ValueError):
        p_tot([1.0], [1.0], rho=-1.0, phi=1.0)
    with pytest.raises(ValueError):
        p_tot([1.0], [1.0], rho=1.0, phi=-1.0)


# ----------------------------------------------------------------------------- cantilever


def test_cantilever_factor_and_round_trip():
    assert CANTILEVER_FACTOR == pytest.approx(3.19344, rel=1e-5)
    mu, L = 2.4e-6, 0.02  # 24 µg/cm, 20 mm
    f0 = np.array([5.0, 12.5, 40.0])
    kappa = kappa_from_frequency(f0, linear_density=mu, length=L)
    np.testing.assert_allclose(kappa, 3.19344 * mu * L**4 * f0**2, rtol=1e-5)
    np.testing.assert_allclose(frequency_from_kappa(kappa, linear_density=mu, length=L), f0)
    assert gravity_parameter(kappa=kappa[0], linear_density=mu, length=L) == pytest.approx(
        mu * 9.80665 * L**3 / kappa[0]
    )
    with pytest.raises(ValueError):
        kappa_from_frequency(-1.0, linear_density=mu, length=L)
    with pytest.raises(ValueError):
        kappa_from_frequency(5.0, linear_density=0.0, length=L)


# ----------------------------------------------------------------------------- stretching


def test_stretching_law_limits():
    q = np.array([300.0, 600.0, 900.0])
    a = np.array([1e-4, 4e-5, 1e-5])
    kappa, mu0 = 1e-9, 2.0
    f0 = stretching_law(0.0, kappa=kappa, mu0=mu0, q=q, a=a)
    # the rod (default): nothing is stressed at f = 0, the geometric deficit alone (c′ = 0)
    assert f0 == pytest.approx(1 - 0.5 * np.sum(q**2 * a**2), rel=1e-14)
    # the paper's printed form adds (κ/μ0) Σ q⁴ a² (c′ = 1 in orthonormal amplitudes)
    paper = stretching_law(0.0, kappa=kappa, mu0=mu0, q=q, a=a, law="paper")
    expected = 1 - 0.5 * np.sum(q**2 * a**2) + kappa / mu0 * np.sum(q**4 * a**2)
    assert paper == pytest.approx(expected, rel=1e-14)
    # all waviness pulled out at large force: L/L0 → 1 + f/μ0
    big = 1e3
    assert stretching_law(big, kappa=kappa, mu0=mu0, q=q, a=a) == pytest.approx(
        1 + big / mu0, rel=1e-9
    )
    f = np.geomspace(1e-9, 1.0, 50)
    assert np.all(np.diff(stretching_law(f, kappa=kappa, mu0=mu0, q=q, a=a)) > 0)
    with pytest.raises(ValueError):
        stretching_law(-1.0, kappa=kappa, mu0=mu0, q=q, a=a)


def test_stretching_law_is_its_mode_form_with_clamped_weights():
    q = np.array([300.0, 600.0, 900.0])
    a = np.array([1e-4, -4e-5, 1e-5])
    f = np.geomspace(1e-9, 1.0, 7)
    law = stretching_law(f, kappa=1e-9, mu0=2.0, q=q, a=a)
    modes = stretching_law_modes(f, kappa=1e-9, mu0=2.0, q2=q**2, w=q**6 * a**2)
    assert np.array_equal(law, modes)
    # one mode, f = 0: 1 − c w/q⁴ (rod), + c′ κ w/(μ0 q²) with c′ = 1 (paper)
    one = stretching_law_modes(0.0, kappa=1.0, mu0=4.0, q2=[2.0], w=[8.0], c=0.25)
    assert one == pytest.approx(1 - 0.25 * 8 / 4, rel=1e-15)
    one = stretching_law_modes(0.0, kappa=1.0, mu0=4.0, q2=[2.0], w=[8.0], c=0.25, law="paper")
    assert one == pytest.approx(1 - 0.25 * 8 / 4 + 8 / (4 * 2), rel=1e-15)
    for kw, msg in [
        (dict(q2=[0.0], w=[1.0]), "q2 must be positive"),
        (dict(q2=[1.0, 2.0], w=[1.0]), "equal length"),
        (dict(q2=[1.0], w=[np.nan]), "w contains NaN"),
    ]:
        with pytest.raises(ValueError, match=msg):
            stretching_law_modes(1.0, kappa=1.0, mu0=1.0, **kw)
    with pytest.raises(ValueError, match="force must be >= 0"):
        stretching_law_modes(-1.0, kappa=1.0, mu0=1.0, q2=[1.0], w=[1.0])
