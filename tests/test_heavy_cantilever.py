"""Heavy cantilever (fiberlab.heavy_cantilever): the sagged elastica, its in-plane frequency
and the f0 → κ inversion, checked against an independent discretised rod (a chain of rigid
links with bending springs: energy minimisation and the eigenvalues of its Hessian and mass
matrix) and against closed-form limits (the weightless beam, Greenhill's buckling load of a
rod clamped pointing up, the hanging chain)."""

from __future__ import annotations

import doctest

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import jv

from fiberlab import heavy_cantilever as hc

MU = 2e-5  # kg/m
KAPPA = 1e-7  # J·m
G = 9.80665
BETA1 = 1.8751040687119611


def _length_for(gamma, kappa=KAPPA, mu=MU):
    return (gamma * kappa / (mu * G)) ** (1.0 / 3.0)


def _f0_from_omega(omega, L, kappa=KAPPA, mu=MU):
    return omega / (2.0 * np.pi) * np.sqrt(kappa / (mu * L**4))


def test_the_docstring_examples():
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report = []
    tests = [t for t in finder.find(hc) if t.examples]
    assert len(tests) >= 5
    for t in tests:
        runner.run(t, out=report.append)
    assert runner.summarize(verbose=False).failed == 0, "".join(report)


def test_weightless_limit_is_the_clamped_free_beam():
    assert hc.frequency_factor(0.0).omega == pytest.approx(BETA1**2, rel=1e-12)
    # any clamp angle: without weight the orientation does not matter
    assert hc.frequency_factor(0.0, clamp_angle_rad=1.2).omega == pytest.approx(BETA1**2, rel=1e-12)
    om, err = hc.chain_frequency_factor(0.0)
    assert om == pytest.approx(BETA1**2, rel=1e-5) and err < 1e-4


def test_small_gamma_coefficient_is_measured_not_assumed():
    """Δf/f = c γ² for a horizontal clamp: the model's c at γ = 0.01 (γ⁴ term below 1e-9) is
    SMALL_GAMMA_COEFFICIENT, and physics.md's 0.0093 to its two digits."""
    gam = 0.01
    c = (hc.frequency_factor(gam).omega / BETA1**2 - 1.0) / gam**2
    assert c == pytest.approx(hc.SMALL_GAMMA_COEFFICIENT, abs=5e-7)
    assert round(c, 4) == 0.0093
    # the independent chain agrees at γ = 0.3 within its own error (the shift is 8.4e-4, the
    # chain's 200/400-link extrapolation good to ~5e-6; with 800 links and more its dense
    # eigenproblem loses digits, so finer chains are not better here)
    shift_model = hc.frequency_factor(0.3).omega / BETA1**2 - 1.0
    om, err = hc.chain_frequency_factor(0.3)
    assert abs(om / BETA1**2 - 1.0 - shift_model) < 3.0 * err / BETA1**2
    assert om / BETA1**2 - 1.0 == pytest.approx(shift_model, rel=5e-3)
    assert err / BETA1**2 < 0.01 * shift_model


@pytest.mark.parametrize("gamma", [1.0, 5.0, 20.0])
def test_inversion_reproduces_kappa_from_the_independent_chain(gamma):
    """The issue's check: f0 made by the discretised rod (no ODE, no collocation) is inverted
    by the model to κ within 1 % (it does to ≤ 1e-5; the chain's own error is ~1e-6)."""
    om_chain, chain_err = hc.chain_frequency_factor(gamma)
    om_model = hc.frequency_factor(gamma)
    assert om_model.omega == pytest.approx(om_chain, rel=max(3 * chain_err / om_chain, 1e-6))
    L = _length_for(gamma)
    inv = hc.invert_frequency(_f0_from_omega(om_chain, L), linear_density_kg_per_m=MU, length_m=L)
    assert inv.refused is None
    assert inv.kappa_J_m == pytest.approx(KAPPA, rel=1e-2)
    assert inv.kappa_J_m == pytest.approx(KAPPA, rel=1e-4)
    assert inv.gamma == pytest.approx(gamma, rel=1e-4)
    # the plain law is off by the whole correction, (Ω/β₁²)² − 1
    assert inv.kappa_plain_J_m / KAPPA - 1.0 == pytest.approx(om_chain**2 / BETA1**4 - 1, rel=1e-3)


