"""Design a fiber population for a wanted equation of state: the inverse of the stack EOS.

The forward model is the one ``fiberlab run`` fits (:func:`fiberlab.compression.stack_stress`):
a stack of N fibers of length L whose shapes have a power-law spectrum (α, ⟨ζ0²⟩^½, clamped
modes k_min…k_max, :func:`fiberlab.spectra.pld_spectrum`), bending modulus κ, first contact at
D0, between plates of width L_y (𝒩 = √N stress planes, ρ = √N/L_y), gives

    P(D0/D) = ρ [P_ref^(2d)(D) + Φ(α) P_self^(2d)(D/𝒩)].

Φ comes from fiberlab's own simulations (:mod:`fiberlab.phi_num`), or from a measured
sample's Φ_exp, or is given.  From the simulations it is, by default, the local Φ(α,
d/⟨ζ0²⟩^½) of the table's runs along the compression, wherever they were recorded
(:class:`PhiModel`), else the one Φ_num(α) per α of the shipped table.

The target is a set of points P(D0/D) and/or features (the pressure or the tangent stiffness
K = (D0/D) dP/d(D0/D) at a compression, or the compression at which P reaches a value), each
with a relative tolerance.  A design is *feasible* when every item is met within its
tolerance.  :func:`solve_design` returns the feasible set, not one point: a quasi-random
(Sobol) sample of the free variables, refined where feasible designs were found, the best
designs polished by least squares (:func:`scipy.optimize.least_squares`), the range of each
variable over the feasible designs, and the combinations of variables the target does not
pin (from the singular values of the misfit's Jacobian in log variables, e.g. κ·⟨ζ0²⟩^½ fixed
while κ/⟨ζ0²⟩^½ is free).

Units: SI inside (m, Pa, J·m); sample.toml-style quantities ("5 cm") in the target file.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import ConfigError
from .estimate import Estimate
from .text import show_value

__all__ = [
    "VARIABLES",
    "Variable",
    "Feature",
    "Target",
    "PhiModel",
    "DesignProblem",
    "DesignResult",
    "design_pressure",
    "design_stress_parts",
    "tangent_stiffness",
    "misfit",
    "solve_design",
    "load_design",
    "materials",
    "material_kappa_bounds",
    "WHAT_IF_KEYS",
    "WhatIfResult",
    "what_if",
]


@dataclass(frozen=True)
class VariableSpec:
    """What a design variable is: its TOML table and key, unit, physical range, scale."""

    table: str
    key: str
    unit: str
    lo: float
    hi: float
    log: bool
    integer: bool = False


#: The design variables, by their internal (SI-suffixed) name.
VARIABLES = {
    "alpha": VariableSpec("fibers", "alpha", "", 1.2, 8.0, log=False),
    "zeta_rms_m": VariableSpec("fibers", "zeta_rms", "m", 1e-8, 1e-1, log=True),
    "length_m": VariableSpec("fibers", "length", "m", 1e-4, 10.0, log=True),
    "kmin": VariableSpec("fibers", "kmin", "", 0, 1000, log=False, integer=True),
    "kmax": VariableSpec("fibers", "kmax", "", 1, 2000, log=False, integer=True),
    "kappa_J_m": VariableSpec("fibers", "kappa", "J*m", 1e-18, 1e-2, log=True),
    "fiber_count": VariableSpec("stack", "fiber_count", "", 4.0, 1e10, log=True),
    "D0_m": VariableSpec("stack", "D0", "m", 1e-6, 10.0, log=True),
    "Ly_m": VariableSpec("stack", "Ly", "m", 1e-4, 10.0, log=True),
}


@dataclass(frozen=True)
class Variable:
    """One design variable: fixed (``value``) or free within ``bounds`` (SI)."""

    name: str
    value: float | None = None
    bounds: tuple | None = None

    @property
    def free(self) -> bool:
        return self.value is None

    @property
    def spec(self) -> VariableSpec:
        return VARIABLES[self.name]

    def to_unit(self, v):
        """Value(s) in the sampling coordinate: ln v for log variables, v otherwise."""
        return np.log(v) if self.spec.log else np.asarray(v, float)

    def from_unit(self, u):
        v = np.exp(u) if self.spec.log else np.asarray(u, float)
        return np.rint(v) if self.spec.integer else v


@dataclass(frozen=True)
class Feature:
    """A feature of the target EOS with a relative tolerance.

    ``kind``: ``"pressure"`` (P at D0/D = ``at``, Pa), ``"stiffness"`` (K = x dP/dx at x =
    ``at``, Pa) or ``"compression"`` (the D0/D at which P reaches ``at`` Pa; ``value`` is
    that D0/D).
    """

    kind: str
    at: float
    value: float
    tolerance: float


@dataclass(frozen=True)
class Target:
    """Points (D0/D, P in Pa) with one relative tolerance, and features."""

    x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    P_Pa: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tolerance: float = 0.1
    features: tuple = ()

    @property
    def n_items(self) -> int:
        return int(self.x.size) + len(self.features)


def _recorded(kmax: int) -> bool:
    """Whether the shipped local-Φ record holds runs at ``kmax``."""
    from .phi_num import profile_alphas

    try:
        return bool(profile_alphas(int(kmax)))
    except (OSError, ValueError, KeyError):  # no (readable) record: one Φ per α
        return False


@dataclass(frozen=True)
class PhiModel:
    """Where Φ comes from: ``source`` is "simulation" (Φ_num(α) at ``kmax_table``), or a
    fixed ``value`` ± ``stderr`` (given, or a measured sample's Φ_exp).

    With ``local`` (simulation only) Φ depends on the compression: the local Φ of the
    table's runs at the design's gap per layer over its ⟨ζ0²⟩^½
    (:func:`fiberlab.phi_num.local_phi`), instead of one Φ per α fitted in each run's
    mean-field window.  ``local=None`` (the default) takes the local Φ wherever the shipped
    record holds runs at ``kmax_table`` (the closed loop meets ±10 % targets with it, and
    misses them by 19–98 % with one Φ per α: docs/design.md), else one Φ per α."""

    source: str = "simulation"
    value: float = math.nan
    stderr: float = math.nan
    kmax_table: int = 40
    local: bool | None = None

    def __post_init__(self):
        if self.local is None:
            object.__setattr__(self, "local", self.source == "simulation"
                               and _recorded(self.kmax_table))  # fmt: skip
        if self.local and self.source != "simulation":
            raise ValueError("a local (compression-dependent) Φ comes from the simulations only")

    def __call__(self, alpha: float) -> Estimate:
        """The one Φ at ``alpha`` (for a local model: the table's window Φ, for reference)."""
        if self.source == "simulation":
            from .phi_num import phi_num

            return phi_num(float(alpha), kmax=self.kmax_table)
        return Estimate(self.value, self.stderr)

    def profile(self, params: dict, x):
        """:class:`fiberlab.phi_num.LocalPhi` at compressions x = D0/D of the design
        ``params`` (d/⟨ζ0²⟩^½ = D0/(x √N ⟨ζ0²⟩^½)); None unless ``local``."""
        if not self.local:
            return None
        from .phi_num import local_phi

        x = np.asarray(x, float)
        d_over_zeta = params["D0_m"] / (x * math.sqrt(params["fiber_count"])
                                        * params["zeta_rms_m"])  # fmt: skip
        return local_phi(float(params["alpha"]), d_over_zeta, kmax=self.kmax_table)

    def at(self, params: dict, x) -> np.ndarray:
        """Φ at each compression x = D0/D of the design ``params`` (one value unless local)."""
        x = np.asarray(x, float)
        if self.local:
            return self.profile(params, x).phi
        return np.full(x.shape, self(params["alpha"]).value)

    def alpha_range(self) -> tuple:
        """The α where Φ is known: the measured range of the shipped table, else anything."""
        if self.source != "simulation":
            return (-math.inf, math.inf)
        from .phi_num import curve

        if self.local:
            from .phi_num import profile_alphas

            a = profile_alphas(self.kmax_table)
            return (a[0], a[-1]) if a else (math.nan, math.nan)
        c = curve(self.kmax_table)
        return (float(c["alpha"].min()), float(c["alpha"].max()))

    def describe(self, alpha=None) -> str:
        """Where Φ comes from; at ``alpha``, with the shipped table's flag when not "ok"."""
        if self.source == "simulation":
            if self.local:
                return (f"local Φ(d/⟨ζ0²⟩^½) of fiberlab's simulations (the k_max "
                        f"{self.kmax_table} runs' profiles, seed mean)")
            text = f"Φ_num(α) of fiberlab's simulations (k_max {self.kmax_table} table)"
            if alpha is not None:
                from .phi_num import verdict

                flag = verdict(float(alpha), kmax=self.kmax_table)
                text += "" if flag == "ok" else f"; flagged at this α ({flag})"
            return text
        text = f"{self.source}: Φ = {Estimate(self.value, self.stderr)}"
        if not (math.isfinite(self.stderr) and self.stderr > 0):
            text += " (no stated error: none is propagated)"
        return text


@dataclass(frozen=True)
class DesignProblem:
    """A target, the variables (fixed or free) and the Φ model."""

    target: Target
    variables: dict
    phi: PhiModel = PhiModel()
    quality: str = "standard"

    @property
    def free(self) -> list:
        return [v for v in self.variables.values() if v.free]

    def params(self, free_values) -> dict:
        """All variables' values (SI) with the free ones from ``free_values``."""
        p = {n: v.value for n, v in self.variables.items() if not v.free}
        for v, x in zip(self.free, free_values, strict=True):
            p[v.name] = float(x)
        return p


# ----------------------------------------------------------------------------- forward model


def design_pressure(x, params: dict, *, phi, quality="standard") -> np.ndarray:
    """P (Pa) at compressions x = D0/D ≥ 1 of the stack ``params`` describes.

    Parameters
    ----------
    x : array_like
        D0/D.
    params : dict
        ``alpha``, ``zeta_rms_m``, ``length_m``, ``kmin``, ``kmax``, ``kappa_J_m``,
        ``fiber_count``, ``D0_m``, ``Ly_m`` (SI).
    phi : float, array_like or PhiModel
        The mean-field factor Φ: one value, one per ``x``, or a :class:`PhiModel` (which
        gives Φ at each ``x`` of this design).
    quality : {"fast", "standard", "precise"}
        Quadrature preset of P_self.

    Examples
    --------
    >>> p = dict(alpha=3.0, zeta_rms_m=1e-4, length_m=0.05, kmin=1, kmax=40, kappa_J_m=1e-9,
    ...          fiber_count=1e4, D0_m=5e-3, Ly_m=0.02)
    >>> [f"{v:.3g}" for v in design_pressure([1.0, 1.25, 2.5], p, phi=1.0)]
    ['0', '4.25', '23']
    """
    pr, ps = design_stress_parts(x, params, quality=quality)
    if isinstance(phi, PhiModel):
        phi = phi.at(params, np.atleast_1d(np.asarray(x, float)))
    return pr + phi * ps


def design_stress_parts(x, params: dict, *, quality="standard") -> tuple:
    """(ρ P_ref, ρ P_self) in Pa at compressions x = D0/D of the stack ``params`` describes:
    the two parts :func:`design_pressure` adds as P_ref + Φ P_self (one EOS build)."""
    from .compression import stack_stress
    from .pld import pld_spectrum

    x = np.atleast_1d(np.asarray(x, float))
    if x.size == 0:
        return np.zeros(0), np.zeros(0)
    q, z = pld_spectrum(params["length_m"], params["zeta_rms_m"], params["alpha"],
                        kmin=int(params["kmin"]), kmax=int(params["kmax"]))  # fmt: skip
    n = float(params["fiber_count"])
    pr, ps, _ = stack_stress(
        params["D0_m"] / x, q_per_m=q, z_m2=z, kappa_J_m=params["kappa_J_m"],
        D0_m=params["D0_m"], planes=math.sqrt(n), rho_per_m=math.sqrt(n) / params["Ly_m"],
        quality=quality,
    )  # fmt: skip
    return pr, ps


def tangent_stiffness(x, params, *, phi, quality="standard", h=1e-4) -> np.ndarray:
    """K = x dP/dx (Pa) at x = D0/D, by a centred difference in ln x."""
    x = np.atleast_1d(np.asarray(x, float))
    up = design_pressure(x * math.exp(h), params, phi=phi, quality=quality)
    dn = design_pressure(x * math.exp(-h), params, phi=phi, quality=quality)
    return (up - dn) / (2 * h)


#: x = D0/D grid on which "compression" features are located (one EOS build per design).
_X_GRID = np.geomspace(1.0 + 1e-6, 100.0, 300)
_H = 1e-4  # step in ln x of the stiffness difference


def misfit(problem: DesignProblem, params: dict) -> np.ndarray:
    """Each target item's error in units of its tolerance: ln(model/target)/ln(1 + tol).

    A design meets the target when every entry is within ±1.  Φ is taken at its value (its
    error is carried separately, :attr:`DesignResult.phi`).  A design the model cannot
    evaluate (α outside the Φ table, say) gives +inf entries.  One EOS is built per call:
    every abscissa the target needs is evaluated at once.
    """
    t = problem.target
    out = np.full(t.n_items, np.inf)
    xs = [t.x]
    for f in t.features:
        if f.kind == "pressure":
            xs.append(np.array([f.at]))
        elif f.kind == "stiffness":
            xs.append(f.at * np.exp([_H, -_H]))
        else:
            xs.append(_X_GRID)
    sizes = [x.size for x in xs]
    try:
        P = design_pressure(np.concatenate(xs), params, phi=problem.phi,
                            quality=problem.quality)  # fmt: skip
    except (ValueError, ZeroDivisionError, FloatingPointError, OverflowError):
        return out
    parts = np.split(P, np.cumsum(sizes)[:-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        if t.x.size:
            out[: t.x.size] = np.log(parts[0] / t.P_Pa) / math.log1p(t.tolerance)
        for i, (f, p) in enumerate(zip(t.features, parts[1:], strict=True), start=t.x.size):
            if f.kind == "pressure":
                model = p[0]
            elif f.kind == "stiffness":
                model = (p[0] - p[1]) / (2 * _H)
            else:  # the first x where P reaches f.at, linear in ln P between grid points
                above = np.flatnonzero(p >= f.at)
                if above.size == 0 or above[0] == 0:
                    continue
                j = above[0]
                lp0, lp1 = np.log(max(p[j - 1], 1e-300)), np.log(p[j])
                lx0, lx1 = np.log(_X_GRID[j - 1]), np.log(_X_GRID[j])
                model = math.exp(lx0 + (math.log(f.at) - lp0) * (lx1 - lx0) / (lp1 - lp0))
            out[i] = math.log(model / f.value) / math.log1p(f.tolerance)
    return np.where(np.isfinite(out), out, np.inf)


# ----------------------------------------------------------------------------- the solver


@dataclass(frozen=True, repr=False)
class DesignResult:
    """The feasible set of a design problem.

    Attributes
    ----------
    best : dict
        The design with the smallest worst-item misfit (SI values of every variable).
    best_misfit : float
        Its largest |error| in tolerance units (≤ 1: feasible).
    samples : DataFrame
        Every evaluated design: the free variables, ``misfit`` (worst item) and ``feasible``.
    ranges : dict
        Free variable → (lowest, highest) value over the feasible designs (NaN when none).
    degenerate : list of dict
        Combinations the target does not pin: ``{"exponents": {name: e}, "sensitivity": s}``,
        meaning the product Π name^e can change by a factor e^1 while the misfit moves by
        only s tolerance units; sorted by s (local, at the best design).
    tradeoffs : list of dict
        The long axes of the feasible set (global): ``{"direction": {coordinate: change},
        "extent": fraction}``, coordinates ``alpha`` or ``ln <name>``, the change per unit
        step along the axis with the largest one ±1, and the feasible set's length along
        it as a fraction of the bounds' diagonal.  A long thin feasible set is a trade-off
        the target cannot resolve (e.g. a stiffer, smoother population for a softer,
        rougher one).
    phi : Estimate
        Φ at the best design's α (with a local Φ: the table's window Φ_num there, for
        reference; NaN where the table has none).
    phi_source : str
        Where Φ came from, in words (for a local Φ with its range over the target).
    evaluations : int
        Forward-model (EOS) evaluations used.
    seconds : float
    """

    best: dict
    best_misfit: float
    samples: pd.DataFrame
    ranges: dict
    degenerate: list
    tradeoffs: list
    phi: Estimate
    phi_source: str
    evaluations: int
    seconds: float
    phi_local: bool = False

    @property
    def feasible(self) -> bool:
        return bool(self.best_misfit <= 1.0)

    def __repr__(self):
        n = int(self.samples["feasible"].sum())
        return (f"DesignResult(best misfit {self.best_misfit:.3g}, {n} feasible of "
                f"{len(self.samples)}, {self.evaluations} EOS evaluations)")  # fmt: skip

    def to_dict(self) -> dict:
        """JSON-ready summary (design.json)."""
        return {
            "feasible": self.feasible,
            "best": self.best,
            "best_misfit": self.best_misfit,
            "ranges": {k: list(v) for k, v in self.ranges.items()},
            "degenerate": self.degenerate,
            "tradeoffs": self.tradeoffs,
            "phi": self.phi.value,
            "phi_stderr": self.phi.stderr,
            "phi_source": self.phi_source,
            "phi_local": self.phi_local,
            "n_samples": len(self.samples),
            "n_feasible": int(self.samples["feasible"].sum()),
            "evaluations": self.evaluations,
            "seconds": self.seconds,
        }


class _Counter:
    def __init__(self, problem):
        self.problem = problem
        self.n = 0

    def __call__(self, free_values):
        self.n += 1
        return misfit(self.problem, self.problem.params(free_values))


def _bounds_u(problem):
    lo, hi = [], []
    for v in problem.free:
        a, b = v.bounds
        if v.name == "alpha":
            ra = problem.phi.alpha_range()
            a, b = max(a, ra[0]), min(b, ra[1])
            if not a < b:
                raise ConfigError(
                    f"[fibers] alpha bounds {v.bounds} lie outside the α range where Φ is "
                    f"known ({ra[0]:g}–{ra[1]:g})"
                )
        lo.append(float(v.to_unit(a)))
        hi.append(float(v.to_unit(b)))
    return np.array(lo), np.array(hi)


def _sample(problem, n, lo, hi, rng_seed):
    from scipy.stats import qmc

    m = int(2 ** math.ceil(math.log2(max(n, 2))))
    u = qmc.Sobol(d=lo.size, scramble=True, seed=rng_seed).random(m)
    return lo + u * (hi - lo)


def _values(problem, U):
    return np.column_stack([v.from_unit(U[:, i]) for i, v in enumerate(problem.free)])


def solve_design(
    problem: DesignProblem, *, n_samples=512, refine_rounds=2, n_polish=3, seed=0
) -> DesignResult:
    """The feasible set of ``problem`` (see the module docstring).

    Parameters
    ----------
    problem : DesignProblem
    n_samples : int
        Sobol points of the first pass (rounded up to a power of 2); each refinement round
        adds as many again, inside the box of the feasible (or best) designs found so far,
        widened by half its size on each side.
    refine_rounds : int
    n_polish : int
        Best designs polished by least squares on the misfit vector (continuous variables;
        integers stay as sampled).
    seed : int
        Seed of the scrambled Sobol sequence (the result is reproducible).

    Returns
    -------
    DesignResult
    """
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    free = problem.free
    if not free:
        raise ConfigError("nothing to design: every variable is fixed")
    lo, hi = _bounds_u(problem)
    f = _Counter(problem)
    rows_u, rows_e = [], []

    def evaluate(U):
        for u in U:
            rows_u.append(u)
            rows_e.append(f(_values(problem, u[None, :])[0]))

    evaluate(_sample(problem, n_samples, lo, hi, seed))
    if not np.isfinite(np.max(np.abs(np.array(rows_e)), axis=1)).any():
        raise ConfigError(
            f"no design in the bounds can be evaluated (Φ: {problem.phi.describe()}; its α "
            f"range {problem.phi.alpha_range()}): check the fixed variables against it")
    for r in range(refine_rounds):
        E = np.array(rows_e)
        worst = np.max(np.abs(E), axis=1)
        keep = worst <= 1.0
        if not keep.any():
            keep = worst <= np.quantile(worst, 0.02)
        U = np.array(rows_u)[keep]
        span = U.max(axis=0) - U.min(axis=0)
        pad = np.maximum(0.5 * span, 0.02 * (hi - lo))
        a, b = np.maximum(lo, U.min(axis=0) - pad), np.minimum(hi, U.max(axis=0) + pad)
        evaluate(_sample(problem, n_samples, a, b, seed + 1 + r))

    E = np.array(rows_e)
    worst = np.max(np.abs(E), axis=1)
    cont = np.array([not v.spec.integer for v in free])
    for i in np.argsort(worst)[:n_polish]:
        if not np.isfinite(worst[i]) or not cont.any():
            continue
        u0 = np.array(rows_u[i])

        def res(uc, u0=u0):
            u = u0.copy()
            u[cont] = uc
            e = f(_values(problem, u[None, :])[0])
            return np.where(np.isfinite(e), e, 1e6)

        try:
            sol = least_squares(res, u0[cont], bounds=(lo[cont], hi[cont]), xtol=1e-10,
                                max_nfev=200)  # fmt: skip
        except ValueError:
            continue
        u = u0.copy()
        u[cont] = sol.x
        rows_u.append(u)
        rows_e.append(f(_values(problem, u[None, :])[0]))

    # the feasible set may be a thin ridge (a combination the target does not pin) that
    # random points rarely hit: each variable's extremes over it are found by optimisation
    E = np.array(rows_e)
    worst = np.max(np.abs(E), axis=1)
    ib = int(np.argmin(worst))
    if worst[ib] <= 1.0 and cont.any():
        for u in _extremes(f, problem, np.array(rows_u[ib]), cont, lo, hi):
            rows_u.append(u)
            rows_e.append(f(_values(problem, u[None, :])[0]))

    U = np.array(rows_u)
    E = np.array(rows_e)
    worst = np.max(np.abs(E), axis=1)
    V = _values(problem, U)
    samples = pd.DataFrame(V, columns=[v.name for v in free])
    samples["misfit"] = worst
    samples["feasible"] = worst <= 1.0
    ib = int(np.argmin(worst))
    best = problem.params(V[ib])
    ok = samples["feasible"].to_numpy()
    ranges = {
        v.name: ((float(V[ok, j].min()), float(V[ok, j].max())) if ok.any()
                 else (math.nan, math.nan))
        for j, v in enumerate(free)
    }  # fmt: skip
    degenerate = _degenerate(problem, f, U[ib], cont)
    tradeoffs = _tradeoffs(problem, U[ok], lo, hi)
    return DesignResult(
        best=best, best_misfit=float(worst[ib]), samples=samples, ranges=ranges,
        degenerate=degenerate, tradeoffs=tradeoffs, phi=_window_phi(problem, best["alpha"]),
        phi_source=_phi_source(problem, best), evaluations=f.n, phi_local=bool(problem.phi.local),
        seconds=time.perf_counter() - t0,
    )  # fmt: skip


def _window_phi(problem, alpha) -> Estimate:
    """Φ at ``alpha``; for a local Φ the table's window value, for reference (NaN where the
    table has none: a local design does not need it)."""
    try:
        return problem.phi(alpha)
    except ValueError:
        if not problem.phi.local:
            raise
        return Estimate(math.nan, math.nan)


def _phi_source(problem, best) -> str:
    """Where Φ comes from; for a local Φ also its range over the target at the best design."""
    text = problem.phi.describe(best["alpha"])
    t = problem.target
    x = np.concatenate([t.x] + [[f.at] for f in t.features if f.kind != "compression"]
                       + [[f.value] for f in t.features if f.kind == "compression"])  # fmt: skip
    if not problem.phi.local or not x.size:
        return text
    try:
        lp = problem.phi.profile(best, x)
    except ValueError as exc:
        return f"{text} ({exc})"
    text += (f"; at the best design Φ runs from {lp.phi.min():.3g} to {lp.phi.max():.3g} over "
             f"the target's D0/D (points and features; seed spread up to "
             f"±{np.nanmax(lp.std):.2g}, "
             f"{lp.n_seeds} seeds)")  # fmt: skip
    if not lp.inside.all():
        text += (f"; {int((~lp.inside).sum())} of the target's items lie outside the simulated "
                 f"gaps d/⟨ζ0²⟩^½ {lp.d_over_zeta_range[0]:.3g}–{lp.d_over_zeta_range[1]:.3g} "
                 "(Φ held at the nearest end there)")  # fmt: skip
    off = lp.inside & ~lp.confirmed
    if off.any():
        from .phi_num import CHECK_TOLERANCE

        text += (f"; at {int(off.sum())} of the target's items inside those gaps the 2000-bead "
                 "scale test does not confirm the local Φ's extrapolation to infinite bead "
                 f"resolution within {CHECK_TOLERANCE:.0%} (docs/simulations.md, \"Φ_num(α)\")")
    return text


def _extremes(f, problem, u_best, cont, lo, hi):
    """For each continuous free variable, the feasible designs where it is lowest and highest:
    minimise ±u_j subject to every item's |error| ≤ 1 (SLSQP on 1 − e_i² ≥ 0, from the best
    design).  Returns the end points that are feasible."""
    from scipy.optimize import minimize

    idx = np.flatnonzero(cont)

    def full(uc):
        u = u_best.copy()
        u[idx] = uc
        return u

    cache = {}

    def e(uc):
        key = uc.tobytes()
        if key not in cache:
            v = f(_values(problem, full(uc)[None, :])[0])
            cache[key] = np.where(np.isfinite(v), v, 1e3)
        return cache[key]

    out = []
    for j in range(idx.size):
        for sign in (1.0, -1.0):
            res = minimize(
                lambda uc, j=j, sign=sign: sign * uc[j],
                u_best[idx],
                method="SLSQP",
                bounds=list(zip(lo[idx], hi[idx], strict=True)),
                # a hair inside the boundary: SLSQP ends on it up to rounding
                constraints=[{"type": "ineq", "fun": lambda uc: (1.0 - 1e-6) - e(uc) ** 2}],
                options={"maxiter": 60, "ftol": 1e-6},
            )
            if np.max(np.abs(e(res.x))) <= 1.0:
                out.append(full(res.x))
    return out


#: A long axis of the feasible set is reported when it spans at least this fraction of the
#: bounds' diagonal (in the sampling coordinates scaled to the unit cube).
TRADEOFF_EXTENT = 0.1


def _tradeoffs(problem, U, lo, hi):
    """Principal axes of the feasible designs in the unit cube of the sampling coordinates."""
    free = problem.free
    if len(U) < 3 or len(free) < 2:
        return []
    width = np.where(hi > lo, hi - lo, 1.0)
    Z = (U - lo) / width
    Zc = Z - Z.mean(axis=0)
    _, _, vt = np.linalg.svd(Zc, full_matrices=False)
    diag = math.sqrt(len(free))
    out = []
    for v in vt:
        proj = Zc @ v
        extent = float(np.ptp(proj)) / diag
        if extent < TRADEOFF_EXTENT:
            continue
        change = v * width  # per unit step along the axis, in the sampling coordinates
        change = change / np.max(np.abs(change))
        direction = {
            (f"ln {x.name}" if x.spec.log else x.name): round(float(c), 3)
            for x, c in zip(free, change, strict=True)
            if abs(c) > 0.05
        }
        out.append({"direction": direction, "extent": round(extent, 3)})
    return out


#: A combination of log variables whose unit change moves the misfit by less than this (in
#: tolerance units) is reported as not pinned by the target.
DEGENERATE_SENSITIVITY = 0.1


def _degenerate(problem, f, u_best, cont, h=1e-3):
    """Singular directions of the misfit Jacobian at the best design, in ln of the
    continuous log variables (α and other linear ones are left out: a power-law
    combination needs logs)."""
    free = problem.free
    idx = [i for i, v in enumerate(free) if cont[i] and v.spec.log]
    if not idx:
        return []
    e0 = f(_values(problem, u_best[None, :])[0])
    if not np.all(np.isfinite(e0)):
        return []
    J = np.empty((e0.size, len(idx)))
    for c, i in enumerate(idx):
        up, dn = u_best.copy(), u_best.copy()
        up[i] += h
        dn[i] -= h
        e_up = f(_values(problem, up[None, :])[0])
        J[:, c] = (e_up - f(_values(problem, dn[None, :])[0])) / (2 * h)
    _, s, vt = np.linalg.svd(J, full_matrices=True)
    s = np.concatenate([s, np.zeros(len(idx) - s.size)])
    out = []
    for k in np.argsort(s):
        if s[k] >= DEGENERATE_SENSITIVITY:
            break
        vec = vt[k] / np.max(np.abs(vt[k]))
        exps = {free[i].name: round(float(x), 3) for i, x in zip(idx, vec, strict=True)
                if abs(x) > 0.05}  # fmt: skip
        out.append({"exponents": exps, "sensitivity": float(s[k])})
    return out


# ----------------------------------------------------------------------------- the target file


def _quantity(value, unit, where, path, spec=None):
    from .config import parse_quantity

    if unit == "":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {show_value(value)}", path)
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"{where} = {show_value(value)}: must be finite", path)
    else:
        v = parse_quantity(value, unit, where=where, path=path)
    if spec is not None and not spec.lo <= v <= spec.hi:
        raise ConfigError(
            f"{where} = {show_value(value)}: outside {spec.lo:g} – {spec.hi:g}"
            f"{' ' + spec.unit if spec.unit else ''}",
            path,
        )
    if spec is not None and spec.integer and v != int(v):
        raise ConfigError(f"{where} = {show_value(value)}: must be an integer", path)
    return v


def _variable(name, raw, path) -> Variable:
    spec = VARIABLES[name]
    where = f"[{spec.table}] {spec.key}"
    if isinstance(raw, list):
        if len(raw) != 2:
            raise ConfigError(f"{where}: a free variable is [lowest, highest], got "
                              f"{show_value(raw)}", path)  # fmt: skip
        a, b = (_quantity(x, spec.unit, where, path, spec) for x in raw)
        if not a < b:
            raise ConfigError(f"{where}: bounds must increase, got {show_value(raw)}", path)
        return Variable(name, bounds=(a, b))
    return Variable(name, value=_quantity(raw, spec.unit, where, path, spec))


_DEFAULTS = {"kmin": 1, "kmax": 40}

#: The fibers of the paper's Table 1 (μ, κ, μ0 with their errors), package data.
MATERIALS = "data/materials.csv"


def materials() -> pd.DataFrame:
    """The material table: one row per sample of the paper's Table 1, with its kind."""
    from importlib import resources

    with resources.files("fiberlab").joinpath(MATERIALS).open("rb") as f:
        return pd.read_csv(f)


def material_kappa_bounds(name: str) -> tuple:
    """κ bounds (J·m) of a material: a sample of the table (``"PP1"``) or a kind
    (``"polypropylene"``, ``"steel wool"``, ``"denim"``): from the lowest κ − σ to the highest
    κ + σ over its rows.

    Examples
    --------
    >>> [f"{k:.3g}" for k in material_kappa_bounds("polypropylene")]
    ['1.3e-13', '5.3e-12']
    """
    t = materials()
    rows = t[(t["material"].str.lower() == name.lower()) | (t["kind"].str.lower() == name.lower())]
    if rows.empty:
        raise ValueError(f"unknown material {name!r}: the table has "
                         f"{sorted(set(t['material']) | set(t['kind']))}")  # fmt: skip
    lo = (rows["kappa_J_m"] - rows["kappa_stderr_J_m"]).min()
    hi = (rows["kappa_J_m"] + rows["kappa_stderr_J_m"]).max()
    return float(max(lo, 0.1 * rows["kappa_J_m"].min())), float(hi)


def load_design(path, *, calibration=None, sample=None) -> DesignProblem:
    """Read a design target file (TOML); see docs/design.md for the schema.

    ``calibration`` (a results.json of ``fiberlab run``) with ``sample`` takes Φ from that
    sample's Φ_exp ± its error instead of the simulations.
    """
    from .config import read_toml

    path = Path(path)
    data = read_toml(path, what="design target")
    unknown = set(data) - {"target", "fibers", "stack", "phi", "design"}
    if unknown:
        raise ConfigError(f"unknown table(s) {sorted(unknown)} (allowed: target, fibers, "
                          "stack, phi, design)", path)  # fmt: skip
    variables = {}
    fibers = data.get("fibers", {})
    if "material" in fibers:
        if "kappa" in fibers:
            raise ConfigError("[fibers] give kappa or material, not both", path)
        try:
            bounds = material_kappa_bounds(str(fibers["material"]))
        except ValueError as exc:
            raise ConfigError(f"[fibers] material: {exc}", path) from None
        variables["kappa_J_m"] = Variable("kappa_J_m", bounds=bounds)
    for name, spec in VARIABLES.items():
        table = data.get(spec.table, {})
        if name in variables:
            continue
        if spec.key in table:
            variables[name] = _variable(name, table[spec.key], path)
        elif name in _DEFAULTS:
            variables[name] = Variable(name, value=float(_DEFAULTS[name]))
        else:
            raise ConfigError(f"[{spec.table}] {spec.key} is missing: give a value or "
                              "[lowest, highest]", path)  # fmt: skip
    for table in ("fibers", "stack"):
        known = {s.key for s in VARIABLES.values() if s.table == table}
        known |= {"material"} if table == "fibers" else set()
        extra = set(data.get(table, {})) - known
        if extra:
            raise ConfigError(f"unknown key(s) {sorted(extra)} in [{table}] (allowed: "
                              f"{sorted(known)})", path)  # fmt: skip
    k0, k1 = variables["kmin"], variables["kmax"]
    if not k0.free and not k1.free and not k0.value < k1.value:
        raise ConfigError("[fibers] need kmin < kmax", path)
    target = _target(data.get("target", {}), path)
    phi = _phi(data.get("phi", {}), path, calibration, sample, variables["kmax"],
               variables["alpha"])  # fmt: skip
    quality = data.get("design", {}).get("quality", "standard")
    if quality not in ("fast", "standard", "precise"):
        raise ConfigError(f"[design] quality must be fast, standard or precise, got "
                          f"{show_value(quality)}", path)  # fmt: skip
    return DesignProblem(target=target, variables=variables, phi=phi, quality=quality)


def _target(t: dict, path) -> Target:
    tol = float(_quantity(t.get("tolerance", 0.1), "", "[target] tolerance", path))
    if not 0 < tol <= 10:
        raise ConfigError(f"[target] tolerance must be in (0, 10], got {tol:g}", path)
    x = np.asarray([], float)
    P = np.asarray([], float)
    if "file" in t:
        f = (path.parent / str(t["file"])) if path is not None else Path(str(t["file"]))
        try:
            table = pd.read_csv(f)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"[target] file {f}: {exc}", path) from None
        unit = t.get("pressure_unit", "Pa")
        if not {"D0_over_D", "pressure"} <= set(table.columns):
            raise ConfigError(
                f"[target] file {f} needs the columns D0_over_D and pressure (in "
                f"pressure_unit = {unit!r}), has {list(table.columns)}",
                path,
            )
        from .config import unit_factor

        x = table["D0_over_D"].to_numpy(float)
        P = table["pressure"].to_numpy(float) * unit_factor(str(unit), "Pa")
    elif "D0_over_D" in t or "pressure" in t:
        xs, ps = t.get("D0_over_D", []), t.get("pressure", [])
        if not isinstance(xs, list) or not isinstance(ps, list) or len(xs) != len(ps):
            raise ConfigError("[target] D0_over_D and pressure must be lists of one length",
                              path)  # fmt: skip
        x = np.array([_quantity(v, "", "[target] D0_over_D", path) for v in xs])
        P = np.array([_quantity(v, "Pa", "[target] pressure", path) for v in ps])
    if x.size and (np.any(~np.isfinite(x)) or np.any(x <= 1) or np.any(~(P > 0))):
        raise ConfigError("[target] points need D0/D > 1 (in contact) and P > 0", path)
    feats = []
    for i, ft in enumerate(t.get("feature", [])):
        where = f"[[target.feature]] {i + 1}"
        kind = ft.get("kind")
        if kind not in ("pressure", "stiffness", "compression"):
            raise ConfigError(f"{where}: kind must be pressure, stiffness or compression, got "
                              f"{show_value(kind)}", path)  # fmt: skip
        ftol = float(_quantity(ft.get("tolerance", tol), "", f"{where} tolerance", path))
        if kind == "compression":
            at = _quantity(ft.get("pressure"), "Pa", f"{where} pressure", path)
            value = _quantity(ft.get("D0_over_D"), "", f"{where} D0_over_D", path)
        else:
            at = _quantity(ft.get("D0_over_D"), "", f"{where} D0_over_D", path)
            value = _quantity(ft.get("value"), "Pa", f"{where} value", path)
        feats.append(Feature(kind, at, value, ftol))
    if x.size + len(feats) == 0:
        raise ConfigError("[target] is empty: give points (D0_over_D, pressure, or file) or "
                          "[[target.feature]] entries", path)  # fmt: skip
    return Target(x=x, P_Pa=P, tolerance=tol, features=tuple(feats))


def _results_sample(path, sample, what):
    """(every sample's values, this sample's) from a results.json of ``fiberlab run``;
    ``what`` names the file in the messages ("calibration", "results")."""
    import json

    try:
        samples = json.loads(Path(path).read_text(encoding="utf-8"))["samples"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"cannot read the {what}: {exc}", path) from None
    if sample not in samples:
        raise ConfigError(f"no sample {show_value(sample)} in the {what} (it has "
                          f"{sorted(samples)[:20]})", path)  # fmt: skip
    return samples, samples[sample]


def _phi(p: dict, path, calibration, sample, kmax_var, alpha_var=None) -> PhiModel:
    extra = set(p) - {"kmax_table", "value", "stderr", "local"}
    if extra:
        raise ConfigError(f"unknown key(s) {sorted(extra)} in [phi] (allowed: kmax_table, "
                          "value, stderr, local)", path)  # fmt: skip
    local = p.get("local")
    if local is not None and not isinstance(local, bool):
        raise ConfigError(f"[phi] local = {show_value(local)}: give true or false", path)
    if local and ("value" in p or calibration is not None):
        raise ConfigError("[phi] local = true takes Φ from the simulations: it cannot go with "
                          "a given value or --calibration", path)  # fmt: skip
    if calibration is not None:
        _, v = _results_sample(calibration, sample, "calibration")
        phi, err = v.get("phi_exp"), v.get("phi_exp_stderr")
        if not isinstance(phi, int | float) or not math.isfinite(phi) or phi <= 0:
            raise ConfigError(f"sample {sample} has no Φ_exp ({v.get('phi_exp_withheld', '')})",
                              calibration)  # fmt: skip
        err = float(err) if isinstance(err, int | float) else math.nan
        return PhiModel(source=f"Φ_exp of sample {sample}", value=float(phi), stderr=err)
    if "stderr" in p and "value" not in p:
        raise ConfigError("[phi] stderr needs a value (the simulations' Φ carries its own)",
                          path)  # fmt: skip
    if "value" in p:
        value = _quantity(p["value"], "", "[phi] value", path)
        if value <= 0:
            raise ConfigError(f"[phi] value = {show_value(p['value'])}: must be positive", path)
        # stderr is optional (docs/design.md): without it Φ has no known error (NaN), which
        # the outputs say rather than inventing one
        err = math.nan
        if "stderr" in p:
            err = _quantity(p["stderr"], "", "[phi] stderr", path)
            if err < 0:
                raise ConfigError(f"[phi] stderr = {show_value(p['stderr'])}: must be >= 0",
                                  path)  # fmt: skip
        return PhiModel(source="given", value=value, stderr=err)
    from .phi_num import load_table

    have = sorted(int(k) for k in load_table()["kmax"].unique())
    want = int(p.get("kmax_table", kmax_var.value if not kmax_var.free else max(have)))
    if want not in have:
        raise ConfigError(f"[phi] kmax_table = {want}: the Φ_num table has k_max {have}; "
                          "give kmax_table", path)  # fmt: skip
    from .phi_num import profile_alphas

    try:
        recorded = profile_alphas(want)
    except (OSError, ValueError, KeyError) as exc:
        if local:
            raise ConfigError(f"[phi] local = true: the local-Φ record cannot be read in this "
                              f"installation ({exc.__class__.__name__})", path) from None
        recorded = []
    if alpha_var is None:
        span = None
    else:
        span = alpha_var.bounds if alpha_var.free else (alpha_var.value, alpha_var.value)
    covers = bool(recorded) and (span is None or recorded[0] <= span[0] and span[1]
                                 <= recorded[-1])  # fmt: skip
    if local is None:  # the local Φ where it was recorded for this design's α, else one per α
        return PhiModel(source="simulation", kmax_table=want, local=covers)
    if local and not recorded:
        raise ConfigError(f"[phi] local = true at kmax_table = {want}: no local-Φ profile was "
                          "recorded at that k_max", path)  # fmt: skip
    return PhiModel(source="simulation", kmax_table=want, local=local)


# ----------------------------------------------------------------------------- what-if


#: What ``--change`` may set, with its unit: the spectrum's exponent and amplitude, κ, the
#: stack's fiber count and first contact, and Φ.
WHAT_IF_KEYS = {"alpha": "", "zeta_rms": "m", "kappa": "J*m", "fiber_count": "",
                "D0": "m", "phi": ""}  # fmt: skip


@dataclass(frozen=True, repr=False)
class WhatIfResult:
    """How a measured sample's EOS moves when some of its properties change.

    ``table`` has per compression x = D0/D: ``P_Pa`` (the measured stress, where measured),
    ``P_base_Pa`` (the sample's fitted EOS, rebuilt), ``P_new_Pa`` (with the changes) and
    ``ratio`` = P_new/P_base with its 16th–84th percentiles over ``n_draws`` draws of the
    inputs' errors (``ratio_lo``, ``ratio_hi``; the errors the two share largely cancel);
    ``P_new_lo_Pa``/``_hi_Pa`` are the base times that band (the base is fitted to the
    measured stress, so the prediction's error is the ratio's).
    """

    sample: str
    changes: dict
    base: dict
    new: dict
    table: pd.DataFrame
    n_draws: int
    notes: tuple

    def to_dict(self) -> dict:
        return {"sample": self.sample, "changes": self.changes, "base": self.base,
                "new": self.new, "n_draws": self.n_draws, "notes": list(self.notes)}  # fmt: skip


def _changed_spectrum(q, z, alpha0, zeta0, changes):
    """z of a measured spectrum with the exponent and/or amplitude changed: z·q^(α0 − α'),
    renormalised to the (new) ⟨ζ0²⟩^½ — the measured departures from a power law are kept."""
    z = np.asarray(z, float)
    if "alpha" in changes:
        z = z * (np.asarray(q, float) / q[0]) ** (alpha0 - changes["alpha"])
        z *= zeta0**2 / z.sum()
    if "zeta_rms" in changes:
        z = z * changes["zeta_rms"] ** 2 / z.sum()
    return z


def _phi_note(alpha0, alpha1) -> str:
    """What the shipped Φ_num(α) says about keeping Φ_exp when α changes."""
    from .phi_num import phi_num

    text = "Φ_exp is kept (give --change phi=… to change it)"
    try:
        a, b = phi_num(alpha0), phi_num(alpha1)
    except (ValueError, OSError):
        return text + "; α is outside the range of the shipped Φ_num table"
    return (f"{text}; the shipped Φ_num is {a} at α = {alpha0:.3g} and {b} at {alpha1:.3g} "
            f"(× {b.value / a.value:.3g})")  # fmt: skip


def what_if(results_path, sample: str, changes: dict, *, n_draws=200, seed=0,
            quality="standard") -> WhatIfResult:
    """Predict how sample ``sample`` of a ``fiberlab run`` results.json would compress with
    ``changes`` (keys of :data:`WHAT_IF_KEYS`, SI values).

    The base is the sample's own fitted EOS, rebuilt from what the run wrote: the spectrum
    P_self was built from (``<sample>/theory_spectrum.csv``), κ, D0, 𝒩, ρ, λ and Φ_exp.
    Errors are propagated by drawing κ, Φ_exp and the fiber count from their standard
    errors and each spectrum bin from its own (log-normal), the same draws for the base and
    the changed stack; a changed quantity is exact.

    Raises
    ------
    ConfigError
        Unknown change, a sample without Φ_exp or without its spectrum file (a run before
        fiberlab wrote it: run it again).
    """
    from .compression import stack_stress
    from .outputs import sample_folders

    path = Path(results_path)
    samples, v = _results_sample(path, sample, "results")
    bad = sorted(set(changes) - set(WHAT_IF_KEYS))
    if bad:
        raise ConfigError(f"--change {bad[0]}: can change only {sorted(WHAT_IF_KEYS)}")
    need = ("phi_exp", "kappa_J_m", "D0_m", "planes_count", "rho_per_m", "alpha", "zeta_rms_m",
            "fiber_count")  # fmt: skip
    missing = [k for k in need if not isinstance(v.get(k), int | float)]
    if missing:
        raise ConfigError(f"sample {sample} has no {', '.join(missing)} (its compression or "
                          "shapes stage did not give them): nothing to start a what-if from",
                          path)  # fmt: skip
    folder = path.parent / sample_folders(list(samples))[sample]
    spec_path = folder / "theory_spectrum.csv"
    comp_path = folder / "compression.csv"
    if not spec_path.exists() or not comp_path.exists():
        raise ConfigError(
            f"{spec_path.name} or {comp_path.name} is missing in {folder} (fiberlab run "
            "writes them since this version: run the experiment again)",
            path,
        )
    spec = pd.read_csv(spec_path)
    comp = pd.read_csv(comp_path)
    q = spec["q_per_m"].to_numpy(float)
    z = spec["z_m2"].to_numpy(float)
    z_err = spec["z_stderr_m2"].to_numpy(float) if "z_stderr_m2" in spec else np.zeros_like(z)
    N0 = float(v["fiber_count"])
    Ly = math.sqrt(N0) / float(v["rho_per_m"])
    base = {"alpha": float(v["alpha"]), "zeta_rms": float(v["zeta_rms_m"]),
            "kappa": float(v["kappa_J_m"]), "fiber_count": N0, "D0": float(v["D0_m"]),
            "phi": float(v["phi_exp"])}  # fmt: skip
    new = dict(base, **{k: float(x) for k, x in changes.items()})
    lam = v.get("wavelength_m")
    x = comp["D0_over_D"].to_numpy(float)
    x = np.unique(np.concatenate([x[x > 1], np.geomspace(1.02, max(2.0, x.max()), 40)]))

    def eos(p, zz, kappa, phi, n):
        planes = math.sqrt(n) * float(v["planes_count"]) / math.sqrt(N0)
        pr, ps, _ = stack_stress(p["D0"] / x, q_per_m=q, z_m2=zz, kappa_J_m=kappa,
                                 D0_m=p["D0"], planes=planes, rho_per_m=math.sqrt(n) / Ly,
                                 wavelength_m=lam, quality=quality)  # fmt: skip
        return pr + phi * ps

    def err(key, default=0.0):
        e = v.get(key)
        return float(e) if isinstance(e, int | float) and math.isfinite(e) else default

    rng = np.random.default_rng(seed)
    draws_b, draws_n = [], []
    for _ in range(n_draws):
        k_f = rng.normal(1.0, err("kappa_stderr_J_m") / base["kappa"])
        p_f = rng.normal(1.0, err("phi_exp_stderr") / base["phi"])
        n_f = rng.normal(1.0, err("fiber_count_stderr") / N0)
        with np.errstate(divide="ignore", invalid="ignore"):
            s_ln = np.where(z > 0, np.log1p(np.nan_to_num(z_err / z)), 0.0)
        zz = z * np.exp(rng.normal(0.0, 1.0, z.size) * s_ln)
        zb = zz * (base["zeta_rms"] ** 2 / z.sum())
        draws_b.append(eos(base, zb, base["kappa"] * k_f, base["phi"] * p_f, N0 * n_f))
        zn = _changed_spectrum(q, zb, base["alpha"], base["zeta_rms"], changes)
        kn = new["kappa"] * (k_f if "kappa" not in changes else 1.0)
        pn = new["phi"] * (p_f if "phi" not in changes else 1.0)
        nn = new["fiber_count"] * (n_f if "fiber_count" not in changes else 1.0)
        draws_n.append(eos(new, zn, kn, pn, nn))
    zb0 = z * (base["zeta_rms"] ** 2 / z.sum())
    P_b = eos(base, zb0, base["kappa"], base["phi"], N0)
    P_n = eos(new, _changed_spectrum(q, zb0, base["alpha"], base["zeta_rms"], changes),
              new["kappa"], new["phi"], new["fiber_count"])  # fmt: skip
    B, Nw = np.array(draws_b), np.array(draws_n)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = Nw / B
        ratio = P_n / P_b
    measured = dict(zip(comp["D0_over_D"], comp["P_Pa"], strict=True))
    r_lo, r_hi = np.nanpercentile(R, 16, axis=0), np.nanpercentile(R, 84, axis=0)
    # the base is fitted to the measured stress, so the prediction's error is the ratio's
    table = pd.DataFrame({
        "D0_over_D": x, "P_Pa": [measured.get(xi, np.nan) for xi in x],
        "P_base_Pa": P_b, "P_new_Pa": P_n, "P_new_lo_Pa": P_b * r_lo, "P_new_hi_Pa": P_b * r_hi,
        "ratio": ratio, "ratio_lo": r_lo, "ratio_hi": r_hi,
    })  # fmt: skip
    notes = [
        "the base is the sample's fitted EOS rebuilt from its spectrum, κ, D0, 𝒩, ρ and Φ_exp",
        _phi_note(base["alpha"], new["alpha"]) if "alpha" in changes and "phi" not in changes
        else "",
        "a changed α tilts the measured spectrum about its first bin, keeping ⟨ζ0²⟩^½ and the "
        "measured departures from a power law" if "alpha" in changes else "",
    ]  # fmt: skip
    return WhatIfResult(sample=sample, changes={k: float(c) for k, c in changes.items()},
                        base=base, new=new, table=table, n_draws=n_draws,
                        notes=tuple(n for n in notes if n))  # fmt: skip
