"""Bending modulus κ from the free oscillations of a horizontal cantilever fiber.

Chain of pure functions (no files here; readers live in :mod:`fiberlab.io`):

1. :func:`fft_peak_frequency` — a start value for the frequency from the zero-padded,
   Hann-windowed periodogram of the detrended trace;
2. :func:`fit_damped_sinusoid` — lmfit least squares of
   ``y = A e^{−r (t − t0)} cos(2π f_d (t − t0) + φ) + c + d (t − t0)``, started by a
   variable-projection scan (f and r on grids, the linear parameters solved exactly), which
   gives the damped frequency f_d and the decay rate r = 1/τ;
   the undamped frequency is f0 = √(f_d² + (r/2π)²) (physics.md §3) and Q = π f0 τ;
3. :func:`kappa_from_oscillation` — κ = 3.19344 μ L⁴ f0² with μ the *mass per unit length*,
   its error (2 × the relative error of f0, plus μ and L errors when given) and the gravity
   parameter γ = μ g L³/κ; where gravity sag moves κ by more than
   :data:`SAG_CORRECTION_THRESHOLD`, κ is the heavy cantilever's
   (:func:`fiberlab.heavy_cantilever.invert_frequency`: the sagged elastica and its in-plane
   oscillation), with the errors propagated through that model, or the recording is withheld
   with the reason the model cannot be trusted;
4. :func:`combine_recordings` — the sample's κ from its recordings: a fit that is no result
   (:func:`fiberlab.fitcheck.fit_problems`) is left out and named; with recordings at two or
   more free lengths, :func:`free_length_test` tests κ(L) for the trend of a clamp that is not
   rigid, and where it is significant κ comes from f0 = (β₁²/2π) √(κ/μ)/(L + δ)² with the
   clamp offset δ; else the recordings are combined by
   :func:`fiberlab.replicates.combine_replicates`;
5. the choice among the sources (:func:`~fiberlab.kappa.choose_kappa`) lives in
   :mod:`fiberlab.kappa`; its names are re-exported here for older imports.

:func:`f0_cramer_rao_bound` gives the Cramér–Rao lower bound of the f0 standard deviation
for white Gaussian noise, against which ``benchmarks/mechanics.py`` measures the estimator.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import lmfit
import numpy as np
import pandas as pd
from scipy import stats

from . import heavy_cantilever, validate
from .errors import StageError
from .fitcheck import fit_problems
from .kappa import KappaChoice, KappaEstimate, choose_kappa, combine_kappa  # re-exported
from .replicates import ReplicateSummary, combine_replicates
from .theory import gravity_parameter, kappa_from_frequency

__all__ = [
    "OscillationFit",
    "CantileverKappa",
    "KappaEstimate",
    "KappaChoice",
    "damped_sinusoid",
    "fft_peak_frequency",
    "spectral_density",
    "fit_damped_sinusoid",
    "f0_cramer_rao_bound",
    "kappa_from_oscillation",
    "oscillation_table",
    "FreeLengthTest",
    "free_length_test",
    "OscillationKappa",
    "combine_recordings",
    "FREE_LENGTH_LEVEL",
    "combine_kappa",
    "choose_kappa",
    "plot_oscillation",
    "SAG_COEFFICIENT",
    "SAG_CORRECTION_THRESHOLD",
    "SAG_WARN_FRACTION",
    "STANDARD_GRAVITY_M_S2",
]

#: Relative rise of the first frequency of a horizontal cantilever per γ², Δf/f ≈ 0.009299 γ²
#: (the small-γ limit of the heavy-cantilever model, measured by benchmarks/heavy_cantilever.py;
#: physics.md's 0.0093 to two digits), so the plain κ is high by ≈ 2 · 0.009299 γ².
SAG_COEFFICIENT = heavy_cantilever.SMALL_GAMMA_COEFFICIENT
#: κ is corrected for gravity sag where the model moves it by more than this fraction (a
#: horizontal clamp: γ > 0.0733); below it the plain law is kept, and switching there moves κ
#: by at most 1e-4, a quarter of the smallest κ error of a real recording here (the ruler's
#: 4.0e-4 from its f0 alone).
SAG_CORRECTION_THRESHOLD = 1e-4
#: For a horizontal clamp whose small-γ series (1 + SAG_COEFFICIENT γ²)² − 1 is below this
#: fraction of the threshold (γ < 0.069), that series is the correction, not a solve of the
#: model: it differs from the model by < 1e-8 there (6e-9 at γ = 0.07, measured)
SAG_SERIES_FRACTION = 0.9
#: A warning is issued when the sag correction of κ exceeds this fraction.
SAG_WARN_FRACTION = 0.005
STANDARD_GRAVITY_M_S2 = 9.80665


# ----------------------------------------------------------------------------- model


def damped_sinusoid(
    t_s,
    *,
    frequency_Hz,
    decay_rate_per_s,
    amplitude,
    phase_rad,
    offset=0.0,
    drift_per_s=0.0,
    t0_s=0.0,
):
    """A e^{−r τ} cos(2π f τ + φ) + c + d τ with τ = t − t0 (units of y follow A, c, d).

    Parameters
    ----------
    t_s : array_like
        Times (s).
    frequency_Hz : float
        Damped frequency f_d (Hz).
    decay_rate_per_s : float
        Amplitude decay rate r = 1/τ (1/s).
    amplitude, phase_rad, offset, drift_per_s : float
        A (at t0), φ (rad), c and d (per second).
    t0_s : float
        Time origin of the amplitude and phase (s).

    Returns
    -------
    ndarray
    """
    tau = np.asarray(t_s, dtype=float) - t0_s
    return (
        amplitude
        * np.exp(-decay_rate_per_s * tau)
        * np.cos(2.0 * np.pi * frequency_Hz * tau + phase_rad)
        + offset
        + drift_per_s * tau
    )


def _check_trace(t_s, y):
    t = np.asarray(t_s, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if t.shape != y.shape:
        raise ValueError(f"time and position differ in length ({t.size} vs {y.size})")
    if t.size < 10:
        raise ValueError(f"a trace needs at least 10 samples, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("time and position must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("time must be strictly increasing")
    return t, y


def _uniform(t, y):
    """The trace on a uniform grid of the median step (linear interpolation if uneven)."""
    dt = float(np.median(np.diff(t)))
    if np.allclose(np.diff(t), dt, rtol=1e-6, atol=0):
        return t, y, dt
    n = int(np.floor((t[-1] - t[0]) / dt)) + 1
    tu = t[0] + dt * np.arange(n)
    return tu, np.interp(tu, t, y), dt


def _detrend(t, y):
    coef = np.polyfit(t - t[0], y, 1)
    return y - np.polyval(coef, t - t[0])


def spectral_density(t_s, y):
    """One-sided power spectral density of a detrended trace (Hann window).

    Parameters
    ----------
    t_s, y : array_like
        Times (s, uneven spacing is interpolated onto the median step) and positions.

    Returns
    -------
    freq_Hz : ndarray
    psd : ndarray
        Density in (unit of y)²/Hz, normalised so that ∫ psd df ≈ variance of the
        detrended trace.
    """
    t, y = _check_trace(t_s, y)
    tu, yu, dt = _uniform(t, y)
    x = _detrend(tu, yu)
    win = np.hanning(x.size)
    spec = np.fft.rfft(x * win)
    psd = 2.0 * dt * np.abs(spec) ** 2 / np.sum(win**2)
    psd[0] /= 2.0
    return np.fft.rfftfreq(x.size, dt), psd


def fft_peak_frequency(t_s, y, *, pad=8):
    """Frequency of the highest periodogram peak, refined by a parabola in log power.

    This is the "simple Fourier transform" estimate of the paper: cheap and robust, but
    biased by the window and by damping and limited to ~1/(pad T) resolution before the
    parabola, so it is used as the start of :func:`fit_damped_sinusoid`.

    Parameters
    ----------
    t_s, y : array_like
        The trace (s, any unit).
    pad : int
        Zero-padding factor (the transform length is the next power of two ≥ pad · n).

    Returns
    -------
    float, Hz.
    """
    t, y = _check_trace(t_s, y)
    tu, yu, dt = _uniform(t, y)
    x = _detrend(tu, yu) * np.hanning(tu.size)
    nfft = 1 << int(np.ceil(np.log2(max(pad, 1) * x.size)))
    power = np.abs(np.fft.rfft(x, nfft)) ** 2
    freq = np.fft.rfftfreq(nfft, dt)
    # below ~1.5 cycles per record the detrending residue dominates: not an oscillation
    duration = tu[-1] - tu[0]
    power[freq < 1.5 / duration] = 0.0
    k = int(np.argmax(power))
    if power[k] <= 0:
        raise ValueError("trace has no oscillation (flat after detrending)")
    if 0 < k < power.size - 1 and power[k - 1] > 0 and power[k + 1] > 0:
        lm, l0, lp = np.log(power[k - 1 : k + 2])
        den = lm - 2.0 * l0 + lp
        shift = 0.5 * (lm - lp) / den if den < 0 else 0.0
        return float(freq[k] + np.clip(shift, -0.5, 0.5) * (freq[1] - freq[0]))
    return float(freq[k])


# ----------------------------------------------------------------------------- fit


@dataclass(frozen=True)
class OscillationFit:
    """Result of :func:`fit_damped_sinusoid` (all errors are 1σ, scaled by the residual).

    Attributes
    ----------
    f0_Hz, f0_stderr_Hz : float
        Undamped frequency √(f_d² + (r/2π)²) and its error.
    fd_Hz, fd_stderr_Hz : float
        Damped (observed) frequency.
    decay_rate_per_s, decay_rate_stderr_per_s : float
        r = 1/τ.
    tau_s : float
        Decay time (inf when no damping is resolved).
    q_factor : float
        π f0 τ.
    damping_ratio : float
        r / (2π f0) = 1/(2Q).
    amplitude, phase_rad, offset, drift_per_s : float
        Remaining model parameters (amplitude at ``t0_s``; same unit as the trace).
    t0_s : float
        Time origin of the model (first sample of the fitted window).
    fft_peak_Hz : float
        The periodogram estimate that started the fit.
    residual_rms : float
        RMS of the fit residual (unit of the trace): an estimate of the noise.
    n_samples : int
    duration_s : float
    n_periods : float
        f_d × duration.
    drift_fitted : bool
    success : bool
        lmfit's convergence flag.
    explained_variance : float
        1 − var(residual)/var(trace): how much of the trace the model describes.
    warnings : tuple of str
        When the model does not describe the trace (it explains less than half of it, the
        oscillation grows instead of decaying, the sensor clipped): f0 may still be right
        (it is the periodogram's peak), but the decay and the errors are not.
    withheld : str or None
        Why the fit is no result (:func:`fiberlab.fitcheck.fit_problems`: it did not move
        from its start values, a parameter is at a bound, there is no covariance, it did not
        converge), the reasons joined by "; "; None for a fit that is one.  f0 and its error
        are kept for the record but must not be used.
    """

    f0_Hz: float
    f0_stderr_Hz: float
    fd_Hz: float
    fd_stderr_Hz: float
    decay_rate_per_s: float
    decay_rate_stderr_per_s: float
    tau_s: float
    q_factor: float
    damping_ratio: float
    amplitude: float
    phase_rad: float
    offset: float
    drift_per_s: float
    t0_s: float
    fft_peak_Hz: float
    residual_rms: float
    n_samples: int
    duration_s: float
    n_periods: float
    drift_fitted: bool
    success: bool
    explained_variance: float = float("nan")
    warnings: tuple = ()
    withheld: str | None = None

    def model(self, t_s):
        """The fitted curve at times ``t_s`` (s)."""
        return damped_sinusoid(
            t_s,
            frequency_Hz=self.fd_Hz,
            decay_rate_per_s=self.decay_rate_per_s,
            amplitude=self.amplitude,
            phase_rad=self.phase_rad,
            offset=self.offset,
            drift_per_s=self.drift_per_s,
            t0_s=self.t0_s,
        )

    def to_dict(self):
        """Plain-float dictionary (JSON-ready)."""
        return asdict(self)


def _design(tau, f, r, drift):
    """Columns of the model that is linear once f and r are fixed."""
    env = np.exp(-r * tau)
    ph = 2.0 * np.pi * f * tau
    cols = [env * np.cos(ph), env * np.sin(ph), np.ones_like(tau)]
    if drift:
        cols.append(tau)
    return np.stack(cols, axis=1)


def _projected(tau, y, f, r, drift):
    """Residual sum of squares and linear coefficients for fixed (f, r)."""
    X = _design(tau, f, r, drift)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ coef
    return float(res @ res), coef


def _start_values(tau, y, f_fft, drift):
    """Variable-projection scan: decay rate on a log grid, then a fine frequency scan.

    Fixing (f, r) makes the model linear, so each grid point costs one small least-squares
    solve and the scan cannot be trapped by a bad amplitude or phase start.
    """
    T = tau[-1]
    rates = np.concatenate([[0.0], np.geomspace(0.05 / T, 50.0 / T, 40)])
    best_r = min(rates, key=lambda r: _projected(tau, y, f_fft, r, drift)[0])
    # the FFT peak is good to a fraction of 1/T; scan ± 1/T in steps of 1/(50 T)
    freqs = f_fft + np.linspace(-1.0, 1.0, 101) / T
    freqs = freqs[freqs > 0]
    best_f = min(freqs, key=lambda f: _projected(tau, y, f, best_r, drift)[0])
    best_r = min(rates, key=lambda r: _projected(tau, y, best_f, r, drift)[0])
    _, coef = _projected(tau, y, best_f, best_r, drift)
    C, S = coef[0], coef[1]
    amp = float(np.hypot(C, S))
    # C cos + S sin = A cos(ph + φ) with A cos φ = C, A sin φ = −S
    phase = float(np.arctan2(-S, C))
    return best_f, best_r, amp, phase, float(coef[2]), float(coef[3]) if drift else 0.0


def _window(window_s) -> tuple:
    """A time window (t_lo, t_hi) in s: two finite, increasing numbers."""
    try:
        lo, hi = (float(v) for v in window_s)
    except (TypeError, ValueError):
        raise ValueError(f"window_s must be two times (t_lo, t_hi) in s, got {window_s!r}") \
            from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"window_s must be finite with t_lo < t_hi, got {window_s!r}")
    return lo, hi


def fit_damped_sinusoid(t_s, y, *, drift=True, window_s=None, min_periods=3.0):
    """Fit a damped sinusoid (with offset and optional linear drift) to a tip trace.

    Parameters
    ----------
    t_s : array_like
        Sample times (s), strictly increasing (even spacing is not required by the fit).
    y : array_like
        Tip position (any unit; amplitude, offset and residuals come back in it).
    drift : bool
        Fit a linear drift of the rest position (a slow creep of the clamp or camera).
    window_s : (float, float), optional
        Only fit samples with window_s[0] ≤ t ≤ window_s[1] (e.g. to skip the pluck).
    min_periods : float
        Refuse traces with fewer oscillation periods than this (the frequency is then not
        separable from the decay and the drift).

    Returns
    -------
    OscillationFit

    Raises
    ------
    ValueError
        Too few samples or periods, non-finite or non-increasing input, no oscillation.

    Examples
    --------
    A synthetic 400 Hz tip trace, 12 periods at 20 kHz, 2 % damping and 2 % noise:

    >>> from fiberlab import fit_damped_sinusoid
    >>> from fiberlab.synth.recordings import oscillation_trace
    >>> trace = oscillation_trace(f0_Hz=400.0, damping_ratio=0.02, sample_rate_Hz=20000.0)
    >>> fit = fit_damped_sinusoid(trace.time_s, trace.position_m)
    >>> f"{fit.f0_Hz:.1f} Hz", f"{fit.damping_ratio:.3f}", f"{fit.n_periods:.1f} periods"
    ('400.0 Hz', '0.020', '12.0 periods')
    """
    validate.positive("min_periods", min_periods)
    t, y = _check_trace(t_s, y)
    if window_s is not None:
        lo, hi = _window(window_s)
        keep = (t >= lo) & (t <= hi)
        t, y = _check_trace(t[keep], y[keep])
    f_fft = fft_peak_frequency(t, y)
    t0 = float(t[0])
    tau = t - t0
    T = float(tau[-1])
    if f_fft * T < min_periods:
        raise ValueError(
            f"trace holds {f_fft * T:.1f} periods, fewer than min_periods = {min_periods}"
        )
    f_s, r_s, a_s, ph_s, c_s, d_s = _start_values(tau, y, f_fft, drift)

    params = lmfit.Parameters()
    params.add("f", value=f_s)
    # the decay rate is left unbounded: r < 0 within errors just means "no damping
    # resolved", and bounds would distort the covariance used for the error of f0
    params.add("r", value=r_s)
    params.add("amp", value=a_s)
    params.add("phase", value=ph_s)
    params.add("offset", value=c_s)
    params.add("drift", value=d_s, vary=bool(drift))

    def residual(p):
        v = p.valuesdict()
        return (
            damped_sinusoid(
                tau,
                frequency_Hz=v["f"],
                decay_rate_per_s=v["r"],
                amplitude=v["amp"],
                phase_rad=v["phase"],
                offset=v["offset"],
                drift_per_s=v["drift"],
            )
            - y
        )

    # scale_covar: the errors are scaled by the residual (the noise is not known)
    out = lmfit.minimize(residual, params, method="leastsq", scale_covar=True)
    problems = fit_problems(out, names=_OSCILLATION_NAMES)
    p = out.params
    fd, r = p["f"].value, p["r"].value
    amp, phase = p["amp"].value, p["phase"].value
    if amp < 0:  # the same curve with a positive amplitude
        amp, phase = -amp, phase + np.pi
    phase = float((phase + np.pi) % (2.0 * np.pi) - np.pi)
    fd, r = abs(fd), float(r)
    f0 = float(np.hypot(fd, r / (2.0 * np.pi)))
    cov = out.covar
    if cov is not None:
        names = out.var_names
        i_f, i_r = names.index("f"), names.index("r")
        sub = cov[np.ix_([i_f, i_r], [i_f, i_r])]
        g = np.array([fd / f0, r / (4.0 * np.pi**2 * f0)])
        f0_err = float(np.sqrt(max(g @ sub @ g, 0.0)))
        fd_err, r_err = float(np.sqrt(sub[0, 0])), float(np.sqrt(sub[1, 1]))
    else:
        f0_err = fd_err = r_err = float("nan")
    tau_s = 1.0 / r if r > 0 else float("inf")
    res = residual(p)
    return OscillationFit(
        f0_Hz=f0,
        f0_stderr_Hz=f0_err,
        fd_Hz=float(fd),
        fd_stderr_Hz=fd_err,
        decay_rate_per_s=r,
        decay_rate_stderr_per_s=r_err,
        tau_s=float(tau_s),
        q_factor=float(np.pi * f0 * tau_s),
        damping_ratio=float(r / (2.0 * np.pi * f0)),
        amplitude=float(amp),
        phase_rad=phase,
        offset=float(p["offset"].value),
        drift_per_s=float(p["drift"].value),
        t0_s=t0,
        fft_peak_Hz=float(f_fft),
        residual_rms=float(np.sqrt(np.mean(res**2))),
        n_samples=int(t.size),
        duration_s=T,
        n_periods=float(fd * T),
        drift_fitted=bool(drift),
        success=bool(out.success),
        explained_variance=float(1.0 - np.var(res) / np.var(y)) if np.var(y) > 0 else np.nan,
        warnings=_trace_warnings(y, res, r, r_err),
        withheld="; ".join(problems) or None,
    )


#: how the damped-sinusoid parameters are named in a withheld fit's reason
_OSCILLATION_NAMES = {"f": "f_d", "r": "decay rate", "amp": "amplitude", "phase": "phase"}


def _trace_warnings(y, res, rate, rate_err):
    """Doubts about a damped-sinusoid fit (see :attr:`OscillationFit.warnings`)."""
    out = []
    ev = 1.0 - np.var(res) / np.var(y) if np.var(y) > 0 else np.nan
    if not ev >= 0.5:
        out.append(
            f"the damped sinusoid describes {100 * max(ev, 0.0):.0f} % of the trace's "
            "variance: it is not one decaying oscillation (several plucks, noise, a pause?)"
        )
    if rate < 0 and rate_err > 0 and -rate > 3 * rate_err:
        out.append(
            "the fitted oscillation grows instead of decaying: the trace is not a free decay"
        )
    lo, hi = float(np.min(y)), float(np.max(y))
    # clipped: flat tops, i.e. runs of ≥ 3 samples at the extreme (a quantised but free signal
    # touches its extremes one sample at a time)
    at = (y <= lo) | (y >= hi)
    run = at & (np.r_[False, at[:-1]] & np.r_[False, False, at[:-2]])
    flat = np.zeros(y.size, bool)
    for shift in range(3):
        flat |= np.r_[run[shift:], np.zeros(shift, bool)]
    clipped = float(np.mean(flat))
    if clipped > 0.01 and hi > lo:
        out.append(
            f"{100 * clipped:.1f} % of the samples sit in flat runs at the trace's extremes: the "
            "sensor clipped (saturated)"
        )
    return tuple(out)


def f0_cramer_rao_bound(
    t_s,
    *,
    frequency_Hz,
    decay_rate_per_s,
    amplitude,
    noise_sd,
    phase_rad=0.0,
    drift=True,
):
    """Cramér–Rao lower bound on the standard deviation of the undamped frequency f0.

    For white Gaussian noise of standard deviation σ the Fisher information of the model
    parameters θ = (f_d, r, A, φ, c[, d]) is JᵀJ/σ², J the model Jacobian at the samples;
    the bound on f0 = √(f_d² + (r/2π)²) is √(gᵀ (JᵀJ)⁻¹ g) σ with g = ∂f0/∂θ.

    Parameters
    ----------
    t_s : array_like
        Sample times (s); the origin is taken at the first sample as in the fit.
    frequency_Hz, decay_rate_per_s, amplitude, phase_rad : float
        True model parameters.
    noise_sd : float
        σ of the additive noise (unit of the amplitude).
    drift : bool
        Whether a drift parameter is estimated too (it costs a little information).

    Returns
    -------
    float, Hz.
    """
    t = np.asarray(t_s, dtype=float).ravel()
    tau = t - t[0]
    f, r, A, ph = frequency_Hz, decay_rate_per_s, amplitude, phase_rad
    env = np.exp(-r * tau)
    arg = 2.0 * np.pi * f * tau + ph
    c, s = np.cos(arg), np.sin(arg)
    cols = [
        -A * env * s * 2.0 * np.pi * tau,  # ∂/∂f
        -A * tau * env * c,  # ∂/∂r
        env * c,  # ∂/∂A
        -A * env * s,  # ∂/∂φ
        np.ones_like(tau),  # ∂/∂offset
    ]
    if drift:
        cols.append(tau)
    J = np.stack(cols, axis=1)
    cov = np.linalg.inv(J.T @ J)
    f0 = np.hypot(f, r / (2.0 * np.pi))
    g = np.zeros(J.shape[1])
    g[0], g[1] = f / f0, r / (4.0 * np.pi**2 * f0)
    return float(noise_sd * np.sqrt(g @ cov @ g))


# ----------------------------------------------------------------------------- κ


@dataclass(frozen=True)
class CantileverKappa:
    """κ of one cantilever recording (SI units).

    Attributes
    ----------
    name : str
        Recording name (file name in a sample).
    kappa_J_m, kappa_stderr_J_m : float
        Bending modulus and its 1σ error (frequency, density and length errors combined).
    f0_Hz, f0_stderr_Hz, q_factor : float
        From the oscillation fit.
    length_m, linear_density_kg_per_m : float
        Free length L and mass per unit length μ used.
    gravity_parameter : float
        γ = μ g L³/κ of the κ reported.
    sag_correction : float
        κ_plain/κ − 1: how much gravity sag raises the plain law's κ, from the heavy-cantilever
        model (at the plain γ below :data:`SAG_CORRECTION_THRESHOLD`; negative for a clamp
        pointing up; NaN where the model found no κ).
    sag_warning : bool
        |sag_correction| > SAG_WARN_FRACTION.
    linear_density_stderr_kg_per_m, length_stderr_m : float
        The 1σ errors of μ and L that are in ``kappa_stderr_J_m`` (0: none given);
        :func:`combine_recordings` keeps μ's, common to the recordings of a sample, out of
        the weights.
    withheld : str or None
        Why this recording gives no κ (None: it does): the oscillation fit's
        :attr:`OscillationFit.withheld`, or ``"gravity sag: …"`` with the reason the
        heavy-cantilever model cannot be trusted (:attr:`sag_refused`).
    kappa_plain_J_m : float
        3.19344 μ L⁴ f0², the weightless law.
    sag_corrected : bool
        ``kappa_J_m`` is the heavy-cantilever model's (|sag_correction| above the threshold).
    kappa_f0_factor, kappa_length_factor : float
        d ln κ / d ln f0 and d ln κ / d ln L of the κ reported (2 and 4 for the plain law;
        d ln κ / d ln μ is 1 for both): how the f0 and L errors entered ``kappa_stderr_J_m``.
    sag_model_rel_error : float
        The model's numerical error of κ (relative; in ``kappa_stderr_J_m``).
    sag_clamp_sensitivity : float
        |Δκ/κ| for a clamp set 1° off ``clamp_angle_rad`` (NaN when not corrected); not in
        ``kappa_stderr_J_m``.
    clamp_angle_rad : float
        The clamp angle above the horizontal the model used.
    sag_refused : str or None
        Why the model gives no trustworthy κ (then ``withheld`` says so too).
    """

    name: str
    kappa_J_m: float
    kappa_stderr_J_m: float
    f0_Hz: float
    f0_stderr_Hz: float
    q_factor: float
    length_m: float
    linear_density_kg_per_m: float
    gravity_parameter: float
    sag_correction: float
    sag_warning: bool
    linear_density_stderr_kg_per_m: float = 0.0
    length_stderr_m: float = 0.0
    withheld: str | None = None
    kappa_plain_J_m: float = float("nan")
    sag_corrected: bool = False
    kappa_f0_factor: float = 2.0
    kappa_length_factor: float = 4.0
    sag_model_rel_error: float = 0.0
    sag_clamp_sensitivity: float = float("nan")
    clamp_angle_rad: float = 0.0
    sag_refused: str | None = None

    def to_dict(self):
        """Plain dictionary (JSON-ready)."""
        return asdict(self)


def kappa_from_oscillation(
    fit,
    *,
    linear_density_kg_per_m,
    length_m,
    linear_density_stderr_kg_per_m=0.0,
    length_stderr_m=0.0,
    name="",
    g_m_s2=STANDARD_GRAVITY_M_S2,
    clamp_angle_rad=0.0,
):
    """κ from an oscillation fit, with errors and gravity sag corrected where it matters.

    The plain law κ = 3.19344 μ L⁴ f0² is the weightless beam's.  The heavy-cantilever model
    (:mod:`fiberlab.heavy_cantilever`) gives how much sag moves it at the plain γ; where
    that is more than :data:`SAG_CORRECTION_THRESHOLD`, κ is the model's (f0 inverted with
    the sagged elastica and its in-plane oscillation) and the f0, μ and L errors propagate
    through it; below, the plain law is kept.

    Parameters
    ----------
    fit : OscillationFit
    linear_density_kg_per_m : float
        Mass per unit length μ (kg/m). Not the total mass: with the total mass M use
        μ = M/L.
    length_m : float
        Free (clamped-to-tip) length L (m).
    linear_density_stderr_kg_per_m, length_stderr_m : float
        1σ errors of μ and L, propagated as (δκ/κ)² = (a_f δf0/f0)² + (δμ/μ)² + (a_L δL/L)²
        with a_f = 2, a_L = 4 for the plain law (the model's factors where corrected:
        :attr:`CantileverKappa.kappa_f0_factor`, ``kappa_length_factor``), plus the model's
        numerical error.
    name : str
        Label carried into the result.
    g_m_s2 : float
        Gravitational acceleration (0: a weightless cantilever, the plain law).
    clamp_angle_rad : float
        Angle of the clamped end above the horizontal: 0 horizontal (the oscillation is
        the vertical one, in the plane of the sag), π/2 pointing up, −π/2 hanging down.

    Returns
    -------
    CantileverKappa
        A ``UserWarning`` is issued when the sag correction exceeds 0.5 % of κ.  A withheld
        fit (:attr:`OscillationFit.withheld`) gives a result with the same ``withheld``
        reason, which :func:`combine_recordings` leaves out; so does a recording the
        heavy-cantilever model refuses (``withheld = "gravity sag: …"``, the plain κ kept
        for the record).

    Examples
    --------
    A 5 mm free length of a fiber of 5 ± 0.1 mg/m oscillating at 400 Hz:

    >>> from fiberlab import fit_damped_sinusoid, kappa_from_oscillation
    >>> from fiberlab.synth.recordings import oscillation_trace
    >>> trace = oscillation_trace(f0_Hz=400.0, damping_ratio=0.02, sample_rate_Hz=20000.0)
    >>> fit = fit_damped_sinusoid(trace.time_s, trace.position_m)
    >>> r = kappa_from_oscillation(fit, linear_density_kg_per_m=5e-6, length_m=0.005,
    ...                            linear_density_stderr_kg_per_m=0.1e-6)
    >>> f"κ = {r.kappa_J_m:.3g} ± {r.kappa_stderr_J_m:.2g} J·m"
    'κ = 1.6e-09 ± 3.2e-11 J·m'
    >>> f"γ = {r.gravity_parameter:.4f}", r.sag_corrected, r.sag_warning
    ('γ = 0.0038', False, False)

    A 60 mm steel-wool cantilever (22 mg/m) at 11.9632 Hz has γ = 0.36: sag raised the plain
    κ by 0.24 %, which is corrected:

    >>> import dataclasses
    >>> slow = dataclasses.replace(fit, f0_Hz=11.963169, f0_stderr_Hz=1e-4)
    >>> r = kappa_from_oscillation(slow, linear_density_kg_per_m=2.2e-5, length_m=0.06)
    >>> f"κ = {r.kappa_J_m:.5g} J·m (plain {r.kappa_plain_J_m:.5g})", r.sag_corrected
    ('κ = 1.3e-07 J·m (plain 1.3031e-07)', True)
    """
    validate.instance("fit", fit, OscillationFit, "fit_damped_sinusoid")
    mu = validate.positive("linear_density_kg_per_m", linear_density_kg_per_m)
    L = validate.positive("length_m", length_m)
    s_mu = validate.non_negative("linear_density_stderr_kg_per_m", linear_density_stderr_kg_per_m)
    s_L = validate.non_negative("length_stderr_m", length_stderr_m)
    g = validate.non_negative("g_m_s2", g_m_s2)
    angle = validate.finite("clamp_angle_rad", clamp_angle_rad)
    if abs(angle) > np.pi / 2 + 1e-12:
        raise ValueError(f"clamp_angle_rad must lie within ±π/2 (±90° from the horizontal), "
                         f"got {clamp_angle_rad!r}")  # fmt: skip
    kappa_plain = float(kappa_from_frequency(fit.f0_Hz, linear_density=mu, length=L))
    sag = _sag(fit, mu, L, g, angle, kappa_plain)
    kappa = sag.kappa_J_m if sag.corrected else kappa_plain
    rel = np.sqrt(
        (sag.f0_factor * fit.f0_stderr_Hz / fit.f0_Hz) ** 2
        + (s_mu / mu) ** 2
        + (sag.length_factor * s_L / L) ** 2
        + sag.model_rel_error**2
    )
    gam = float(gravity_parameter(kappa=kappa, linear_density=mu, length=L, g=g)) if g > 0 else 0.0
    warn = bool(abs(sag.correction) > SAG_WARN_FRACTION)
    if warn and sag.corrected:
        from .estimate import format_pm

        warnings.warn(
            f"{name or 'oscillation'}: gravity parameter γ = {gam:.3g} (clamp at "
            f"{np.degrees(angle):.0f}° to the horizontal): sag raised the plain κ by "
            f"{100 * sag.correction:.3g} %; corrected with the heavy-cantilever model to "
            f"κ = {format_pm(kappa, kappa * rel)} J·m (plain {kappa_plain:.4g})",
            UserWarning,
            stacklevel=2,
        )
    withheld = fit.withheld or (f"gravity sag: {sag.refused}" if sag.refused else None)
    return CantileverKappa(
        name=str(name),
        kappa_J_m=kappa,
        kappa_stderr_J_m=float(kappa * rel),
        f0_Hz=fit.f0_Hz,
        f0_stderr_Hz=fit.f0_stderr_Hz,
        q_factor=fit.q_factor,
        length_m=L,
        linear_density_kg_per_m=mu,
        gravity_parameter=gam,
        sag_correction=float(sag.correction),
        sag_warning=warn,
        linear_density_stderr_kg_per_m=s_mu,
        length_stderr_m=s_L,
        withheld=withheld,
        kappa_plain_J_m=kappa_plain,
        sag_corrected=sag.corrected,
        kappa_f0_factor=float(sag.f0_factor),
        kappa_length_factor=float(sag.length_factor),
        sag_model_rel_error=float(sag.model_rel_error),
        sag_clamp_sensitivity=float(sag.clamp_sensitivity),
        clamp_angle_rad=float(angle),
        sag_refused=sag.refused,
    )


@dataclass(frozen=True)
class _Sag:
    """What gravity sag does to one recording's κ (see :func:`_sag`)."""

    correction: float = 0.0
    corrected: bool = False
    kappa_J_m: float = float("nan")
    f0_factor: float = 2.0
    length_factor: float = 4.0
    model_rel_error: float = 0.0
    clamp_sensitivity: float = float("nan")
    refused: str | None = None


