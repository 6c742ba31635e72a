"""Which κ a sample has: the per-sample estimates of each measurement and the choice among them.

* :class:`KappaEstimate` — a sample-level κ from one kind of measurement (oscillation,
  stretching) or from the configuration;
* :func:`combine_kappa` — the inverse-variance weighted mean of single-recording values ± its
  error (Birge-inflated) and spread;
* :func:`choose_kappa` — the κ the compression analysis uses: oscillation, else stretching,
  else ``[fiber] kappa`` (with ``[fiber] kappa_stderr`` as its error), warning when the
  sources disagree.

Both measurement stages (:mod:`fiberlab.oscillation`, :mod:`fiberlab.stretching`) hand on a
:class:`KappaEstimate`; neither imports the other.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from . import validate

__all__ = ["KappaEstimate", "KappaChoice", "combine_kappa", "choose_kappa"]


@dataclass(frozen=True)
class KappaEstimate:
    """A sample-level κ from one kind of measurement.

    Attributes
    ----------
    source : str
        "oscillation", "stretching" or "config".
    kappa_J_m : float
        Central value (:func:`combine_kappa`: the recordings or fibres combined as
        replicates by their errors and scatter).
    kappa_stderr_J_m : float
        1σ error of that central value (nan for a configured value).
    kappa_sd_J_m : float
        Spread (sample standard deviation) of the single-fiber values (nan for n < 2).
    n : int
        Number of recordings / fibers.
    """

    source: str
    kappa_J_m: float
    kappa_stderr_J_m: float
    kappa_sd_J_m: float
    n: int

    def to_dict(self):
        """Plain dictionary (JSON-ready)."""
        return asdict(self)


def combine_kappa(results, *, source="oscillation") -> KappaEstimate:
    """Single-recording (or single-fibre) κ values combined as replicates of one κ.

    :func:`fiberlab.replicates.combine_replicates` does it (the one implementation): weights
    1/(s² + τ²) with the scatter τ beyond the errors, an error that covers that scatter
    (Knapp–Hartung × Student's t for few values), the plain mean ± t·sd/√n when an error
    is unknown.

    Parameters
    ----------
    results : sequence of CantileverKappa, or DataFrame with columns
        ``kappa_J_m`` and ``kappa_stderr_J_m``.
    source : str
        Label of the estimate.

    Returns
    -------
    KappaEstimate

    Examples
    --------
    Two recordings 1.4σ apart: their mean, with an error from their scatter (t with one
    degree of freedom: 1.84 × the Knapp–Hartung 1.0e-10):

    >>> import pandas as pd
    >>> from fiberlab import combine_kappa
    >>> table = pd.DataFrame({"kappa_J_m": [1.0e-9, 1.2e-9], "kappa_stderr_J_m": [1e-10, 1e-10]})
    >>> e = combine_kappa(table)
    >>> e.source, e.n, f"{e.kappa_J_m:.3g} ± {e.kappa_stderr_J_m:.2g} J·m"
    ('oscillation', 2, '1.1e-09 ± 1.8e-10 J·m')
    """
    from .replicates import combine_replicates

    k, e = _kappa_values(results)
    if k.size == 0:
        raise ValueError("no κ values to combine")
    if not np.all(np.isfinite(k)) or np.any(k <= 0):
        raise ValueError("results: every κ (kappa_J_m) must be positive and finite")
    e = np.where(np.isfinite(e) & (e > 0), e, np.nan)
    combined = combine_replicates(k, e)
    sd = float(k.std(ddof=1)) if k.size > 1 else float("nan")
    err = combined.stderr if np.isfinite(combined.stderr) else float("nan")
    return KappaEstimate(source, combined.value, float(err), sd, int(k.size))


def _kappa_values(results):
    """(κ, their errors) of a table or a sequence of single-recording results."""
    if isinstance(results, pd.DataFrame):
        missing = [c for c in ("kappa_J_m", "kappa_stderr_J_m") if c not in results.columns]
        if missing:
            raise ValueError(f"results lacks columns {missing}")
        return (results["kappa_J_m"].to_numpy(float),
                results["kappa_stderr_J_m"].to_numpy(float))  # fmt: skip
    if isinstance(results, str | bytes) or not hasattr(results, "__iter__"):
        raise ValueError(
            "results must be a sequence of single-recording κ results (CantileverKappa) or a "
            f"DataFrame, got {type(results).__name__}"
        )
    rows = list(results)
    for i, r in enumerate(rows):
        if not (hasattr(r, "kappa_J_m") and hasattr(r, "kappa_stderr_J_m")):
            raise ValueError(
                f"results[{i}] must have kappa_J_m and kappa_stderr_J_m (a CantileverKappa), "
                f"got {type(r).__name__}"
            )
    return (np.array([r.kappa_J_m for r in rows], dtype=float),
            np.array([r.kappa_stderr_J_m for r in rows], dtype=float))  # fmt: skip


@dataclass(frozen=True)
class KappaChoice:
    """The κ handed to the compression analysis and where it came from.

    Attributes
    ----------
    kappa_J_m, kappa_stderr_J_m : float
        The error is the measurement's, or ``[fiber] kappa_stderr`` (NaN when not given)
        for a configured κ.
    source : str
        "oscillation", "stretching" or "config".
    messages : tuple of str
        Disagreements found between the available sources (also issued as warnings).
    """

    kappa_J_m: float
    kappa_stderr_J_m: float
    source: str
    messages: tuple[str, ...]

    def to_dict(self):
        """Plain dictionary (JSON-ready)."""
        d = asdict(self)
        d["messages"] = list(self.messages)
        return d


def choose_kappa(
    *,
    oscillation=None,
    stretching=None,
    config_kappa_J_m=None,
    config_kappa_stderr_J_m=None,
    n_sigma=2.0,
):
    """Pick the κ for the compression analysis: oscillation, else stretching, else config.

    Parameters
    ----------
    oscillation, stretching : KappaEstimate, optional
        Sample-level estimates (None when the sample has no such data).
    config_kappa_J_m : float, optional
        The ``[fiber] kappa`` of sample.toml.
    config_kappa_stderr_J_m : float, optional
        The ``[fiber] kappa_stderr`` of sample.toml: the error of the choice when the source
        is the configuration (NaN when not given); not used when κ is measured.
    n_sigma : float
        Two measured values disagree when they differ by more than n_sigma times their
        combined error; a configured value disagrees with the chosen measurement when it
        lies more than n_sigma of the measurement's error away.

    Returns
    -------
    KappaChoice

    Raises
    ------
    ValueError
        No source at all.

    Examples
    --------
    Oscillation and stretching agree within 2σ: the oscillation value is used.

    >>> from fiberlab import choose_kappa
    >>> from fiberlab.kappa import KappaEstimate
    >>> osc = KappaEstimate("oscillation", 1.60e-9, 0.03e-9, 0.05e-9, 3)
    >>> stretch = KappaEstimate("stretching", 1.50e-9, 0.10e-9, 0.20e-9, 4)
    >>> choice = choose_kappa(oscillation=osc, stretching=stretch)
    >>> choice.source, f"{choice.kappa_J_m:.3g}", choice.messages
    ('oscillation', '1.6e-09', ())

    Without measurements, sample.toml's ``[fiber] kappa`` is the one:

    >>> choose_kappa(config_kappa_J_m=2e-9, config_kappa_stderr_J_m=0.2e-9).source
    'config'
    """
    for name, estimate in (("oscillation", oscillation), ("stretching", stretching)):
        if estimate is not None:
            validate.instance(name, estimate, KappaEstimate, "combine_kappa")
    validate.positive("n_sigma", n_sigma)
    if config_kappa_J_m is not None:
        validate.positive("config_kappa_J_m", config_kappa_J_m)
    measured = [e for e in (oscillation, stretching) if e is not None]
    if measured:
        chosen = measured[0]
        kappa, err, source = chosen.kappa_J_m, chosen.kappa_stderr_J_m, chosen.source
    elif config_kappa_J_m is not None:
        err = float("nan") if config_kappa_stderr_J_m is None else _number(
            "config_kappa_stderr_J_m", config_kappa_stderr_J_m
        )
        if err < 0:
            raise ValueError(f"config_kappa_stderr_J_m must be >= 0, got {err!r}")
        kappa, source = float(config_kappa_J_m), "config"
    else:
        raise ValueError("no κ available: no oscillation, no stretching, no [fiber] kappa")
    from .estimate import format_pm  # messages follow the report's rounding rule

    msgs = []
    if len(measured) == 2:
        a, b = measured
        comb = np.hypot(a.kappa_stderr_J_m, b.kappa_stderr_J_m)
        if np.isfinite(comb) and abs(a.kappa_J_m - b.kappa_J_m) > n_sigma * comb:
            msgs.append(
                f"κ from {a.source} ({format_pm(a.kappa_J_m, a.kappa_stderr_J_m)} J·m) and from "
                f"{b.source} ({format_pm(b.kappa_J_m, b.kappa_stderr_J_m)} J·m) disagree by "
                f"{abs(a.kappa_J_m - b.kappa_J_m) / comb:.1f}σ; using {a.source}"
            )
    if measured and config_kappa_J_m is not None:
        c = float(config_kappa_J_m)
        if np.isfinite(err) and abs(c - kappa) > n_sigma * err:
            msgs.append(
                f"[fiber] kappa = {c:.3g} J·m differs from the measured {source} value "
                f"{format_pm(kappa, err)} J·m; using the measurement"
            )
    for m in msgs:
        warnings.warn(m, UserWarning, stacklevel=2)
    return KappaChoice(float(kappa), float(err), source, tuple(msgs))


def _number(name, value) -> float:
    """``value`` as a float (NaN allowed: an unknown error)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
