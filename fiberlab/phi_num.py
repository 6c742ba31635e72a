"""Φ_num(α): the mean-field factor fiberlab's own bead-spring simulations measure.

The table ``fiberlab/data/phi_num.csv`` is written by ``python pipelines/phi_num.py --ship``
(settings, window criterion and measured values in docs/simulations.md, "Φ_num(α)").  One
row per α and k_max: Φ_num is the mean over seeds of the Φ fitted in each run's mean-field
window, after extrapolating the run to infinite bead resolution with its half-size copy;
``phi_stderr`` is the standard error of that mean, ``n_seeds`` counts the extrapolated runs
(``n_runs`` all runs) and ``phi_1000`` is the 1000-bead value before extrapolation.
``verdict`` starts with "ok" where a double-size copy confirmed the extrapolation, else it
says what is unchecked or missing (:func:`verdict`).  A row with an empty ``phi`` is
withheld, and :func:`phi_num` says so.

Φ_num depends on the highest mode kept (for α ≤ 3 P_self is set by the short modes), so every
value is quoted with its k_max.
"""

from __future__ import annotations

import functools
from importlib import resources

import numpy as np
import pandas as pd

from .results import Estimate

__all__ = [
    "TABLE",
    "PRODUCTION",
    "HALF_COPY",
    "PROTOCOL",
    "FIRE",
    "ANALYSIS",
    "load_table",
    "curve",
    "phi_num",
    "phi_seed_std",
    "verdict",
]

#: the shipped table, relative to the package
TABLE = "data/phi_num.csv"

# The settings the shipped table was measured with (``pipelines/phi_num.py`` runs them;
# ``fiberlab design --close-loop`` simulates a design with them, so that its stack is the
# kind of stack Φ_num describes).
#: Production stacks (reduced LJ units: ζ in σ, κ in ε σ); α, k_max and the seed vary.
PRODUCTION = dict(n_fibers=20, n_beads=1000, zeta_rms=3.0, kmin=1, kappa=2000.0)
#: Each production run's half-size copy (every length halved), for the extrapolation.
HALF_COPY = dict(n_fibers=20, n_beads=500, zeta_rms=1.5, kmin=1, kappa=2000.0)
#: Compression protocol: 16 geometric steps from first contact to D/D0 = 0.03.
PROTOCOL = dict(D_end_ratio=0.03, n_steps=16, save_snapshots=False)
#: Minimiser settings beyond the defaults of :class:`fiberlab.sim.minimize.FireParams`.
FIRE = dict(max_iter=300000)
#: The window criterion: the widest range of steps where one Φ holds to rms ln P ≤ 0.1.
ANALYSIS = dict(max_rms_log=0.1, min_gap=0.0, min_points=4)


@functools.lru_cache(maxsize=1)
def _read() -> pd.DataFrame:
    with resources.files("fiberlab").joinpath(TABLE).open("rb") as f:
        return pd.read_csv(f)


def load_table() -> pd.DataFrame:
    """The shipped Φ_num table, one row per (α, k_max), as a new DataFrame.

    Examples
    --------
    >>> t = load_table()
    >>> {"alpha", "kmax", "phi", "phi_stderr", "n_seeds", "criterion"} <= set(t.columns)
    True
    """
    return _read().copy()


def curve(kmax: int = 40, *, table: pd.DataFrame | None = None) -> pd.DataFrame:
    """Φ_num vs α at one k_max: the rows with a measured value, by increasing α.

    ``table`` (same columns as the shipped one) replaces the shipped table, e.g. one just
    written by ``pipelines/phi_num.py``.

    Raises
    ------
    ValueError
        When the table has no row at that k_max (the message lists those it has).
    """
    t = _read() if table is None else table
    have = sorted(int(k) for k in t["kmax"].unique())
    if int(kmax) not in have:
        raise ValueError(f"no Φ_num measured at k_max = {kmax}; the table has k_max {have}")
    rows = t[(t["kmax"] == int(kmax)) & t["phi"].notna()]
    return rows.sort_values("alpha").reset_index(drop=True)


def phi_num(alpha: float, *, kmax: int = 40, table: pd.DataFrame | None = None) -> Estimate:
    """Φ_num at ``alpha`` (linear between the measured α), with its standard error.

    Parameters
    ----------
    alpha : float
        Roughness exponent, inside the measured range.
    kmax : int
        Highest clamped mode of the simulated fibers (20, 30 or 40 in the shipped table).
    table : DataFrame, optional
        Instead of the shipped table.

    Raises
    ------
    ValueError
        Outside the measured α range, or where the neighbouring α have no window (Φ_num
        withheld); the message says which.
    """
    t = _read() if table is None else table
    c = curve(kmax, table=t)
    if c.empty:
        raise ValueError(f"Φ_num is withheld at every α for k_max = {kmax} (no mean-field window)")
    a = c["alpha"].to_numpy(float)
    if not (a[0] <= alpha <= a[-1]):
        raise ValueError(
            f"α = {alpha:g} is outside the α range where Φ_num was measured at k_max = {kmax} "
            f"({a[0]:g}–{a[-1]:g})"
        )
    missing = t[(t["kmax"] == int(kmax)) & t["phi"].isna()]["alpha"]
    i = int(np.searchsorted(a, alpha))
    lo, hi = a[max(i - 1, 0)], a[min(i, a.size - 1)]
    gap = missing[(missing > lo) & (missing < hi)]
    if len(gap):
        raise ValueError(
            f"Φ_num is withheld at α = {', '.join(f'{x:g}' for x in gap)} (k_max = {kmax}: "
            "no mean-field window); no value is interpolated across it"
        )
    value = float(np.interp(alpha, a, c["phi"].to_numpy(float)))
    stderr = float(np.interp(alpha, a, c["phi_stderr"].to_numpy(float)))
    return Estimate(value, stderr)


def phi_seed_std(alpha: float, *, kmax: int = 40, table: pd.DataFrame | None = None) -> float:
    """The spread (standard deviation over seeds) of Φ_num at ``alpha``, linear between the
    measured α: how far one simulated stack of the table's size scatters around
    :func:`phi_num`'s mean.  NaN where fewer than two seeds were run.

    Raises
    ------
    ValueError
        As :func:`phi_num`.
    """
    phi_num(alpha, kmax=kmax, table=table)  # the same range and withheld-row checks
    c = curve(kmax, table=_read() if table is None else table)
    return float(np.interp(alpha, c["alpha"].to_numpy(float), c["phi_std"].to_numpy(float)))


def verdict(alpha: float, *, kmax: int = 40, table: pd.DataFrame | None = None) -> str:
    """"ok" when the measured α on both sides of ``alpha`` (or at it) have a verdict that
    starts with "ok", else their verdicts joined: the flag a value from :func:`phi_num`
    carries."""
    t = _read() if table is None else table
    c = curve(kmax, table=t)
    if "verdict" not in c or c.empty:
        return "ok"
    a = c["alpha"].to_numpy(float)
    i = int(np.searchsorted(a, alpha))
    near = c[a == alpha] if np.any(a == alpha) else c.iloc[[max(i - 1, 0), min(i, a.size - 1)]]
    flags = [f"α = {r.alpha:g}: {r.verdict}" for r in near.itertuples()
             if not str(r.verdict).startswith("ok")]  # fmt: skip
    return "ok" if not flags else "; ".join(dict.fromkeys(flags))