def _sag(fit, mu, L, g, angle, kappa_plain) -> _Sag:
    """The heavy-cantilever correction of one recording: none for a weightless cantilever or
    a withheld fit; the model's estimate at the plain γ below the threshold; else the
    inversion (or the model's reason for refusing it)."""
    if g == 0.0 or fit.withheld is not None:
        return _Sag()
    gamma_plain = mu * g * L**3 / kappa_plain
    series = (1.0 + SAG_COEFFICIENT * gamma_plain**2) ** 2 - 1.0
    if angle == 0.0 and series <= SAG_SERIES_FRACTION * SAG_CORRECTION_THRESHOLD:
        # the model's own small-γ series (off by < 1e-8 there): one solve saved per recording,
        # which calibration runs over thousands of recordings feel
        return _Sag(correction=float(series))
    try:
        # κ_plain/κ − 1 = (Ω(γ)/β₁²)² − 1, at γ_plain to first order in the correction
        estimate = heavy_cantilever.frequency_factor(gamma_plain, clamp_angle_rad=angle).ratio - 1
    except heavy_cantilever.ModelRefused:
        estimate = float("inf")  # unstable at γ_plain (a clamp pointing up): invert
    if abs(estimate) <= SAG_CORRECTION_THRESHOLD:
        return _Sag(correction=float(estimate))
    inv = heavy_cantilever.invert_frequency(
        fit.f0_Hz, linear_density_kg_per_m=mu, length_m=L, g_m_s2=g, clamp_angle_rad=angle
    )
    if inv.refused is not None:
        found = inv.kappa_J_m != inv.kappa_plain_J_m
        return _Sag(correction=inv.correction if found else float("nan"), refused=inv.refused)
    return _Sag(
        correction=inv.correction,
        corrected=True,
        kappa_J_m=inv.kappa_J_m,
        f0_factor=inv.d_ln_kappa_d_ln_f0,
        length_factor=inv.d_ln_kappa_d_ln_length,
        model_rel_error=inv.model_rel_error,
        clamp_sensitivity=inv.clamp_sensitivity,
    )


