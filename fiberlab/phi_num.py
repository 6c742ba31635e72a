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

The table is fiberlab's own measurement: the paper gives no Φ_num values (its Φ vs α figure
has no data in its source; its text says only "of order unit" for α ∼ 2), and a Φ_num depends
on conventions it does not fix.  Every row names its own (``gap_convention``, ``window`` and
``criterion``, ``resolution``) and carries the values in the others (``phi_fixed``: the fixed
window D/D0 0.1–0.4; ``phi_raw_gap…``: P_self at the raw wall gap per layer d + σ_c; the
``…_1000`` columns: without the extrapolation), written by
``python -m fiberlab.phi_num conventions --ship`` (:func:`conventions`, :func:`main`;
docs/simulations.md, "Φ_num's conventions").

The record ``fiberlab/data/phi_num_profiles.csv`` keeps every step of the table's runs (their
local Φ along the compression, extrapolated as the table is); the table is tabulated from it
(``python pipelines/phi_num.py --stage table --ship``), and :func:`local_phi` averages it into a
Φ that depends on the gap per layer over ⟨ζ0²⟩^½, which ``fiberlab design`` uses by default
where it is recorded (``[phi] local = false``: one Φ per α).

The record ``fiberlab/data/phi_num_checks.csv`` keeps every step of the double-size copies
(2000 beads, seed 0, k_max 40) that check the extrapolation: :func:`extrapolation_check`
compares them with what the record predicts, and :func:`confirmed_steps` gives the steps
where the check holds, the only ones a window of the table may hold; :class:`LocalPhi`
marks the gaps where it holds (``confirmed``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources

import numpy as np
import pandas as pd

from .estimate import Estimate

__all__ = [
    "TABLE",
    "PRODUCTION",
    "HALF_COPY",
    "PROTOCOL",
    "DEEP_PROTOCOL",
    "DEEP_ALPHAS",
    "protocol_for",
    "FIRE",
    "ANALYSIS",
    "load_table",
    "curve",
    "phi_num",
    "phi_seed_std",
    "verdict",
    "PROFILES",
    "load_profiles",
    "LocalPhi",
    "local_phi",
    "profile_alphas",
    "DOUBLE_COPY",
    "CHECKS",
    "load_checks",
    "scale_test",
    "extrapolation_check",
    "confirmed_steps",
    "SIGMA_C",
    "GAP_CONVENTION",
    "WINDOW",
    "FIXED_WINDOW",
    "RESOLUTION",
    "VALUE_COLUMNS",
    "CONVENTION_COLUMNS",
    "raw_gap_p_self",
    "convention_runs",
    "conventions",
    "with_conventions",
    "conventions_markdown",
]

#: the shipped table, relative to the package
TABLE = "data/phi_num.csv"
#: the shipped per-step record of the table's runs (local Φ along each compression)
PROFILES = "data/phi_num_profiles.csv"

# The settings the shipped table was measured with (``pipelines/phi_num.py`` runs them;
# ``fiberlab design --close-loop`` simulates a design with them, so that its stack is the
# kind of stack Φ_num describes).
#: Production stacks (reduced LJ units: ζ in σ, κ in ε σ); α, k_max and the seed vary.
PRODUCTION = dict(n_fibers=20, n_beads=1000, zeta_rms=3.0, kmin=1, kappa=2000.0)
#: Each production run's half-size copy (every length halved), for the extrapolation.
HALF_COPY = dict(n_fibers=20, n_beads=500, zeta_rms=1.5, kmin=1, kappa=2000.0)
#: Compression protocol: 16 geometric steps from first contact to D/D0 = 0.03.
PROTOCOL = dict(D_end_ratio=0.03, n_steps=16, save_snapshots=False)
#: The same geometric steps continued three further, to D/D0 = 0.03^(19/16) = 0.0155 (steps
#: 0–16 at the same D/D0 as PROTOCOL's), for the α in DEEP_ALPHAS: at α = 5 the double-size
#: copy confirms the extrapolation only from D/D0 = 0.0465 on, three of PROTOCOL's steps,
#: fewer than a window needs (docs/simulations.md, "Φ_num(α)").
DEEP_PROTOCOL = dict(PROTOCOL, D_end_ratio=0.03 ** (19 / 16), n_steps=19)
#: The α whose runs follow DEEP_PROTOCOL.
DEEP_ALPHAS = (5.0,)
#: Minimiser settings beyond the defaults of :class:`fiberlab.sim.minimize.FireParams`.
FIRE = dict(max_iter=300000)
#: The window criterion: the widest range of steps where one Φ holds to rms ln P ≤ 0.1.
ANALYSIS = dict(max_rms_log=0.1, min_gap=0.0, min_points=4)
#: The double-size copy (every length doubled) of the seed-0 run at CHECK_KMAX that checks
#: the extrapolation to infinite bead resolution.
DOUBLE_COPY = dict(n_fibers=20, n_beads=2000, zeta_rms=6.0, kmin=1, kappa=2000.0)
#: The check's k_max (the highest of the table's: the steepest shapes).
CHECK_KMAX = 40
#: How far the copy's local Φ may differ from the predicted one at a confirmed step.
CHECK_TOLERANCE = 0.05
#: The stress-relative force tolerance (max bead force ≤ F_TOL_REL · P σ) of a better-relaxed
#: copy; where the record has one, it is compared instead of the absolute-tolerance one.
F_TOL_REL = 0.002
#: The shipped per-step record of the double-size copies, relative to the package.
CHECKS = "data/phi_num_checks.csv"


def protocol_for(alpha: float, *, protocol: dict | None = None, deep: dict | None = None,
                 deep_alphas=None) -> dict:
    """The compression protocol of the table's runs at ``alpha`` (a new dict): ``deep``
    (default DEEP_PROTOCOL) at the α in ``deep_alphas`` (default DEEP_ALPHAS), else
    ``protocol`` (default PROTOCOL).

    Examples
    --------
    >>> protocol_for(2.0)["n_steps"], protocol_for(5.0)["n_steps"]
    (16, 19)
    """
    deep_alphas = DEEP_ALPHAS if deep_alphas is None else deep_alphas
    if float(alpha) in {float(a) for a in deep_alphas}:
        return dict(DEEP_PROTOCOL if deep is None else deep)
    return dict(PROTOCOL if protocol is None else protocol)


@functools.lru_cache(maxsize=2)
def _package_csv(name: str) -> pd.DataFrame:
    """A CSV of the package's data (the table or the record), read once."""
    with resources.files("fiberlab").joinpath(name).open("rb") as f:
        return pd.read_csv(f)


def _read() -> pd.DataFrame:
    return _package_csv(TABLE)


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


#: How far beyond an end of the measured α range an α still counts as that end (a design
#: solved to α = 4 lands at 4 + 2e-6; Φ changes by about 1e-5 over it).
ALPHA_ROUNDING = 1e-4


def phi_num(alpha: float, *, kmax: int = 40, table: pd.DataFrame | None = None) -> Estimate:
    """Φ_num at ``alpha`` (linear between the measured α), with its standard error.

    Parameters
    ----------
    alpha : float
        Roughness exponent, inside the measured range (up to ALPHA_ROUNDING beyond its
        ends counts as the end).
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
    missing = t[(t["kmax"] == int(kmax)) & t["phi"].isna()]["alpha"]
    # an optimiser's α at an end of the range lands its tolerance beyond it (4 + 2e-6)
    if a[0] - ALPHA_ROUNDING <= alpha <= a[-1] + ALPHA_ROUNDING:
        alpha = float(np.clip(alpha, a[0], a[-1]))
    if not (a[0] <= alpha <= a[-1]):
        past = missing[missing > a[-1]] if alpha > a[-1] else missing[missing < a[0]]
        if len(past):
            raise ValueError(
                f"Φ_num is withheld at α = {', '.join(f'{x:g}' for x in sorted(past))} (k_max = "
                f"{kmax}; its verdict says why); it has a value at α = {a[0]:g}–{a[-1]:g} only"
            )
        raise ValueError(
            f"α = {alpha:g} is outside the α range where Φ_num was measured at k_max = {kmax} "
            f"({a[0]:g}–{a[-1]:g})"
        )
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


# ---------------------------------------------------------------------------- local Φ profiles


def _read_profiles() -> pd.DataFrame:
    return _package_csv(PROFILES)


def load_profiles() -> pd.DataFrame:
    """The shipped per-step record of the Φ_num runs, as a new DataFrame.

    One row per (α, k_max, seed, step) of a production run: ``D_over_D0``, the gap per
    layer ``d`` and the stack's realised ⟨ζ0²⟩^½ ``zeta_rms`` (both in σ), ``P2d``, ``P_ref``
    and ``P_self`` (ε/σ²) of the 1000-bead run, its local Φ ``phi_local`` and
    ``phi_local_inf``, the local Φ extrapolated to infinite bead resolution with the run's
    half-size copy (NaN where the copy did not converge).  Written by
    ``python pipelines/phi_num.py --stage table --ship``, which tabulates the shipped table
    from it; the runs themselves are not kept.

    Examples
    --------
    >>> p = load_profiles()
    >>> {"alpha", "kmax", "seed", "d", "zeta_rms", "phi_local_inf"} <= set(p.columns)
    True
    """
    return _read_profiles().copy()


@dataclass(frozen=True)
class LocalPhi:
    """Φ along the compression, at gaps per layer d/⟨ζ0²⟩^½ (arrays of one shape).

    Attributes
    ----------
    phi : ndarray
        Seed mean of the local Φ (extrapolated to infinite bead resolution), linear in α
        between the measured α and in ln(d/⟨ζ0²⟩^½) between the steps.
    stderr : ndarray
        Its standard error over the seeds (between two measured α, the two means' errors
        weighted and added in quadrature); NaN where an α has a single seed.
    std : ndarray
        The seeds' spread (standard deviation): how far one stack of the table's size
        scatters around ``phi``.
    inside : ndarray of bool
        Where every seed at the neighbouring α was simulated; outside, each seed's profile is
        held at its own nearest measured value before the mean: not a measurement.
    n_seeds : int
        Seeds averaged (the fewest of the neighbouring α).
    d_over_zeta_range : tuple
        The range where ``inside`` holds.
    confirmed : ndarray of bool
        Where the double-size copy at each neighbouring α confirms the extrapolation
        (:func:`confirmed_steps`): between two consecutive confirmed steps, or at one, at the
        seeds' mean gap of each step.  False also where a neighbouring α has no check.
    """

    phi: np.ndarray
    stderr: np.ndarray
    std: np.ndarray
    inside: np.ndarray
    n_seeds: int
    d_over_zeta_range: tuple
    confirmed: np.ndarray


def _seed_curves(p: pd.DataFrame, alpha: float, kmax: int) -> list:
    """[(ln d/ζ ascending, local Φ_∞)] per seed at one measured α."""
    g = p[(p["alpha"] == alpha) & (p["kmax"] == kmax)]
    out = []
    for _, s in g.groupby("seed"):
        s = s[np.isfinite(s["phi_local_inf"]) & (s["d"] > 0)]
        if len(s) < 2:
            continue
        y = np.log(s["d"].to_numpy(float) / s["zeta_rms"].to_numpy(float))
        o = np.argsort(y)
        out.append((y[o], s["phi_local_inf"].to_numpy(float)[o]))
    return out


_SPLIT: dict = {}


def _split(p: pd.DataFrame) -> dict:
    """The seed curves of one record, computed once per record object (a design calls
    :func:`local_phi` thousands of times)."""
    hit = _SPLIT.get(id(p))
    if hit is None or hit[0] is not p:
        _SPLIT.clear()
        hit = _SPLIT[id(p)] = (p, {})
    return hit[1]


def _table_alphas(kmax: int) -> list:
    """The α of the shipped table's rows at ``kmax``, with a value or withheld."""
    t = _read()
    return sorted(float(a) for a in t.loc[t["kmax"] == int(kmax), "alpha"])


def profile_alphas(kmax: int = 40, *, profiles: pd.DataFrame | None = None) -> list:
    """The α at which the record has usable local-Φ profiles at ``kmax`` (ascending).

    With the shipped record (``profiles`` None), only those below the first α of the
    shipped table at ``kmax`` that the record lacks: the local Φ is not interpolated across
    an α that was simulated but is not in the record (at k_max 30 the record can hold
    α = 2–3 and 5 while 3.5 and 4 are still the table's older runs)."""
    p = _read_profiles() if profiles is None else profiles
    cache = _split(p)
    key = ("alphas", int(kmax), profiles is None)
    if key not in cache:
        have = sorted(float(a) for a in p.loc[p["kmax"] == int(kmax), "alpha"].unique()
                      if _cached_curves(p, float(a), int(kmax)))  # fmt: skip
        if profiles is None and have:
            lacking = [a for a in _table_alphas(kmax) if a > have[0] and a not in have]
            have = [a for a in have if not lacking or a < lacking[0]]
        cache[key] = have
    return cache[key]


def _cached_curves(p: pd.DataFrame, alpha: float, kmax: int) -> list:
    cache = _split(p)
    if (alpha, kmax) not in cache:
        cache[(alpha, kmax)] = _seed_curves(p, alpha, kmax)
    return cache[(alpha, kmax)]


def _confirmed_spans(p: pd.DataFrame, checks, alpha: float, kmax: int) -> list:
    """[(lo, hi)] in ln d/ζ where the check at ``alpha`` confirms consecutive steps (or one);
    computed for every α of the record at once, cached per record, k_max and checks object."""
    if checks is None or not len(checks):
        return []
    cache = _split(p)
    key = ("confirmed", kmax, id(checks))
    hit = cache.get(key)
    if hit is None or hit[0] is not checks:
        steps = confirmed_steps(extrapolation_check(p, checks))
        spans = {}
        for a, ok in steps.items():
            g = p[(p["alpha"] == a) & (p["kmax"] == kmax) & np.isfinite(p["phi_local_inf"])
                  & (p["d"] > 0)]  # fmt: skip
            y = np.log(g["d"] / g["zeta_rms"]).groupby(g["step"]).mean()
            spans[a] = []
            for st in sorted(ok):
                if st not in y.index:
                    continue
                nxt = st + 1 if st + 1 in ok and st + 1 in y.index else st
                spans[a].append((min(y[st], y[nxt]), max(y[st], y[nxt])))
        hit = cache[key] = (checks, spans)
    return hit[1].get(alpha, [])


def _in_spans(y: np.ndarray, spans: list) -> np.ndarray:
    ok = np.zeros(y.shape, bool)
    for lo, hi in spans:
        ok |= (y >= lo - 1e-9) & (y <= hi + 1e-9)
    return ok


def _at_alpha(curves: list, y: np.ndarray):
    vals = np.array([np.interp(y, cy, cv) for cy, cv in curves])
    lo = max(cy[0] for cy, _ in curves)
    hi = min(cy[-1] for cy, _ in curves)
    n = len(curves)
    std = vals.std(axis=0, ddof=1) if n > 1 else np.full(y.shape, np.nan)
    return vals.mean(axis=0), std, (lo, hi), n


def local_phi(alpha: float, d_over_zeta, *, kmax: int = 40,
              profiles: pd.DataFrame | None = None,
              checks: pd.DataFrame | None = None) -> LocalPhi:
    """The local Φ of the Φ_num runs at ``alpha`` and gaps per layer ``d_over_zeta``
    (= d/⟨ζ0²⟩^½): the compression-dependent alternative to :func:`phi_num`'s one Φ per α.

    Mean field fails where the gap is of the order of ⟨ζ0²⟩^½ and the local Φ drifts
    inside each run's window (docs/simulations.md, "Local Φ"); this carries the drift
    instead of averaging it away.

    Parameters
    ----------
    alpha : float
        Inside the α range the profiles were measured at (linear between them).
    d_over_zeta : array_like
        Gap per layer over the fibers' ⟨ζ0²⟩^½.
    kmax : int
        Highest clamped mode of the simulated fibers.
    profiles : DataFrame, optional
        Instead of the shipped record (same columns as :func:`load_profiles`; read once per
        object, so do not modify it between calls).
    checks : DataFrame, optional
        The double-size copies that mark where the local Φ is ``confirmed`` (same columns as
        :func:`load_checks`); by default the shipped ones with the shipped record, none with
        another ``profiles``.

    Raises
    ------
    ValueError
        When no profile was recorded at that k_max, or ``alpha`` lies outside the measured
        α; the message says which α are there.
    """
    p = _read_profiles() if profiles is None else profiles
    if checks is None and profiles is None:
        checks = _read_checks()
    have = profile_alphas(kmax, profiles=profiles)
    y = np.log(np.asarray(d_over_zeta, float))
    if not have:
        raise ValueError(f"no local-Φ profile recorded at k_max = {kmax}")
    if not (have[0] <= alpha <= have[-1]):
        raise ValueError(f"α = {alpha:g} is outside the α where local-Φ profiles were recorded "
                         f"at k_max = {kmax} ({', '.join(f'{a:g}' for a in have)})")
    i = int(np.searchsorted(have, alpha))
    lo, hi = have[max(i - 1, 0)], have[min(i, len(have) - 1)]
    if alpha in have:
        lo = hi = alpha
    parts = [_at_alpha(_cached_curves(p, a, int(kmax)), y) for a in dict.fromkeys((lo, hi))]
    w = 0.0 if hi == lo else (alpha - lo) / (hi - lo)
    if len(parts) == 1:
        parts = parts * 2
    (m0, s0, r0, n0), (m1, s1, r1, n1) = parts
    n = min(n0, n1)
    std = (1 - w) * s0 + w * s1
    # the two α are independent runs: their means' errors add in quadrature
    stderr = (np.sqrt(((1 - w) * s0) ** 2 / n0 + (w * s1) ** 2 / n1) if lo != hi
              else s0 / np.sqrt(n0))  # fmt: skip
    rng = (max(r0[0], r1[0]), min(r0[1], r1[1]))
    confirmed = np.ones(y.shape, bool)
    for a in dict.fromkeys((lo, hi)):
        confirmed &= _in_spans(y, _confirmed_spans(p, checks, float(a), int(kmax)))
    return LocalPhi(
        phi=(1 - w) * m0 + w * m1, stderr=stderr, std=std,
        inside=(y >= rng[0] - 1e-12) & (y <= rng[1] + 1e-12), n_seeds=n,
        d_over_zeta_range=(float(np.exp(rng[0])), float(np.exp(rng[1]))), confirmed=confirmed,
    )  # fmt: skip


# ------------------------------------------------------------- the scale test from the records


def load_checks() -> pd.DataFrame:
    """The shipped per-step record of the double-size copies, as a new DataFrame.

    One row per (α, k_max, seed, bead count, ``f_tol_rel``, step): the copy's ``D_over_D0``,
    ``d``, ``P2d``, ``P_ref``, ``P_self``, its local Φ ``phi_local``, the residual force
    ``f_max`` and the ``iterations`` it took (``f_tol_rel`` 0: the absolute tolerance alone).

    Examples
    --------
    >>> c = load_checks()
    >>> {"alpha", "n_beads", "step", "phi_local", "f_max"} <= set(c.columns)
    True
    """
    return _read_checks().copy()


def _scale_run(profiles: pd.DataFrame, alpha, kmax: int) -> pd.DataFrame:
    """The scale test's run at ``alpha`` (seed 0): its steps where it and its half-size copy
    converged, with the copy's local Φ (``phi_local_500``), which the record keeps as
    2 Φ_1000 − Φ_∞."""
    r = profiles[(profiles["alpha"] == alpha) & (profiles["kmax"] == kmax)
                 & (profiles["seed"] == 0) & (profiles["status"] == "converged")]  # fmt: skip
    r = r[np.isfinite(r["phi_local_inf"]) & np.isfinite(r["phi_local"])]
    r = r[["step", "D_over_D0", "phi_local", "phi_local_inf"]].rename(
        columns={"phi_local": "phi_local_1000"})
    return r.assign(phi_local_500=2 * r["phi_local_1000"] - r["phi_local_inf"])


def _double_copies(checks: pd.DataFrame, kmax: int, n_beads: int, f_tol_rel: float) -> dict:
    """α → the double-size copy's converged steps (``step``, ``phi_local_2000``): the
    stress-relative run where there is one (``f_tol_rel`` preferred), else the absolute one."""
    if checks is None or checks.empty:
        return {}
    c = checks[(checks["kmax"] == kmax) & (checks["seed"] == 0)
               & (checks["n_beads"] == n_beads)
               & (checks["status"] == "converged") & np.isfinite(checks["phi_local"])]  # fmt: skip
    found = {}
    for a, g in c.groupby("alpha"):
        tols = set(g["f_tol_rel"])
        rel = sorted(t for t in tols if t > 0)
        tol = f_tol_rel if f_tol_rel in tols else (rel[0] if rel else 0.0)
        found[float(a)] = g[g["f_tol_rel"] == tol][["step", "D_over_D0", "phi_local",
                                                    "f_tol_rel"]].rename(
            columns={"phi_local": "phi_local_2000", "D_over_D0": "D_over_D0_2000"})
    return found


def _join(run: pd.DataFrame, copy: pd.DataFrame) -> pd.DataFrame:
    """A run's steps beside its double-size copy's, on the step, which the same protocol
    puts at the same D/D0 (refused when it does not: a copy run with other steps)."""
    m = run.merge(copy, on="step")
    if not np.allclose(m["D_over_D0"], m["D_over_D0_2000"], rtol=1e-9, atol=0):
        raise ValueError("a double-size copy's steps lie at other D/D0 than its stack's: it "
                         "was not run with the production protocol")
    return m.drop(columns="D_over_D0_2000")


def _read_checks() -> pd.DataFrame:
    return _package_csv(CHECKS)


def _records(profiles, checks):
    return (_read_profiles() if profiles is None else profiles,
            _read_checks() if checks is None else checks)  # fmt: skip


def scale_test(profiles: pd.DataFrame | None = None, checks: pd.DataFrame | None = None, *,
               kmax: int = CHECK_KMAX, n_beads: int = DOUBLE_COPY["n_beads"],
               f_tol_rel: float = F_TOL_REL) -> pd.DataFrame:
    """The scale test from the records: per α and step (seed 0, ``kmax``) the local Φ of a
    stack (``phi_local_small``) and of its 2× copy (``phi_local_big``) and their ``ratio``,
    for the pairs ``sizes`` "500/1000" (every recorded α) and "1000/2000" (where ``checks``
    has the double-size copy of ``n_beads``).

    ``profiles`` and ``checks`` default to the shipped records (an empty ``checks``: none).
    """
    profiles, checks = _records(profiles, checks)
    rows = []
    large = _double_copies(checks, kmax, n_beads, f_tol_rel)
    for a in sorted(profiles["alpha"].unique()) if len(profiles) else []:
        r = _scale_run(profiles, a, kmax)
        if r.empty:
            continue
        pairs = [("500/1000", r.assign(phi_local_small=r["phi_local_500"],
                                       phi_local_big=r["phi_local_1000"]))]  # fmt: skip
        if float(a) in large:
            h = _join(r, large[float(a)])
            pairs.append(("1000/2000", h.assign(phi_local_small=h["phi_local_1000"],
                                                phi_local_big=h["phi_local_2000"])))  # fmt: skip
        for sizes, m in pairs:
            m = m[["step", "D_over_D0", "phi_local_small", "phi_local_big"]].copy()
            m.insert(0, "sizes", sizes)
            m.insert(0, "alpha", float(a))
            m["ratio"] = m["phi_local_big"] / m["phi_local_small"]
            rows.append(m)
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def extrapolation_check(profiles: pd.DataFrame | None = None,
                        checks: pd.DataFrame | None = None, *, kmax: int = CHECK_KMAX,
                        n_beads: int = DOUBLE_COPY["n_beads"],
                        f_tol_rel: float = F_TOL_REL) -> pd.DataFrame:
    """Where ``checks`` has a double-size copy: its local Φ (``phi_local_2000``) against the
    one the (500, 1000) pair of the record predicts for it under the 1/size law,
    ``predicted_2000`` = (3 Φ_1000 − Φ_500)/2, and their ``deviation`` (predicted/measured
    − 1), per α and step (seed 0, ``kmax``).

    ``profiles`` and ``checks`` default to the shipped records (an empty ``checks``: none).

    Raises
    ------
    ValueError
        When a copy's steps lie at other D/D0 than its stack's.
    """
    profiles, checks = _records(profiles, checks)
    rows = []
    for a, h in _double_copies(checks, kmax, n_beads, f_tol_rel).items():
        m = _join(_scale_run(profiles, a, kmax), h)
        if m.empty:
            continue
        m.insert(0, "alpha", a)
        m["predicted_2000"] = (3 * m["phi_local_1000"] - m["phi_local_500"]) / 2
        m["deviation"] = m["predicted_2000"] / m["phi_local_2000"] - 1
        rows.append(m[["alpha", "step", "D_over_D0", "phi_local_500", "phi_local_1000",
                       "phi_local_2000", "predicted_2000", "deviation", "phi_local_inf",
                       "f_tol_rel"]])  # fmt: skip
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def confirmed_steps(check: pd.DataFrame | None = None, *,
                    tolerance: float = CHECK_TOLERANCE) -> dict:
    """α → the steps where the double-size copy confirms the extrapolated local Φ within
    ``tolerance`` (``check``: :func:`extrapolation_check`, default the shipped one's).

    Steps, not D/D0: every run of the table at one α follows the same protocol
    (:func:`protocol_for`), so a step is the same D/D0 at every k_max and seed.  An α
    absent from the result has no check.

    Examples
    --------
    >>> ok = confirmed_steps()
    >>> sorted(ok[2.0]) == list(range(1, 17))  # at α = 2 every compressed step
    True
    """
    check = extrapolation_check() if check is None else check
    if check is None or not len(check):
        return {}
    good = check[np.abs(check["deviation"]) <= tolerance]
    return {float(a): set(good.loc[good["alpha"] == a, "step"].astype(int))
            for a in sorted(set(check["alpha"]))}  # fmt: skip


# ------------------------------------------------------------------ Φ_num's conventions, measured

#: The thickness one fiber layer adds at zero force, σ_c = 2^(1/6) σ (the WCA range,
#: ``fiberlab.sim.forces.CONTACT_DIAMETER``): the wall gap per layer is d + σ_c.
SIGMA_C = 2.0 ** (1.0 / 6.0)
#: The gap the table's Φ_num is fitted on (``fiberlab.sim.protocol``).
GAP_CONVENTION = "thin-fiber gap per layer d: the wall gap per layer less σ_c = 1.122 σ (WCA range)"
#: The table's window, in short (its ``criterion`` column gives it in full).
WINDOW = "deep: the mean-field criterion among the steps the 2000-bead copy confirms"
#: The fixed window of the ``*_fixed`` columns (D/D0, both ends inclusive).
FIXED_WINDOW = (0.1, 0.4)
#: How the bead resolution enters every value of the table.
RESOLUTION = "extrapolated to infinite bead resolution, 2 Φ(1000 beads) − Φ(500 beads) per step"
#: The Φ values of :func:`convention_runs` beside the table's ``phi`` (a seed mean ± s.e.
#: each in :func:`conventions`, whose ``phi_fixed`` also counts its seeds).
VALUE_COLUMNS = ["phi_fixed", "phi_raw_gap", "phi_raw_gap_fixed", "phi_1000", "phi_fixed_1000",
                 "phi_raw_gap_1000", "phi_raw_gap_fixed_1000"]  # fmt: skip
#: The columns :func:`with_conventions` adds to the table.
CONVENTION_COLUMNS = [
    "gap_convention", "window", "resolution", "fixed_window",
    "phi_fixed", "phi_fixed_stderr", "n_seeds_fixed", "fixed_window_confirmed",
    "phi_raw_gap", "phi_raw_gap_stderr", "phi_raw_gap_fixed", "phi_raw_gap_fixed_stderr",
    "phi_fixed_1000", "phi_fixed_1000_stderr", "phi_raw_gap_1000", "phi_raw_gap_1000_stderr",
    "phi_raw_gap_fixed_1000", "phi_raw_gap_fixed_1000_stderr",
]  # fmt: skip


#: The record's columns the conventions are computed from.
_RUN_COLUMNS = ("alpha", "kmax", "seed", "step", "D_over_D0", "d", "zeta_rms", "P2d", "P_ref",
                "P_self", "status", "phi_local_inf")  # fmt: skip


def _need(frame, columns, what: str):
    """ValueError naming what ``frame`` (a DataFrame, ``what``) lacks of ``columns``."""
    if not isinstance(frame, pd.DataFrame):
        raise ValueError(f"{what} must be a DataFrame, got {type(frame).__name__}")
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{what} lacks the column(s) {', '.join(missing)}")
    if frame.empty:
        raise ValueError(f"{what} has no rows")


def _extrapolated_run(t: pd.DataFrame) -> pd.DataFrame:
    """One run of the record as the table fits it: P2d = P_ref + Φ_∞ P_self, the steps
    without an extrapolated Φ kept but unconverged (so that they bar a window across them,
    as in ``pipelines/phi_num.py``'s ``runs_from_record``)."""
    has = np.isfinite(t["phi_local_inf"]).to_numpy()
    return t.assign(P2d=t["P_ref"] + t["phi_local_inf"] * t["P_self"],
                    status=np.where(has, t["status"], "no extrapolation"))  # fmt: skip


def raw_gap_p_self(run: pd.DataFrame, *, system: dict | None = None) -> np.ndarray:
    """P_self (ε/σ²) of one recorded run at the raw wall gap per layer, d + σ_c, with first
    contact at d0 + σ_c: the convention the table does not use, for comparison.

    The run's stack is rebuilt from ``system`` (default PRODUCTION) with the run's α, k_max
    and seed, and P_self is computed from its realised spectrum as the record's was; P_ref
    needs no such change, since 192 κ d0 (D0 − D)/(D0 λ⁴) = 192 κ (D0 − D)/(𝒩 λ⁴) is the
    same in either gap.

    Raises
    ------
    ValueError
        When the rebuilt stack is not the record's (its realised ⟨ζ0²⟩^½ differs).
    """
    from .sim.systems import pld_stack, realised_spectrum
    from .theory import p_self_2d

    _need(run, _RUN_COLUMNS, "run")
    if len(run.groupby(["alpha", "kmax", "seed"])) != 1:
        raise ValueError("run holds more than one (α, k_max, seed): pass one run's steps")
    system = PRODUCTION if system is None else system
    first = run.iloc[0]
    stack = pld_stack(alpha=float(first["alpha"]), kmax=int(first["kmax"]),
                      seed=int(first["seed"]), **system)  # fmt: skip
    q, z, _ = realised_spectrum(stack)
    if not np.isclose(np.sqrt(z.sum()), first["zeta_rms"], rtol=1e-9, atol=0):
        raise ValueError(f"α = {first['alpha']:g}, k_max {first['kmax']}, seed {first['seed']}: "
                         f"the rebuilt stack has ⟨ζ0²⟩^½ {np.sqrt(z.sum()):.6g} σ, the record "
                         f"{first['zeta_rms']:.6g} σ (other settings than {system})")
    d = run["d"].to_numpy(float)
    d0 = float(d[np.argmax(run["D_over_D0"].to_numpy(float))])  # step 0: first contact
    ok = (d > 0) & (d <= d0 * (1 + 1e-12)) & np.isfinite(run["P_self"].to_numpy(float))
    out = np.full(d.shape, np.nan)
    if ok.any():
        out[ok] = p_self_2d(np.minimum(d[ok], d0) + SIGMA_C, q=q, z=z, kappa=stack.kappa,
                            d0=d0 + SIGMA_C)  # fmt: skip
    return out


def _fit_or_nan(table, d_over_d0):
    from .sim.analysis import fit_phi

    try:
        return fit_phi(table, d_over_d0=d_over_d0).phi
    except ValueError:  # fewer than 2 steps in the window
        return np.nan


def _in_window(table: pd.DataFrame, window) -> np.ndarray:
    r = table["D_over_D0"].to_numpy(float)
    return ((r >= window[0] * (1 - 1e-9)) & (r <= window[1] * (1 + 1e-9))
            & (table["status"] == "converged").to_numpy())  # fmt: skip


def convention_runs(profiles: pd.DataFrame | None = None, checks: pd.DataFrame | None = None,
                    *, raw_gap: bool = True, system: dict | None = None,
                    analysis: dict | None = None) -> pd.DataFrame:
    """Φ of every recorded run in each convention: one row per (α, k_max, seed).

    ``phi`` is the table's: fitted on the run extrapolated to infinite bead resolution, on
    the thin-fiber gap, in the mean-field window (ANALYSIS) among the steps the 2000-bead
    copy confirms (:func:`confirmed_steps`; ``window_lo``, ``window_hi``: its D/D0, NaN
    where the run has none).  ``phi_fixed`` fits every step in FIXED_WINDOW instead,
    confirmed or not (``fixed_confirmed``: how many of its ``fixed_steps`` the copy
    confirms).  The ``_1000`` columns are the same fits on the 1000-bead run alone (its
    mean-field window with every step allowed, as the table's ``phi_1000``).  With
    ``raw_gap``, the ``phi_raw_gap…`` columns refit the same windows with P_self at the raw
    wall gap (:func:`raw_gap_p_self`; it rebuilds each stack, about 2 s a run).

    ``profiles`` and ``checks`` default to the shipped records, ``system`` (the stacks'
    settings) to PRODUCTION and ``analysis`` (the window criterion) to ANALYSIS.
    """
    from .sim.analysis import mean_field_window

    p, c = _records(profiles, checks)
    _need(p, _RUN_COLUMNS, "profiles")
    confirmed = confirmed_steps(extrapolation_check(p, c)) if len(c) else {}
    rule = ANALYSIS if analysis is None else analysis
    criterion = dict(max_rms_log=rule["max_rms_log"], min_points=rule["min_points"],
                     min_gap=rule["min_gap"])  # fmt: skip
    rows = []
    for (a, k, s), t in p.groupby(["alpha", "kmax", "seed"]):
        t = t.sort_values("step").reset_index(drop=True)
        steps = confirmed.get(float(a))
        allowed = None if steps is None else t["step"].isin(steps).to_numpy()
        raw_ps = raw_gap_p_self(t, system=system) if raw_gap else None
        row = {"alpha": float(a), "kmax": int(k), "seed": int(s)}
        fixed = _in_window(t, FIXED_WINDOW)
        row.update(fixed_steps=int(fixed.sum()),
                   fixed_confirmed=int((fixed & (True if allowed is None else allowed)).sum()))
        # (suffix, the run as fitted, the steps its window may hold)
        for sfx, run, ok in (("", _extrapolated_run(t), allowed), ("_1000", t, None)):
            window = mean_field_window(run, allowed=ok, **criterion)
            row[f"phi{sfx}"] = np.nan if window is None else _fit_or_nan(
                run if ok is None else run[ok], window)
            row[f"window_lo{sfx}"], row[f"window_hi{sfx}"] = window or (np.nan, np.nan)
            row[f"phi_fixed{sfx}"] = _fit_or_nan(run, FIXED_WINDOW)
            if raw_gap:
                raw = run.assign(P_self=raw_ps)
                row[f"phi_raw_gap{sfx}"] = np.nan if window is None else _fit_or_nan(
                    raw if ok is None else raw[ok], window)
                row[f"phi_raw_gap_fixed{sfx}"] = _fit_or_nan(raw, FIXED_WINDOW)
        rows.append(row)
    return pd.DataFrame(rows)


def _mean_se(x: pd.Series):
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return np.nan, np.nan, 0
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(n)) if n > 1 else np.nan, n