@pytest.mark.parametrize("angle_deg", [-90.0, -30.0, 30.0, 90.0])
def test_other_clamp_angles_agree_with_the_chain(angle_deg):
    a = np.radians(angle_deg)
    gamma = 5.0
    om_chain, err = hc.chain_frequency_factor(gamma, clamp_angle_rad=a)
    om = hc.frequency_factor(gamma, clamp_angle_rad=a).omega
    assert om == pytest.approx(om_chain, rel=max(3 * err / om_chain, 1e-6))
    L = _length_for(gamma)
    inv = hc.invert_frequency(_f0_from_omega(om_chain, L), linear_density_kg_per_m=MU,
                              length_m=L, clamp_angle_rad=a)  # fmt: skip
    assert inv.refused is None and inv.kappa_J_m == pytest.approx(KAPPA, rel=1e-4)
    # pointing straight up the weight compresses the rod and lowers f0; hanging down it
    # stretches it and raises f0 (in between the sag raises f0 too: +12 % at 30°)
    if abs(angle_deg) == 90.0:
        assert (inv.correction < 0) == (angle_deg > 0)


def test_sagged_shape_matches_the_chain_and_linear_theory():
    # small γ: the tip drops by γ/8 (linear theory of a uniformly loaded cantilever)
    assert hc.sagged_shape(1e-3).tip_drop == pytest.approx(1e-3 / 8, rel=1e-4)
    # large γ: against the chain's equilibrium (its node positions from the link angles)
    gamma, n = 20.0, 300
    shape = hc.sagged_shape(gamma)
    th = _chain_angles(gamma, n)
    y_tip = np.sum(np.sin(th)) / n
    assert shape.y[-1] == pytest.approx(y_tip, abs=5e-5)
    # the clamp holds θ(0) = 0
    assert shape.theta_rad[0] == pytest.approx(0.0, abs=1e-15)
    assert np.all(np.diff(shape.theta_rad) < 0)  # it bends down monotonically


def _chain_angles(gamma, n):
    """Link angles of the chain's equilibrium from its joint torque balance, solved here with
    scipy's hybrid root finder (independent of the module's Newton): the spring torque at
    joint i, k_i (θ_i − θ_{i−1}), balances the moment of the weight outboard of it,
    −γ h Σ_{j≥i} W_j cos θ_j (W_j the node masses outboard of link j's inner end)."""
    from scipy.optimize import root

    h = 1.0 / n
    m = np.full(n, h)
    m[-1] = h / 2
    W = np.cumsum(m[::-1])[::-1]
    k = np.full(n, 1.0 / h)
    k[0] = 2.0 / h

    def residual(th, g):
        torque = -g * h * np.cumsum((W * np.cos(th))[::-1])[::-1]
        return k * np.diff(np.r_[0.0, th]) - torque

    th = np.zeros(n)
    for g in np.linspace(gamma / 10, gamma, 10):  # continued in γ
        th = root(residual, th, args=(g,), method="hybr", tol=1e-13).x
    assert np.max(np.abs(residual(th, gamma))) < 1e-9
    return th


def test_buckling_of_a_rod_clamped_pointing_up():
    j = brentq(lambda x: jv(-1.0 / 3.0, x), 1.5, 2.5)
    assert hc.BUCKLING_GAMMA == pytest.approx(2.25 * j**2, rel=1e-10)
    up = np.pi / 2
    assert hc.frequency_factor(0.999 * hc.BUCKLING_GAMMA, clamp_angle_rad=up).omega < 0.2
    with pytest.raises(hc.ModelRefused, match="buckles under its weight above γ = 7.837"):
        hc.frequency_factor(1.001 * hc.BUCKLING_GAMMA, clamp_angle_rad=up)


def test_hanging_chain_limit_and_the_refusal_below_it():
    om = hc.frequency_factor(1000.0).omega
    assert om / np.sqrt(1000.0) == pytest.approx(hc.HANGING_CHAIN_FACTOR, rel=0.03)
    assert hc.PLAIN_GAMMA_LIMIT == pytest.approx(8.5506, abs=1e-4)
    # f0 slower than any heavy cantilever of this length: γ_plain = 9 > 8.55
    L = 0.1
    f0 = np.sqrt(G / (3.19344 * L * 9.0))
    inv = hc.invert_frequency(f0, linear_density_kg_per_m=MU, length_m=L)
    assert inv.refused.startswith("no κ gives this frequency")
    assert inv.kappa_J_m == inv.kappa_plain_J_m


def test_a_frequency_set_by_gravity_is_refused():
    L = _length_for(100.0)
    f0 = _f0_from_omega(hc.frequency_factor(100.0).omega, L)
    inv = hc.invert_frequency(f0, linear_density_kg_per_m=MU, length_m=L)
    assert inv.refused.startswith("the frequency is set by gravity, not by κ")
    assert inv.d_ln_kappa_d_ln_f0 > hc.MAX_KAPPA_AMPLIFICATION
    assert inv.gamma == pytest.approx(100.0, rel=1e-6)  # found, but not trusted


