"""Roughness spectra: averaging over fibers and the α fit pieces (the power-law-disorder
model itself is :mod:`fiberlab.pld`, re-exported here).

The α of a sample is fitted by :func:`fiberlab.shapes.fit_spectrum`: it picks the rows of the
modes table, averages them (:func:`average_spectrum`), chooses the power-law range (the one
automatic-range rule, :func:`fiberlab.shapes.auto_range`: noise floor and end leakage) and
fits over it with :func:`fit_alpha`, the least-squares power law over a *given* range with
a bootstrap over fibers and the verdict of :class:`AlphaCriteria`.

Data between stages are DataFrames, trackpy-style:

* a *modes table* has one row per (fiber, mode): columns ``fiber``, ``k``, ``q_per_m``,
  ``amplitude_m`` (more columns are carried along and ignored here);
* a *spectrum* has one row per q bin: ``q_per_m``, ``z_m2`` (= ⟨a_k²⟩), ``z_stderr_m2``,
  ``n_fibers``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import lmfit
import numpy as np
import pandas as pd

from . import validate
from .modes import clamped_roots
from .pld import pld_spectrum, random_pld_amplitudes  # re-exported: the PLD model

__all__ = [
    "pld_spectrum",
    "random_pld_amplitudes",
    "average_spectrum",
    "power_law",
    "fit_alpha",
    "AlphaFit",
    "AlphaCriteria",
    "ALPHA_CRITERIA",
    "withheld_fit",
    "resample_fibers",
    "spectrum_bins",
]

MODES_COLUMNS = ("fiber", "k", "q_per_m", "amplitude_m")


def average_spectrum(modes: pd.DataFrame, *, bins=None) -> pd.DataFrame:
    """Average per-fiber squared amplitudes into a spectrum ⟨a_k²⟩ on a common q grid.

    Fibers of different length have different q grids.  The bins are centred on the q grid
    of the median-length fiber (edges at geometric midpoints), unless ``bins`` gives edges.
    Each fiber counts once per bin (its modes falling in one bin are averaged first), so
    ``n_fibers`` is the number of independent samples behind ``z_m2`` and ``z_stderr_m2`` is the
    standard error of the mean over fibers (NaN where only one fiber contributes).

    Parameters
    ----------
    modes : DataFrame
        Modes table with columns ``fiber``, ``k``, ``q_per_m``, ``amplitude_m``.
    bins : array_like, optional
        Increasing bin edges in q (1/m).

    Returns
    -------
    DataFrame with columns ``q_per_m`` (geometric mean of the contributing q), ``z_m2``,
    ``z_stderr_m2``, ``n_fibers``; empty bins are dropped.

    Examples
    --------
    A modes table of 4000 synthetic 2 cm fibers with a known spectrum z_k:

    >>> import numpy as np
    >>> import pandas as pd
    >>> from fiberlab import average_spectrum, pld_spectrum, random_pld_amplitudes, wavenumbers
    >>> q, z = pld_spectrum(0.02, 50e-6, 3.0, kmax=9)
    >>> a = random_pld_amplitudes(z, 4000, rng=1)
    >>> modes = pd.DataFrame({
    ...     "fiber": np.repeat(np.arange(4000), 10),
    ...     "k": np.tile(np.arange(10), 4000),
    ...     "q_per_m": np.tile(wavenumbers(0.02, 10), 4000),
    ...     "amplitude_m": a.ravel(),
    ... })
    >>> spectrum = average_spectrum(modes)
    >>> list(spectrum.columns)
    ['q_per_m', 'z_m2', 'z_stderr_m2', 'n_fibers']
    >>> len(spectrum), int(spectrum["n_fibers"].min())
    (10, 4000)
    >>> bool(np.allclose(spectrum["z_m2"] / z, 1.0, atol=0.1))
    True
    """
    validate.dataframe("modes table", modes, MODES_COLUMNS)
    q = modes["q_per_m"].to_numpy(float)
    if np.any(~np.isfinite(q)) or np.any(q <= 0):
        raise ValueError("q_per_m must be positive and finite")
    if bins is None:
        bins = spectrum_bins(modes)
    edges = np.asarray(bins, dtype=float)
    if (edges.ndim != 1 or edges.size < 2 or not np.all(np.isfinite(edges))
            or np.any(np.diff(edges) <= 0)):  # fmt: skip
        raise ValueError("bins must be at least two increasing, finite edges")
    df = pd.DataFrame(
        {
            "fiber": _fiber_key(modes),
            "bin": np.searchsorted(edges, q, side="right") - 1,
            "logq": np.log(q),
            "a2": modes["amplitude_m"].to_numpy(float) ** 2,
        }
    )
    df = df[(df["bin"] >= 0) & (df["bin"] < edges.size - 1)]
    per_fiber = df.groupby(["bin", "fiber"], sort=True).mean()
    grouped = per_fiber.groupby(level="bin")
    n = grouped["a2"].count()
    out = pd.DataFrame(
        {
            "q_per_m": np.exp(grouped["logq"].mean()),
            "z_m2": grouped["a2"].mean(),
            "z_stderr_m2": grouped["a2"].std(ddof=1) / np.sqrt(n),
            "n_fibers": n.astype(int),
        }
    )
    return out.reset_index(drop=True)


def _fiber_key(modes: pd.DataFrame) -> np.ndarray:
    # A fiber is identified by (image, fiber) when the table has images, else by fiber alone.
    if "image" in modes.columns:
        return (modes["image"].astype(str) + "#" + modes["fiber"].astype(str)).to_numpy()
    return modes["fiber"].astype(str).to_numpy()


def spectrum_bins(modes: pd.DataFrame) -> np.ndarray:
    """Bin edges in q centred on the q grid of the median-length fiber (geometric midpoints):
    the bins of :func:`average_spectrum` when none are given."""
    keys = _fiber_key(modes)
    df = pd.DataFrame({"fiber": keys, "k": modes["k"].to_numpy(), "q": modes["q_per_m"]})
    # q_k L = β_k, so the fiber's length follows from any of its rows.
    beta = clamped_roots(int(df["k"].max()) + 1)
    lengths = beta[df["k"].to_numpy(int)] / df["q"].to_numpy(float)
    df["L"] = lengths
    per_fiber_L = df.groupby("fiber")["L"].first()
    L_ref = float(np.median(per_fiber_L))
    kmax = int(np.ceil(df["q"].max() * L_ref / np.pi)) + 2
    q_ref = clamped_roots(kmax + 1) / L_ref
    mid = np.sqrt(q_ref[1:] * q_ref[:-1])
    lo = q_ref[0] ** 2 / mid[0]
    return np.concatenate([[lo], mid, [q_ref[-1] ** 2 / mid[-1]]])


def power_law(q, amplitude, alpha):
    """z(q) = amplitude · q^(−alpha) (the PLD law; amplitude in m² · m^(−alpha))."""
    return amplitude * np.asarray(q, dtype=float) ** (-alpha)


def _log_power_law(logq, log_amplitude, alpha):
    return log_amplitude - alpha * logq


_LOG_MODEL = lmfit.Model(_log_power_law, independent_vars=["logq"])


@dataclass(frozen=True)
class AlphaFit:
    """Result of the α fit (:func:`fiberlab.shapes.fit_spectrum`, :func:`fit_alpha`).

    Attributes
    ----------
    alpha, alpha_stderr : float
        Exponent and its bootstrap standard error over fibers (NaN when no bootstrap ran;
        ``alpha_fit_stderr`` is then the only error).
    alpha_fit_stderr : float
        Least-squares standard error from lmfit (scaled by the reduced χ²).
    amplitude : float
        Prefactor A of z = A q^(−α) (SI).
    q_min_per_m, q_max_per_m : float
        Fit range used (inclusive).
    n_points : int
        Spectrum bins inside the range.
    zeta_rms_m : float
        ⟨ζ0²⟩^½ = (Σ_k z_k)^½ over the whole measured spectrum.
    spectrum : DataFrame
        The averaged spectrum the fit was made on, with a boolean ``in_fit`` column.
    bootstrap_alpha : ndarray
        The bootstrap replicates.
    rms_log_residual : float
        Goodness of fit: rms of ln z − ln(A q^−α) over the fitted bins.
    chi2_reduced : float
        Σ((ln z − model)/(sem/z))² / (n − 2): ≈ 1 when the power law describes the bins
        within their errors.
    verdict : str
        ``"ok"`` or ``"withheld"``: α is a result only when the fit meets
        :class:`AlphaCriteria`; otherwise ``reasons`` says why, and α must not be reported.
    reasons : tuple of str
        Why α was withheld (empty when ok).
    warnings : tuple of str
        Doubts that do not withhold α: the spectrum bends inside the fit range (α of its two
        halves differ by more than 3 standard errors).
    """

    alpha: float
    alpha_stderr: float
    alpha_fit_stderr: float
    amplitude: float
    q_min_per_m: float
    q_max_per_m: float
    n_points: int
    zeta_rms_m: float
    spectrum: pd.DataFrame = field(repr=False)
    bootstrap_alpha: np.ndarray = field(repr=False)
    rms_log_residual: float = float("nan")
    chi2_reduced: float = float("nan")
    verdict: str = "ok"
    reasons: tuple = ()
    warnings: tuple = ()

    @property
    def ok(self) -> bool:
        return self.verdict == "ok"

    @property
    def withheld(self) -> str | None:
        """Why α is not a result (None when it is)."""
        return None if self.ok else "; ".join(self.reasons)

    def law(self) -> dict:
        """What the spectrum figure draws of this fit: ``alpha`` (None when withheld) with
        ``alpha_stderr``, ``amplitude``, ``q_range`` and ``withheld`` (the reasons, or None)."""
        return {
            "alpha": self.alpha if self.ok else None,
            "alpha_stderr": self.alpha_stderr if self.ok else None,
            "amplitude": self.amplitude,
            "q_range": [self.q_min_per_m, self.q_max_per_m],
            "withheld": self.withheld,
        }

    def plot(self, *, title="", ax=None):
        """The spectrum with this power-law fit and the noise floor (paper Fig. 5), on
        ``ax`` when given; returns the figure."""
        from .report.figures import spectrum_figure

        return spectrum_figure(self.spectrum, self.law(), title=title, ax=ax)


@dataclass(frozen=True)
class AlphaCriteria:
    """When a fitted α is a result (``[shapes]`` settings of the same names).

    Attributes
    ----------
    min_span : float
        The fit must span at least this factor in q (q_max / q_min).
    min_bins : int
        … and use at least this many spectrum bins.
    max_stderr : float
        The bootstrap standard error of α must be below this.
    """

    min_span: float = 3.0
    min_bins: int = 5
    max_stderr: float = 0.5

    def judge(self, fit: AlphaFit) -> tuple[str, tuple, tuple]:
        """(verdict, reasons, warnings) of a fit against these criteria."""
        reasons = []
        span = fit.q_max_per_m / fit.q_min_per_m if fit.q_min_per_m > 0 else 0.0
        if not np.isfinite(fit.alpha):
            reasons.append("no power-law fit could be made")
        if not span >= self.min_span:
            reasons.append(f"the fit spans a factor {span:.2g} in q (needs ≥ {self.min_span:g})")
        if fit.n_points < self.min_bins:
            reasons.append(f"it uses {fit.n_points} spectrum bins (needs ≥ {self.min_bins})")
        if np.isfinite(fit.alpha) and not fit.alpha > 0:
            reasons.append(f"α = {fit.alpha:.3g} is not positive")
        err = fit.alpha_stderr if np.isfinite(fit.alpha_stderr) else fit.alpha_fit_stderr
        if not (np.isfinite(err) and err < self.max_stderr):
            reasons.append(f"its standard error {err:.2g} is not below {self.max_stderr:g}")
        warnings = []
        bend = _bend(fit)
        if bend is not None:
            (a_lo, e_lo), (a_hi, e_hi) = bend
            if abs(a_hi - a_lo) > 3.0 * np.hypot(e_lo, e_hi):
                from .estimate import format_pm  # the report's rounding rule

                warnings.append(
                    f"the spectrum is not one power law over the fit range: α = "
                    f"{format_pm(a_lo, e_lo)} in its lower half, {format_pm(a_hi, e_hi)} in its "
                    "upper half "
                    f"(rms of ln residuals {fit.rms_log_residual:.3g})"
                )
        return ("withheld" if reasons else "ok"), tuple(reasons), tuple(warnings)


def _bend(fit):
    """α fitted separately on the lower and upper halves (in log q) of the fit range, with
    their errors, or None when a half has fewer than 4 bins: a power law has the same α in
    both, a noise floor or an end leakage entering the range bends it."""
    spec = fit.spectrum
    if "in_fit" not in spec or fit.n_points < 8:
        return None
    sel = spec[spec["in_fit"].to_numpy(bool)]
    q = sel["q_per_m"].to_numpy(float)
    z = (sel["z_fit_m2"] if "z_fit_m2" in sel else sel["z_m2"]).to_numpy(float)
    sem = sel["z_stderr_m2"].to_numpy(float)
    mid = np.sqrt(q.min() * q.max())
    out = []
    for part in (q <= mid, q > mid):
        if part.sum() < 4:
            return None
        r = _fit_log(q[part], z[part], sem[part])
        err = r.params["alpha"].stderr
        out.append((float(r.params["alpha"].value), float(err) if err else np.inf))
    return tuple(out)


#: The default criteria (docs/images.md: where they come from).
ALPHA_CRITERIA = AlphaCriteria()


def _fit_log(q, z, sem):
    logq = np.log(q)
    logz = np.log(z)
    # weights from the relative error of each bin; bins with one fiber get the median weight
    rel = sem / z
    ok = np.isfinite(rel) & (rel > 0)
    rel = np.where(ok, rel, np.median(rel[ok]) if ok.any() else 1.0)
    params = _LOG_MODEL.make_params(log_amplitude=float(logz[0] + 3 * logq[0]), alpha=3.0)
    return _LOG_MODEL.fit(logz, params, logq=logq, weights=1.0 / rel)


def fit_alpha(
    modes: pd.DataFrame,
    *,
    q_range,
    n_boot: int = 200,
    rng=None,
    bins=None,
    subtract_m2=None,
    criteria: AlphaCriteria = ALPHA_CRITERIA,
) -> AlphaFit:
    """Fit the power-law exponent α of ⟨a_k²⟩ ∝ q^(−α) over a given q range, with a
    bootstrap error over fibers.

    This is the fit step of :func:`fiberlab.shapes.fit_spectrum`, which is the α fit of a
    sample (it selects the rows and chooses the range from the noise floor and the end
    leakage); call this one directly only with a range of your own.

    Parameters
    ----------
    modes : DataFrame
        Modes table (``fiber``, ``k``, ``q_per_m``, ``amplitude_m``; optional ``image``).
    q_range : (float, float)
        Inclusive fit range in 1/m (required: the automatic range is
        :func:`fiberlab.shapes.auto_range`, applied by :func:`fiberlab.shapes.fit_spectrum`).
    n_boot : int
        Bootstrap replicates (resampling whole fibers with replacement); 0 disables.
    rng : numpy.random.Generator or int, optional
    bins : array_like, optional
        Bin edges passed to :func:`average_spectrum`.
    subtract_m2 : float or callable, optional
        A floor (m², or a function of q) subtracted from every bin mean before the fit, in the
        bootstrap replicates too; bins left ≤ 0 are not fitted.  ``spectrum`` then also holds
        ``z_fit_m2``, the values fitted.
    criteria : AlphaCriteria
        When α is a result; the fit's ``verdict`` and ``reasons`` say whether it is.

    Returns
    -------
    AlphaFit
    """
    if bins is None:
        bins = spectrum_bins(modes)  # once: the bootstrap reuses the same bins
    spec = average_spectrum(modes, bins=bins)
    q_lo, q_hi = map(float, q_range)
    if not q_lo < q_hi:
        raise ValueError(f"q_range must be increasing, got {q_range!r}")
    q = spec["q_per_m"].to_numpy()
    z_fit = spec["z_m2"].to_numpy() - _subtracted(subtract_m2, q)
    in_fit = (q >= q_lo * (1 - 1e-12)) & (q <= q_hi * (1 + 1e-12)) & (z_fit > 0)
    if in_fit.sum() < 3:
        raise ValueError(f"only {int(in_fit.sum())} spectrum bins inside q_range {q_lo, q_hi}")
    sem = spec["z_stderr_m2"].to_numpy()[in_fit]
    res = _fit_log(q[in_fit], z_fit[in_fit], sem)
    alpha = float(res.params["alpha"].value)
    resid = np.log(z_fit[in_fit]) - res.best_fit
    rel = sem / z_fit[in_fit]
    ok = np.isfinite(rel) & (rel > 0)
    chi2 = float(np.sum((resid[ok] / rel[ok]) ** 2) / max(ok.sum() - 2, 1)) if ok.any() else np.nan
    alpha_fit_err = res.params["alpha"].stderr
    boot = _bootstrap_alpha(modes, bins, q_lo, q_hi, n_boot, rng, subtract_m2)
    spec = spec.assign(in_fit=in_fit)
    if subtract_m2 is not None:
        spec = spec.assign(z_fit_m2=z_fit)
    fit = AlphaFit(
        alpha=alpha,
        alpha_stderr=float(np.std(boot, ddof=1)) if boot.size > 1 else float("nan"),
        alpha_fit_stderr=float(alpha_fit_err) if alpha_fit_err is not None else float("nan"),
        amplitude=float(np.exp(res.params["log_amplitude"].value)),
        q_min_per_m=q_lo,
        q_max_per_m=q_hi,
        n_points=int(in_fit.sum()),
        zeta_rms_m=float(np.sqrt(spec["z_m2"].sum())),
        spectrum=spec,
        bootstrap_alpha=boot,
        rms_log_residual=float(np.sqrt(np.mean(resid**2))),
        chi2_reduced=chi2,
    )
    verdict, reasons, warns = criteria.judge(fit)
    return replace(fit, verdict=verdict, reasons=reasons, warnings=warns)


def withheld_fit(spectrum: pd.DataFrame, reason: str, q_range=(np.nan, np.nan)) -> AlphaFit:
    """An :class:`AlphaFit` that holds the measured spectrum but no α (and says why)."""
    z = spectrum["z_m2"].to_numpy(float)
    return AlphaFit(
        alpha=float("nan"),
        alpha_stderr=float("nan"),
        alpha_fit_stderr=float("nan"),
        amplitude=float("nan"),
        q_min_per_m=float(q_range[0]),
        q_max_per_m=float(q_range[1]),
        n_points=0,
        zeta_rms_m=float(np.sqrt(np.sum(z))),
        spectrum=spectrum.assign(in_fit=np.zeros(len(spectrum), bool)),
        bootstrap_alpha=np.array([]),
        verdict="withheld",
        reasons=(reason,),
    )


def _subtracted(subtract_m2, q):
    if subtract_m2 is None:
        return np.zeros_like(q)
    return np.broadcast_to(subtract_m2(q) if callable(subtract_m2) else subtract_m2, q.shape)


def resample_fibers(modes: pd.DataFrame, n: int, rng=None):
    """Bootstrap resamples of a modes table: ``n`` tables of whole fibers drawn with
    replacement (copies of one fiber count as distinct fibers).  Nothing when fewer than 2
    fibers."""
    rng = np.random.default_rng(rng)
    keys = _fiber_key(modes)
    uniq, inverse = np.unique(keys, return_inverse=True)
    if uniq.size < 2 or n <= 0:
        return
    rows_of = [np.flatnonzero(inverse == i) for i in range(uniq.size)]
    for _ in range(int(n)):
        pick = rng.integers(0, uniq.size, uniq.size)
        sample = modes.iloc[np.concatenate([rows_of[i] for i in pick])].copy()
        sample["fiber"] = np.repeat(np.arange(uniq.size), [rows_of[i].size for i in pick])
        if "image" in sample.columns:
            sample = sample.drop(columns="image")
        yield sample


def _bootstrap_alpha(modes, bins, q_lo, q_hi, n_boot, rng, subtract_m2=None):
    out = []
    for sample in resample_fibers(modes, n_boot, rng):
        spec = average_spectrum(sample, bins=bins)
        q = spec["q_per_m"].to_numpy()
        z = spec["z_m2"].to_numpy() - _subtracted(subtract_m2, q)
        m = (q >= q_lo * (1 - 1e-12)) & (q <= q_hi * (1 + 1e-12)) & (z > 0)
        if m.sum() < 3:
            continue
        r = _fit_log(q[m], z[m], spec["z_stderr_m2"].to_numpy()[m])
        out.append(r.params["alpha"].value)
    return np.asarray(out, dtype=float)
