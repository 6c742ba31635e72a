"""Replicates: one value from several measurements of the same quantity, with the scatter
between them in its error, and the replicate that disagrees named.

A sample is measured more than once as a rule: several compression logs, oscillation
recordings, stretched fibres.  Each gives a value with its own standard error, and their
spread tells whether those errors are the whole story.  :func:`combine_replicates` is the
one place where fiberlab turns them into the sample's value:

* **weights** 1/(s_i² + τ²): the replicates' own errors and the between-replicate scatter
  τ (DerSimonian–Laird), so a precise replicate counts more, and a scatter larger than the
  stated errors counts in the error instead of being averaged away.  τ is taken as 0 unless
  the scatter exceeds the errors at 5 % significance (Cochran's Q above the χ²_{n−1} 95th
  percentile): two replicates 1.9σ apart, a precise one and a poor one, are not turned into
  a plain mean (3.96 ± 1.57 and 0.95 ± 0.02 give 0.951 ± 0.070, not 2.0 ± 2.7);
* **error** the larger of the random-effects error √(1/Σw) and the Knapp–Hartung one (the
  weighted scatter of the replicates about their mean over n − 1) times Student's
  t_{n−1}(0.8413), so that the scatter of a few replicates, itself uncertain, still gives a
  ±1σ that covers 68 %.  Measured over 3000 sets each (``tests/test_replicates.py``):
  ±1σ covers ≥ 67 % for 2–8 replicates whatever the scatter; ±2σ covers ≥ 89 % with 4 or
  more, and 83–87 % with 2–3 replicates whose scatter dominates their errors (the tails of
  t with 1–2 degrees of freedom, which no single factor can match at both 1σ and 2σ);
* **disagreement**: a replicate further than :data:`DISAGREE_SIGMA` of its combined error
  from the mean of the others is named (with two, the pair is).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["ReplicateSummary", "combine_replicates", "DISAGREE_SIGMA"]

#: A replicate is named as disagreeing beyond this many standard errors from the others.
DISAGREE_SIGMA = 3.0
#: The scatter counts as beyond the errors (τ > 0) when Cochran's Q exceeds this quantile
#: of χ²_{n−1}.
HETEROGENEITY_LEVEL = 0.95


@dataclass(frozen=True)
class ReplicateSummary:
    """The combined value of replicates and how it was made.

    Attributes
    ----------
    value, stderr : float
        The combined value and its standard error.
    labels : tuple of str
        The replicates (e.g. file names), in the order given.
    values, stderrs : tuple of float
        Each replicate's value and standard error (NaN: unknown).
    method : str
        ``"one replicate"``, ``"weighted mean"`` (the scatter is within the errors),
        ``"random-effects mean"`` (τ > 0) or ``"mean"`` (some error unknown: unweighted mean
        ± t_{n−1}(0.8413) standard deviation / √n).
    tau : float
        Between-replicate scatter beyond the stated errors (0 when within them).
    chi2_reduced : float
        Σ (v_i − v̄)²/s_i² / (n − 1) about the weighted mean (NaN for one replicate or an
        unknown error): ≫ 1 means the errors miss a part of the spread.
    disagreeing : tuple of (str, float)
        Replicates that disagree with the others, with their distance in standard errors.
    """

    value: float
    stderr: float
    labels: tuple
    values: tuple
    stderrs: tuple
    method: str
    tau: float = 0.0
    chi2_reduced: float = float("nan")
    disagreeing: tuple = ()

    @property
    def n(self) -> int:
        return len(self.values)

    def describe(self, what: str, unit: str = "") -> str:
        """One line: how ``what`` was combined from its replicates (value ± error rounded by
        the report's rule)."""
        from .estimate import format_pm

        u = f" {unit}" if unit else ""
        shown = format_pm(self.value, self.stderr)
        head = f"{what} from {self.n} replicates: {shown}{u} ({self.method}"
        if self.tau > 0:
            head += f"; between-replicate scatter {format_pm(self.tau)}{u} beyond their errors"
        elif np.isfinite(self.chi2_reduced):
            head += f"; reduced χ² {self.chi2_reduced:.2g}"
        head += ")"
        if self.disagreeing:
            head += "; " + ", ".join(f"{lab} disagrees by {z:.1f}σ" for lab, z in self.disagreeing)
        return head


#: Student's t_{ν}(0.8413) for ν = 0 … 30 (ν = 0 unused; ≥ 30: 1.0): the ±1σ of a scatter
#: estimated from ν + 1 replicates
_T_1SIGMA = (np.nan, *map(float, stats.t.ppf(0.8413, np.arange(1, 31))))


def _random_effects(v, s):
    """(mean, stderr, tau, chi2_reduced) of values ``v`` with errors ``s`` (n ≥ 2)."""
    w = 1.0 / s**2
    m_fe = np.sum(w * v) / np.sum(w)
    q = float(np.sum(w * (v - m_fe) ** 2))
    n = v.size
    denom = np.sum(w) - np.sum(w**2) / np.sum(w)
    tau2 = max(0.0, (q - (n - 1)) / denom) if denom > 0 else 0.0
    if q <= stats.chi2.ppf(HETEROGENEITY_LEVEL, n - 1):  # within the errors: no τ to estimate
        tau2 = 0.0
    ws = 1.0 / (s**2 + tau2)
    m = float(np.sum(ws * v) / np.sum(ws))
    se_re = float(np.sqrt(1.0 / np.sum(ws)))
    se_kh = float(np.sqrt(np.sum(ws * (v - m) ** 2) / ((n - 1) * np.sum(ws))))
    return m, max(se_re, _t_1sigma(n - 1) * se_kh), float(np.sqrt(tau2)), q / (n - 1)


def _t_1sigma(dof: int) -> float:
    return _T_1SIGMA[dof] if dof < len(_T_1SIGMA) else 1.0


def combine_replicates(values, stderrs, labels=None) -> ReplicateSummary:
    """Combine replicate measurements of one quantity (see the module's description).

    Parameters
    ----------
    values, stderrs : array_like
        One value and its standard error per replicate (NaN error: unknown).  Non-finite
        values are refused.
    labels : sequence of str, optional
        Names of the replicates (default ``"1"``, ``"2"``, …).

    Returns
    -------
    ReplicateSummary

    Examples
    --------
    Four logs, one of them off by far more than its error:

    >>> s = combine_replicates([3.0, 3.1, 2.9, 4.5], [0.1, 0.1, 0.1, 0.1], ["a", "b", "c", "d"])
    >>> s.method, s.disagreeing[0][0]
    ('random-effects mean', 'd')
    >>> round(s.value, 2), round(s.stderr, 2) >= 0.3
    (3.37, True)
    """
    v = np.asarray(values, float).ravel()
    s = np.asarray(stderrs, float).ravel()
    if v.size == 0 or v.shape != s.shape:
        raise ValueError("values and stderrs must be non-empty and of equal length")
    if not np.all(np.isfinite(v)):
        raise ValueError("every replicate value must be finite")
    if np.any(s[np.isfinite(s)] < 0):
        raise ValueError("standard errors must be >= 0")
    labels = tuple(str(x) for x in (labels if labels is not None else range(1, v.size + 1)))
    if len(labels) != v.size:
        raise ValueError(f"{len(labels)} labels for {v.size} replicates")
    common = dict(labels=labels, values=tuple(map(float, v)), stderrs=tuple(map(float, s)))
    if v.size == 1:
        return ReplicateSummary(float(v[0]), float(s[0]), method="one replicate", **common)
    if not np.all(np.isfinite(s) & (s > 0)):
        sd = float(v.std(ddof=1) / np.sqrt(v.size)) * _t_1sigma(v.size - 1)
        return ReplicateSummary(float(v.mean()), sd, method="mean", **common)
    m, se, tau, chi2 = _random_effects(v, s)
    return ReplicateSummary(m, se, method="random-effects mean" if tau > 0 else "weighted mean",
                            tau=tau, chi2_reduced=chi2, disagreeing=_disagreeing(v, s, labels),
                            **common)  # fmt: skip


def _disagreeing(v, s, labels) -> tuple:
    if v.size == 2:
        z = abs(v[0] - v[1]) / float(np.hypot(s[0], s[1]))
        return ((f"{labels[0]} and {labels[1]}", z),) if z > DISAGREE_SIGMA else ()
    out = []
    for i in range(v.size):
        rest = np.arange(v.size) != i
        m, se, tau, _ = _random_effects(v[rest], s[rest])
        z = abs(v[i] - m) / float(np.sqrt(s[i] ** 2 + se**2 + tau**2))
        if z > DISAGREE_SIGMA:
            out.append((labels[i], float(z)))
    return tuple(out)
