"""Close the loop of a design: simulate the stack it describes and compare it with the target,
with no fit.

A design (:mod:`fiberlab.design`) predicts its stress from the mean-field EOS and a Φ taken
from fiberlab's own simulations (:mod:`fiberlab.phi_num`).  The closed loop checks that
prediction where no experiment is needed: it draws the design's fibers with the generator the
simulations use (:func:`fiberlab.sim.systems.pld_stack`: Gaussian clamped-mode amplitudes of
the design's spectrum), compresses a stack of them with :mod:`fiberlab.sim`, and sets the
simulated stress beside the target in the mean-field window.  Nothing is fitted: the window
is chosen by the Φ_num criterion on the simulation alone, and the stresses are compared as
they are.

Units.  A fiber of length L is ``n_beads`` beads, so σ = L/N_b and ⟨ζ0²⟩^½ = N_b ζ_rms/L
beads; the simulation's κ (2000 ε σ, the table's) fixes ε = κ/(2000 σ); a 2D stress P^(2d)
(ε/σ²) is ρ ε/σ² in Pa (ρ = √N/L_y stress planes per metre, as in the design's EOS) and a
gap per layer d (σ) is σ d in metres.  The simulated stack has the table's 20 layers, the
design √N: the mean-field stress per layer is a function of d alone (the assumption Φ_num
itself rests on), and at a fixed d it hardly depends on the first-contact gap d0 (P_self at
d ≤ 0.53 ⟨ζ0²⟩^½ changes by ≤ 1.3 % for d0 from 1.7 to 5 ⟨ζ0²⟩^½ at α = 2–4; tested), so
the two are compared at the same d, i.e. at D0/D = d0_design/d.  Where the design's d0
differs from the one its own fibers touch at, the page says so: the compression axis of the
target then assumes a first contact the fibers do not have.

Each stack is run with its half-size copy (half the beads, every length halved, same seed)
and extrapolated to infinite bead resolution as the table is
(:func:`fiberlab.sim.analysis.extrapolate_resolution`); the seeds are not the table's
(default 100, 101), so the loop tests the table on stacks it has not seen.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import phi_num as _table
from .errors import ConfigError, UsageError
from .estimate import Estimate

__all__ = [
    "LoopSettings",
    "ClosedLoopResult",
    "loop_systems",
    "loop_scales",
    "crimp_profiles",
    "contact_gap_m",
    "write_profiles",
    "compare_loop",
    "sim_features",
    "run_closed_loop",
    "load_loop_runs",
]


@dataclass(frozen=True)
class LoopSettings:
    """How the design's stack is simulated.  The defaults are the Φ_num table's settings
    (:data:`fiberlab.phi_num.PRODUCTION`, :data:`~fiberlab.phi_num.PROTOCOL`,
    :data:`~fiberlab.phi_num.ANALYSIS`) with seeds the table did not use.

    Attributes
    ----------
    n_fibers : int
        Layers of the simulated stack.
    n_beads : int
        Beads per fiber (even: the half-size copy has ``n_beads // 2``).
    seeds : tuple of int
    kappa : float
        κ of the simulation (ε σ); a unit choice (it fixes ε), kept at the table's.
    protocol, fire, analysis : dict
        Sweep tables ``[protocol]``, ``[fire]``, ``[analysis]`` (the window criterion).
    extrapolate : bool
        Run the half-size copies and extrapolate (False: the ``n_beads`` runs alone, faster
        and bead-limited).
    exact_spectrum : bool
        Draw the stacks so that their fibers realise the design's spectrum exactly
        (:func:`fiberlab.sim.systems.pld_stack`'s ``exact_spectrum``: each mode's amplitudes
        rescaled to mean square z_k over the stack), as a manufactured population of many
        fibers would; False draws plain samples of it, whose low modes scatter.
    """

    n_fibers: int = _table.PRODUCTION["n_fibers"]
    n_beads: int = _table.PRODUCTION["n_beads"]
    seeds: tuple = (100, 101)
    kappa: float = _table.PRODUCTION["kappa"]
    protocol: dict = field(default_factory=lambda: dict(_table.PROTOCOL))
    fire: dict = field(default_factory=lambda: dict(_table.FIRE))
    analysis: dict = field(default_factory=lambda: dict(_table.ANALYSIS))
    extrapolate: bool = True
    exact_spectrum: bool = True

    def __post_init__(self):
        if self.n_fibers < 2:
            raise ValueError(f"n_fibers must be >= 2, got {self.n_fibers}")
        if self.n_beads < 32 or self.n_beads % 2:
            raise ValueError(f"n_beads must be even and >= 32, got {self.n_beads}")
        if not self.seeds:
            raise ValueError("at least one seed")

    def window(self):
        from .sim.analysis import PhiWindow

        return PhiWindow(**self.analysis)

    def to_dict(self) -> dict:
        return dict(n_fibers=self.n_fibers, n_beads=self.n_beads, seeds=list(self.seeds),
                    kappa=self.kappa, protocol=self.protocol, fire=self.fire,
                    analysis=self.analysis, extrapolate=self.extrapolate,
                    exact_spectrum=self.exact_spectrum)  # fmt: skip


def loop_systems(params: dict, settings: LoopSettings | None = None) -> tuple:
    """The ``[system]`` tables (reduced units) of the design's stack and of its half-size copy.

    Parameters
    ----------
    params : dict
        A design (:meth:`fiberlab.design.DesignProblem.params`, SI).
    settings : LoopSettings, optional

    Examples
    --------
    >>> p = dict(alpha=3.0, zeta_rms_m=1.5e-4, length_m=0.05, kmin=1, kmax=40,
    ...          kappa_J_m=1e-9, fiber_count=1e4, D0_m=5e-3, Ly_m=0.02)
    >>> big, half = loop_systems(p)
    >>> big["n_beads"], round(big["zeta_rms"], 6), half["n_beads"], round(half["zeta_rms"], 6)
    (1000, 3.0, 500, 1.5)
    """
    s = LoopSettings() if settings is None else settings
    zeta = float(params["zeta_rms_m"]) / float(params["length_m"]) * s.n_beads
    big = dict(kind="pld", n_fibers=s.n_fibers, n_beads=s.n_beads, alpha=float(params["alpha"]),
               zeta_rms=zeta, kmin=int(params["kmin"]), kmax=int(params["kmax"]),
               kappa=float(s.kappa))  # fmt: skip
    if s.exact_spectrum:
        big["exact_spectrum"] = True
    half = dict(big, n_beads=s.n_beads // 2, zeta_rms=zeta / 2)
    return big, half


def loop_scales(params: dict, settings: LoopSettings | None = None) -> dict:
    """SI values of the simulation's units for a design: ``sigma_m`` (the bead size, m) and
    ``pressure_Pa`` (one ε/σ² of 2D stress, in Pa of the design's stack)."""
    s = LoopSettings() if settings is None else settings
    sigma = float(params["length_m"]) / s.n_beads
    rho = math.sqrt(float(params["fiber_count"])) / float(params["Ly_m"])
    eps = float(params["kappa_J_m"]) / (s.kappa * sigma)
    return dict(sigma_m=sigma, epsilon_J=eps, pressure_Pa=rho * eps / sigma**2)


def _stacks(params: dict, s: LoopSettings, seeds):
    """(seed, Stack) of the design's simulated stacks: the generator the sweep runs."""
    from .sim.systems import make_stack

    big, _ = loop_systems(params, s)
    system = {k: v for k, v in big.items() if k != "kind"}
    for seed in seeds:
        yield seed, make_stack("pld", **system, seed=seed)


def crimp_profiles(params: dict, settings: LoopSettings | None = None) -> pd.DataFrame:
    """The intrinsic shapes of the simulated fibers, in metres: a crimp profile per fiber.

    The same generator as the simulation (:func:`fiberlab.sim.systems.pld_stack`, one stack
    per seed), so these are the fibers whose stack the closed loop compresses.  Each profile
    is a sum of clamped-beam modes k_min…k_max: ζ and its slope vanish at both ends.

    Returns
    -------
    DataFrame
        ``seed``, ``fiber``, ``x_m``, ``zeta_m``.
    """
    s = LoopSettings() if settings is None else settings
    sigma = loop_scales(params, s)["sigma_m"]
    parts = []
    for seed, st in _stacks(params, s, s.seeds):
        for n in range(st.n_fibers):
            parts.append(pd.DataFrame({"seed": seed, "fiber": n, "x_m": st.x * sigma,
                                       "zeta_m": st.zeta0[n] * sigma}))  # fmt: skip
    return pd.concat(parts, ignore_index=True)


def contact_gap_m(params: dict, settings: LoopSettings | None = None, *, seeds=None) -> Estimate:
    """The first-contact gap per layer d0 (m) of stacks of the design's fibers: where the
    simulation's stacks first touch (geometry only, nothing is simulated), mean ± standard
    error over ``seeds`` (default the settings' seeds).

    d0 is set by the fibers (about 2.5 ⟨ζ0²⟩^½ for 20-layer stacks), so a design whose D0 is
    free or given can be checked against it: √N · d0 is the D0 a stack of those fibers has.
    """
    from .sim.forces import CONTACT_DIAMETER
    from .sim.protocol import contact_positions

    s = LoopSettings() if settings is None else settings
    sigma = loop_scales(params, s)["sigma_m"]
    d0 = []
    for _, st in _stacks(params, s, s.seeds if seeds is None else seeds):
        _, gap = contact_positions(st)
        d0.append((gap - st.n_fibers * CONTACT_DIAMETER) / st.n_fibers * sigma)
    d0 = np.asarray(d0)
    err = float(d0.std(ddof=1) / math.sqrt(d0.size)) if d0.size > 1 else math.nan
    return Estimate(float(d0.mean()), err)


def write_profiles(profiles: pd.DataFrame, folder) -> list:
    """One CSV per fiber (``seed<s>_fiber<nn>.csv``: ``x_m``, ``zeta_m``) in ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for (seed, n), g in profiles.groupby(["seed", "fiber"], sort=True):
        p = folder / f"seed{seed}_fiber{n:02d}.csv"
        g[["x_m", "zeta_m"]].to_csv(p, index=False, float_format="%.9g")
        paths.append(p)
    return paths


@dataclass(frozen=True, repr=False)
class ClosedLoopResult:
    """The simulated stack of a design beside its target.

    Attributes
    ----------
    runs : DataFrame
        One row per seed and converged step: ``seed``, ``step``, ``D_over_D0``, ``d_m``,
        ``x`` (= d0_design/d, the target's D0/D at that gap), ``P_sim_Pa`` (extrapolated),
        ``P_big_Pa`` (the ``n_beads`` run alone), ``P_design_Pa`` (the design's EOS),
        ``P_target_Pa`` (the target's points interpolated in ln–ln, NaN outside them).
    mean : DataFrame
        One row per step converged in every seed: the same columns averaged in ln P over
        the seeds, ``spread_log`` (their standard deviation in ln P), ``in_window``.
    window : tuple or None
        (lowest, highest) D/D0 of the mean-field window of the seed-averaged stack.
    x_window : tuple or None
        The same window in the target's D0/D.
    dev_target, dev_design : float
        Largest |ln(P_sim/P)| in the window, in units of ln(1 + tolerance), against the
        target's points (NaN where none falls in the window) and features (the largest over
        both) and against the design's EOS.
    dev_big : float
        ``dev_target`` (or ``dev_design``) of the ``n_beads`` runs alone, without the
        extrapolation.
    dev_realised : float
        The same against the design's model applied to the simulated fibers themselves
        (their own spectrum and first contact, ``P_real_Pa``): Φ_num's error alone, without
        the sampling of a few simulated fibers.
    tolerance : float
    phi : Estimate
        The Φ of the design's prediction; with a local Φ (``[phi] local``), the table's
        window Φ_num at the design's α, for reference (the prediction's Φ per step is the
        ``phi_design`` column of ``runs`` and ``mean``); NaN where the table has none.
    phi_seed_std : float
        Φ_num's spread over the table's seeds at the design's α (how far one stack scatters).
    phi_sim : float
        The Φ the seed-averaged simulated stack has in its window (fitted as the table's
        are; for information: the comparison uses the design's Φ, never this).
    calibration : dict
        The prediction's own errors in the window, as relative stress errors (max over the
        window): ``phi_stderr`` (from Φ's standard error), ``phi_seed_spread`` (the table's
        seed spread, for the mean of this many seeds), ``window_residual`` (the rms ln P of
        the table's fits near this α: one Φ describes a stack only to that), ``sampling``
        (how far the simulated fibers' own spectrum puts P_self from the design's).  The
        verdict's widened tolerance is ln(1 + tolerance) plus their sum in quadrature.
    d0_design_m, d0_sim_m : float
        First-contact gap per layer the design assumes, and the one its simulated fibers
        touch at (mean over seeds).
    verdict : str
    notes : tuple of str
    settings : LoopSettings
    params : dict
        The design simulated (SI).
    seconds : float
    features : DataFrame
        The target's features measured on the simulated seed mean inside the window
        (:func:`sim_features`); they count in ``dev_target`` and the verdict like points.
    dev_all_steps : float
        ``dev_target`` over every compressed step with a target point, inside the window or
        not (for information; the verdict is the window's).
    """

    runs: pd.DataFrame
    mean: pd.DataFrame
    window: tuple | None
    x_window: tuple | None
    dev_target: float
    dev_design: float
    dev_big: float
    dev_realised: float
    tolerance: float
    phi: Estimate
    phi_seed_std: float
    phi_sim: float
    calibration: dict
    d0_design_m: float
    d0_sim_m: float
    verdict: str
    notes: tuple
    settings: LoopSettings
    params: dict = field(default_factory=dict)
    seconds: float = math.nan
    features: pd.DataFrame = field(default_factory=lambda: sim_features((), None))
    dev_all_steps: float = math.nan

    @property
    def ok(self) -> bool:
        """The simulated stack meets the target (not only the design's own EOS) within its
        tolerance in the mean-field window."""
        return self.verdict.startswith("meets")

    def __repr__(self):
        return f"ClosedLoopResult({self.verdict})"

    def to_dict(self) -> dict:
        """JSON-ready summary (``design.json``'s ``closed_loop``)."""
        return {
            "verdict": self.verdict,
            "ok": self.ok,
            "window_D_over_D0": list(self.window) if self.window else None,
            "window_D0_over_D": list(self.x_window) if self.x_window else None,
            "dev_target": self.dev_target,
            "dev_all_steps": self.dev_all_steps,
            "dev_design": self.dev_design,
            "dev_without_extrapolation": self.dev_big,
            "dev_realised": self.dev_realised,
            "tolerance": self.tolerance,
            "phi": self.phi.value,
            "phi_stderr": self.phi.stderr,
            "phi_seed_std": self.phi_seed_std,
            "phi_sim": self.phi_sim,
            "calibration": self.calibration,
            "d0_design_m": self.d0_design_m,
            "d0_sim_m": self.d0_sim_m,
            "notes": list(self.notes),
            "features": self.features.to_dict(orient="records"),
            "settings": self.settings.to_dict(),
            "design": self.params,
            "seconds": self.seconds,
        }


def sim_features(features, window_mean) -> pd.DataFrame:
    """The target's features measured on the simulated stack, inside its mean-field window.

    Parameters
    ----------
    features : sequence of fiberlab.design.Feature
    window_mean : DataFrame or None
        The seed-mean steps in the window (``x`` = D0/D on the design's axis, ``P_sim_Pa``).

    Returns
    -------
    DataFrame
        One row per feature: ``kind``, ``at``, ``target``, ``tolerance``, ``simulated``,
        ``dev`` (|ln simulated/target| in units of ln(1 + tolerance); NaN when not measured,
        +inf when the simulated value is not positive), ``slope`` (d ln P/d ln x at a
        compression feature's crossing) and ``note`` (why not, or why infinite).
        Pressure: ln P interpolated linearly in ln x between the
        steps; stiffness: K = P d ln P/d ln x, the slope by second-order differences
        (``numpy.gradient``) interpolated the same way; compression: the first x where P
        reaches the value.  Nothing is taken from outside the window.
    """
    cols = ["kind", "at", "target", "tolerance", "simulated", "dev", "slope", "note"]
    rows = []
    m = None
    if window_mean is not None and len(window_mean) >= 2:
        m = window_mean.sort_values("x")
        lx = np.log(m["x"].to_numpy(float))
        lp = np.log(m["P_sim_Pa"].to_numpy(float))
    for f in features:
        sim, note, slope = math.nan, "", math.nan
        if m is None:
            note = "fewer than 2 window steps"
        elif f.kind in ("pressure", "stiffness"):
            la = math.log(f.at)
            if not lx[0] <= la <= lx[-1]:
                note = (f"D0/D = {f.at:g} lies outside the window "
                        f"({math.exp(lx[0]):.3g}–{math.exp(lx[-1]):.3g})")  # fmt: skip
            else:
                sim = math.exp(np.interp(la, lx, lp))
                if f.kind == "stiffness":
                    sim *= float(np.interp(la, lx, np.gradient(lp, lx)))
        else:
            above = np.flatnonzero(lp >= math.log(f.at))
            if above.size == 0 or above[0] == 0:
                note = (f"P = {f.at:.3g} Pa is not crossed inside the window "
                        f"({math.exp(lp.min()):.3g}–{math.exp(lp.max()):.3g} Pa)")  # fmt: skip
            else:
                j = above[0]
                slope = (lp[j] - lp[j - 1]) / (lx[j] - lx[j - 1])
                sim = math.exp(lx[j - 1] + (math.log(f.at) - lp[j - 1]) / slope)
        if sim > 0:
            dev = abs(math.log(sim / f.value)) / math.log1p(f.tolerance)
        elif sim == sim:  # measured, but not positive (a stiffness where the mean falls)
            dev, note = math.inf, f"the simulated {f.kind} is {sim:.3g}, not positive"
        else:
            dev = math.nan
        rows.append(dict(kind=f.kind, at=f.at, target=f.value, tolerance=f.tolerance,
                         simulated=sim, dev=dev, slope=slope, note=note))  # fmt: skip
    return pd.DataFrame(rows, columns=cols)


def _target_curve(target):
    """ln P_target(ln x) from the target's points (NaN outside them), or None."""
    if target.x.size < 2:
        return None
    o = np.argsort(target.x)
    lx, lp = np.log(target.x[o]), np.log(target.P_Pa[o])

    def f(x):
        v = np.interp(np.log(x), lx, lp, left=np.nan, right=np.nan)
        return np.exp(v)

    return f


def _per_seed(seed, big, small, params, phi, spread, problem, scales):
    from .design import design_stress_parts
    from .sim.analysis import extrapolate_resolution

    def usable(t):  # a stress to compare in ln P: compressed, in the thin-fiber range
        return t[np.isfinite(t["P_self"]) & (t["d"] > 0) & (t["P2d"] > 0) & (t["P_self"] > 0)]

    conv = usable(big[big["status"] == "converged"])
    if small is not None:
        t = usable(extrapolate_resolution(big, small))
        t = t[t["step"].isin(conv["step"])]
        P_big = conv.set_index("step").loc[t["step"], "P2d"].to_numpy(float)
    else:
        t, P_big = conv, conv["P2d"].to_numpy(float)
    d_m = t["d"].to_numpy(float) * scales["sigma_m"]
    x = _d0_design_m(params) / d_m
    out = pd.DataFrame({
        "seed": seed, "step": t["step"].to_numpy(int), "D_over_D0": t["D_over_D0"].to_numpy(float),
        "d_sigma": t["d"].to_numpy(float), "d_m": d_m, "x": x,
        "P_sim_Pa": t["P2d"].to_numpy(float) * scales["pressure_Pa"],
        "P_big_Pa": P_big * scales["pressure_Pa"],
        "P_ref_Pa": t["P_ref"].to_numpy(float) * scales["pressure_Pa"],
        "P_self_Pa": t["P_self"].to_numpy(float) * scales["pressure_Pa"],
    })  # fmt: skip
    # x ≤ 1 (a gap wider than the design's first contact): the design predicts no stress
    xc = np.maximum(x, 1.0)
    pr, ps = design_stress_parts(xc, params, quality=problem.quality)
    lp = problem.phi.profile(params, xc)
    if lp is None:
        f_d = np.full(x.shape, phi.value)
        f_err, f_std = np.full(x.shape, phi.stderr), np.full(x.shape, spread)
        # the design's model applied to the simulated fibers themselves (their own spectrum
        # and first contact): what is left between it and P_sim is Φ_num's own error
        f_real = f_d
        out_phi = np.zeros(x.shape, bool)
    else:
        f_d, f_err, f_std = lp.phi, lp.stderr, lp.std
        out_phi = ~lp.inside
        d_over_zeta = t["d"].to_numpy(float) / t["zeta_rms"].to_numpy(float)
        f_real = _table.local_phi(params["alpha"], d_over_zeta,
                                  kmax=problem.phi.kmax_table).phi  # fmt: skip
    out["phi_design"], out["phi_design_stderr"], out["phi_design_std"] = f_d, f_err, f_std
    out["phi_outside"] = out_phi
    out["P_design_Pa"] = np.where(x > 1, pr + f_d * ps, 0.0)
    out["P_self_design_Pa"] = np.where(x > 1, ps, 0.0)
    out["P_real_Pa"] = out["P_ref_Pa"] + f_real * out["P_self_Pa"]
    f = _target_curve(problem.target)
    out["P_target_Pa"] = f(x) if f is not None else np.nan
    return out


def _table_residual(alpha, phi_model) -> float:
    """The largest rms ln P residual of the table's Φ_num fits next to ``alpha``: how far one
    Φ describes a stack inside its window."""
    try:
        c = _table.curve(phi_model.kmax_table)
    except ValueError:
        return math.nan
    if "rms_log_max" not in c or c.empty:
        return math.nan
    a = c["alpha"].to_numpy(float)
    i = int(np.searchsorted(a, alpha))
    near = c.iloc[sorted({max(i - 1, 0), min(i, a.size - 1)})]
    return float(near["rms_log_max"].max())


def _d0_design_m(params) -> float:
    """The first-contact gap per layer the design assumes: D0/𝒩, 𝒩 = √N."""
    return params["D0_m"] / math.sqrt(params["fiber_count"])


def _nanmax(v) -> float:
    v = np.asarray(v, float)
    v = v[~np.isnan(v)]
    return float(v.max()) if v.size else math.nan


def _geo(g, col):
    v = g[col].to_numpy(float)
    return float(np.exp(np.mean(np.log(v)))) if np.all(v > 0) else float(np.mean(v))


def compare_loop(problem, params: dict, big: dict, small: dict | None = None, *,
                 settings: LoopSettings | None = None, seconds=math.nan) -> ClosedLoopResult:
    """Compare the simulated stacks of a design with its target and its own prediction.

    Parameters
    ----------
    problem : fiberlab.design.DesignProblem
    params : dict
        The design simulated (SI).
    big, small : dict
        Seed → :func:`fiberlab.sim.analysis.compare_pld` table of the ``n_beads`` run and of
        its half-size copy (``small`` None: no extrapolation).
    settings : LoopSettings, optional

    Returns
    -------
    ClosedLoopResult
    """
    from .design import _window_phi
    from .sim.analysis import fit_phi, mean_field_window

    s = LoopSettings() if settings is None else settings
    phi = _window_phi(problem, params["alpha"])
    try:
        spread = _table.phi_seed_std(params["alpha"], kmax=problem.phi.kmax_table) \
            if problem.phi.source == "simulation" else math.nan
    except ValueError:
        spread = math.nan
    residual = _table_residual(params["alpha"], problem.phi) if problem.phi.source == \
        "simulation" else math.nan
    if small is not None and set(small) != set(big):
        raise ValueError(f"half-size copies for seeds {sorted(small)}, runs for {sorted(big)}")
    scales = loop_scales(params, s)
    parts = [_per_seed(seed, big[seed], None if small is None else small[seed], params, phi,
                       spread, problem, scales) for seed in sorted(big)]  # fmt: skip
    runs = pd.concat(parts, ignore_index=True)
    # step 0 is first contact: its d is the gap per layer the fibers touch at
    d0_sim = float(np.mean([b["d"].iloc[0] for b in big.values()])) * scales["sigma_m"]
    d0_design = _d0_design_m(params)
    tol = float(problem.target.tolerance) if problem.target.x.size else min(
        [f.tolerance for f in problem.target.features] or [0.1])  # fmt: skip
    notes = []

    # the steps every seed converged at, averaged over seeds in ln P
    n_seeds = runs["seed"].nunique()
    common = runs.groupby("step").filter(lambda g: g["seed"].nunique() == n_seeds)
    rows = []
    for step, g in common.groupby("step", sort=True):
        lr = np.log(g["P_sim_Pa"].to_numpy(float))
        row = dict(step=step, D_over_D0=float(g["D_over_D0"].mean()),
                   P_sim_Pa=float(np.exp(lr.mean())),
                   spread_log=float(lr.std(ddof=1)) if lr.size > 1 else np.nan)  # fmt: skip
        for col in ("d_m", "d_sigma", "x", "P_big_Pa", "P_ref_Pa", "P_self_Pa", "P_design_Pa",
                    "P_target_Pa", "P_self_design_Pa", "P_real_Pa"):  # fmt: skip
            row[col] = _geo(g, col)
        for col in ("phi_design", "phi_design_stderr", "phi_design_std"):
            row[col] = float(g[col].mean())
        row["phi_outside"] = bool(g["phi_outside"].any())
        rows.append(row)
    mean = pd.DataFrame(rows)
    window, phi_sim = None, math.nan
    if len(mean):
        # the Φ_num criterion on the seed-averaged stack, in the simulation's own terms
        sim_units = pd.DataFrame({"D_over_D0": mean["D_over_D0"], "d": mean["d_sigma"],
                                  "P2d": mean["P_sim_Pa"], "P_ref": mean["P_ref_Pa"],
                                  "P_self": mean["P_self_Pa"], "status": "converged"})  # fmt: skip
        w = s.window()
        window = w.fixed if w.fixed is not None else mean_field_window(
            sim_units, max_rms_log=w.max_rms_log, min_points=w.min_points, min_gap=w.min_gap)
        if window is not None:
            try:  # for information only: the comparison uses the design's Φ, not this
                phi_sim = fit_phi(sim_units, d_over_d0=window).phi
            except ValueError:
                pass
    if window is None:
        mean["in_window"] = False
    else:
        r = mean["D_over_D0"].to_numpy(float)
        mean["in_window"] = (r >= window[0] * (1 - 1e-9)) & (r <= window[1] * (1 + 1e-9))
    inw = mean[mean["in_window"]] if len(mean) else mean
    lt = math.log1p(tol)

    def dev(sim, ref, rows=inw):
        with np.errstate(divide="ignore"):
            v = np.log(rows[sim].to_numpy(float) / rows[ref].to_numpy(float))
        # NaN: no target there; ±inf (a stress the design says is zero) counts as a miss
        v = v[~np.isnan(v)]
        return (float(np.max(np.abs(v)) / lt), int(v.size)) if v.size else (math.nan, 0)

    (dev_t, n_t), (dev_d, _), (dev_r, _) = (
        dev("P_sim_Pa", "P_target_Pa"), dev("P_sim_Pa", "P_design_Pa"),
        dev("P_sim_Pa", "P_real_Pa"))  # fmt: skip
    dev_b = dev("P_big_Pa", "P_target_Pa" if n_t else "P_design_Pa")[0]
    # for information: every compressed step, inside the window or not (a local Φ claims the
    # whole compression; the verdict stays with the window)
    dev_all = dev("P_sim_Pa", "P_target_Pa", mean[mean["P_sim_Pa"] > 0])[0] if len(mean) \
        else math.nan
    cal = {"phi_stderr": math.nan, "phi_seed_spread": math.nan, "window_residual": math.nan,
           "sampling": math.nan}  # fmt: skip
    if len(inw):
        f = inw["phi_design"].to_numpy(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            share_i = f * inw["P_self_Pa"] / (inw["P_ref_Pa"] + f * inw["P_self_Pa"])
            share_i = share_i.to_numpy(float)
            cal["phi_stderr"] = _nanmax(share_i * inw["phi_design_stderr"] / f)
            cal["phi_seed_spread"] = _nanmax(share_i * inw["phi_design_std"] / f) \
                / math.sqrt(n_seeds)
        share = _nanmax(share_i)
        # a local Φ follows the drift inside the window that one Φ per α leaves as residual
        cal["window_residual"] = math.nan if problem.phi.local else residual
        # the simulated fibers are a sample of the spectrum: their own P_self differs from
        # the design's by this much (it shrinks as 1/√(fibers simulated))
        with np.errstate(divide="ignore", invalid="ignore"):
            samp = np.abs(np.log(inw["P_self_Pa"] / inw["P_self_design_Pa"]).to_numpy(float))
        samp = samp[np.isfinite(samp)]
        cal["sampling"] = float(samp.max()) * share if samp.size else math.nan
    x_window = (float(inw["x"].min()), float(inw["x"].max())) if len(inw) else None
    band = math.hypot(*[v for v in cal.values() if np.isfinite(v)])
    feats = sim_features(problem.target.features, inw)
    judged = feats[feats["dev"].notna()]
    points = bool(window is not None and len(inw)
                  and n_t >= min(s.window().min_points, len(inw)))  # fmt: skip
    # every item compared: the window's points (one tolerance; fewer than the criterion's
    # steps alone never make a comparison, but they count once a feature does) and the
    # features (each its own tolerance; a compression feature's error is in ln x, so the
    # prediction's stress errors enter it divided by the local d ln P/d ln x)
    use_points = n_t > 0 and (points or len(judged) > 0)
    worst = ([dev_t] if use_points else []) + [float(v) for v in judged["dev"]]
    in_band = ([dev_t * lt <= lt + band] if use_points else []) + [
        bool(d * math.log1p(t) <= math.log1p(t) + band / (sl if k == "compression" else 1.0))
        for d, t, k, sl in zip(judged["dev"], judged["tolerance"], judged["kind"],
                               judged["slope"], strict=True)]  # fmt: skip
    if worst:
        dev_t = max(worst)
    what = ", ".join(([f"{n_t} step{'s' if n_t != 1 else ''}"] if use_points else []) + (
        [f"{len(judged)} of {len(feats)} features"] if len(feats) else []))  # fmt: skip

    if window is None or not len(inw):
        verdict = ("not compared: the simulated stack has no mean-field window "
                   f"({s.window().describe()})")
    elif not worst:
        why = "; ".join(feats["note"]) if len(feats) else ""
        verdict = (f"not compared with the target: {n_t} of the {len(inw)} steps of the "
                   f"mean-field window (D0/D {x_window[0]:.3g}–{x_window[1]:.3g}) lie within "
                   f"the target's points" + (f", and no feature lies in it ({why})" if why
                                             else "")
                   + f"; against the design's own EOS: worst {dev_d:.2f} tolerance units")
    else:
        where = f"D0/D {x_window[0]:.3g}–{x_window[1]:.3g}, {what}"
        if dev_t <= 1:
            verdict = (f"meets the target within ±{tol:.0%} in the mean-field window ({where}; "
                       f"worst {dev_t:.2f} tolerance units)")
        elif all(in_band):
            verdict = (f"misses the target's ±{tol:.0%} in the mean-field window ({where}; "
                       f"worst {dev_t:.2f} tolerance units) but lies within it widened by the "
                       f"stated errors of the prediction (±{band:.0%})")
        else:
            verdict = (f"misses the target in the mean-field window ({where}; worst "
                       f"{dev_t:.2f} tolerance units, beyond the prediction's stated errors "
                       f"±{band:.0%})")
    if problem.phi.local and len(inw):
        k = int(inw["phi_outside"].sum())
        if k:
            notes.append(f"{k} of the {len(inw)} window steps lie at gaps the local-Φ record "
                         "does not reach (Φ held at its nearest measured value there)")
    if abs(d0_sim / d0_design - 1) > 0.1:
        notes.append(
            f"the design assumes first contact at d0 = {d0_design:.3g} m per layer; its "
            f"simulated fibers touch at {d0_sim:.3g} m ({d0_sim / d0_design:.2f}×): compared at "
            "equal gap, so the target's D0/D axis assumes a first contact these fibers do not "
            "have")
    return ClosedLoopResult(
        runs=runs, mean=mean, window=window, x_window=x_window, dev_target=dev_t,
        dev_design=dev_d, dev_big=dev_b, dev_realised=dev_r, tolerance=tol, phi=phi,
        phi_seed_std=spread, phi_sim=phi_sim,
        calibration=cal, d0_design_m=d0_design, d0_sim_m=d0_sim, verdict=verdict,
        notes=tuple(notes), settings=s, params=dict(params), seconds=seconds, features=feats,
        dev_all_steps=dev_all,
    )  # fmt: skip


def run_closed_loop(problem, params: dict, out_dir, *, settings: LoopSettings | None = None,
                    jobs=None, progress=False, runs_dir=None) -> ClosedLoopResult:
    """Simulate the design ``params`` and compare it (:func:`compare_loop`).

    Writes into ``out_dir`` (which the caller owns): ``sweeps/`` (the SWEEP.toml files, to
    rerun with ``fiberlab simulate``), ``runs/`` (the sweeps' folders) and ``profiles/``
    (:func:`write_profiles` of :func:`crimp_profiles`).  ``runs_dir`` keeps the sweeps'
    folders there instead (guarded sweep folders: a rerun of the same design reads its
    finished runs back and resumes the others).

    Raises
    ------
    ConfigError
        When the design cannot be simulated (fibers too steep for the bead chain, too few
        beads per shortest wavelength): the message says which.
    """
    from .sim.sweep import run_sweep, sweep_toml

    s = LoopSettings() if settings is None else settings
    out = Path(out_dir)
    t0 = time.perf_counter()
    big_sys, half_sys = loop_systems(params, s)
    write_profiles(crimp_profiles(params, s), out / "profiles")
    names = [("stack", big_sys)] + ([("half_copy", half_sys)] if s.extrapolate else [])
    tables = {}
    for name, system in names:
        path = out / "sweeps" / f"{name}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(sweep_toml(name, system, s.seeds, protocol=s.protocol, fire=s.fire,
                                   analysis=s.analysis))  # fmt: skip
        runs = (out / "runs" if runs_dir is None else Path(runs_dir)) / name
        try:
            summary = run_sweep(path, out_dir=runs, jobs=jobs, progress=progress)
        except UsageError as exc:  # a kept runs folder of another design
            raise ConfigError(f"{exc}" + (" (give --loop-runs another folder)"
                                          if runs_dir is not None else ""), path) from None
        tables[name] = _tables(summary, path)
    return compare_loop(problem, params, tables["stack"], tables.get("half_copy"), settings=s,
                        seconds=time.perf_counter() - t0)


def _tables(summary: pd.DataFrame, where) -> dict:
    """Seed → compare table of a sweep's summary; a task that failed is a ConfigError."""
    tables = {}
    for _, row in summary.iterrows():
        if row["status"] not in ("converged", "partial"):
            raise ConfigError(f"closed-loop simulation {row['task']} failed: "
                              f"{row.get('error', row['status'])}", where)  # fmt: skip
        tables[int(row["seed"])] = pd.read_csv(Path(row["folder"]) / "compare.csv")
    return tables


def load_loop_runs(runs_dir) -> tuple:
    """(stack, half_copy) seed → compare table of a closed loop's finished runs in
    ``runs_dir`` (``--loop-runs``, or ``closed_loop/runs`` of a design folder), read from the
    sweeps' summaries; half_copy is None when the loop ran without copies."""
    runs_dir = Path(runs_dir)
    found = {}
    for name in ("stack", "half_copy"):
        summary = runs_dir / name / "summary.csv"
        if summary.exists():
            found[name] = _tables(pd.read_csv(summary), summary)
    if "stack" not in found:
        raise ConfigError("no closed-loop runs here (no stack/summary.csv)", runs_dir)
    return found["stack"], found.get("half_copy")
