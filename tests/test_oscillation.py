"""Oscillation → f0 → κ: known answers, accuracy on synthetic recordings, video tracking."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fiberlab.errors import InputError
from fiberlab.io.video import timestamps_uneven, track_tip
from fiberlab.oscillation import (
    combine_recordings,
    damped_sinusoid,
    f0_cramer_rao_bound,
    fft_peak_frequency,
    fit_damped_sinusoid,
    kappa_from_oscillation,
    oscillation_table,
    plot_oscillation,
    spectral_density,
)
from fiberlab.synth.recordings import (
    cantilever_mode_shape,
    oscillation_trace,
    write_oscillation_video,
)

# written out here, not imported: κ = (2π/β1²)² μ L⁴ f0², β1 the first root of 1 + cos cosh = 0
BETA1 = 1.8751040687119611
FACTOR = (2 * np.pi / BETA1**2) ** 2


def test_cantilever_factor_and_mode_shape():
    assert FACTOR == pytest.approx(3.19344, abs=5e-6)
    assert 1 + np.cos(BETA1) * np.cosh(BETA1) == pytest.approx(0, abs=1e-12)
    assert cantilever_mode_shape(0.0) == pytest.approx(0, abs=1e-15)
    assert cantilever_mode_shape(1.0) == pytest.approx(1)
    # clamped: zero slope at the root
    h = 1e-6
    assert (cantilever_mode_shape(h) - cantilever_mode_shape(0)) / h == pytest.approx(0, abs=1e-4)


def test_damped_sinusoid_known_values():
    t = np.array([0.0, 0.25, 1.0])
    y = damped_sinusoid(
        t,
        frequency_Hz=1.0,
        decay_rate_per_s=np.log(2),
        amplitude=2.0,
        phase_rad=0.0,
        offset=1.0,
        drift_per_s=0.5,
    )
    np.testing.assert_allclose(y, [3.0, 1.125, 2.5], atol=1e-12)


# ----------------------------------------------------------------------------- accuracy


@pytest.mark.parametrize("damping", [0.01, 0.05])
@pytest.mark.parametrize("noise", [0.01, 0.05])
@pytest.mark.parametrize("seed", [0, 1])
def test_f0_and_kappa_accuracy_on_synthetic_traces(damping, noise, seed):
    # issue 4 target: f0 within 0.1 %, κ within 0.5 % given exact μ and L, for ζ 1–5 %,
    # noise 1–5 % of the amplitude and ≥ 10 periods.  The estimator reaches the Cramér–Rao
    # bound, so the sampling must make the bound small enough: at ζ = 5 %, 5 % noise and
    # 10 periods that takes ~800 samples per period (σ_f0/f0 ≈ 2e-4).
    tr = oscillation_trace(
        f0_Hz=25.0,
        damping_ratio=damping,
        n_periods=10,
        sample_rate_Hz=20000,
        amplitude_m=2e-3,
        noise_fraction=noise,
        offset_m=1e-3,
        drift_m_s=2e-4,
        seed=seed,
    )
    fit = fit_damped_sinusoid(tr.time_s, tr.position_m)
    assert fit.success and fit.withheld is None
    assert abs(fit.f0_Hz / tr.f0_Hz - 1) < 1e-3
    mu, L = 24e-7, 0.05  # 24 µg/cm, 50 mm (γ ≈ 0.1: no sag warning)
    k = kappa_from_oscillation(fit, linear_density_kg_per_m=mu, length_m=L)
    kappa_true = FACTOR * mu * L**4 * tr.f0_Hz**2
    assert abs(k.kappa_J_m / kappa_true - 1) < 5e-3
    # the reported error is honest: the truth within 4σ
    assert abs(fit.f0_Hz - tr.f0_Hz) < 4 * fit.f0_stderr_Hz
    assert fit.q_factor == pytest.approx(1 / (2 * damping), rel=0.1)


def test_undamped_conversion_matters_at_five_percent_damping():
    tr = oscillation_trace(
        f0_Hz=5.0,
        damping_ratio=0.05,
        n_periods=10,
        sample_rate_Hz=4000,
        noise_fraction=0.01,
        seed=3,
    )
    fit = fit_damped_sinusoid(tr.time_s, tr.position_m)
    # f_d is 0.125 % below f0: reporting it would miss the 0.1 % target
    assert abs(fit.fd_Hz / tr.f0_Hz - 1) > 1e-3
    assert abs(fit.f0_Hz / tr.f0_Hz - 1) < 3e-4
    assert fit.f0_Hz == pytest.approx(np.hypot(fit.fd_Hz, fit.decay_rate_per_s / (2 * np.pi)))
    assert fit.tau_s == pytest.approx(1 / tr.decay_rate_per_s, rel=0.02)


def test_fit_reaches_the_cramer_rao_bound_and_errors_are_calibrated():
    est, rep = [], []
    for seed in range(40):
        tr = oscillation_trace(
            f0_Hz=7.0,
            damping_ratio=0.03,
            n_periods=12,
            sample_rate_Hz=300,
            noise_fraction=0.05,
            seed=seed,
            phase_rad=0.3,
        )
        fit = fit_damped_sinusoid(tr.time_s, tr.position_m)
        est.append(fit.f0_Hz)
        rep.append(fit.f0_stderr_Hz)
    crb = f0_cramer_rao_bound(
        tr.time_s,
        frequency_Hz=tr.fd_Hz,
        decay_rate_per_s=tr.decay_rate_per_s,
        amplitude=tr.amplitude_m,
        noise_sd=tr.noise_sd_m,
        phase_rad=0.3,
    )
    sd = np.std(est, ddof=1)
    # 40 samples: the sample sd is within ±30 % of the truth at > 99 %
    assert 0.7 * crb < sd < 1.3 * crb
    assert np.mean(rep) == pytest.approx(crb, rel=0.1)
    assert abs(np.mean(est) - tr.f0_Hz) < 4 * crb / np.sqrt(40)


def test_cramer_rao_bound_matches_the_undamped_closed_form():
    # real sinusoid, unknown A, φ, f (Rife & Boorstyn / Kay):
    # var(ω) ≥ 24 σ² / (A² N (N² − 1)) in rad/sample
    fs, N, A, sd = 1000.0, 5000, 1.0, 0.1
    t = np.arange(N) / fs
    bound = f0_cramer_rao_bound(
        t, frequency_Hz=13.37, decay_rate_per_s=0.0, amplitude=A, noise_sd=sd, drift=False
    )
    closed = np.sqrt(24 * sd**2 / (A**2 * N * (N**2 - 1))) * fs / (2 * np.pi)
    # the extra offset and decay-rate parameters cost well under 1 % at 67 periods
    assert bound == pytest.approx(closed, rel=0.01)


def test_fft_peak_alone_is_worse_than_the_fit():
    errs_fft, errs_fit = [], []
    for seed in range(8):
        tr = oscillation_trace(
            f0_Hz=6.0,
            damping_ratio=0.04,
            n_periods=10,
            sample_rate_Hz=500,
            noise_fraction=0.02,
            seed=seed,
        )
        errs_fft.append(fft_peak_frequency(tr.time_s, tr.position_m) / tr.f0_Hz - 1)
        errs_fit.append(fit_damped_sinusoid(tr.time_s, tr.position_m).f0_Hz / tr.f0_Hz - 1)
    # (benchmarks/mechanics.py measures the ratio over noise levels: 3–10× here)
    assert np.sqrt(np.mean(np.square(errs_fft))) > 2 * np.sqrt(np.mean(np.square(errs_fit)))


def test_spectral_density_peaks_at_the_frequency_and_integrates_to_the_variance():
    t = np.arange(4000) / 1000.0
    y = 0.3 * np.sin(2 * np.pi * 25.0 * t)
    f, psd = spectral_density(t, y)
    assert f[np.argmax(psd)] == pytest.approx(25.0, abs=0.3)
    assert np.sum(psd) * (f[1] - f[0]) == pytest.approx(np.var(y), rel=0.02)


def test_uneven_sampling_is_accepted():
    tr = oscillation_trace(
        f0_Hz=5.0,
        damping_ratio=0.02,
        n_periods=12,
        sample_rate_Hz=1000,
        noise_fraction=0.01,
        seed=4,
    )
    rng = np.random.default_rng(0)
    keep = np.sort(rng.choice(tr.time_s.size, tr.time_s.size // 2, replace=False))
    fit = fit_damped_sinusoid(tr.time_s[keep], tr.position_m[keep])
    assert fit.f0_Hz == pytest.approx(tr.f0_Hz, rel=5e-4)


def test_drift_is_fitted():
    tr = oscillation_trace(
        f0_Hz=5.0,
        damping_ratio=0.02,
        n_periods=12,
        sample_rate_Hz=1000,
        noise_fraction=0.01,
        drift_m_s=5e-4,
        offset_m=3e-3,
        seed=5,
    )
    with_drift = fit_damped_sinusoid(tr.time_s, tr.position_m)
    without = fit_damped_sinusoid(tr.time_s, tr.position_m, drift=False)
    assert with_drift.drift_per_s == pytest.approx(5e-4, rel=0.05)
    assert with_drift.offset == pytest.approx(3e-3, rel=0.01)
    assert without.drift_per_s == 0 and not without.drift_fitted
    assert with_drift.residual_rms < 0.5 * without.residual_rms


def test_window_selects_samples():
    tr = oscillation_trace(
        f0_Hz=5.0,
        damping_ratio=0.02,
        n_periods=12,
        sample_rate_Hz=1000,
        noise_fraction=0.01,
        seed=6,
    )
    y = tr.position_m.copy()
    y[tr.time_s < 0.2] += 0.05  # a pluck transient the window leaves out
    fit = fit_damped_sinusoid(tr.time_s, y, window_s=(0.2, 10.0))
    assert fit.t0_s >= 0.2
    assert fit.f0_Hz == pytest.approx(tr.f0_Hz, rel=5e-4)


@pytest.mark.parametrize(
    "t, y, match",
    [
        (np.arange(5.0), np.zeros(5), "at least 10"),
        (np.arange(20.0)[::-1], np.zeros(20), "increasing"),
        (np.arange(20.0), np.r_[np.zeros(19), np.nan], "finite"),
        (np.arange(100) / 100, np.sin(2 * np.pi * 2 * np.arange(100) / 100), "periods"),
    ],
)
def test_bad_traces_raise(t, y, match):
    with pytest.raises(ValueError, match=match):
        fit_damped_sinusoid(t, y)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    scale=st.floats(1e-4, 1e4),
    shift=st.floats(-1e3, 1e3),
    t_shift=st.floats(-100.0, 100.0),
)
def test_frequency_is_invariant_to_units_offsets_and_time_origin(scale, shift, t_shift):
    tr = oscillation_trace(
        f0_Hz=4.0, damping_ratio=0.02, n_periods=10, sample_rate_Hz=400, noise_fraction=0.02, seed=9
    )
    ref = fit_damped_sinusoid(tr.time_s, tr.position_m)
    y = tr.position_m / tr.amplitude_m * scale + shift * scale
    other = fit_damped_sinusoid(tr.time_s + t_shift, y)
    assert other.f0_Hz == pytest.approx(ref.f0_Hz, rel=1e-7)
    assert other.f0_stderr_Hz == pytest.approx(ref.f0_stderr_Hz, rel=1e-4)


# ----------------------------------------------------------------------------- κ and γ


def _fit(**kw):
    tr = oscillation_trace(
        f0_Hz=5.0,
        damping_ratio=0.02,
        n_periods=12,
        sample_rate_Hz=1000,
        noise_fraction=0.01,
        seed=1,
        **kw,
    )
    return fit_damped_sinusoid(tr.time_s, tr.position_m)


def test_kappa_known_answer_and_error_propagation():
    fit = dataclasses.replace(_fit(), f0_Hz=20.0, f0_stderr_Hz=0.02)
    mu, L = 1e-6, 0.05
    # weightless (g = 0): the plain law exactly (with gravity γ = 0.154 here, which the
    # heavy-cantilever model corrects by 4.4e-4: test_heavy_cantilever_correction)
    k = kappa_from_oscillation(fit, linear_density_kg_per_m=mu, length_m=L, name="a.csv",
                               g_m_s2=0.0)  # fmt: skip
    assert k.kappa_J_m == pytest.approx(3.19344 * mu * L**4 * 400.0, rel=2e-6)
    assert k.kappa_stderr_J_m / k.kappa_J_m == pytest.approx(2e-3, rel=1e-9)
    k2 = kappa_from_oscillation(
        fit,
        linear_density_kg_per_m=mu,
        length_m=L,
        linear_density_stderr_kg_per_m=0.01 * mu,
        length_stderr_m=0.01 * L,
        g_m_s2=0.0,
    )
    assert k2.kappa_stderr_J_m / k2.kappa_J_m == pytest.approx(np.sqrt(2e-3**2 + 1e-4 + 16e-4))
    assert k.name == "a.csv"


def test_gravity_parameter_and_sag_warning():
    fit = dataclasses.replace(_fit(), f0_Hz=20.0, f0_stderr_Hz=0.01)
    mu, L = 6.1e-5, 0.02  # SW2-like: 610 µg/cm, 20 mm: γ = 0.38
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # corrected by 0.27 %: below the 0.5 % warning
        short = kappa_from_oscillation(fit, linear_density_kg_per_m=mu, length_m=L)
    assert short.gravity_parameter == pytest.approx(mu * 9.80665 * L**3 / short.kappa_J_m)
    assert short.sag_corrected and not short.sag_warning
    assert short.kappa_plain_J_m == pytest.approx(3.19344 * mu * L**4 * 400.0, rel=2e-6)
    # the model's correction is the small-γ expansion 2 · 0.009299 γ² to O(γ⁴)
    assert short.sag_correction == pytest.approx(2 * 0.009299 * short.gravity_parameter**2,
                                                 rel=2e-2)  # fmt: skip
    assert short.kappa_J_m == pytest.approx(short.kappa_plain_J_m / (1 + short.sag_correction))
    # a longer one, γ = 1.0: corrected by 1.8 %, with a warning that says so
    with pytest.warns(UserWarning, match=r"γ = 0.998 \(clamp at 0° to the horizontal\): sag "
                                         r"raised the plain κ by 1.8\d %; corrected"):
        mid = kappa_from_oscillation(dataclasses.replace(fit, f0_Hz=8.85),
                                     linear_density_kg_per_m=mu, length_m=0.04)  # fmt: skip
    assert mid.sag_warning and mid.withheld is None
    # a long cantilever that rings slower than a hanging chain of its length (plain γ = 13.7):
    # no κ gives its f0, and it is withheld with that reason, not given the plain κ
    slow = dataclasses.replace(fit, f0_Hz=1.5)
    long_ = kappa_from_oscillation(slow, linear_density_kg_per_m=mu, length_m=0.1)
    assert long_.withheld.startswith("gravity sag: no κ gives this frequency")
    assert long_.sag_refused and not long_.sag_corrected and np.isnan(long_.sag_correction)


def test_heavy_cantilever_correction():
    """κ of a heavy horizontal cantilever (γ = 1, 5, 20), its f0 made by the independent chain
    of fiberlab.heavy_cantilever, comes back within 1e-4 (the issue asks 1 %), with the f0
    and L errors propagated through the model (d ln κ/d ln f0 = 2e, d ln κ/d ln L = 3 + e)."""
    from fiberlab.heavy_cantilever import chain_frequency_factor

    mu, kappa = 2.2e-5, 1.3e-7
    for gamma in (1.0, 5.0, 20.0):
        L = (gamma * kappa / (mu * 9.80665)) ** (1 / 3)
        f0 = chain_frequency_factor(gamma)[0] / (2 * np.pi) * np.sqrt(kappa / (mu * L**4))
        fit = dataclasses.replace(_fit(), f0_Hz=f0, f0_stderr_Hz=1e-3 * f0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            k = kappa_from_oscillation(fit, linear_density_kg_per_m=mu, length_m=L,
                                       length_stderr_m=1e-3 * L)  # fmt: skip
        assert k.sag_corrected and k.withheld is None
        assert k.kappa_J_m == pytest.approx(kappa, rel=1e-4)
        assert k.gravity_parameter == pytest.approx(gamma, rel=1e-4)
        assert k.kappa_f0_factor > 2 and k.kappa_length_factor > 4
        rel = np.hypot(k.kappa_f0_factor * 1e-3, k.kappa_length_factor * 1e-3)
        assert k.kappa_stderr_J_m / k.kappa_J_m == pytest.approx(rel, rel=1e-6)


def test_sag_below_the_threshold_keeps_the_plain_law_and_switches_continuously():
    from fiberlab.oscillation import SAG_CORRECTION_THRESHOLD

    mu, L = 2.2e-5, 0.03
    fit = _fit()
    lo_hi = []
    # γ_plain just below and just above the switch at a correction of 1e-4 (γ ≈ 0.0733)
    for gamma in (0.0725, 0.0745):
        f0 = np.sqrt(9.80665 / (3.19344 * L * gamma))
        k = kappa_from_oscillation(dataclasses.replace(fit, f0_Hz=f0), linear_density_kg_per_m=mu,
                                   length_m=L)  # fmt: skip
        lo_hi.append(k)
    below, above = lo_hi
    assert not below.sag_corrected and below.kappa_J_m == below.kappa_plain_J_m
    assert 0 < below.sag_correction <= SAG_CORRECTION_THRESHOLD
    assert above.sag_corrected and above.sag_correction > SAG_CORRECTION_THRESHOLD
    # the jump at the switch is the correction there, ≤ 1.05e-4 of κ
    assert above.kappa_plain_J_m / above.kappa_J_m - 1 < 1.05 * SAG_CORRECTION_THRESHOLD


def test_clamp_angle_reaches_the_model():
    """Clamped pointing up, the weight lowers f0: the plain κ is too low and is raised."""
    mu, kappa, gamma = 2.2e-5, 1.3e-7, 5.0
    L = (gamma * kappa / (mu * 9.80665)) ** (1 / 3)
    from fiberlab.heavy_cantilever import frequency_Hz

    f0 = frequency_Hz(kappa, linear_density_kg_per_m=mu, length_m=L, clamp_angle_rad=np.pi / 2)
    fit = dataclasses.replace(_fit(), f0_Hz=f0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k = kappa_from_oscillation(fit, linear_density_kg_per_m=mu, length_m=L,
                                   clamp_angle_rad=np.pi / 2)  # fmt: skip
    assert k.kappa_J_m == pytest.approx(kappa, rel=1e-6) and k.sag_correction < -0.5
    with pytest.raises(ValueError, match="clamp_angle_rad must lie within"):
        kappa_from_oscillation(fit, linear_density_kg_per_m=mu, length_m=L, clamp_angle_rad=2.0)


def test_combine_kappa_weighted_mean_and_spread():
    from fiberlab.kappa import combine_kappa

    recs = [
        kappa_from_oscillation(
            dataclasses.replace(_fit(), f0_Hz=f, f0_stderr_Hz=e),
            linear_density_kg_per_m=1e-6,
            length_m=0.02,
        )
        for f, e in [(30.0, 0.03), (30.0, 0.06), (31.5, 0.03)]
    ]
    from fiberlab.replicates import combine_replicates

    k = np.array([r.kappa_J_m for r in recs])
    e = np.array([r.kappa_stderr_J_m for r in recs])
    est = combine_kappa(recs)
    # one implementation: the replicates' combination (31.5 Hz is 50σ from the other two,
    # so the scatter, not the stated errors, sets the error)
    same = combine_replicates(k, e)
    assert (est.kappa_J_m, est.kappa_stderr_J_m) == (same.value, same.stderr)
    assert same.method == "random-effects mean"
    w = 1 / e**2
    assert est.kappa_stderr_J_m > 10 / np.sqrt(np.sum(w))
    assert est.kappa_sd_J_m == pytest.approx(np.std(k, ddof=1))
    assert est.n == 3 and est.source == "oscillation"
    # the same through the table
    again = combine_kappa(oscillation_table(recs))
    assert again.kappa_J_m == pytest.approx(same.value)
    one = combine_kappa(recs[:1])
    assert one.kappa_stderr_J_m == pytest.approx(e[0]) and np.isnan(one.kappa_sd_J_m)


def test_a_fit_that_cannot_move_is_withheld_and_left_out():
    # a tip sampled at exactly two samples per period (a camera at twice the beam's
    # frequency): every sample sits at ±A cos φ, frequency, decay and phase cannot be told
    # apart, and the fit stays where its start put it, with an error of 5e-14 Hz
    tr = oscillation_trace(f0_Hz=50.0, damping_ratio=0.0, n_periods=100, sample_rate_Hz=100.0,
                           noise_fraction=0.0, seed=1)  # fmt: skip
    fit = fit_damped_sinusoid(tr.time_s, tr.position_m)
    assert fit.withheld is not None and "did not move from its start value" in fit.withheld
    assert fit.withheld.startswith("f_d = 50, decay rate = 0")
    bad = kappa_from_oscillation(fit, linear_density_kg_per_m=1e-6, length_m=0.5, name="n.csv")
    assert bad.withheld == fit.withheld
    good = kappa_from_oscillation(_fit(), linear_density_kg_per_m=1e-6, length_m=0.5,
                                  name="g.csv")  # fmt: skip
    assert good.withheld is None and _fit().withheld is None
    k = combine_recordings([good, bad])
    assert k.n == 1 and k.kappa_J_m == good.kappa_J_m and k.withheld == (("n.csv", fit.withheld),)
    assert "withheld" in oscillation_table([good, bad]).columns


def test_kappa_carries_the_errors_it_was_given():
    k = kappa_from_oscillation(
        _fit(), linear_density_kg_per_m=1e-6, length_m=0.5,
        linear_density_stderr_kg_per_m=2e-8, length_stderr_m=1e-3,
    )  # fmt: skip
    assert (k.linear_density_stderr_kg_per_m, k.length_stderr_m) == (2e-8, 1e-3)


def test_kappa_names_still_import_from_oscillation():
    from fiberlab import kappa, oscillation

    for name in ("KappaEstimate", "KappaChoice", "combine_kappa", "choose_kappa"):
        assert getattr(oscillation, name) is getattr(kappa, name)


def test_plot_oscillation_returns_a_figure():
    tr = oscillation_trace(f0_Hz=5.0, n_periods=10, sample_rate_Hz=500, seed=2)
    fit = fit_damped_sinusoid(tr.time_s, tr.position_m)
    fig = plot_oscillation(tr.time_s, tr.position_m, fit)
    ax, spectrum = fig.axes  # the spectral density beside the trace, not over it
    assert len(ax.lines) == 2 and not ax.child_axes
    np.testing.assert_allclose(ax.lines[0].get_ydata(), tr.position_m * 1e3)
    assert spectrum.get_xlabel() == "f (Hz)" and len(spectrum.lines) == 2  # density, f0
    err = ax.get_title().split("± ")[1].split(" Hz")[0]  # the error to 2 significant digits
    assert len(err.replace(".", "").lstrip("0")) == 2, ax.get_title()
    # on a notebook's own axes: the trace alone, or both panels
    from matplotlib.figure import Figure

    mine = Figure()
    a, b = mine.subplots(1, 2)
    assert plot_oscillation(tr.time_s, tr.position_m, fit, ax=a) is mine and not b.lines
    assert plot_oscillation(tr.time_s, tr.position_m, fit, ax=a, spectrum_ax=b) is mine
    assert b.get_yscale() == "log" and len(b.lines) == 2


# ----------------------------------------------------------------------------- video


@pytest.mark.parametrize(
    "codec, ext, side, orientation",
    [
        ("MJPG", "avi", "left", "horizontal"),
        ("mp4v", "mp4", "right", "horizontal"),
        ("MJPG", "avi", "left", "vertical"),
    ],
)
def test_video_tracking_gives_f0_within_0p3_percent(tmp_path, codec, ext, side, orientation):
    path = tmp_path / f"osc.{ext}"
    v = write_oscillation_video(
        path,
        fps=200,
        n_periods=10,
        damping_ratio=0.03,
        codec=codec,
        clamp_side=side,
        orientation=orientation,
        seed=1,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # consistent file: no warning expected
        tr = track_tip(path)
    assert tr.info.n_frames == v.n_frames and tr.info.fps == 200
    expected_side = {
        ("left", "horizontal"): "left",
        ("right", "horizontal"): "right",
        ("left", "vertical"): "top",
    }[side, orientation]
    assert tr.clamp_side == expected_side
    fit = fit_damped_sinusoid(tr.time_s, tr.position_px)
    assert abs(fit.f0_Hz / v.f0_Hz - 1) < 3e-3
    # sub-pixel: the trace is the true deflection at the tracked columns, to < 0.15 px
    c0, c1 = tr.track_columns
    cols = np.arange(c0, c1 + 1)
    dist = cols - v.clamp_px[0] if side == "left" else v.clamp_px[0] - cols
    gain = np.mean(cantilever_mode_shape(dist / v.length_px))
    truth = v.tip_px * gain * (1 if orientation == "horizontal" else -1)
    resid = tr.position_px - truth
    assert np.std(resid) < 0.15


def test_video_fps_given_overrides_container_with_a_warning(tmp_path):
    path = tmp_path / "osc.avi"
    v = write_oscillation_video(path, fps=200, container_fps=100, n_periods=10, seed=2)
    with pytest.warns(UserWarning, match="container says 100"):
        tr = track_tip(path, fps=200)
    assert tr.info.fps_source == "given"
    fit = fit_damped_sinusoid(tr.time_s, tr.position_px)
    assert abs(fit.f0_Hz / v.f0_Hz - 1) < 3e-3
    # without the given value the container's rate is used (and f0 comes out halved)
    tr2 = track_tip(path)
    assert tr2.info.fps_source == "container" and tr2.info.fps == 100


def test_timestamp_irregularity():
    assert not timestamps_uneven(np.arange(50) * 0.005)
    assert not timestamps_uneven(np.zeros(50))  # no stamps in the container
    st_ = np.arange(50) * 0.005
    st_[30:] += 0.003
    assert timestamps_uneven(st_)


def test_unopenable_video_names_the_file(tmp_path):
    bad = tmp_path / "broken.avi"
    bad.write_bytes(b"this is not a video" * 100)
    with pytest.raises(InputError, match="broken.avi"):
        track_tip(bad)
    with pytest.raises(InputError, match="not found"):
        track_tip(tmp_path / "missing.mp4")


def test_video_without_fiber_names_the_file(tmp_path):
    import cv2

    path = tmp_path / "empty.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 200, (160, 120), False)
    rng = np.random.default_rng(0)
    for _ in range(30):
        w.write(np.clip(200 + rng.normal(0, 2, (120, 160)), 0, 255).astype(np.uint8))
    w.release()
    with pytest.raises(InputError, match="empty.avi.*fiber"):
        track_tip(path)


def test_a_trace_that_is_not_one_free_decay_is_flagged():
    # several plucks, clipped at ±16 (the accelerometer's range): f0 is still the
    # periodogram's, but the model does not describe the trace, and the fit says so
    t = np.arange(0, 6, 1 / 500)
    y = np.zeros_like(t)
    for start in (0.5, 2.0, 3.5, 5.0):
        on = t >= start
        y[on] += 60 * np.sin(2 * np.pi * 21.6 * (t[on] - start)) * np.exp(-(t[on] - start) / 0.3)
    y = np.clip(y + np.random.default_rng(0).normal(0, 0.2, t.size), -16, 16)
    fit = fit_damped_sinusoid(t, y)
    assert fit.f0_Hz == pytest.approx(21.6, rel=0.02)
    text = " ".join(fit.warnings)
    assert "not one decaying oscillation" in text and "clipped" in text
    # a clean, quantised free decay is not flagged
    clean = np.round(40 * np.sin(2 * np.pi * 20 * t) * np.exp(-t / 5))
    assert fit_damped_sinusoid(t, clean).warnings == ()