def conventions(profiles: pd.DataFrame | None = None, checks: pd.DataFrame | None = None,
                *, raw_gap: bool = True, system: dict | None = None,
                analysis: dict | None = None) -> pd.DataFrame:
    """The table's conventions and what Φ_num is in the others: one row per (α, k_max) of
    the record, the columns CONVENTION_COLUMNS (seed mean ± s.e. of :func:`convention_runs`)
    beside ``alpha``, ``kmax``, ``phi`` and ``n_seeds`` (the table's own value, recomputed).

    Examples
    --------
    >>> c = conventions(raw_gap=False)
    >>> r = c[(c["alpha"] == 3.0) & (c["kmax"] == 40)].iloc[0]
    >>> int(r["n_seeds"]), int(r["n_seeds_fixed"]), r["fixed_window"]
    (2, 4, 'D/D0 0.1–0.4')
    """
    runs = convention_runs(profiles, checks, raw_gap=raw_gap, system=system, analysis=analysis)
    rows = []
    for (a, k), g in runs.groupby(["alpha", "kmax"]):
        phi, _, n = _mean_se(g["phi"])
        phi_1000, _, _ = _mean_se(g["phi_1000"])
        fixed, fixed_se, n_fixed = _mean_se(g["phi_fixed"])
        row = {"alpha": float(a), "kmax": int(k), "phi": phi, "n_seeds": n, "phi_1000": phi_1000,
               "gap_convention": GAP_CONVENTION, "window": WINDOW, "resolution": RESOLUTION,
               "fixed_window": f"D/D0 {FIXED_WINDOW[0]:g}–{FIXED_WINDOW[1]:g}",
               "phi_fixed": fixed, "phi_fixed_stderr": fixed_se, "n_seeds_fixed": n_fixed,
               "fixed_window_confirmed": f"{int(g['fixed_confirmed'].min())} of "
                                         f"{int(g['fixed_steps'].max())} steps"}  # fmt: skip
        for col in VALUE_COLUMNS:
            if col in ("phi_fixed", "phi_1000"):
                continue
            m, se, _ = _mean_se(g[col]) if col in g else (np.nan, np.nan, 0)
            row.update({col: m, f"{col}_stderr": se})
        rows.append(row)
    return pd.DataFrame(rows).sort_values(["kmax", "alpha"]).reset_index(drop=True)