def oscillation_table(results: Sequence[CantileverKappa]) -> pd.DataFrame:
    """One row per recording (columns are the :class:`CantileverKappa` fields)."""
    return pd.DataFrame([r.to_dict() for r in results])


# ----------------------------------------------------------------------------- per sample

#: κ depends on the free length (the recordings need the clamp offset δ) when a rigid clamp
#: (δ = 0) is rejected at this level: the two-sided p-value of the fitted offset.
FREE_LENGTH_LEVEL = 0.05
#: free lengths closer than this (relative) are one length
_SAME_LENGTH_RTOL = 1e-6


def _recordings(name, results) -> list:
    """``results`` as a list of CantileverKappa (a ValueError naming what is wrong)."""
    if isinstance(results, str | bytes) or not hasattr(results, "__iter__"):
        raise ValueError(f"{name} must be a sequence of CantileverKappa (kappa_from_oscillation), "
                         f"got {type(results).__name__}")  # fmt: skip
    rows = list(results)
    if not rows:
        raise ValueError(f"{name} is empty: no recordings")
    for i, r in enumerate(rows):
        validate.instance(f"{name}[{i}]", r, CantileverKappa, "kappa_from_oscillation")
    return rows


def _distinct_lengths(rows) -> list:
    """The distinct free lengths of ``rows`` (ascending; within _SAME_LENGTH_RTOL are one)."""
    out = []
    for L in sorted(r.length_m for r in rows):
        if not out or L - out[-1] > _SAME_LENGTH_RTOL * L:
            out.append(L)
    return out


