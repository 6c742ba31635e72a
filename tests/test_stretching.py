"""Stretching law (diagonal and matrix forms), the κ/μ0 fit, sample summaries, plots.

The comparison with an independent exact-geometry elastica is in test_elastica_reference.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from fiberlab.errors import StageError
from fiberlab.modes import clamped_modes, clamped_roots
from fiberlab.replicates import combine_replicates
from fiberlab.stretching import (
    ReferenceShape,
    fit_stretching,
    plot_stretching,
    stretching_curve,
    stretching_table,
    summarize_stretching,
    tension_matrix,
)
from fiberlab.synth.recordings import random_reference_shape, stretching_log
from fiberlab.theory import stretching_law

KAPPA, MU0 = 3e-12, 1.0


def _phi(s, k, m):
    return clamped_modes(np.atleast_1d(s), k + 1, derivative=m)[k, 0]


def test_tension_matrix_against_integration_by_parts():
    # ∫Φ_j'Φ_k' = −∫Φ_j''Φ_k (Φ = 0 at both ends): a different integrand, adaptive quad
    K = tension_matrix(8)
    for j, k in [(0, 0), (0, 2), (1, 3), (5, 5), (2, 6)]:
        val, _ = quad(lambda s, j=j, k=k: -_phi(s, j, 2) * _phi(s, k, 0), 0, 1, limit=200)
        assert K[j, k] == pytest.approx(val, rel=1e-9, abs=1e-9)


def test_tension_matrix_structure():
    K = tension_matrix(30)
    beta = clamped_roots(30)
    np.testing.assert_allclose(K, K.T, atol=0)
    assert np.all(np.linalg.eigvalsh(K) > 0)
    # modes are even/odd about s = 1/2: opposite parities do not couple
    j, k = np.meshgrid(np.arange(30), np.arange(30), indexing="ij")
    assert np.max(np.abs(K[(j + k) % 2 == 1])) < 1e-9 * np.max(K)
    # same parity does couple: the reason the diagonal law is approximate
    assert abs(K[0, 2]) > 0.1 * K[0, 0]
    # the diagonal approaches β² only slowly (K_kk ≈ β² − 2β for large β):
    # "q²" in the diagonal law overstates the tension stiffness of every mode
    assert np.all(np.diag(K) < beta**2)
    assert np.diag(K)[-1] / beta[-1] ** 2 == pytest.approx(1 - 2 / beta[-1], rel=1e-4)
    assert not K.flags.writeable


def test_diagonal_curve_is_the_published_law():
    shape = random_reference_shape(seed=1)
    f = np.geomspace(1e-9, 1e-2, 30)
    np.testing.assert_allclose(
        stretching_curve(f, kappa_J_m=KAPPA, mu0_N=MU0, shape=shape, method="diagonal"),
        stretching_law(f, kappa=KAPPA, mu0=MU0, q=shape.q_per_m, a=shape.a_m),
        rtol=1e-14,
    )


def test_matrix_curve_at_zero_force_is_the_exact_projected_deficit():
    # at f = 0 (and μ0 → ∞) the shape is unchanged: in the chord frame (the paper's form)
    # L/L0 = 1 − (1/2ℓ)∫ζ0'² dx, in the rod's arc frame L/L0 = 1 − (1/2L0)∫θ0² ds, both
    # computed here from the shape itself on a fine grid; the exact value is ℓ/L0
    shape = random_reference_shape(seed=2, n_modes=15)
    ell = shape.chord_m
    x = np.linspace(0, 1, 200001)
    slope = shape.a_m @ clamped_modes(x, 15, derivative=1) / ell
    deficit_chord = 0.5 * np.trapezoid(slope**2, x)
    ds = np.sqrt(1 + slope**2)  # ds/dx
    L0 = ell * np.trapezoid(ds, x)
    deficit_arc = 0.5 * ell * np.trapezoid(np.arctan(slope) ** 2 * ds, x) / L0
    exact = 1 - ell / L0
    r = stretching_curve(0.0, kappa_J_m=KAPPA, mu0_N=1e15, shape=shape, method="matrix",
                         frame="chord")  # fmt: skip
    assert 1 - r[0] == pytest.approx(deficit_chord, rel=1e-8)
    ra = stretching_curve(0.0, kappa_J_m=KAPPA, mu0_N=1e15, shape=shape, method="matrix")
    # (to 1e-3 only: Z0 = ∫θ0 ds ends at ∫θ0 ds ≠ 0, O(slope³), which the clamped modes
    # approach slowly; 35 modes here, 5e-4 off)
    assert 1 - ra[0] == pytest.approx(deficit_arc, rel=1e-3)
    # the arc frame is the closer to the exact geometry (both differ from it at O(slope⁴))
    assert abs(1 - ra[0] - exact) < 0.5 * abs(1 - r[0] - exact)
    # the diagonal law gets it wrong (½Σq²a²)
    rd = stretching_curve(0.0, kappa_J_m=KAPPA, mu0_N=1e15, shape=shape, method="diagonal")
    assert abs((1 - rd[0]) / deficit_chord - 1) > 0.05


def test_matrix_law_converges_in_extra_modes():
    shape = random_reference_shape(seed=3)
    f = np.geomspace(1e-9, 1e-2, 40)
    curves = [
        stretching_curve(f, kappa_J_m=KAPPA, mu0_N=MU0, shape=shape, extra_modes=n)
        for n in (0, 20, 80)
    ]
    deficit = 1 - curves[2][0]
    assert np.max(np.abs(curves[1] - curves[2])) < 1e-3 * deficit
    assert np.max(np.abs(curves[0] - curves[2])) < 2e-2 * deficit


def test_large_force_limit_is_pure_elongation():
    shape = random_reference_shape(seed=4)
    f = np.array([1e3, 1e4])  # f/κ ≫ q²: all waviness pulled out
    for method in ("matrix", "diagonal"):
        r = stretching_curve(f, kappa_J_m=KAPPA, mu0_N=1e9, shape=shape, method=method)
        np.testing.assert_allclose(r, 1 + f / 1e9, rtol=1e-9)


def test_straight_fiber_has_no_floppy_regime():
    shape = ReferenceShape(0.03, clamped_roots(5) / 0.03, np.zeros(5))
    f = np.geomspace(1e-8, 1e-1, 10)
    r = stretching_curve(f, kappa_J_m=KAPPA, mu0_N=MU0, shape=shape)
    np.testing.assert_allclose(r, 1 + f / MU0, rtol=1e-15)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    slope=st.floats(0.01, 0.1),
    alpha=st.floats(2.0, 4.0),
    method=st.sampled_from(["matrix", "diagonal"]),
)
def test_law_is_monotonic_and_scales_with_kappa(seed, slope, alpha, method):
    shape = random_reference_shape(seed=seed, rms_slope=slope, alpha=alpha, n_modes=12)
    f = np.geomspace(1e-10, 1e-1, 200)
    r = stretching_curve(f, kappa_J_m=KAPPA, mu0_N=MU0, shape=shape, method=method)
    assert np.all(np.diff(r) > 0)
    # the floppy part depends on f/κ only: doubling κ and f gives the same unfolding
    big = 1e12  # μ0 out of the way
    r1 = stretching_curve(f, kappa_J_m=KAPPA, mu0_N=big, shape=shape, method=method)
    r2 = stretching_curve(2 * f, kappa_J_m=2 * KAPPA, mu0_N=big, shape=shape, method=method)
    np.testing.assert_allclose(r1, r2, rtol=1e-9)


def test_matrix_law_rejects_non_clamped_wavenumbers():
    q = (np.arange(10) + 1.0) * np.pi / 0.03  # sine-series wavenumbers, not β_k/ℓ
    shape = ReferenceShape(0.03, q, np.full(10, 1e-5))
    with pytest.raises(ValueError, match="clamped wavenumbers"):
        stretching_curve([1e-6], kappa_J_m=KAPPA, mu0_N=MU0, shape=shape)
    # the diagonal law takes any q
    stretching_curve([1e-6], kappa_J_m=KAPPA, mu0_N=MU0, shape=shape, method="diagonal")


def test_reference_shape_validation():
    with pytest.raises(ValueError, match="contour length"):
        ReferenceShape(-1.0, [1.0], [0.0])
    with pytest.raises(ValueError, match="equal length"):
        ReferenceShape(1.0, [1.0, 2.0], [0.0])
    with pytest.raises(ValueError, match="positive"):
        ReferenceShape(1.0, [-1.0], [0.0])


# ----------------------------------------------------------------------------- fit


@pytest.mark.parametrize("method", ["matrix", "diagonal"])
def test_fit_recovers_exact_parameters_from_its_own_law(method):
    shape = random_reference_shape(seed=7)
    log = stretching_log(
        shape=shape, kappa_J_m=KAPPA, mu0_N=MU0, method=method, length_zero_m=-2e-4
    )
    fit = fit_stretching(log.length_m, log.force_N, shape=shape, method=method)
    assert fit.success
    assert fit.kappa_J_m == pytest.approx(KAPPA, rel=1e-6)
    assert fit.mu0_N == pytest.approx(MU0, rel=1e-6)
    assert fit.length_offset_m == pytest.approx(2e-4, rel=1e-5)
    np.testing.assert_allclose(fit.model(fit.force_N), fit.length_ratio, atol=1e-10)


def test_fit_errors_are_honest_under_noise():
    shape = random_reference_shape(seed=8)
    pulls_k, pulls_m = [], []
    for seed in range(12):
        log = stretching_log(
            shape=shape, kappa_J_m=KAPPA, mu0_N=MU0, length_noise_m=2e-6, seed=seed
        )
        fit = fit_stretching(log.length_m, log.force_N, shape=shape)
        pulls_k.append((fit.kappa_J_m - KAPPA) / fit.kappa_stderr_J_m)
        pulls_m.append((fit.mu0_N - MU0) / fit.mu0_stderr_N)
        assert fit.kappa_J_m == pytest.approx(KAPPA, rel=0.15)
        assert fit.mu0_N == pytest.approx(MU0, rel=0.08)
    # pulls of a calibrated fit have unit spread (the weights are not 1/σ², so allow room)
    assert 0.4 < np.std(pulls_k) < 2.5
    assert 0.4 < np.std(pulls_m) < 2.5


def test_log_force_weighting_balances_the_regimes():
    # a length-controlled run puts few points in the floppy regime; the weighting gives
    # the floppy decades (f below the stiffest mode's crossover κ q_max²) a fair share
    shape = random_reference_shape(seed=9)
    log = stretching_log(shape=shape, kappa_J_m=KAPPA, mu0_N=MU0, n_points=80)
    f = log.force_N.to_numpy()
    floppy = f < KAPPA * shape.q_per_m.max() ** 2
    weighted = fit_stretching(log.length_m, f, shape=shape)
    uniform = fit_stretching(log.length_m, f, shape=shape, weighting="uniform")
    share_w = weighted.weight[floppy].sum() / weighted.weight.sum()
    share_u = uniform.weight[floppy].sum() / uniform.weight.sum()
    assert share_u < 0.25
    assert share_w > 1.5 * share_u
    # the weighting pays off when the stiff regime departs from the law (here a mild strain
    # stiffening, ΔL/L0 = −(f/μ0)², 9e-4 at the top): uniform weights let the many stiff
    # points drag κ; log-force weights keep the floppy regime in charge of κ
    L_stiff = log.length_m.to_numpy() - shape.contour_length_m * (f / MU0) ** 2
    err_w = fit_stretching(L_stiff, f, shape=shape).kappa_J_m / KAPPA - 1
    err_u = fit_stretching(L_stiff, f, shape=shape, weighting="uniform").kappa_J_m / KAPPA - 1
    assert abs(err_w) < 0.15
    assert abs(err_w) < 0.5 * abs(err_u)


def test_fit_drops_slack_points_and_counts_them():
    shape = random_reference_shape(seed=10)
    log = stretching_log(shape=shape, kappa_J_m=KAPPA, mu0_N=MU0)
    L = np.r_[log.length_m.iloc[0] - np.array([3e-4, 2e-4, 1e-4]), log.length_m]
    f = np.r_[-1e-7, 0.0, 0.0, log.force_N]
    fit = fit_stretching(L, f, shape=shape)
    assert fit.n_excluded == 3 and fit.force_N.size == log.force_N.size
    assert fit.kappa_J_m == pytest.approx(KAPPA, rel=1e-5)


def test_fit_without_offset():
    shape = random_reference_shape(seed=11)
    log = stretching_log(shape=shape, kappa_J_m=KAPPA, mu0_N=MU0)
    fit = fit_stretching(log.length_m, log.force_N, shape=shape, fit_offset=False)
    assert fit.length_offset_m == 0.0 and fit.length_offset_stderr_m == 0.0
    assert fit.kappa_J_m == pytest.approx(KAPPA, rel=1e-6)


def test_fit_rejects_bad_input():
    shape = random_reference_shape(seed=12)
    with pytest.raises(ValueError, match="differ in size"):
        fit_stretching([1, 2, 3], [1, 2], shape=shape)
    with pytest.raises(ValueError, match="only 2 points"):
        fit_stretching(np.arange(10.0), np.r_[np.zeros(8), 1.0, 2.0], shape=shape)
    with pytest.raises(ValueError, match="weighting"):
        fit_stretching(np.arange(10.0), np.arange(1, 11.0), shape=shape, weighting="x")
    with pytest.raises(ValueError, match="method"):
        fit_stretching(np.arange(10.0), np.arange(1, 11.0), shape=shape, method="x")


def test_matrix_and_diagonal_fits_differ_on_the_same_data():
    # the size of the difference is what benchmarks/mechanics.py reports
    shape = random_reference_shape(seed=13)
    log = stretching_log(shape=shape, kappa_J_m=KAPPA, mu0_N=MU0)
    # forces taken as exact: with the force noise estimated, the diagonal law's misfit in the
    # floppy regime is partly taken for force noise (kd/km 1.02 here instead of 0.53)
    km = fit_stretching(log.length_m, log.force_N, shape=shape, force_noise="none").kappa_J_m
    kd = fit_stretching(log.length_m, log.force_N, shape=shape, method="diagonal",
                        force_noise="none").kappa_J_m  # fmt: skip
    assert km == pytest.approx(KAPPA, rel=1e-6)
    assert abs(kd / km - 1) > 0.05


# ----------------------------------------------------------------------------- sample


def _fits(n=3):
    out = []
    for i in range(n):
        shape = random_reference_shape(seed=20 + i)
        k, m = KAPPA * (1 + 0.2 * i), MU0 * (1 - 0.1 * i)
        log = stretching_log(shape=shape, kappa_J_m=k, mu0_N=m)
        out.append(fit_stretching(log.length_m, log.force_N, shape=shape, name=f"f{i}"))
    return out


def test_summary_combines_the_fibers_by_their_errors():
    fits = _fits()
    s = summarize_stretching(fits)
    k = KAPPA * np.array([1.0, 1.2, 1.4])
    m = MU0 * np.array([1.0, 0.9, 0.8])
    # the paper's Table 1: plain mean and sd over the fibers
    assert s.kappa_mean_J_m == pytest.approx(k.mean(), rel=1e-5)
    assert s.kappa_sd_J_m == pytest.approx(k.std(ddof=1), rel=1e-4)
    assert s.mu0_mean_N == pytest.approx(m.mean(), rel=1e-5)
    assert s.mu0_sd_N == pytest.approx(m.std(ddof=1), rel=1e-4)
    # the sample's value: the fibers combined with their errors and the scatter between them
    kc = combine_replicates([f.kappa_J_m for f in fits], [f.kappa_stderr_J_m for f in fits])
    mc = combine_replicates([f.mu0_N for f in fits], [f.mu0_stderr_N for f in fits])
    assert (s.kappa_J_m, s.kappa_stderr_J_m) == (kc.value, kc.stderr)
    assert (s.mu0_N, s.mu0_stderr_N) == (mc.value, mc.stderr)
    # exact fibers of different κ scatter far beyond their errors: τ carries it
    assert s.kappa_combination.method == "random-effects mean"
    assert s.kappa_stderr_J_m > 0.1 * KAPPA
    est = s.kappa_estimate()
    assert est.source == "stretching" and est.n == 3
    assert (est.kappa_J_m, est.kappa_stderr_J_m) == (s.kappa_J_m, s.kappa_stderr_J_m)
    assert s.kappa_combination.labels == ("f0", "f1", "f2")
    assert any(n.startswith("κ from 3 replicates") for n in s.notes)
    table = stretching_table(fits)
    assert list(table["name"]) == ["f0", "f1", "f2"]
    assert {"kappa_J_m", "kappa_stderr_J_m", "mu0_N", "mu0_stderr_N", "withheld"} <= set(
        table.columns
    )
    one = summarize_stretching(fits[:1])
    assert np.isnan(one.kappa_sd_J_m) and one.n == 1
    assert one.kappa_estimate().kappa_stderr_J_m == fits[0].kappa_stderr_J_m
    with pytest.raises(ValueError):
        summarize_stretching([])


def _fiber(seed_shape, length_noise_m, seed, name):
    shape = random_reference_shape(seed=seed_shape)
    log = stretching_log(shape=shape, kappa_J_m=KAPPA, mu0_N=MU0, length_noise_m=length_noise_m,
                         seed=seed)  # fmt: skip
    return fit_stretching(log.length_m, log.force_N, shape=shape, name=name)


def test_a_fiber_the_law_fits_poorly_counts_less():
    # the sample: one fiber fitted well, one poorly (reduced χ² 1500x larger) and
    # 1.46x the truth; a plain mean gave 1.23x, the fibers' own errors say which to believe.
    # The fit with errors in both variables no longer goes wrong on the poor log (κ within
    # its error), so the old fit's 1.46x, with the relative error (3.96 ± 1.57: 40 %),
    # is put on that fit to test how the summary weighs it
    good = _fiber(30, 2e-7, 6, "good.csv")
    poor = _fiber(31, 8e-6, 6, "poor.csv")
    assert poor.redchi > 1000 * good.redchi
    assert abs(poor.kappa_J_m - KAPPA) < 2 * poor.kappa_stderr_J_m
    assert poor.kappa_stderr_J_m > 30 * good.kappa_stderr_J_m
    poor = dataclasses.replace(poor, kappa_J_m=1.46 * KAPPA, kappa_stderr_J_m=0.58 * KAPPA)
    s = summarize_stretching([good, poor])
    assert s.kappa_mean_J_m / KAPPA > 1.2  # the plain mean, kept as Table 1's
    assert abs(s.kappa_J_m / KAPPA - 1) < 0.02
    assert abs(s.kappa_J_m - KAPPA) < 2 * s.kappa_stderr_J_m
    assert s.kappa_stderr_J_m < 0.05 * KAPPA


def test_a_fibers_error_includes_its_fit_quality():
    # lmfit's covariance scaled by the reduced χ² (scale_covar): the length noise is not
    # given, so ten times the noise must state about ten times the error
    quiet = _fiber(32, 2e-7, 1, "q")
    noisy = _fiber(32, 2e-6, 1, "n")
    ratio = noisy.kappa_stderr_J_m / quiet.kappa_stderr_J_m
    assert 5 < ratio < 20
    assert noisy.redchi == pytest.approx(100 * quiet.redchi, rel=0.5)


def test_a_straight_fiber_gives_no_kappa_and_is_left_out_by_name():
    # a fiber with no waviness has no floppy regime: the log cannot determine κ, and its fit
    # is withheld (before, κ ran off to 1e-17 or 7e-3 J·m, or 10**log κ overflowed)
    shape = random_reference_shape(seed=33)
    for scale in (1e-1, 1e-3, 1e-6):
        flat = ReferenceShape(shape.contour_length_m, shape.q_per_m, shape.a_m * scale)
        log = stretching_log(shape=flat, kappa_J_m=KAPPA, mu0_N=MU0, length_noise_m=2e-7, seed=2)
        fit = fit_stretching(log.length_m, log.force_N, shape=flat, name="straight.csv")
        assert fit.withheld is not None and "κ" in fit.withheld, scale
        assert fit.mu0_N == pytest.approx(MU0, rel=0.01)
    # pulled at evenly spaced forces, the fit used to run off until 10**log κ overflowed
    flat = ReferenceShape(shape.contour_length_m, shape.q_per_m, shape.a_m * 1e-3)
    f = np.linspace(1e-4, 0.03, 60)
    L = flat.contour_length_m * (1 + f / MU0) + np.random.default_rng(0).normal(0, 2e-7, f.size)
    assert "κ" in fit_stretching(L, f, shape=flat).withheld
    good = _fiber(30, 2e-7, 6, "good.csv")
    s = summarize_stretching([good, fit])
    assert s.n == 1 and s.kappa_J_m == good.kappa_J_m
    assert s.withheld == (("straight.csv", fit.withheld),)
    assert any(w.startswith("straight.csv: the stretching fit is withheld") for w in s.warnings)
    with pytest.raises(StageError, match="no stretching fit is a result: straight.csv: "):
        summarize_stretching([fit])
    assert stretching_table([good, fit])["withheld"].isna().tolist() == [True, False]


def test_plot_stretching_returns_a_figure():
    fits = _fits(2)
    fig = plot_stretching(fits)
    ax = fig.axes[0]
    assert len(ax.lines) == 4  # data and curve per fiber
    np.testing.assert_allclose(ax.lines[0].get_xdata(), fits[0].length_ratio)
    assert ax.get_yscale() == "log"


def test_plot_reference_shape_and_profile():
    from fiberlab.report.figures import plot_reference_shape

    shape = random_reference_shape(seed=30, n_modes=10)
    x = np.linspace(0, shape.chord_m, 50)
    z = shape.profile(x)
    # the profile is the mode sum, zero at the clamped ends
    assert z[0] == pytest.approx(0, abs=1e-12) and z[-1] == pytest.approx(0, abs=1e-12)
    np.testing.assert_allclose(z, shape.a_m @ clamped_modes(x / shape.chord_m, 10))
    fig = plot_reference_shape(shape, x_m=x, zeta_m=z)
    ax = fig.axes[0]
    assert len(ax.lines) == 2
    np.testing.assert_allclose(ax.lines[0].get_ydata(), z * 1e3)


PIXEL_M = 1e-5  # 10 µm pixels: a 2000 px chord is 2 cm
A_TRUE = np.array([2.0e-4, -1.0e-4, 6.0e-5, -3.0e-5, 2.0e-5])  # clamped amplitudes (m)


def _exact_contour_length(a, chord_m):
    def ds(s):
        slope = a @ clamped_modes(np.array([s]), a.size, derivative=1)[:, 0] / chord_m
        return np.sqrt(1.0 + slope**2)

    return chord_m * quad(ds, 0.0, 1.0, limit=200, epsabs=0, epsrel=1e-13)[0]


def _centerline_px(a, chord_px=2000.0, n=4001, angle=0.0, shift=(0.0, 0.0)):
    """Image points (y down) of ζ0 = Σ a_k Φ_k, ζ0 to the left of travel, rotated and shifted."""
    x = np.linspace(0.0, chord_px, n)
    zeta_px = a @ clamped_modes(x / chord_px, a.size) / PIXEL_M
    # left of travel along +x in a y-down image is −y
    pts = np.stack([x, -zeta_px], 1)
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return pts @ R.T + np.asarray(shift)


def test_reference_shape_from_known_clamped_amplitudes():
    from fiberlab.shapes import fiber_modes

    chord_m = 2000.0 * PIXEL_M
    exact_L0 = _exact_contour_length(A_TRUE, chord_m)
    pts = _centerline_px(A_TRUE, angle=0.4, shift=(30.0, 700.0))
    sigma = np.full(len(pts), 0.05)
    shape = ReferenceShape.from_centerline(pts, sigma, PIXEL_M)
    assert shape.chord_m == pytest.approx(chord_m, rel=1e-12)
    assert shape.a_m.size >= A_TRUE.size
    np.testing.assert_allclose(shape.a_m[:5], A_TRUE, rtol=0, atol=1e-9 * A_TRUE[0])
    assert np.all(np.abs(shape.a_m[5:]) < 1e-9 * A_TRUE[0])
    assert shape.contour_length_m == pytest.approx(exact_L0, rel=1e-12)
    # traversed backwards: the same shape (canonical chord direction)
    back = ReferenceShape.from_centerline(pts[::-1], sigma, PIXEL_M)
    np.testing.assert_allclose(back.a_m, shape.a_m, rtol=0, atol=1e-12 * A_TRUE[0])
    # one sign convention with shapes.chord_frame: the mode sum is the measured ζ0
    fm = fiber_modes(pts, sigma, PIXEL_M, ends="clamped")
    np.testing.assert_allclose(shape.profile(fm.x_m), fm.zeta_m, atol=1e-5 * A_TRUE[0])
    # and from_modes is the same adapter
    same = ReferenceShape.from_modes(fm)
    assert same.contour_length_m == shape.contour_length_m
    np.testing.assert_array_equal(same.a_m, shape.a_m)


def test_reference_length_is_the_mode_sums_not_the_noisy_polylines():
    rng = np.random.default_rng(5)
    chord_m = 2000.0 * PIXEL_M
    exact_L0 = _exact_contour_length(A_TRUE, chord_m)
    pts = _centerline_px(A_TRUE, n=2001)
    noisy = pts + rng.normal(0.0, 0.3, pts.shape) * [0, 1]  # 0.3 px perpendicular noise
    noisy[[0, -1]] = pts[[0, -1]]
    shape = ReferenceShape.from_centerline(noisy, np.full(len(pts), 0.3), PIXEL_M)
    polyline = float(np.sum(np.hypot(*np.diff(noisy, axis=0).T))) * PIXEL_M
    # the polyline overstates the length deficit L0 − ℓ 60-fold; the mode sum gets it to 0.03 %
    assert polyline - chord_m > 20 * (exact_L0 - chord_m)
    assert abs(shape.contour_length_m - exact_L0) < 0.01 * (exact_L0 - chord_m)
    np.testing.assert_allclose(shape.a_m[:5], A_TRUE, rtol=0, atol=0.005 * A_TRUE[0])


def test_from_modes_zeroes_unresolved_modes_and_refuses_what_it_cannot_use():
    import dataclasses

    from fiberlab.shapes import fiber_modes

    pts = _centerline_px(A_TRUE)
    fm = fiber_modes(pts, np.full(len(pts), 0.05), PIXEL_M, ends="clamped")
    n = fm.k_max_resolved + 1
    gap = fm.resolved.copy()
    gap[2] = False  # an unresolved mode inside the band is zeroed, not dropped
    shape = ReferenceShape.from_modes(dataclasses.replace(fm, resolved=gap))
    assert shape.a_m.size == n and shape.a_m[2] == 0.0
    np.testing.assert_array_equal(shape.q_per_m, fm.q_per_m[:n])
    assert shape.a_m[1] == fm.amplitude_m[1]
    with pytest.raises(ValueError, match="clamped-mode amplitudes"):
        ReferenceShape.from_modes(dataclasses.replace(fm, ends="free"))
    with pytest.raises(ValueError, match="noise floor"):
        ReferenceShape.from_modes(dataclasses.replace(fm, resolved=np.zeros_like(fm.resolved)))
    # a hook is refused
    x = np.linspace(0.0, 2000.0, 2001)
    hook = np.stack([np.r_[x, x[-1] - 0.2 * x[1:200]], np.r_[0 * x, 5.0 + 0 * x[1:200]]], 1)
    with pytest.raises(ValueError, match="single-valued"):
        ReferenceShape.from_centerline(hook, np.full(len(hook), 0.1), PIXEL_M)