def with_conventions(table: pd.DataFrame, profiles: pd.DataFrame | None = None,
                     checks: pd.DataFrame | None = None, *, system: dict | None = None,
                     analysis: dict | None = None, conv: pd.DataFrame | None = None
                     ) -> pd.DataFrame:  # fmt: skip
    """``table`` (one row per α, k_max) with the columns CONVENTION_COLUMNS of
    :func:`conventions` (``conv``, computed from the records when None), replaced where it
    had them; a row the record does not hold keeps the text columns and NaN values.  What
    ``pipelines/phi_num.py`` calls on the table it ships."""
    _need(table, ("alpha", "kmax"), "table")
    if conv is None:
        conv = conventions(profiles, checks, system=system, analysis=analysis)
    _need(conv, ("alpha", "kmax", *CONVENTION_COLUMNS), "conv")
    base = table.drop(columns=[c for c in CONVENTION_COLUMNS if c in table])
    out = base.merge(conv[["alpha", "kmax", *CONVENTION_COLUMNS]], on=["alpha", "kmax"],
                     how="left")  # fmt: skip
    for col, text in (("gap_convention", GAP_CONVENTION), ("window", WINDOW),
                      ("resolution", RESOLUTION),
                      ("fixed_window", f"D/D0 {FIXED_WINDOW[0]:g}–{FIXED_WINDOW[1]:g}")):
        out[col] = out[col].fillna(text)
    return out