def _independent_stderr(r) -> float:
    """κ's error of one recording without μ's part (f0 and L are the recording's own; μ is
    the sample's, common to its recordings, and added once to the combination)."""
    # the factors are 2 and 4 for the plain law, the heavy-cantilever model's where it set κ
    rel = np.hypot(r.kappa_f0_factor * r.f0_stderr_Hz / r.f0_Hz,
                   r.kappa_length_factor * r.length_stderr_m / r.length_m)  # fmt: skip
    return r.kappa_J_m * float(rel)


def _density_rel_error(rows) -> float:
    """Relative error of μ, common to the recordings (the largest one given)."""
    return max(r.linear_density_stderr_kg_per_m / r.linear_density_kg_per_m for r in rows)


def _combine(rows) -> ReplicateSummary:
    return combine_replicates([r.kappa_J_m for r in rows], [_independent_stderr(r) for r in rows],
                              [r.name for r in rows])  # fmt: skip


@dataclass(frozen=True)
class FreeLengthTest:
    """Whether κ depends on the free length L: the clamped law with a clamp offset δ.

    A clamp that is not rigid lets the beam pivot a little behind its edge, so it rings as a
    longer one: f0 = (β₁²/2π) √(κ/μ)/(L + δ)², and κ = 3.19344 μ L⁴ f0² computed with the
    measured L is κ (L/(L + δ))⁴, lower at the shorter lengths.  In
    y = f0^(−1/2) (3.19344 μ)^(−1/4) = κ^(−1/4) (L + δ) the law is a straight line in L,
    through the origin for a rigid clamp, so the test is the weighted least-squares line
    y = b L + c through the recordings (weights from the f0 and L errors): δ = c/b,
    κ = b⁻⁴, and the trend is significant when the intercept c differs from 0.

    Attributes
    ----------
    lengths_m : tuple of float
        The distinct free lengths, ascending.
    kappa_by_length_J_m, kappa_by_length_stderr_J_m : tuple of float
        κ of the recordings at each length without an offset (combined by
        :func:`fiberlab.replicates.combine_replicates`; errors include μ's).
    offset_m, offset_stderr_m : float
        Clamp offset δ (the effective length is L + δ) and its 1σ error.
    kappa_J_m, kappa_stderr_J_m : float
        κ of the law with the offset (its error includes μ's).
    p_value : float
        Two-sided probability of an intercept at least this far from 0 with a rigid clamp:
        c/σ_c against the normal distribution; when the recordings scatter about the line
        beyond their errors (χ² above its 95th percentile), as
        :func:`~fiberlab.replicates.combine_replicates` treats replicates: a between-recording
        scatter τ² added to each error (method of moments), the errors scaled by the
        weighted scatter about the line (Knapp–Hartung) and c/σ_c against Student's t with
        n − 2 degrees of freedom (the stated errors of δ and κ are then t_{n−2}(0.8413)
        times these, as combine_replicates' are, so that ±1σ covers 68 %).
    significant : bool
        ``p_value < level``: κ depends on L.
    chi2_reduced : float
        Of the line (NaN with two recordings, which it goes through).
    scattered : bool
        The recordings scatter about the line beyond their errors (χ² above its 95th
        percentile): the errors are scaled, and the law with an offset does not describe
        them (a tip mass, lengths misread beyond their errors; docs/mechanics.md).
    n : int
        Recordings in the fit.
    level : float
    """

    lengths_m: tuple
    kappa_by_length_J_m: tuple
    kappa_by_length_stderr_J_m: tuple
    offset_m: float
    offset_stderr_m: float
    kappa_J_m: float
    kappa_stderr_J_m: float
    p_value: float
    significant: bool
    chi2_reduced: float
    scattered: bool
    n: int
    level: float = FREE_LENGTH_LEVEL

    def describe(self) -> str:
        """One line: the κ at each length and whether they agree (values by the report's
        rounding rule)."""
        from .estimate import format_pm

        per = ", ".join(f"{format_pm(k, e)} J·m at {format_pm(L * 1e3)} mm" for L, k, e in
                        zip(self.lengths_m, self.kappa_by_length_J_m,
                            self.kappa_by_length_stderr_J_m, strict=True))  # fmt: skip
        delta = f"{format_pm(self.offset_m * 1e3, self.offset_stderr_m * 1e3)} mm"
        scatter = (f"; the recordings scatter beyond their errors (χ²_red = "
                   f"{self.chi2_reduced:.3g}), which the errors include" if self.scattered
                   else "")  # fmt: skip
        if not self.significant:
            return (f"the free lengths agree: κ = {per}; the clamp offset δ = {delta} is "
                    f"consistent with 0 (p = {self.p_value:.2g}){scatter}")  # fmt: skip
        kappa = format_pm(self.kappa_J_m, self.kappa_stderr_J_m)
        text = (f"κ depends on the free length: {per} (p = {self.p_value:.2g} for a rigid "
                f"clamp): the clamp is not rigid (or the fiber carries a tip mass, see "
                f"docs/mechanics.md); f0 = (β₁²/2π) √(κ/μ)/(L + δ)² gives the clamp offset "
                f"δ = {delta} and κ = {kappa} J·m")  # fmt: skip
        if self.scattered:
            text += (f"; but the law with an offset does not describe them either (χ²_red = "
                     f"{self.chi2_reduced:.3g}): a tip mass, which it fits only when light, "
                     f"or free lengths misread beyond their errors")  # fmt: skip
        return text

    def to_dict(self):
        """Plain dictionary (JSON-ready)."""
        return asdict(self)