def test_near_buckling_the_clamp_angle_is_too_sensitive():
    """A rod clamped pointing up at γ = 7.5 (Greenhill's 7.84): the same f0 with the clamp
    1° off has no κ on the straight branch at all."""
    up = np.pi / 2
    gamma = 7.5
    L = _length_for(gamma)
    f0 = _f0_from_omega(hc.frequency_factor(gamma, clamp_angle_rad=up).omega, L)
    inv = hc.invert_frequency(f0, linear_density_kg_per_m=MU, length_m=L, clamp_angle_rad=up)
    assert inv.refused == "a clamp set 1° off 90° would give no κ at γ = 7.5: too near buckling"
    # at γ = 5 the same clamp is fine
    L = _length_for(5.0)
    f0 = _f0_from_omega(hc.frequency_factor(5.0, clamp_angle_rad=up).omega, L)
    inv = hc.invert_frequency(f0, linear_density_kg_per_m=MU, length_m=L, clamp_angle_rad=up)
    assert inv.refused is None and inv.kappa_J_m == pytest.approx(KAPPA, rel=1e-6)
    # a horizontal clamp at γ = 20 is not sensitive
    L = _length_for(20.0)
    f0 = _f0_from_omega(hc.frequency_factor(20.0).omega, L)
    inv = hc.invert_frequency(f0, linear_density_kg_per_m=MU, length_m=L)
    assert inv.refused is None and inv.clamp_sensitivity < 0.01


def test_several_kappas_for_one_frequency_are_refused():
    """Clamped 60° above the horizontal, γ = 5 and a much heavier γ give the same f0."""
    a = np.radians(60.0)
    L = _length_for(5.0)
    f0 = _f0_from_omega(hc.frequency_factor(5.0, clamp_angle_rad=a).omega, L)
    inv = hc.invert_frequency(f0, linear_density_kg_per_m=MU, length_m=L, clamp_angle_rad=a)
    assert inv.refused.startswith("several κ give this frequency with the clamp at 60°")


def test_horizontal_and_downward_clamps_have_one_root():
    """The residual γ (β₁²/Ω)² is increasing in γ for clamps at or below the horizontal, so
    their inversion is unique (the scan is skipped for them)."""
    u = np.linspace(np.log(1e-2), np.log(1e4), 60)
    for deg in (0.0, -45.0, -90.0):
        h = [hc._residual(x, 0.0, np.radians(deg)) for x in u]
        assert np.all(np.diff(h) > 0), deg


@pytest.mark.parametrize("gamma", [0.5, 5.0, 20.0])
def test_error_factors_are_the_inversion_derivatives(gamma):
    L = _length_for(gamma)
    f0 = _f0_from_omega(hc.frequency_factor(gamma).omega, L)
    base = hc.invert_frequency(f0, linear_density_kg_per_m=MU, length_m=L, clamp_check=False)
    d = 1e-5

    def lnk(**kw):
        args = dict(linear_density_kg_per_m=MU, length_m=L, clamp_check=False)
        args.update(kw)
        f = args.pop("f0", f0)
        return np.log(hc.invert_frequency(f, **args).kappa_J_m)

    df = (lnk(f0=f0 * np.exp(d)) - lnk(f0=f0 * np.exp(-d))) / (2 * d)
    dL = (lnk(length_m=L * np.exp(d)) - lnk(length_m=L * np.exp(-d))) / (2 * d)
    dmu = (lnk(linear_density_kg_per_m=MU * np.exp(d))
           - lnk(linear_density_kg_per_m=MU * np.exp(-d))) / (2 * d)  # fmt: skip
    assert base.d_ln_kappa_d_ln_f0 == pytest.approx(df, rel=1e-4)
    assert base.d_ln_kappa_d_ln_length == pytest.approx(dL, rel=1e-4)
    assert dmu == pytest.approx(1.0, rel=1e-6)
    assert base.model_rel_error < 1e-9


def test_bad_arguments_are_one_line_value_errors():
    with pytest.raises(ValueError, match="gamma must be ≥ 0"):
        hc.frequency_factor(-1.0)
    with pytest.raises(ValueError, match="clamp_angle_rad must lie within"):
        hc.sagged_shape(1.0, clamp_angle_rad=2.0)
    with pytest.raises(ValueError, match="f0_Hz must be positive"):
        hc.invert_frequency(0.0, linear_density_kg_per_m=MU, length_m=0.1)
    with pytest.raises(ValueError, match="n_links must be an integer"):
        hc.chain_frequency_factor(1.0, n_links=2)