#: The columns of :func:`conventions_markdown`: (column, window, gap, resolution).
MARKDOWN_COLUMNS = [
    ("phi", "deep", "thin-fiber", "∞"),
    ("phi_fixed", "0.1–0.4", "thin-fiber", "∞"),
    ("phi_1000", "deep", "thin-fiber", "1000"),
    ("phi_fixed_1000", "0.1–0.4", "thin-fiber", "1000"),
    ("phi_raw_gap", "deep", "raw", "∞"),
    ("phi_raw_gap_fixed", "0.1–0.4", "raw", "∞"),
    ("phi_raw_gap_1000", "deep", "raw", "1000"),
    ("phi_raw_gap_fixed_1000", "0.1–0.4", "raw", "1000"),
]


def conventions_markdown(conv: pd.DataFrame) -> str:
    """The comparison of conventions as a markdown table (seed means; the first column is
    the shipped table's Φ_num), one row per (k_max, α) of :func:`conventions`."""
    _need(conv, ("alpha", "kmax", "n_seeds", "n_seeds_fixed",
                 *(c for c, *_ in MARKDOWN_COLUMNS)), "conv")  # fmt: skip
    head = ["k_max", "α"] + [f"{w}, {g}, {r}" for _c, w, g, r in MARKDOWN_COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in conv.sort_values(["kmax", "alpha"], ascending=[False, True]).itertuples():
        cells = []
        for col, *_ in MARKDOWN_COLUMNS:
            v = getattr(r, col)
            cells.append("—" if not np.isfinite(v) else f"{v:.2f}")
        seeds = f" ({r.n_seeds} of {r.n_seeds_fixed} seeds)" if r.n_seeds < r.n_seeds_fixed else ""
        cells[0] += seeds
        lines.append(f"| {r.kmax} | {r.alpha:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    """``python -m fiberlab.phi_num conventions [--ship]``: the comparison of conventions
    from the shipped records (about 3 minutes of one core: every stack is rebuilt for the
    raw gap), printed as markdown; ``--ship`` writes the CONVENTION_COLUMNS into the
    shipped table (``fiberlab/data/phi_num.csv``, the table's other columns unchanged)."""
    import argparse
    from pathlib import Path

    ap = argparse.ArgumentParser(prog="python -m fiberlab.phi_num",
                                 description="Φ_num in the conventions the paper does not fix")
    ap.add_argument("what", choices=["conventions"])
    ap.add_argument("--ship", action="store_true",
                    help="write the convention columns into fiberlab/data/phi_num.csv")
    args = ap.parse_args(argv)
    conv = conventions()
    print(conventions_markdown(conv))
    if args.ship:
        path = Path(__file__).resolve().parent / TABLE
        out = with_conventions(load_table(), conv=conv)
        out.to_csv(path, index=False, float_format="%.6g")  # the pipeline's TABLE_FORMAT
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