def free_length_test(results, *, level=FREE_LENGTH_LEVEL) -> FreeLengthTest:
    """Test κ(L) for the trend of a clamp that is not rigid, and fit its offset δ.

    See :class:`FreeLengthTest` for the model and the test.  The length errors enter as
    effective errors of y (b σ_L); μ's error, common to the recordings, is added to κ's.

    Parameters
    ----------
    results : sequence of CantileverKappa
        Recordings of one fiber (or of fibers of one μ and κ) at two or more free lengths;
        withheld ones are left out.  Each needs a finite, positive f0 error.
    level : float
        Significance level of the trend (0 < level < 1).

    Returns
    -------
    FreeLengthTest

    Raises
    ------
    ValueError
        Fewer than two distinct free lengths among the results that are not withheld, an
        f0 error that is not finite and positive, a level outside (0, 1).

    Examples
    --------
    A ruler whose clamp adds 8 mm, recorded at 120, 160 and 200 mm (0.1 % f0 errors):

    >>> import dataclasses
    >>> from fiberlab.oscillation import (fit_damped_sinusoid, free_length_test,
    ...                                   kappa_from_oscillation)
    >>> from fiberlab.synth.recordings import oscillation_trace
    >>> from fiberlab.theory import frequency_from_kappa
    >>> trace = oscillation_trace()
    >>> fit = fit_damped_sinusoid(trace.time_s, trace.position_m)
    >>> recs = []
    >>> for L in (0.12, 0.16, 0.20):
    ...     f0 = float(frequency_from_kappa(0.18, linear_density=0.157, length=L + 0.008))
    ...     one = dataclasses.replace(fit, f0_Hz=f0, f0_stderr_Hz=1e-3 * f0)
    ...     recs.append(kappa_from_oscillation(one, linear_density_kg_per_m=0.157, length_m=L))
    >>> test = free_length_test(recs)
    >>> test.significant, f"δ = {test.offset_m * 1e3:.1f} mm", f"κ = {test.kappa_J_m:.3f} J·m"
    (True, 'δ = 8.0 mm', 'κ = 0.180 J·m')
    """
    rows = [r for r in _recordings("results", results) if r.withheld is None]
    level = validate.positive("level", level)
    if level >= 1:
        raise ValueError(f"level must be below 1, got {level!r}")
    lengths = _distinct_lengths(rows)
    if len(lengths) < 2:
        raise ValueError(
            f"free_length_test needs recordings at two or more free lengths, got "
            f"{len(lengths)} ({', '.join(f'{L * 1e3:g} mm' for L in lengths) or 'none'})"
        )
    f = np.array([r.f0_Hz for r in rows])
    rel_f = np.array([r.f0_stderr_Hz for r in rows]) / f
    if not np.all(np.isfinite(rel_f) & (rel_f > 0)):
        raise ValueError("every recording needs a finite, positive f0 error (f0_stderr_Hz)")
    L = np.array([r.length_m for r in rows])
    sL = np.array([r.length_stderr_m for r in rows])
    # y = κ^(−1/4) L of each recording: (3.19344 μ)^(−1/4) f0^(−1/2) for the plain law, and
    # with its sag corrected where the heavy-cantilever model set κ (the sag is no offset)
    kappa = np.array([r.kappa_J_m for r in rows])
    y = kappa**-0.25 * L
    f_factor = np.array([r.kappa_f0_factor for r in rows])  # d ln κ / d ln f0: 2 when plain
    X = np.column_stack([L, np.ones_like(L)])
    # A length error moves y as b σ_L, b = κ^(−1/4) ≈ y/L (within δ/L).  The slope that
    # weighs them is that ratio, not the fitted line's: recordings at nearly one length
    # determine the line's slope poorly, and a fitted slope that came out low shrank the
    # length errors in the weights.  A rigid clamp at 20.0/20.2/20.4 ± 0.2 mm (f0 ± 0.1 %)
    # was taken for an offset in 33 of 400 samples with the fitted slope, 17 with y/L (the
    # level is 5 %; tests/test_free_length.py); at 120/160/200 mm in 5.0 and 5.2 %.
    slope = float(np.median(y / L))
    var = (0.25 * f_factor * y * rel_f) ** 2 + (slope * sL) ** 2
    coef, cov, chi2 = _weighted_line(X, y, var)
    dof = y.size - 2
    scattered = dof > 0 and chi2 > stats.chi2.ppf(0.95, dof)
    cov_test = cov
    if scattered:
        coef, cov_test, cov = _random_effects_line(X, y, var, chi2)
    b, c = float(coef[0]), float(coef[1])
    z = c / float(np.sqrt(cov_test[1, 1]))
    p = float(2.0 * (stats.t.sf(abs(z), dof) if scattered else stats.norm.sf(abs(z))))
    grad = np.array([-c / b**2, 1.0 / b])  # δ = c/b
    rel_mu = _density_rel_error(rows)
    kappa = b**-4
    per = [_combine([r for r in rows if abs(r.length_m - Lk) <= _SAME_LENGTH_RTOL * Lk])
           for Lk in lengths]  # fmt: skip
    return FreeLengthTest(
        lengths_m=tuple(map(float, lengths)),
        kappa_by_length_J_m=tuple(s.value for s in per),
        kappa_by_length_stderr_J_m=tuple(float(np.hypot(s.stderr, s.value * rel_mu)) for s in per),
        offset_m=c / b,
        offset_stderr_m=float(np.sqrt(max(grad @ cov @ grad, 0.0))),
        kappa_J_m=float(kappa),
        kappa_stderr_J_m=float(kappa * np.hypot(4.0 * np.sqrt(cov[0, 0]) / b, rel_mu)),
        p_value=p,
        significant=bool(p < level),
        chi2_reduced=chi2 / dof if dof > 0 else float("nan"),
        scattered=bool(scattered),
        n=int(y.size),
        level=float(level),
    )


