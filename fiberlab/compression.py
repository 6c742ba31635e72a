"""Compression stage: force log → stress P(D) → Φ_exp of P_tot = ρ(P_ref + Φ_exp P_self).

Pure functions over arrays; the log reader is :func:`read_compression_log`, the physics in
:mod:`fiberlab.theory`.  Geometry (paper, physics.md §4): N fibers, 𝒩 = √N per plane,
ρ = √N / L_y planes per metre, d = D/𝒩, P = F/(L_x L_y).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import lmfit
import numpy as np
import pandas as pd

from . import validate
from .errors import FiberlabError, InputError, StageError
from .fitcheck import BOUND_RTOL, fit_problems
from .io.tables import read_log, read_log_records
from .replicates import ReplicateSummary
from .theory import p_ref_2d, self_consistent_eos

__all__ = [
    "PhiBudget",
    "CompressionLog",
    "CompressionRamps",
    "read_compression_log",
    "read_compression_ramps",
    "split_ramps",
    "StackGeometry",
    "stack_geometry",
    "detect_contact",
    "CompressionFit",
    "fit_compression",
    "PeerFit",
    "fit_peer_laws",
    "fit_stress",
    "default_wavelength_m",
    "phi_error_budget",
    "CombinedPhi",
    "combine_phi_exp",
    "COMMON_BUDGET_PARTS",
]


@dataclass(frozen=True, eq=False)
class CompressionLog:
    """Gap and force of one loading ramp of a compression test, ordered by decreasing gap.

    Attributes
    ----------
    lines : ndarray or None
        File line of each row (same order), to say which part of the log was used.
    cycle : int
        Which loading ramp of the log this is (1 = the first).
    n_cycles : int
        Loading ramps found in the log.
    """

    path: object
    gap_m: np.ndarray
    force_N: np.ndarray
    time_s: np.ndarray | None = None
    notes: tuple[str, ...] = ()
    lines: np.ndarray | None = field(default=None, repr=False)
    cycle: int = 1
    n_cycles: int = 1
    #: (force at rest, its noise) in N from an earlier ramp of the same log, for a ramp that
    #: starts in contact; None: measured on this ramp's own pre-contact rows
    baseline: tuple | None = None


@dataclass(frozen=True, eq=False)
class CompressionRamps:
    """Every loading and unloading ramp of a compression log (see :func:`split_ramps`)."""

    path: object
    loading: tuple  # CompressionLog per loading ramp, in order
    unloading: tuple  # (gap_m, force_N) per unloading ramp that follows a loading ramp
    notes: tuple = ()
    description: tuple = ()  # which column was taken for which role
    #: which record of a file of several (sheet, specimen, line range); None: the whole file
    record: str | None = None

    @property
    def n_cycles(self) -> int:
        return len(self.loading)

    def hysteresis(self, i: int) -> float:
        """Fraction of loading ramp i's work that its unloading ramp does not give back:
        (W_load − W_unload) / W_load over their common gap range (NaN without an unloading)."""
        if i >= len(self.unloading) or self.unloading[i] is None:
            return float("nan")
        lo = self.loading[i]
        g_u, f_u = self.unloading[i]
        a, b = max(lo.gap_m.min(), g_u.min()), min(lo.gap_m.max(), g_u.max())
        if not b > a:
            return float("nan")
        grid = np.linspace(a, b, 200)
        # forces from rest: the first ramp's baseline, which later ramps carry
        base = next((r.baseline[0] for r in self.loading if r.baseline is not None), 0.0)
        f_l = np.interp(grid, lo.gap_m[::-1], lo.force_N[::-1]) - base
        order = np.argsort(g_u)
        f_un = np.interp(grid, g_u[order], f_u[order]) - base
        w_l = float(np.trapezoid(f_l, grid))
        return float((w_l - np.trapezoid(f_un, grid)) / w_l) if w_l > 0 else float("nan")


def split_ramps(gap_m, *, min_travel_fraction=0.02):
    """Monotone ramps of a gap signal: ``[(start, stop, direction), ...]``.

    A reversal counts once the gap has moved back from the last extremum by more than
    ``min_travel_fraction`` of its whole range, and by more than 8 standard deviations of its
    row-to-row noise, so that noise on a ramp is not taken for cycles.
    ``direction`` is −1 for a loading ramp (gap decreasing) and +1 for an unloading one;
    ``stop`` is exclusive and each ramp ends at its extremum.
    """
    g = np.asarray(gap_m, float)
    if g.size < 2:
        return [(0, g.size, -1)]
    # never less than 8 standard deviations of the gap's own noise (from its row-to-row
    # steps), so that a noisy ramp is not taken for many cycles
    dg = np.diff(g)
    noise = 1.4826 * float(np.median(np.abs(dg - np.median(dg)))) / np.sqrt(2.0)
    travel = max(min_travel_fraction * float(np.ptp(g)), 8.0 * noise)
    ramps, start, ext, direction = [], 0, 0, 0
    for i in range(1, g.size):
        if direction == 0:
            if abs(g[i] - g[start]) > travel:
                direction = -1 if g[i] < g[start] else 1
                ext = i
            continue
        if (g[i] - g[ext]) * direction > 0:  # further along the ramp
            ext = i
        elif abs(g[i] - g[ext]) > travel:  # turned back for real
            ramps.append((start, ext + 1, direction))
            start, direction = ext, -direction
            ext = i
    ramps.append((start, g.size, direction or -1))
    return ramps


def read_compression_ramps(path, *, D0_m=None, gap_start_m=None, columns=None):
    """Read a compression force log and cut it into its loading and unloading ramps.

    Columns are recognised by name and unit in any common export (:func:`fiberlab.io.tables
    .read_log`), or mapped in ``columns`` (sample.toml's ``[compression.columns]``: role →
    header name or ``{name, unit}``; roles ``gap``, ``displacement``, ``position``, ``force``,
    ``time``).  A ``position`` column that is not mapped is taken as the gap when all its
    values are positive, else as a displacement (and the notes say so).  A displacement log
    is converted with ``gap = gap_start − displacement`` (or ``D0 − displacement`` when only
    D0 is known: the displacement then counts from contact).  Compressive forces logged as
    negative numbers are flipped.

    Raises
    ------
    InputError
        Wrong columns, non-numeric cells, too few rows, a displacement log without
        D0/gap_start, a time column that goes back, a non-positive gap.
    """
    path = validate.path("path", path)
    D0_m = validate.optional_positive("D0_m", D0_m)
    gap_start_m = validate.optional_positive("gap_start_m", gap_start_m)
    columns = validate.mapping("columns", columns)
    table = read_log(path, columns=columns, **_LOG_ROLES)
    return ramps_from_table(table, D0_m=D0_m, gap_start_m=gap_start_m)


#: What a compression log's reader looks for (read_log / read_log_records arguments).
_LOG_ROLES = dict(
    roles=["gap", "displacement", "position", "force", "time"],
    required=[("gap", "displacement", "position"), "force"],
    default_units={"gap": "mm", "displacement": "mm", "position": "mm"},
    section="compression",
)


def read_compression_records(path, *, D0_m=None, gap_start_m=None, columns=None) -> list:
    """Every record of a compression export (a workbook of one specimen per sheet, a text
    file of several tests), each cut into its ramps: one :class:`CompressionRamps` per
    record, in file order, ``.record`` naming it (None for a file of one record).

    Arguments and errors as :func:`read_compression_ramps`; an error in one record names it
    first.  The sheets left out of a workbook (no gap or force columns) are in the first
    record's notes.
    """
    path = validate.path("path", path)
    D0_m = validate.optional_positive("D0_m", D0_m)
    gap_start_m = validate.optional_positive("gap_start_m", gap_start_m)
    columns = validate.mapping("columns", columns)
    records = read_log_records(path, columns=columns, **_LOG_ROLES)
    out = []
    for table in records:
        try:
            ramps = ramps_from_table(table, D0_m=D0_m, gap_start_m=gap_start_m)
        except InputError as exc:
            if table.record is None or exc.reason.startswith(table.record):
                raise
            raise InputError(f"{table.record}: {exc.reason}", path) from exc
        out.append(ramps)
    if records.skipped and out:
        out[0] = replace(out[0], notes=out[0].notes + tuple(records.skipped))
    return out


def ramps_from_table(table, *, D0_m=None, gap_start_m=None) -> CompressionRamps:
    """A compression log's table (:func:`fiberlab.io.tables.read_log`) cut into its loading
    and unloading ramps (see :func:`read_compression_ramps`)."""
    path = table.path
    notes = list(table.notes)
    if "gap" in table:
        gap_col, kind = table["gap"], "gap"
    elif "displacement" in table:
        gap_col, kind = table["displacement"], "displacement"
    else:
        # an instrument's "Position" is the plate gap on some machines and the actuator's
        # travel on others (Instron WaveMatrix): read the wrong way it gives a D0 off by the
        # actuator's offset with no error, so the user says which
        name = table["position"].header
        raise InputError(
            f"column {name!r} could be the gap or the actuator's displacement; say which in "
            f'sample.toml: [compression.columns] gap = "{name}" or displacement = "{name}"',
            path,
        )
    if kind == "gap":
        gap = gap_col.values_si
    else:
        start = gap_start_m if gap_start_m is not None else D0_m
        if start is None:
            raise InputError(
                "displacement-only log: set [compression] gap_start or D0 in sample.toml", path
            )
        disp = gap_col.values_si
        # a compression displacement grows into the stack: either sign convention is used
        if np.median(disp - disp[0]) < 0:
            disp = -disp
        gap = start - (disp - disp[0]) if gap_start_m is not None else start - disp
        notes.append(f"gap computed from displacement ({'gap_start' if gap_start_m else 'D0'})")
    force = table["force"].values_si
    if np.median(force) < 0 and abs(np.min(force)) > abs(np.max(force)):
        force = -force
        notes.append("compressive forces were negative: sign flipped")
    lines = table.lines
    t = table["time"].values_si if "time" in table else None
    if t is not None:
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            raise InputError(
                f"line {lines[back[0] + 1]}: time decreases; a log's time column "
                "must not go backwards",
                path,
            )
    loading, unloading = [], []
    ramps = split_ramps(gap)
    baseline = None
    for j, (a, b, direction) in enumerate(ramps):
        if direction > 0:
            continue
        sl = np.arange(a, b)
        # a hold at one gap (relaxation) is not part of the loading curve: keep the first row
        # of each run of rows that do not move the gap by more than a tenth of a typical step
        steps = np.abs(np.diff(gap[sl]))
        typical = float(np.ptp(gap[sl])) / max(sl.size - 1, 1)  # a hold's rows lower it
        if typical > 0:
            still = np.r_[False, steps <= 0.1 * typical]
            if still.sum() > 0.05 * sl.size:
                notes.append(
                    f"{int(still.sum())} rows at a constant gap (a hold) left out of ramp "
                    f"{len(loading) + 1}"
                )
            sl = sl[~still]
        g, f = gap[sl], force[sl]
        if np.any(g <= 0):
            raise InputError(
                f"gap must be positive (lines {lines[a]}–{lines[b - 1]}; check gap_start/D0 "
                "or the gap column)",
                path,
            )
        if g.size < 10:
            continue
        order = np.argsort(-g, kind="stable")
        ramp = CompressionLog(
            path,
            g[order],
            f[order],
            None if t is None else t[sl][order],
            (),
            lines[sl][order],
            len(loading) + 1,
            baseline=baseline,
        )
        if baseline is None:
            # later ramps may start in contact: the force at rest is the first ramp's
            baseline = rest_state(ramp.force_N)[:2]
        loading.append(ramp)
        nxt = ramps[j + 1] if j + 1 < len(ramps) else None
        unloading.append(
            (gap[nxt[0] : nxt[1]], force[nxt[0] : nxt[1]]) if nxt and nxt[2] > 0 else None
        )
    if not loading:
        raise InputError("no loading ramp of ≥ 10 rows (the gap never decreases for long)", path)
    n = len(loading)
    loading = [replace(lo, n_cycles=n) for lo in loading]
    return CompressionRamps(path, tuple(loading), tuple(unloading), tuple(notes),
                            table.describe(), record=table.record)  # fmt: skip


def read_compression_log(
    path, *, D0_m=None, gap_start_m=None, columns=None, cycle=1
) -> CompressionLog:
    """Read one loading ramp of a compression force log (see :func:`read_compression_ramps`).

    Parameters
    ----------
    cycle : int
        Which loading ramp (1 = the first).  A log with several is cycled: the notes say
        how many ramps it holds and which rows were used, so that a cyclic export is never
        read as one zig-zag curve.

    Raises
    ------
    InputError
        As :func:`read_compression_ramps`, or no such cycle.

    Examples
    --------
    A gap in µm and a load in mN, recognised from the headers and converted to SI:

    >>> import pathlib, tempfile
    >>> from fiberlab import read_compression_log
    >>> folder = tempfile.TemporaryDirectory()
    >>> path = pathlib.Path(folder.name) / "compression.csv"
    >>> loads = [0, 0, 0, 1, 3, 7, 14, 25, 41, 63, 92]
    >>> rows = "".join(f"{g},{f}\\n" for g, f in zip(range(2000, 900, -100), loads))
    >>> _ = path.write_text("Gap (um),Load (mN)\\n" + rows)
    >>> log = read_compression_log(path)
    >>> log.n_cycles, log.gap_m[[0, -1]], log.force_N[-3:]  # m; N
    (1, array([0.002, 0.001]), array([0.041, 0.063, 0.092]))
    >>> folder.cleanup()
    """
    validate.integer("cycle", cycle, 1)
    ramps = read_compression_ramps(path, D0_m=D0_m, gap_start_m=gap_start_m, columns=columns)
    if not 1 <= cycle <= ramps.n_cycles:
        raise InputError(
            f"[compression] cycle = {cycle}: the log holds {ramps.n_cycles} loading ramp(s)",
            path,
        )
    log = ramps.loading[cycle - 1]
    notes = list(ramps.notes)
    if ramps.n_cycles > 1 or any(u is not None for u in ramps.unloading):
        lo, hi = int(log.lines.min()), int(log.lines.max())
        notes.append(
            f"{ramps.n_cycles} loading ramp(s) in the log; ramp {cycle} used (lines {lo}–{hi})"
            + (
                '; set [compression] cycle to choose another, or "all"'
                if ramps.n_cycles > 1
                else ""
            )
        )
    return replace(log, notes=tuple(notes))


@dataclass(frozen=True)
class StackGeometry:
    """Stack geometry in SI: N, 𝒩 (fibers per plane), ρ (planes per metre), plate area."""

    fiber_count: float
    planes_count: float  # 𝒩
    rho_per_m: float
    Lx_m: float
    Ly_m: float


def stack_geometry(
    *,
    Lx_m,
    Ly_m,
    fiber_count=None,
    stack_mass_kg=None,
    linear_density_kg_per_m=None,
    fiber_length_m=None,
    planes=None,
    rho_per_m=None,
    path=None,
) -> StackGeometry:
    """N from ``fiber_count`` or stack mass/(μ L); 𝒩 = √N and ρ = √N/L_y unless overridden.

    Examples
    --------
    A 2.5 g stack of 5 cm fibers of 5 mg/m between 3 cm × 2 cm plates:

    >>> from fiberlab import stack_geometry
    >>> g = stack_geometry(Lx_m=0.03, Ly_m=0.02, stack_mass_kg=2.5e-3,
    ...                    linear_density_kg_per_m=5e-6, fiber_length_m=0.05)
    >>> f"N = {g.fiber_count:.0f}", f"𝒩 = {g.planes_count:.0f}", f"ρ = {g.rho_per_m:.0f} /m"
    ('N = 10000', '𝒩 = 100', 'ρ = 5000 /m')
    """
    if Lx_m is None or Ly_m is None:
        raise StageError("[compression] Lx and Ly are needed for the stress", path)
    Lx_m, Ly_m = validate.positive("Lx_m", Lx_m), validate.positive("Ly_m", Ly_m)
    fiber_count = validate.optional_positive("fiber_count", fiber_count)
    stack_mass_kg = validate.optional_positive("stack_mass_kg", stack_mass_kg)
    linear_density_kg_per_m = validate.optional_positive(
        "linear_density_kg_per_m", linear_density_kg_per_m
    )
    fiber_length_m = validate.optional_positive("fiber_length_m", fiber_length_m)
    planes = validate.optional_positive("planes", planes)
    rho_per_m = validate.optional_positive("rho_per_m", rho_per_m)
    if fiber_count is None:
        if None in (stack_mass_kg, linear_density_kg_per_m, fiber_length_m):
            raise StageError(
                "[compression] fiber_count, or stack_mass with [fiber] "
                "linear_density and length, is needed",
                path,
            )
        fiber_count = stack_mass_kg / (linear_density_kg_per_m * fiber_length_m)
    n_planes = planes if planes is not None else np.sqrt(fiber_count)
    rho = rho_per_m if rho_per_m is not None else np.sqrt(fiber_count) / Ly_m
    return StackGeometry(float(fiber_count), float(n_planes), float(rho), float(Lx_m), float(Ly_m))


def rest_force(force_N, fraction=0.1):
    """(force at rest, its noise) from the first ``fraction`` of the rows of a loading ramp
    ordered by decreasing gap: their median and 1.4826·MAD."""
    n0 = max(5, int(fraction * np.size(force_N)))
    base = float(np.median(force_N[:n0]))
    return base, float(1.4826 * np.median(np.abs(force_N[:n0] - base)))


#: The first rows of a ramp "rise" (the log starts in contact) when the line through them
#: climbs by more than this many standard errors of such a climb over pure noise.
RISING_START_Z = 8.0
#: Fewest rows at rest (:func:`rest_force`'s) for that test: with fewer, the noise is too
#: poorly known to tell (over pure noise of 50-row logs, 3 in 1000 exceed the threshold;
#: of 100-row logs or longer none of 1000).
RISING_START_MIN_ROWS = 10


def rest_state(force_N, fraction=0.1):
    """(force at rest, its noise, why the ramp starts in contact or None) of a loading ramp
    ordered by decreasing gap.

    The force at rest is :func:`rest_force`'s unless the ramp's first rows already climb:
    the line through the first third of the rows :func:`rest_force` would use (at least 5)
    rises by more than :data:`RISING_START_Z` standard errors, the noise taken from the
    second differences of all those rows (blind to a smooth rise, so a rising start does not
    hide itself in its own noise).  A log that starts in contact (a preloaded specimen, a
    spring) has no force at rest: it is then taken as 0 N (the load cell's zero), that noise
    as the noise, and the third value says so.  A stack whose contact falls late inside
    those rows keeps a flat start and is read as before.  Ramps with fewer than
    :data:`RISING_START_MIN_ROWS` rows at rest are not tested.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> flat_then_contact = np.r_[np.zeros(40), np.linspace(0, 5, 160)] + rng.normal(0, 0.01, 200)
    >>> rest_state(flat_then_contact)[2] is None
    True
    >>> spring = np.linspace(24.0, 1000.0, 150) + rng.normal(0, 0.3, 150)
    >>> rest_state(spring)[2][:34]
    'the force rises from the first row'
    """
    f = np.asarray(force_N, float)
    base, noise = rest_force(f, fraction)
    n0 = max(5, int(fraction * f.size))
    if n0 < RISING_START_MIN_ROWS:
        return base, noise, None
    m = max(5, n0 // 3)
    d2 = np.diff(f[:n0], 2)
    scatter = max(float(np.sqrt(np.mean(d2**2) / 6.0)), 1e-12 * max(1.0, float(np.max(np.abs(f)))))
    rise = float(np.polyfit(np.arange(m, dtype=float), f[:m], 1)[0]) * (m - 1)
    # the climb of a line through m rows of pure noise has this standard deviation
    rise_sd = scatter * np.sqrt(12.0 * (m - 1) / (m * (m + 1)))
    if not rise > RISING_START_Z * rise_sd:
        return base, noise, None
    why = (
        f"the force rises from the first row ({f[0]:.4g} N to {f[m - 1]:.4g} N over the first "
        f"{m} rows, {rise / rise_sd:.0f} standard errors)"
    )
    return 0.0, scatter, why


def detect_contact(gap_m, force_N, *, n_sigma=5.0, baseline_fraction=0.1, baseline=None):
    """First contact D0 and the force noise, from the pre-contact part of the log.

    The baseline and noise (median and 1.4826·MAD) come from the ``baseline_fraction`` of rows
    at the largest gaps.  The force stays above baseline + n_sigma·noise from some row on;
    the rise after it (up to 20× that threshold) is fitted by a straight line, since the
    stress grows linearly from contact, and D0 is where that line reaches zero force.  With
    fewer than 4 rows in the rise, D0 is the threshold crossing itself.

    ``baseline`` = (force at rest, noise), when known from an earlier ramp of the same log,
    replaces the estimate from this ramp's first rows (a later ramp may start in contact).

    Returns
    -------
    D0_m, baseline_N, noise_N
    """
    base, noise = baseline if baseline is not None else rest_force(force_N, baseline_fraction)
    noise = max(noise, 1e-12 * max(1.0, float(np.max(np.abs(force_N)))))
    above = force_N > base + n_sigma * noise
    if not above[-1]:
        raise StageError("the force never rises above the noise: no contact in the log")
    # last index where the force is still below threshold; contact just after it
    below = np.flatnonzero(~above)
    if below.size == 0:
        return float(gap_m[0]), base, noise
    i = int(below[-1])
    # The threshold is crossed after contact (the stress starts linearly from zero), so the
    # early rise, up to 20× the threshold, is fitted by a line and extrapolated to zero force.
    thr = n_sigma * noise
    rise = np.arange(i + 1, gap_m.size)
    rise = rise[force_N[rise] - base < 20 * thr]
    if rise.size >= 4:
        slope, icpt = np.polyfit(gap_m[rise], force_N[rise] - base, 1)
        if slope < 0:
            D0 = -icpt / slope
            if gap_m[i + 1] <= D0 <= gap_m[0]:
                return float(D0), base, noise
    f1, f2 = force_N[i] - base, force_N[i + 1] - base
    t = (thr - f1) / (f2 - f1) if f2 != f1 else 0.0
    return float(gap_m[i] + t * (gap_m[i + 1] - gap_m[i])), base, noise


@dataclass(frozen=True)
class PeerFit:
    """A comparison law fitted to the same data in log stress.

    A fit that is no result (:func:`fiberlab.fitcheck.fit_problems`: it did not move from
    its start values, a parameter sits at a bound, or it has no covariance) is *withheld*:
    ``withheld`` says why, and ``params``, ``stderr``, ``aic`` and the curve ``P_Pa`` are NaN
    (the keys stay, so a table or figure that reads them shows no number instead of failing).
    """

    name: str
    formula: str
    params: dict[str, float]
    stderr: dict[str, float]
    aic: float
    P_Pa: np.ndarray = field(repr=False)
    #: why the law's fit is no result, or None when it is one
    withheld: str | None = None
    #: rms of ln(P_law/P) over the fitted points: how far the law misses the data (0.7: by a
    #: factor 2 typically), NaN when withheld
    rms_log_residual: float = float("nan")

    @property
    def ok(self) -> bool:
        """Whether the fit is a result (not withheld)."""
        return self.withheld is None

    @property
    def warning(self) -> str:
        """One line for the sample's warnings: ``"<law> law withheld: <why>"``, or ``""``."""
        return f"{self.name} law withheld: {self.withheld}" if self.withheld else ""


@dataclass(frozen=True)
class CompressionFit:
    """Result of the compression stage (SI).

    ``withheld`` (None: a result) says why the Φ_exp fit is none: it did not move, a
    parameter is at a bound (Φ_exp at 0, D0 at the largest gap of the log or at the largest
    gap in contact), or it has no covariance.  Its ``phi_exp``/``phi_exp_stderr`` are then
    NaN and D0 is the given or detected one, as from :func:`fit_stress`.
    """

    table: pd.DataFrame  # gap_m, D0_over_D, P_Pa, P_ref_Pa, P_self_Pa, P_tot_Pa, in_fit
    phi_exp: float
    phi_exp_stderr: float
    D0_m: float
    D0_stderr_m: float
    D0_detected: bool
    d0_m: float
    wavelength_m: float
    geometry: StackGeometry
    kappa_J_m: float
    k_max_per_m: float
    n_modes: int
    noise_Pa: float
    aic: float
    peers: tuple[PeerFit, ...]
    notes: tuple[str, ...] = ()
    #: goodness of fit: rms of ln P − ln P_tot over the fitted points
    rms_log_residual: float = float("nan")
    #: when P_tot does not follow the data across the fit window (see :func:`_drift`)
    warnings: tuple[str, ...] = ()
    #: why the Φ_exp fit (with a fitted D0) is no result, or None.  A withheld fit carries
    #: what the log gives without it (:func:`fit_stress`: P(D), the given or detected D0,
    #: the peer laws); its Φ_exp fields are NaN
    withheld: str | None = None

    @property
    def ok(self) -> bool:
        """Whether the fit is a result: not withheld (the peer laws say their own)."""
        return self.withheld is None


def _drift(gap_m, log_res) -> tuple:
    """A warning when the model's log residuals differ between the low- and high-stress halves
    of the fit window by more than 3 standard errors: the law does not describe the data
    across it (e.g. the window reaches where mean field fails, or a stiff wall takes over)."""
    if gap_m.size < 8:
        return ()
    mid = np.median(gap_m)
    lo, hi = log_res[gap_m >= mid], log_res[gap_m < mid]  # low stress at large gaps
    err = np.hypot(lo.std(ddof=1) / np.sqrt(lo.size), hi.std(ddof=1) / np.sqrt(hi.size))
    diff = hi.mean() - lo.mean()
    if err > 0 and abs(diff) > 3 * err and abs(diff) > 0.05:
        return (
            f"P_tot does not follow the data across the fit window: ln(P_tot/P) is "
            f"{lo.mean():+.2f} in its low-stress half and {hi.mean():+.2f} in its high-stress "
            "half (a spectrum or κ that is not this stack's, or a window reaching where mean "
            "field fails: [compression] fit_min_stress, fit_max_D0_over_D)",
        )
    return ()


def _aic(resid, k):
    n = resid.size
    rss = float(np.sum(resid**2))
    return n * np.log(rss / n) + 2 * k if rss > 0 else -np.inf


def fit_compression(
    log: CompressionLog,
    *,
    geometry: StackGeometry,
    q_per_m,
    z_m2,
    kappa_J_m,
    D0_m=None,
    wavelength_m=None,
    quality="standard",
    fit_min_stress_Pa=None,
    fit_max_D0_over_D=None,
) -> CompressionFit:
    """Fit Φ_exp of P_tot = ρ (P_ref^(2d) + Φ_exp P_self^(2d)) to a compression log.

    The fit is weighted least squares in log P over the points above the stress noise (5σ of
    the pre-contact force, or ``fit_min_stress_Pa``) and below ``fit_max_D0_over_D``; each
    log residual is scaled by √((σ_P/P)² + r²), σ_P the additive noise from the baseline and r
    the relative scatter of the stiff points.  Without ``D0_m``, D0 is fitted too.  P_self uses
    exactly the spectrum (q, z) given — the sample's measured one — and κ.

    Parameters
    ----------
    log : CompressionLog
    geometry : StackGeometry
    q_per_m, z_m2 : array_like
        The measured spectrum (``spectrum.csv``).
    kappa_J_m : float
    D0_m : float, optional
        Gap at first contact; detected from the log when omitted.
    wavelength_m : float, optional
        λ of P_ref; default 2π/q of the first spectrum row.
    quality : str
        Quadrature preset of P_self.

    Returns
    -------
    CompressionFit
        With ``withheld`` set (and NaN Φ_exp) when the fit is no result: it did not move,
        Φ_exp or D0 is at a bound, or it has no covariance
        (:func:`fiberlab.fitcheck.fit_problems`); the rest is then :func:`fit_stress`'s.

    Raises
    ------
    InputError
        A given D0 that is not above every gap with stress above the noise.
    StageError
        No contact in the log, a log that starts in contact without a given D0, too few
        points above the noise.

    Examples
    --------
    A synthetic 40-point log of 10 000 fibers between 3 cm × 2 cm plates (PLD spectrum,
    κ = 1e-9 J·m, D0 = 2 mm, Φ_exp = 0.5, 3 % noise), D0 fitted too:

    >>> import pathlib, tempfile
    >>> from fiberlab import fit_compression, pld_spectrum, read_compression_log, stack_geometry
    >>> from fiberlab.synth.compression import synth_compression_log, write_compression_csv
    >>> q, z = pld_spectrum(0.02, 50e-6, 3.0, kmax=19)
    >>> gap, force, t, truth = synth_compression_log(
    ...     q_per_m=q, z_m2=z, kappa_J_m=1e-9, fiber_count=10000, Lx_m=0.03, Ly_m=0.02,
    ...     D0_m=2e-3, phi_exp=0.5, n_points=40, force_noise_N=1e-4, rng=0)
    >>> folder = tempfile.TemporaryDirectory()
    >>> path = write_compression_csv(pathlib.Path(folder.name) / "log.csv", gap, force, t)
    >>> fit = fit_compression(read_compression_log(path),
    ...                       geometry=stack_geometry(Lx_m=0.03, Ly_m=0.02, fiber_count=10000),
    ...                       q_per_m=q, z_m2=z, kappa_J_m=1e-9, quality="fast")
    >>> f"Φ_exp = {fit.phi_exp:.3f} ± {fit.phi_exp_stderr:.3f}", f"D0 = {fit.D0_m * 1e3:.2f} mm"
    ('Φ_exp = 0.494 ± 0.003', 'D0 = 1.99 mm')
    >>> bool(abs(fit.phi_exp - truth.phi_exp) < 3 * fit.phi_exp_stderr)
    True
    >>> folder.cleanup()
    """
    _check_log_and_geometry(log, geometry, fit_min_stress_Pa, fit_max_D0_over_D, D0_m)
    validate.positive("kappa_J_m", kappa_J_m)
    validate.optional_positive("wavelength_m", wavelength_m)
    args = dict(
        geometry=geometry,
        q_per_m=q_per_m,
        z_m2=z_m2,
        kappa_J_m=kappa_J_m,
        wavelength_m=wavelength_m,
        quality=quality,
        fit_min_stress_Pa=fit_min_stress_Pa,
    )
    window_D0_m = D0_m
    if D0_m is None and fit_max_D0_over_D is not None:
        # the D0/D window needs D0: take it from a fit over all points, then refit inside it
        first = _fit_compression(log, **args, D0_m=None)
        if isinstance(first, _Withheld):
            why = f"the fit over all points that sets the D0/D window: {first.reason}"
            return _withheld_fit(log, why, args, D0_m, fit_max_D0_over_D)
        window_D0_m = first.D0_m
    fit = _fit_compression(
        log, **args, D0_m=D0_m, max_D0_over_D=fit_max_D0_over_D, window_D0_m=window_D0_m
    )
    if isinstance(fit, _Withheld):
        return _withheld_fit(log, fit.reason, args, D0_m, fit_max_D0_over_D)
    return fit


@dataclass(frozen=True)
class _Withheld:
    """A Φ_exp fit that is no result, and why (:func:`_fit_compression`)."""

    reason: str


def _withheld_fit(log, reason, args, D0_m, fit_max_D0_over_D) -> CompressionFit:
    """A withheld Φ_exp fit as what the log gives without it: P(D), the given or detected
    D0 and the peer laws (:func:`fit_stress`), with the reason in ``withheld``."""
    try:
        bare = fit_stress(log, geometry=args["geometry"], D0_m=D0_m,
                          fit_min_stress_Pa=args["fit_min_stress_Pa"],
                          fit_max_D0_over_D=fit_max_D0_over_D)  # fmt: skip
    except StageError as exc:
        raise StageError(f"the Φ_exp fit is no result ({reason}), and without it: {exc.reason}",
                         exc.path or log.path) from exc  # fmt: skip
    q = np.asarray(args["q_per_m"], float)
    lam = args["wavelength_m"] if args["wavelength_m"] is not None else 2 * np.pi / q[0]
    return replace(bare, withheld=reason, kappa_J_m=float(args["kappa_J_m"]),
                   wavelength_m=float(lam))  # fmt: skip


def _phi_fit_problems(res, phi_start, D0_free, D0_lo_m, gap_max_m, contact_max_m) -> list:
    """Why the Φ_exp fit is no result (:func:`fiberlab.fitcheck.fit_problems`), with what a
    D0 at either end of its range means, and a fitted D0 below a gap in contact."""
    problems = fit_problems(res, names={"phi": "Φ_exp", "D0": "D0 (m)"})
    phi = float(res.params["phi"].value)
    # fit_problems measures the distance to a one-sided bound relative to the value itself,
    # which never calls 1e-11 "at 0": Φ's own scale is its start (the Φ that meets the
    # stiffest point)
    if 0 < phi <= BOUND_RTOL * phi_start and not any("Φ_exp is at" in p for p in problems):
        problems.append(f"Φ_exp is at its bound 0 ({phi:.2g})")
    if any("Φ_exp is at" in p for p in problems):
        problems.append("P_ref alone reaches the data: a κ or spectrum that is not this "
                        "stack's, or a stress offset")  # fmt: skip
    if not D0_free:
        return problems
    D0 = float(res.params["D0"].value)
    span = gap_max_m - D0_lo_m
    if not D0 > contact_max_m:
        problems.append(f"the fitted D0 = {D0:.4g} m is not above the largest gap in contact "
                        f"({contact_max_m:.4g} m)")  # fmt: skip
    elif D0 - D0_lo_m <= BOUND_RTOL * span:
        problems.append("D0 fitted at the largest gap with stress above the noise: the law "
                        "would put first contact inside the data")  # fmt: skip
    if gap_max_m - D0 <= BOUND_RTOL * span:
        problems.append("D0 ran to the largest gap of the log: contact is not resolved, give "
                        "[compression] D0")  # fmt: skip
    return problems


def _check_log_and_geometry(log, geometry, fit_min_stress_Pa, fit_max_D0_over_D, D0_m):
    """The arguments :func:`fit_compression` and :func:`fit_stress` share."""
    validate.instance("log", log, CompressionLog, "read_compression_log")
    validate.instance("geometry", geometry, StackGeometry, "stack_geometry")
    if fit_min_stress_Pa is not None:
        validate.non_negative("fit_min_stress_Pa", fit_min_stress_Pa)
    if fit_max_D0_over_D is not None and not validate.positive(
        "fit_max_D0_over_D", fit_max_D0_over_D
    ) > 1:
        raise ValueError(f"fit_max_D0_over_D must be > 1 (D0/D), got {fit_max_D0_over_D!r}")
    validate.optional_positive("D0_m", D0_m)


def _fit_compression(
    log,
    *,
    geometry,
    q_per_m,
    z_m2,
    kappa_J_m,
    D0_m,
    wavelength_m,
    quality,
    fit_min_stress_Pa,
    max_D0_over_D=None,
    window_D0_m=None,
) -> CompressionFit | _Withheld:
    """One fit of :func:`fit_compression`, inside D0/D ≤ ``max_D0_over_D`` at the D0
    ``window_D0_m`` when given; a fit that is no result comes back as :class:`_Withheld`."""
    pts = _stress_points(log, geometry, fit_min_stress_Pa)
    gap, P, noise, noise_Pa, D0_det = pts.gap, pts.P, pts.noise, pts.noise_Pa, pts.D0_det
    window = pts.window
    notes = [*log.notes, *pts.notes]
    if D0_m is None and pts.in_contact:
        raise _no_contact_in_log(pts, log)
    q = np.asarray(q_per_m, float)
    z = np.asarray(z_m2, float)
    lam = float(wavelength_m) if wavelength_m is not None else 2 * np.pi / q[0]
    n_pl = geometry.planes_count
    rho = geometry.rho_per_m
    if D0_m is not None:
        _check_D0(D0_m, gap[window], log.path)
    if max_D0_over_D is not None:
        window &= window_D0_m / gap <= max_D0_over_D
    if window.sum() < 3:
        raise StageError("fewer than 3 points above the stress noise inside the fit window")
    g_fit, logP = gap[window], np.log(P[window])

    def model_parts(D0):
        return stack_stress(
            gap, q_per_m=q, z_m2=z, kappa_J_m=kappa_J_m, D0_m=D0, planes=n_pl, rho_per_m=rho,
            wavelength_m=lam, quality=quality,
        )  # fmt: skip

    # Log-stress residuals are weighted by their expected scatter: the additive force noise
    # (known from the pre-contact baseline) dominates at low stress, a relative scatter r
    # (estimated from the high-stress points after a first pass) at high stress.
    add_rel = noise[window] / P[window]
    sigma = {"r": 0.05}

    def resid(params):
        pr, ps, _ = model_parts(params["D0"].value)
        model = pr[window] + params["phi"].value * ps[window]
        return (np.log(np.maximum(model, 1e-300)) - logP) / np.sqrt(add_rel**2 + sigma["r"] ** 2)

    # Every point above the noise is in contact, so D0 lies above the largest such gap.  When
    # D0 is not given it is fitted together with Φ, starting from the detected first contact
    # (a threshold detector alone is biased late: the stress rises from zero).
    D0_lo = float(g_fit.max()) * (1 + 1e-9)
    if D0_m is None and not D0_lo < gap[0]:
        return _Withheld(
            "the stress is above the noise at the log's largest gap (it starts in contact?): "
            "D0 cannot be fitted above it, give [compression] D0"
        )
    D0_start = float(D0_m) if D0_m is not None else min(max(D0_det, D0_lo * 1.001), gap[0])
    pr, ps, _ = model_parts(D0_start)
    i = int(np.argmax(ps[window]))
    phi0 = max((P[window][i] - pr[window][i]) / ps[window][i], 1e-6)
    params = lmfit.Parameters()
    params.add("phi", value=phi0, min=0.0)
    if D0_m is None:
        params.add("D0", value=D0_start, min=D0_lo, max=float(gap[0]))
    else:
        params.add("D0", value=float(D0_m), vary=False)
    first = res = lmfit.minimize(resid, params, method="leastsq")
    stiff = add_rel < 0.1
    if stiff.sum() >= 3:
        raw = res.residual * np.sqrt(add_rel**2 + sigma["r"] ** 2)
        sigma["r"] = max(float(np.sqrt(np.mean(raw[stiff] ** 2))), 1e-4)
        res = lmfit.minimize(resid, res.params, method="leastsq")
        # whether the fit moved is judged from its first start, not from the first pass
        res.init_values = dict(first.init_values)
    phi = float(res.params["phi"].value)
    D0 = float(res.params["D0"].value)
    problems = _phi_fit_problems(res, phi0, D0_m is None, D0_lo, float(gap[0]), float(g_fit.max()))
    if problems:
        return _Withheld("; ".join(problems))
    phi_err = res.params["phi"].stderr
    phi_err = float(phi_err) if phi_err is not None else float("nan")
    D0_err = res.params["D0"].stderr if D0_m is None else 0.0
    D0_err = float(D0_err) if D0_err is not None else float("nan")
    P_ref, P_self, eos = model_parts(D0)
    in_fit = window.copy()
    P_tot = P_ref + phi * P_self
    table = pd.DataFrame(
        {
            "gap_m": gap,
            "D0_over_D": D0 / gap,
            "P_Pa": P,
            "P_ref_Pa": P_ref,
            "P_self_Pa": P_self,
            "P_tot_Pa": P_tot,
            "in_fit": in_fit,
        }
    )
    weights = 1.0 / np.sqrt(add_rel**2 + sigma["r"] ** 2)
    peers = fit_peer_laws(gap[in_fit], P[in_fit], D0, gap_all_m=gap, weights=weights)
    from .estimate import format_pm  # notes follow the report's rounding rule

    if D0_m is None:
        notes.append(
            f"D0 = {format_pm(D0, D0_err)} m, fitted together with Φ_exp (threshold detector: "
            f"{D0_det:.4g} m)"
        )
    log_res = np.log(np.maximum(P_tot[window], 1e-300)) - np.log(P[window])
    warnings = [*_rest_warning(pts), *_drift(gap[window], log_res)]
    if not phi > 0 or (np.isfinite(phi_err) and phi_err > phi):
        warnings.append(f"Φ_exp = {format_pm(phi, phi_err)} is not resolved from 0")
    return CompressionFit(
        rms_log_residual=float(np.sqrt(np.mean(log_res**2))),
        warnings=tuple(warnings),
        table=table,
        phi_exp=phi,
        phi_exp_stderr=phi_err,
        D0_m=D0,
        D0_stderr_m=D0_err,
        D0_detected=D0_m is None,
        d0_m=D0 / n_pl,
        wavelength_m=lam,
        geometry=geometry,
        kappa_J_m=float(kappa_J_m),
        k_max_per_m=eos.k_max_q,
        n_modes=eos.n_modes,
        noise_Pa=noise_Pa,
        aic=_aic(res.residual, 1 if D0_m is not None else 2),
        peers=peers,
        notes=tuple(notes),
    )


def stack_stress(
    gap_m, *, q_per_m, z_m2, kappa_J_m, D0_m, planes, rho_per_m, wavelength_m=None,
    quality="standard",
):
    """The mean-field equation of state of a stack, by parts: ρ P_ref^(2d)(D) and
    ρ P_self^(2d)(D/𝒩) in Pa, both zero for D ≥ D0; P_tot = P_ref + Φ P_self.

    The model :func:`fit_compression` fits and ``fiberlab design`` inverts.

    Parameters
    ----------
    gap_m : array_like
        Plate gaps D (m).
    q_per_m, z_m2 : array_like
        Spectrum of the fibers' intrinsic shapes.
    kappa_J_m : float
    D0_m : float
        Gap at first contact; d0 = D0/𝒩.
    planes, rho_per_m : float
        𝒩 and ρ (:func:`stack_geometry`).
    wavelength_m : float, optional
        λ of P_ref; default 2π/q of the first mode.
    quality : {"fast", "standard", "precise"}

    Returns
    -------
    (P_ref_Pa, P_self_Pa, eos) : ndarray, ndarray, SelfConsistentEOS

    Examples
    --------
    >>> from fiberlab import pld_spectrum
    >>> from fiberlab.compression import stack_stress
    >>> q, z = pld_spectrum(0.05, 1e-4, 3.0, kmax=40)
    >>> pr, ps, _ = stack_stress([6e-3, 4e-3, 2e-3], q_per_m=q, z_m2=z, kappa_J_m=1e-9,
    ...                          D0_m=5e-3, planes=100, rho_per_m=5000)
    >>> [f"{p:.3g}" for p in pr], [f"{p:.3g}" for p in ps]
    (['0', '0.000493', '0.00148'], ['0', '0.632', '4.09'])
    """
    gap = np.atleast_1d(np.asarray(gap_m, float))
    q = np.asarray(q_per_m, float)
    lam = float(wavelength_m) if wavelength_m is not None else 2 * np.pi / q[0]
    d0 = float(D0_m) / planes
    c = gap < D0_m
    pr = np.zeros_like(gap)
    ps = np.zeros_like(gap)
    pr[c] = p_ref_2d(gap[c], kappa=kappa_J_m, d0=d0, wavelength=lam, D0=D0_m)
    eos = self_consistent_eos(
        q, z_m2, kappa=kappa_J_m, d0=d0, quality=quality, d_min=float(gap.min() / planes)
    )
    ps[c] = eos.pressure(gap[c] / planes)
    return rho_per_m * pr, rho_per_m * ps, eos


def fit_stress(
    log: CompressionLog,
    *,
    geometry: StackGeometry,
    D0_m=None,
    fit_min_stress_Pa=None,
    fit_max_D0_over_D=None,
) -> CompressionFit:
    """What a compression log gives without κ or a spectrum: P(D), D0 and the peer laws.

    D0 is given or detected (:func:`detect_contact`); van Wyk and Toll are fitted to the
    stress above the noise (as in :func:`fit_compression`) at that D0, with the same weights,
    so their AICs compare.  The fields of P_self (``phi_exp`` …) are NaN.

    Raises
    ------
    InputError
        A given D0 that is not above every gap with stress above the noise (the gap at first
        contact lies above every gap in contact: a D0 in the wrong unit, say).
    StageError
        No contact in the log, or fewer than 4 points above the noise in the fit window.
    """
    _check_log_and_geometry(log, geometry, fit_min_stress_Pa, fit_max_D0_over_D, D0_m)
    pts = _stress_points(log, geometry, fit_min_stress_Pa)
    gap, P, noise, window, D0_det = pts.gap, pts.P, pts.noise, pts.window, pts.D0_det
    notes = [*log.notes, *pts.notes]
    if D0_m is not None:
        _check_D0(D0_m, gap[window], log.path)
    elif pts.in_contact:
        raise _no_contact_in_log(pts, log)
    else:
        notes += _before_contact(gap, window, D0_det)
    # without P_self there is no model whose shape pins D0 near contact (a peer law with D0
    # free runs to the largest gap): D0 is the contact detector's
    D0 = float(D0_m) if D0_m is not None else D0_det
    if fit_max_D0_over_D is not None:
        window &= D0 / gap <= fit_max_D0_over_D
    if window.sum() < 4:
        raise StageError("fewer than 4 points above the stress noise inside the fit window")
    g = gap[window]
    w = 1.0 / np.sqrt((noise[window] / P[window]) ** 2 + 0.05**2)
    D0_err = 0.0 if D0_m is not None else float("nan")
    peers = fit_peer_laws(g, P[window], D0, gap_all_m=gap, weights=w)
    if D0_m is None:
        notes.append(
            f"D0 = {D0:.4g} m from the contact detector (the rise extrapolated to zero force; "
            "without P_self it is not refined by a fit)"
        )
    nan = np.full(gap.size, np.nan)
    table = pd.DataFrame(
        {
            "gap_m": gap,
            "D0_over_D": D0 / gap,
            "P_Pa": P,
            "P_ref_Pa": nan,
            "P_self_Pa": nan,
            "P_tot_Pa": nan,
            "in_fit": window,
        }  # fmt: skip
    )
    return CompressionFit(
        table=table, phi_exp=float("nan"), phi_exp_stderr=float("nan"), D0_m=D0,
        D0_stderr_m=D0_err, D0_detected=D0_m is None, d0_m=D0 / geometry.planes_count,
        wavelength_m=float("nan"), geometry=geometry, kappa_J_m=float("nan"),
        k_max_per_m=float("nan"), n_modes=0, noise_Pa=pts.noise_Pa, aic=float("nan"),
        peers=peers, notes=tuple(notes), warnings=_rest_warning(pts),
    )  # fmt: skip


def _check_D0(D0_m, gap_in_contact_m, path) -> None:
    """A given D0 must lie above every gap at which the stress is above the noise.

    D0 is the gap at first contact: compression only closes the gap from there, so a point
    in contact at a larger gap means D0 is wrong (most often its unit: "1.28 mm" written for
    "12.8 mm"), and every law, zero beyond D0, would be "fitted" to points it cannot reach.
    """
    if gap_in_contact_m.size == 0 or D0_m > gap_in_contact_m.max():
        return
    from .estimate import format_value

    def mm(x):
        return format_value(x, 1e3, digits=4)

    lo, hi = float(gap_in_contact_m.min()), float(gap_in_contact_m.max())
    # a slipped digit or unit is the usual cause: show it where it would fit the log
    slip = next((k for k in (10.0, 1000.0, 25.4) if k * D0_m > hi), None)
    check = (f'check its unit and digits ("{mm(D0_m)} mm" vs "{mm(slip * D0_m)} mm"?)'
             if slip is not None and slip * D0_m < 2 * hi
             else "check its value and unit, and the gap column (or gap_start)")  # fmt: skip
    raise InputError(
        f"[compression] D0 = {mm(D0_m)} mm is not above the gaps it is fitted on ({mm(lo)}–"
        f"{mm(hi)} mm, {gap_in_contact_m.size} points with stress above the noise): D0 is the "
        "gap at first contact and compression only closes the gap from there, so it must "
        f"exceed {mm(hi)} mm; {check}",
        path,
    )


def _before_contact(gap_m, window, D0_det) -> tuple:
    """Points above the noise at gaps at or above the detected contact are no part of the
    fits at that D0 (excursions before contact: the force stays above the noise only from
    D0 on); they leave ``window`` (changed in place) and a note says so."""
    early = window & (gap_m >= D0_det)
    if not early.any():
        return ()
    window &= ~early
    return (
        f"{int(early.sum())} point(s) above the stress noise before the detected contact "
        f"(gaps up to {gap_m[early].max():.4g} m, contact at {D0_det:.4g} m) left out of the "
        "peer-law fits: the force returns below the noise after them",
    )


#: Above this many rows on the loading ramp, the fit runs on bins in log D (its cost would
#: otherwise grow with the row count: a 10 M-row log took > 170 s per P_self evaluation).
MAX_FIT_POINTS = 2000


@dataclass(frozen=True, eq=False)
class _Points:
    """The stress of a loading ramp as the fits see it (:func:`_stress_points`)."""

    gap: np.ndarray
    P: np.ndarray
    noise: np.ndarray  # per point (a bin mean's is noise/√n)
    noise_Pa: float  # of one row
    D0_det: float
    window: np.ndarray  # points above the noise
    notes: tuple
    #: why the ramp starts in contact (its force rises from the first row), or None
    in_contact: str | None = None


def _stress_points(log, geometry, fit_min_stress_Pa) -> _Points:
    """The stress of a loading ramp with its noise, the detected contact and the points
    above the noise; long ramps binned in log D (the noise of a bin mean is noise/√n)."""
    gap = log.gap_m
    baseline, in_contact = log.baseline, None
    if baseline is None:
        base, noise_N, in_contact = rest_state(log.force_N)
        baseline = (base, noise_N)
    D0_det, base, noise_N = detect_contact(gap, log.force_N, baseline=baseline)
    area = geometry.Lx_m * geometry.Ly_m
    P = (log.force_N - base) / area
    noise_Pa = noise_N / area
    notes = []
    noise = np.full(gap.size, noise_Pa)
    if gap.size > MAX_FIT_POINTS:
        edges = np.geomspace(gap.min(), gap.max() * (1 + 1e-12), MAX_FIT_POINTS + 1)
        idx = np.clip(np.searchsorted(edges, gap, side="right") - 1, 0, MAX_FIT_POINTS - 1)
        cnt = np.bincount(idx, minlength=MAX_FIT_POINTS)
        keep = cnt > 0
        g = (np.bincount(idx, gap, MAX_FIT_POINTS)[keep] / cnt[keep])[::-1]
        P = (np.bincount(idx, P, MAX_FIT_POINTS)[keep] / cnt[keep])[::-1]
        n_per = cnt[keep][::-1]
        notes.append(
            f"{gap.size} rows on the loading ramp: fitted as {g.size} bins equal in log D "
            f"(median {int(np.median(n_per))} rows per bin)"
        )
        gap = g
        noise = noise_Pa / np.sqrt(n_per)
    window = P > np.maximum(5 * noise, fit_min_stress_Pa or 0.0)
    return _Points(gap, P, noise, noise_Pa, D0_det, window, tuple(notes), in_contact)


def _no_contact_in_log(pts, log) -> StageError:
    """The error of a ramp that starts in contact when D0 was not given."""
    return StageError(
        f"{pts.in_contact}: the log starts in contact, so first contact is not in it; give "
        f"[compression] D0 (above its largest gap, {log.gap_m.max() * 1e3:.4g} mm)",
        log.path,
    )


def _rest_warning(pts) -> tuple:
    """The warning of a ramp that starts in contact, D0 given."""
    if pts.in_contact is None:
        return ()
    return (
        f"{pts.in_contact}: the log starts in contact, and the force at rest is not in it; "
        "it is taken as 0 N (the load cell's zero)",
    )


def fit_peer_laws(gap_m, P_Pa, D0_m, *, gap_all_m=None, weights=None):
    """van Wyk (P = A((D0/D)³ − 1)) and Toll (P = A((D0/D)ⁿ − 1)) fitted in log P, with AIC.

    With the volume fraction φ ∝ 1/D and φ0 at contact, kE φ0ⁿ is one amplitude A: E and φ0
    are not separately identifiable from a compression curve.  Each law's curve is returned
    on ``gap_all_m`` (default: the fitted gaps), zero beyond contact.  ``weights`` scale the
    log residuals (use the same as the main fit so that the AICs compare).  A law whose fit
    is no result (:func:`fiberlab.fitcheck.fit_problems`) comes back withheld, with the
    reason (:class:`PeerFit`).

    Raises
    ------
    ValueError
        Fewer than 2 points, gaps and stresses of different lengths or not finite, a stress
        that is not positive, or a gap at or above D0 (the laws are zero there: such a point
        cannot be fitted in log P; :func:`fit_stress` says which D0 and gaps).
    """
    gap = validate.samples("gap_m", gap_m, minimum=2)
    P = validate.samples("P_Pa", P_Pa, size=gap.size)
    D0_m = validate.positive("D0_m", D0_m)
    if np.any(P <= 0):
        raise ValueError("P_Pa must be positive (the laws are fitted in log P)")
    if np.any(gap >= D0_m):
        raise ValueError(f"every gap must be below D0 = {D0_m:.4g} m (first contact), the "
                         f"largest is {gap.max():.4g} m")  # fmt: skip
    w = np.ones(gap.size) if weights is None else np.asarray(weights, float)
    x = D0_m / gap
    x_all = D0_m / np.asarray(gap if gap_all_m is None else gap_all_m, float)
    logP = np.log(P)
    out = []
    for name, formula, free_n in (
        ("van Wyk", "A((D0/D)^3 - 1)", False),
        ("Toll", "A((D0/D)^n - 1)", True),
    ):
        params = lmfit.Parameters()
        n0 = 3.0
        A0 = float(np.exp(np.median(logP - np.log(x**n0 - 1))))
        params.add("log_A", value=np.log(A0))
        params.add("n", value=n0, min=0.5, max=30.0, vary=free_n)

        def resid(p):
            model = np.exp(p["log_A"].value) * (x ** p["n"].value - 1)
            return (np.log(np.maximum(model, 1e-300)) - logP) * w

        res = lmfit.minimize(resid, params, method="leastsq")
        problems = fit_problems(res, names={"log_A": "ln A"})
        if problems:
            nan = float("nan")
            keys = ("A_Pa", "n")
            out.append(
                PeerFit(
                    name,
                    formula,
                    dict.fromkeys(keys, nan),
                    dict.fromkeys(keys, nan),
                    nan,
                    np.full(x_all.size, nan),
                    withheld="; ".join(problems),
                )
            )
            continue
        A = float(np.exp(res.params["log_A"].value))
        n_fit = float(res.params["n"].value)
        n_err = res.params["n"].stderr
        stderr = {
            "A_Pa": A * float(res.params["log_A"].stderr),
            "n": float(n_err) if (free_n and n_err is not None) else float("nan"),
        }
        out.append(
            PeerFit(
                name,
                formula,
                {"A_Pa": A, "n": n_fit},
                stderr,
                _aic(res.residual, 2 if free_n else 1),
                A * np.clip(x_all**n_fit - 1, 0.0, None),
                rms_log_residual=float(np.sqrt(np.mean((res.residual / w) ** 2))),
            )
        )
    return tuple(out)


def default_wavelength_m(spectrum: pd.DataFrame) -> float:
    """λ of P_ref when sample.toml gives none: 2π/q of the first spectrum bin that at least
    two fibers measure (a bin of one fiber is that fiber's accident, not the sample's)."""
    rows = spectrum[spectrum["n_fibers"] >= 2] if "n_fibers" in spectrum.columns else spectrum
    return 2 * np.pi / float((rows if len(rows) else spectrum)["q_per_m"].iloc[0])


@dataclass(frozen=True)
class PhiBudget:
    """Φ_exp's error budget: each part (``fit``, ``kappa``, ``fiber_count``, ``spectrum``)
    and their sum in quadrature (:func:`fiberlab.compression.phi_error_budget`)."""

    phi_exp: float
    stderr: float
    parts: dict
    n_resamples: int = 0
    resample_mean: float = float("nan")
    warnings: tuple = ()


def phi_error_budget(
    fit: CompressionFit,
    refit,
    *,
    kappa_J_m,
    kappa_stderr_J_m=0.0,
    geometry_for=None,
    fiber_count=None,
    fiber_count_stderr=0.0,
    spectra=(),
    min_resamples=5,
):
    """Φ_exp's error: the fit ⊕ κ ⊕ N ⊕ the spectrum, added in quadrature.

    κ and N enter by first-order propagation, their sensitivities from refits at ±1σ; N
    moves 𝒩, ρ and d through ``geometry_for(N)``.  The spectrum, measured on a few tens of
    fibers, enters as the spread of Φ_exp refitted on bootstrap resamples of them
    (``spectra``), D0 held at the fit's.

    Parameters
    ----------
    fit : CompressionFit
        The fit whose Φ_exp the budget is of.
    refit : callable(kappa_J_m, geometry, spectrum=None, D0_m=None) -> CompressionFit
        The same fit with one input changed.
    kappa_J_m, kappa_stderr_J_m : float
    geometry_for : callable(fiber_count) -> StackGeometry, optional
    fiber_count, fiber_count_stderr : float, optional
        N and its error (0: N is exact, or 𝒩 is given and N does not enter).
    spectra : sequence of DataFrame
        Bootstrap spectra (``q_per_m``, ``z_m2``).
    min_resamples : int
        Fewest successful refits for the spectrum's part to be given.

    A refit that is withheld (:attr:`CompressionFit.withheld`) counts as one that failed:
    the κ or N part is then not given (a warning says why), a bootstrap resample is left out.

    Returns
    -------
    fiberlab.compression.PhiBudget

    Raises
    ------
    ValueError
        ``fit`` is not a CompressionFit, or one without Φ_exp (:func:`fit_stress`'s).
    StageError
        ``fit`` is withheld (:attr:`CompressionFit.withheld`): its reason, there is no Φ_exp
        to give an error of.
    """

    validate.instance("fit", fit, CompressionFit, "fit_compression")
    if fit.withheld is not None:
        raise StageError(f"Φ_exp withheld: {fit.withheld}")
    if not np.isfinite(fit.phi_exp):
        raise ValueError("fit has no Φ_exp to give an error budget of (fit_stress's: no P_self)")

    def phi_of(*args, what):
        again = refit(*args)
        if again.withheld is not None:
            raise StageError(f"the refit {what} is withheld: {again.withheld}")
        return again.phi_exp

    parts = {"fit": fit.phi_exp_stderr}
    warnings = []
    try:
        if kappa_stderr_J_m and np.isfinite(kappa_stderr_J_m) and kappa_stderr_J_m > 0:
            hi = phi_of(kappa_J_m + kappa_stderr_J_m, fit.geometry, what="at κ + 1σ")
            lo = phi_of(kappa_J_m - kappa_stderr_J_m, fit.geometry, what="at κ − 1σ")
            parts["kappa"] = abs(hi - lo) / 2
        if fiber_count_stderr and fiber_count_stderr > 0 and geometry_for is not None:
            hi = phi_of(kappa_J_m, geometry_for(fiber_count + fiber_count_stderr),
                        what="at N + 1σ")  # fmt: skip
            lo = phi_of(kappa_J_m, geometry_for(fiber_count - fiber_count_stderr),
                        what="at N − 1σ")  # fmt: skip
            parts["fiber_count"] = abs(hi - lo) / 2
    except FiberlabError as exc:
        warnings.append(f"Φ_exp error propagation incomplete: {exc.reason}")
    reps = []
    for spec in spectra:
        try:
            reps.append(phi_of(kappa_J_m, fit.geometry, spec, fit.D0_m, what="on a resample"))
        except FiberlabError:
            continue
    if len(reps) >= min_resamples:
        parts["spectrum"] = float(np.std(reps, ddof=1))
    stderr = float(np.sqrt(sum(v**2 for v in parts.values() if np.isfinite(v))))
    return PhiBudget(
        phi_exp=fit.phi_exp,
        stderr=stderr,
        parts=parts,
        n_resamples=len(reps),
        resample_mean=float(np.mean(reps)) if reps else float("nan"),
        warnings=tuple(warnings),
    )


#: Parts of Φ_exp's error budget that every log of a sample shares: one κ, one spectrum
#: (its bootstrap resamples the same fibres for every log), one fibre count N.  An error in
#: any of them moves every log's Φ_exp the same way, so a mean over the logs does not
#: average it down by √n.
COMMON_BUDGET_PARTS = ("kappa", "fiber_count", "spectrum")


@dataclass(frozen=True)
class CombinedPhi:
    """Φ_exp of a sample from several compression logs (:func:`combine_phi_exp`).

    Attributes
    ----------
    phi_exp, stderr : float
        The sample's Φ_exp and its whole error.
    parts : dict of str to float
        ``replicates`` (the logs' own errors and the scatter between them, as
        :func:`fiberlab.replicates.combine_replicates` gives it), then each part of
        :data:`COMMON_BUDGET_PARTS` that the logs' budgets have; ``stderr`` is their sum in
        quadrature.
    replicates : fiberlab.replicates.ReplicateSummary
        Each log's Φ_exp and own error, the method, the between-log scatter τ and the logs
        that disagree with the others (``replicates.disagreeing``).
    excluded : tuple of (str, str)
        (label, why) of the logs that gave no Φ_exp (withheld fit, no budget).
    warnings : tuple of str
        A log that disagrees with the others.
    notes : tuple of str
        A common part computed on some of the logs only (it is every log's).
    n_resamples : int
        Fewest bootstrap refits of the spectrum among the logs that have them.
    resample_mean : float
        Their weighted mean of the bootstrap means (a diagnostic; NaN when no log has one).
    """

    phi_exp: float
    stderr: float
    parts: dict[str, float]
    replicates: ReplicateSummary
    excluded: tuple[tuple[str, str], ...] = ()
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    n_resamples: int = 0
    resample_mean: float = float("nan")

    def as_budget(self):
        """The combination as a :class:`fiberlab.compression.PhiBudget` (what
        :class:`fiberlab.results.CompressionResult` reports as the sample's Φ_exp)."""

        return PhiBudget(phi_exp=self.phi_exp, stderr=self.stderr, parts=dict(self.parts),
                         n_resamples=self.n_resamples, resample_mean=self.resample_mean,
                         warnings=self.warnings)  # fmt: skip

    def describe(self) -> str:
        """One line: the combined Φ_exp with its error and how it was made."""
        from .estimate import format_err, format_pm

        line = self.replicates.describe("Φ_exp (own errors: the fit's)")
        common = [f"{k} ± {format_err(v)}" for k, v in self.parts.items() if k != "replicates"]
        line += f"; with the parts common to every log ({', '.join(common) or 'none'}): "
        line += f"Φ_exp = {format_pm(self.phi_exp, self.stderr)}"
        if self.excluded:
            line += "; not combined: " + ", ".join(f"{lab} ({why})" for lab, why in self.excluded)
        return line


def combine_phi_exp(per_log) -> CombinedPhi:
    """Φ_exp of a sample from several compression logs, each with its own fit and budget.

    Each log's Φ_exp comes with its own error, the parts of its budget that are its alone
    (the fit's, and any part not in :data:`COMMON_BUDGET_PARTS`), added in quadrature.  They
    are combined by :func:`fiberlab.replicates.combine_replicates`: weights 1/(s_i² + τ²)
    with τ the scatter between the logs beyond their own errors, an error that covers that
    scatter, and a log that disagrees with the others named.  The parts common to every log
    (κ, N, the spectrum) would move every log's Φ_exp together: each enters once, as the
    mean of the logs' parts with the same weights (the change of the combined Φ_exp when κ
    moves by 1σ), added in quadrature to the replicates' error, never divided by √n.

    Parameters
    ----------
    per_log : sequence of (str, CompressionFit, PhiBudget or None)
        Each log's label (its file name), its fit (:func:`fit_compression`) and its budget
        (:func:`phi_error_budget`; None where the fit is withheld).  All fits must use the
        same κ (one sample).

    Returns
    -------
    CombinedPhi

    Raises
    ------
    ValueError
        No logs, an entry that is not (label, CompressionFit, PhiBudget or None), labels
        that repeat, fits with different κ.
    StageError
        No log gives a Φ_exp (each withheld or without a budget): the error names each with
        its reason.

    Examples
    --------
    Four logs of one stack, the fourth a Φ_exp far from the others:

    >>> from fiberlab.compression import combine_phi_exp
    >>> from fiberlab.compression import PhiBudget
    >>> def log(phi):  # a stand-in for a fit: what combine_phi_exp reads of it
    ...     return CompressionFit(table=None, phi_exp=phi, phi_exp_stderr=0.1, D0_m=0.02,
    ...         D0_stderr_m=1e-4, D0_detected=True, d0_m=1e-3, wavelength_m=0.05,
    ...         geometry=None, kappa_J_m=3e-9, k_max_per_m=1e3, n_modes=10, noise_Pa=1.0,
    ...         aic=0.0, peers=())
    >>> logs = [(f"log{i}.csv", log(phi), PhiBudget(phi, 0.32, {"fit": 0.1, "kappa": 0.3}))
    ...         for i, phi in enumerate([8.0, 8.1, 7.9, 9.5], start=1)]
    >>> c = combine_phi_exp(logs)
    >>> c.replicates.disagreeing[0][0], f"{c.parts['kappa']:.2f}"
    ('log4.csv', '0.30')
    """
    from .replicates import combine_replicates

    entries = list(per_log) if isinstance(per_log, list | tuple) else None
    if not entries:
        raise ValueError("per_log must be a non-empty list of (label, CompressionFit, "
                         "PhiBudget or None)")  # fmt: skip
    for entry in entries:
        ok = (isinstance(entry, tuple | list) and len(entry) == 3 and isinstance(entry[0], str)
              and isinstance(entry[1], CompressionFit)
              and (entry[2] is None or isinstance(entry[2], PhiBudget)))  # fmt: skip
        if not ok:
            raise ValueError(f"per_log entries must be (label, CompressionFit, PhiBudget or "
                             f"None), got {type(entry).__name__} {entry!r:.80}")  # fmt: skip
    labels = [e[0] for e in entries]
    if len(set(labels)) != len(labels):
        raise ValueError(f"per_log labels repeat: {labels}")
    used, excluded = [], []
    for label, fit, budget in entries:
        if fit.withheld is not None:
            excluded.append((label, f"Φ_exp withheld: {fit.withheld}"))
        elif budget is None or not np.isfinite(budget.phi_exp):
            excluded.append((label, "no Φ_exp budget"))
        else:
            used.append((label, fit, budget))
    if not used:
        raise StageError("no compression log gives a Φ_exp: "
                         + "; ".join(f"{lab}: {why}" for lab, why in excluded))  # fmt: skip
    kappas = np.array([fit.kappa_J_m for _, fit, _ in used])
    if np.ptp(kappas) > 1e-9 * np.max(np.abs(kappas)):
        raise ValueError(f"the fits use different κ ({', '.join(f'{k:.4g}' for k in kappas)} "
                         "J·m): logs of one sample share one κ")  # fmt: skip
    own = [float(np.sqrt(sum(v**2 for k, v in b.parts.items() if k not in COMMON_BUDGET_PARTS)))
           for _, _, b in used]  # fmt: skip
    rep = combine_replicates([b.phi_exp for _, _, b in used], own, [lab for lab, _, _ in used])
    weights = _replicate_weights(rep)
    parts = {"replicates": rep.stderr}
    warnings, notes = [], []
    for name in COMMON_BUDGET_PARTS:
        have = [(w, b.parts[name]) for w, (_, _, b) in zip(weights, used, strict=True)
                if np.isfinite(b.parts.get(name, np.nan))]  # fmt: skip
        if not have:
            continue
        if len(have) < len(used):
            # common to every log by its nature (κ, N, the spectrum are the sample's), so one
            # log's is every log's: the pipeline bootstraps the spectrum on one log only
            lacking = [lab for lab, _, b in used if not np.isfinite(b.parts.get(name, np.nan))]
            notes.append(f"Φ_exp's {name} part, common to every log, is computed on "
                         f"{len(have)} of them (not on {', '.join(lacking)})")  # fmt: skip
        w, v = np.array(have).T
        parts[name] = float(np.sum(w * v) / np.sum(w))
    warnings += [f"{lab}: Φ_exp disagrees with the other logs by {z:.1f}σ"
                 for lab, z in rep.disagreeing]  # fmt: skip
    means = np.array([b.resample_mean for _, _, b in used])
    boot = np.isfinite(means) & np.array([b.n_resamples > 0 for _, _, b in used])
    return CombinedPhi(
        phi_exp=rep.value,
        stderr=float(np.sqrt(sum(v**2 for v in parts.values()))),
        parts=parts,
        replicates=rep,
        excluded=tuple(excluded),
        warnings=tuple(warnings),
        notes=tuple(notes),
        n_resamples=min((b.n_resamples for (_, _, b), ok in zip(used, boot, strict=True) if ok),
                        default=0),  # fmt: skip
        resample_mean=(float(np.sum(weights[boot] * means[boot]) / np.sum(weights[boot]))
                       if boot.any() else float("nan")),  # fmt: skip
    )


def _replicate_weights(rep) -> np.ndarray:
    """The weights :func:`fiberlab.replicates.combine_replicates` gave each replicate:
    1/(s² + τ²), or equal where an error is unknown (its plain mean)."""
    s = np.asarray(rep.stderrs, float)
    if rep.method in ("weighted mean", "random-effects mean"):
        return 1.0 / (s**2 + rep.tau**2)
    return np.ones(s.size)