def _weighted_line(X, y, var):
    """(coefficients, covariance, χ²) of the weighted least-squares fit y = X β."""
    w = 1.0 / var
    cov = np.linalg.inv(X.T @ (w[:, None] * X))
    coef = cov @ X.T @ (w * y)
    return coef, cov, float(np.sum(w * (y - X @ coef) ** 2))


def _random_effects_line(X, y, var, chi2):
    """The line of recordings that scatter beyond their errors, as
    :func:`fiberlab.replicates.combine_replicates` treats replicates: a between-recording
    variance τ² (method of moments) added to each error, and the covariance scaled by the
    weighted scatter about the line over n − 2 (Knapp–Hartung) when that exceeds 1, so that
    the intercept is tested against Student's t with n − 2 degrees of freedom.

    Returns the coefficients, the covariance of the test and that of the stated errors."""
    n, k = X.shape
    w = 1.0 / var
    A = np.linalg.inv(X.T @ (w[:, None] * X))
    # tr(W) − tr((XᵀWX)⁻¹ XᵀW²X): the expected χ² per unit τ²
    denom = float(np.sum(w) - np.trace(A @ (X.T @ ((w**2)[:, None] * X))))
    tau2 = max(0.0, (chi2 - (n - k)) / denom) if denom > 0 else 0.0
    coef, cov, chi2_re = _weighted_line(X, y, var + tau2)
    cov_test = cov * max(1.0, chi2_re / (n - k))
    # the stated errors, as combine_replicates', are t_{n−2}(0.8413) times the Knapp–Hartung
    # ones where those are the larger, so that ±1σ covers 68 % with few recordings
    t1 = float(stats.t.ppf(0.8413, n - k))
    return coef, cov_test, cov * max(1.0, t1**2 * chi2_re / (n - k))


@dataclass(frozen=True)
class OscillationKappa:
    """The sample's κ from its oscillation recordings, and how it was made.

    Attributes
    ----------
    kappa_J_m, kappa_stderr_J_m : float
        The sample's κ and its 1σ error (μ's error included once, not per recording).
    kappa_sd_J_m : float
        Standard deviation of the recordings' κ (NaN for one).
    n : int
        Recordings used (withheld ones are not).
    method : str
        ``"clamp offset"`` (κ from the law with the offset δ: :attr:`free_length`), else how
        the recordings were combined (:attr:`fiberlab.replicates.ReplicateSummary.method`:
        ``"one replicate"``, ``"weighted mean"``, ``"random-effects mean"``, ``"mean"``).
    replicates : ReplicateSummary
        The recordings combined as replicates of one κ (their errors without μ's).
    free_length : FreeLengthTest or None
        The test of κ(L), with recordings at two or more free lengths.
    withheld : tuple of (str, str)
        Recordings left out, with the reason their fit is no result.
    notes, warnings : tuple of str
        One line each: how κ was combined and that the lengths agree (notes); a trend with L
        and its offset, a recording that disagrees with the others, a withheld recording
        (warnings).
    """

    kappa_J_m: float
    kappa_stderr_J_m: float
    kappa_sd_J_m: float
    n: int
    method: str
    replicates: ReplicateSummary
    free_length: FreeLengthTest | None = None
    withheld: tuple = ()
    notes: tuple = ()
    warnings: tuple = ()

    @property
    def offset_m(self) -> float:
        """The clamp offset δ in the κ used (0 unless ``method == "clamp offset"``)."""
        return self.free_length.offset_m if self.method == "clamp offset" else 0.0

    def kappa_estimate(self) -> KappaEstimate:
        """The sample κ as a :class:`~fiberlab.kappa.KappaEstimate` (for ``choose_kappa``)."""
        return KappaEstimate(
            "oscillation", self.kappa_J_m, self.kappa_stderr_J_m, self.kappa_sd_J_m, self.n
        )

    def to_dict(self):
        """Plain dictionary (JSON-ready)."""
        return asdict(self)


def combine_recordings(results, *, level=FREE_LENGTH_LEVEL) -> OscillationKappa:
    """The sample's κ from its recordings.

    1. A recording whose fit is withheld (:attr:`CantileverKappa.withheld`) is left out and
       named.
    2. With recordings at two or more free lengths, :func:`free_length_test`: where κ
       depends on L (p < ``level``), κ is the clamped law's with the fitted offset δ, and a
       warning gives κ at each length, δ and the κ used; else a note says the lengths agree.
    3. Otherwise the recordings are replicates of one κ:
       :func:`fiberlab.replicates.combine_replicates` of their κ with their own (f0, L)
       errors, the between-recording scatter in the error and a recording that disagrees
       named; μ's error, common to them, is added once.

    Parameters
    ----------
    results : sequence of CantileverKappa
    level : float
        Significance level of the free-length trend.

    Returns
    -------
    OscillationKappa

    Raises
    ------
    ValueError
        Not a non-empty sequence of CantileverKappa.
    StageError
        Every recording's fit withheld (the reasons named).

    Examples
    --------
    Three recordings at 50 mm, one of them off by far more than its error:

    >>> import dataclasses
    >>> from fiberlab.oscillation import (combine_recordings, fit_damped_sinusoid,
    ...                                   kappa_from_oscillation)
    >>> from fiberlab.synth.recordings import oscillation_trace
    >>> trace = oscillation_trace()
    >>> fit = fit_damped_sinusoid(trace.time_s, trace.position_m)
    >>> recs = [kappa_from_oscillation(dataclasses.replace(fit, f0_Hz=f, f0_stderr_Hz=0.01),
    ...                                linear_density_kg_per_m=2.2e-5, length_m=0.05, name=n)
    ...         for n, f in (("a.csv", 17.2), ("b.csv", 17.21), ("c.csv", 17.6))]
    >>> k = combine_recordings(recs)
    >>> k.method, f"κ = {k.kappa_J_m:.3g} J·m", k.warnings[0][:38]
    ('random-effects mean', 'κ = 1.32e-07 J·m', 'c.csv disagrees with the others by 29σ')
    """
    rows = _recordings("results", results)
    withheld = tuple((r.name, r.withheld) for r in rows if r.withheld is not None)
    kept = [r for r in rows if r.withheld is None]
    warns = [f"{name}: the oscillation fit is withheld ({why}); left out of κ"
             for name, why in withheld]  # fmt: skip
    if not kept:
        raise StageError("no oscillation fit is a result: "
                         + "; ".join(f"{name}: {why}" for name, why in withheld))  # fmt: skip
    rep = _combine(kept)
    rel_mu = _density_rel_error(kept)
    kappa, err, method = rep.value, float(np.hypot(rep.stderr, rep.value * rel_mu)), rep.method
    notes = []
    test = free_length_test(kept, level=level) if len(_distinct_lengths(kept)) > 1 else None
    if test is not None and test.significant and min(r.length_m for r in kept) + test.offset_m > 0:
        kappa, err, method = test.kappa_J_m, test.kappa_stderr_J_m, "clamp offset"
        warns.append(test.describe())
    elif test is not None and test.significant:
        warns.append(test.describe() + "; an offset that long is no clamp's: κ from the "
                     "recordings combined as they are")  # fmt: skip
    elif test is not None:
        notes.append(test.describe())
    if method != "clamp offset":
        from .estimate import format_pm

        if rep.n > 1:
            notes.append(rep.describe("κ", "J·m"))
        warns += [f"{lab} disagrees with the others by {z:.2g}σ (κ = "
                  f"{format_pm(rep.value, rep.stderr)} J·m combined)"
                  for lab, z in rep.disagreeing]  # fmt: skip
    k = np.array([r.kappa_J_m for r in kept])
    return OscillationKappa(
        kappa_J_m=float(kappa),
        kappa_stderr_J_m=float(err),
        kappa_sd_J_m=float(k.std(ddof=1)) if k.size > 1 else float("nan"),
        n=int(k.size),
        method=method,
        replicates=rep,
        free_length=test,
        withheld=withheld,
        notes=tuple(notes),
        warnings=tuple(warns),
    )


# ----------------------------------------------------------------------------- plot


def plot_oscillation(
    t_s, y, fit, *, y_label="tip position (mm)", y_scale=1e3, title=None, ax=None, spectrum_ax=None
):
    """Tip trace with the fitted damped sinusoid, and its spectral density beside it (Fig. 6).

    Parameters
    ----------
    t_s, y : array_like
        The trace that was fitted (s, and position in m unless ``y_scale`` says otherwise).
    fit : OscillationFit
    y_label : str
    y_scale : float
        Factor applied to positions for display (1e3: m → mm).
    title : str, optional
    ax, spectrum_ax : matplotlib.axes.Axes, optional
        Draw the trace (and the spectral density) on these, e.g. a notebook's subplots; with
        ``ax`` alone only the trace is drawn.  Default: a new figure with both panels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    from .estimate import format_pm

    t = np.asarray(t_s, float)
    y = np.asarray(y, float)
    if ax is None:
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        # the spectrum gets its own panel: as an inset it covered the trace it describes
        ax, spectrum_ax = fig.subplots(1, 2, width_ratios=[3, 1])
    fig = ax.figure
    ax.plot(t, y * y_scale, ".", ms=2, color="0.4", label="tip")
    tt = np.linspace(t[0], t[-1], max(2000, 20 * int(fit.n_periods + 1)))
    ax.plot(tt, fit.model(tt) * y_scale, "-", lw=1, color="C3", label="damped-sinusoid fit")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(y_label)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(
        title or f"f0 = {format_pm(fit.f0_Hz, fit.f0_stderr_Hz)} Hz, Q = {fit.q_factor:.3g}",
        fontsize=9,
    )
    if spectrum_ax is None:
        return fig
    ins = spectrum_ax
    f, psd = spectral_density(t, y)
    sel = f > 0
    ins.semilogy(f[sel], psd[sel], lw=0.8, color="C0")
    ins.axvline(fit.f0_Hz, color="C3", lw=0.8, ls="--")
    ins.set_xlim(0, min(f[-1], 4.0 * fit.f0_Hz))
    ins.set_xlabel("f (Hz)", fontsize=8)
    ins.set_ylabel("spectral density", fontsize=8)
    ins.tick_params(labelsize=7)
    return fig
