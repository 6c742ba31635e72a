"""Heavy cantilever: κ from the in-plane frequency of a clamped–free elastica that sags under
its own weight.

The plain law κ = 3.19344 μ L⁴ f0² is the weightless Euler–Bernoulli beam.  A real cantilever
sags: its own weight bends it into a heavy elastica, and the small oscillations about that
shape are faster (clamp horizontal or pointing down) or slower (clamp pointing up) than the
weightless beam's.  Everything here is dimensionless, lengths in units of L, forces in κ/L²,
times in √(μL⁴/κ), and the one parameter is the gravity parameter γ = μ g L³/κ:

1. :func:`sagged_shape` — the equilibrium θ'' = γ (1 − s) cos θ, θ(0) = θ₀ (the clamp angle
   above the horizontal), θ'(1) = 0 (no moment at the free end), θ the tangent angle over
   arc length s; Chebyshev collocation and Newton's method, continued in γ from the straight
   rod;
2. :func:`frequency_factor` — Ω = ω √(μL⁴/κ) of the fundamental in-plane mode about that
   shape: the linearised Kirchhoff rod (inextensible, no rotary inertia) with the tangent
   angle φ, the moment ψ = φ', the displacement ρ and the internal-force perturbation ν,
   φ' = ψ, ψ' = −γ(1 − s) sin θ φ + sin θ νx − cos θ νy, ρ' = φ (−sin θ, cos θ), ν' = −Ω² ρ,
   with φ(0) = ρ(0) = 0 and ψ(1) = ν(1) = 0, a generalised eigenproblem on the same grid
   whose eigenvalue nearest 0 (inverse iteration) is the fundamental; the equilibrium's
   stability comes from the second variation of its energy, and the numerical error from
   repeating it on a finer grid;
3. :func:`invert_frequency` — κ from a measured f0: the root in ln γ of
   γ (β₁²/Ω(γ))² = γ_plain, γ_plain = μ g L³/κ_plain = g/(3.19344 L f0²) being the γ that the
   plain law gives (and its start), with the propagation factors of f0, μ, L and the
   reasons the model is refused where it cannot be trusted;
4. :func:`chain_frequency_factor` — the independent check: a chain of rigid links with
   bending springs at its joints and lumped masses, its equilibrium found by minimising its
   energy, its frequency from the Hessian and mass matrix (``scipy.linalg.eigh``), and the
   chain limit extrapolated from two link counts (the error falls as 1/n²).

The oscillation modelled is the one *in the plane of the sag* (vertical for a horizontal
clamp).  Out-of-plane swinging of a sagged rod couples bending with torsion and is not
modelled.  The small-γ expansion of the model is Δf/f = 0.009299 γ² for a horizontal clamp
(:data:`SMALL_GAMMA_COEFFICIENT`, measured by ``benchmarks/heavy_cantilever.py``), so the
plain κ is too high by 2 · 0.009299 γ².
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from . import validate

__all__ = [
    "BETA1_SQUARED",
    "HANGING_CHAIN_FACTOR",
    "PLAIN_GAMMA_LIMIT",
    "BUCKLING_GAMMA",
    "SMALL_GAMMA_COEFFICIENT",
    "MAX_KAPPA_AMPLIFICATION",
    "MAX_CLAMP_SENSITIVITY",
    "SaggedShape",
    "FrequencyFactor",
    "HeavyInversion",
    "ModelRefused",
    "sagged_shape",
    "frequency_factor",
    "frequency_Hz",
    "invert_frequency",
    "chain_frequency_factor",
]

#: β₁² of the clamped–free beam: Ω of the weightless rod (β₁ = 1.8751040687119611).
BETA1_SQUARED = 1.8751040687119611**2
#: A rod with κ → 0 hangs as a chain: Ω → (j₀,₁/2) √γ, j₀,₁ the first zero of J₀.
HANGING_CHAIN_FACTOR = 2.404825557695773 / 2.0
#: The largest plain γ = g/(3.19344 L f0²) that any κ gives, the hanging chain's
#: β₁⁴/(j₀,₁/2)² = 8.5506: a slower cantilever is slower than a chain of its length.
PLAIN_GAMMA_LIMIT = BETA1_SQUARED**2 / HANGING_CHAIN_FACTOR**2
#: Greenhill's load: a rod clamped pointing straight up buckles under its weight above
#: γ = (9/4) j²₋₁/₃,₁ = 7.8373 (j₋₁/₃,₁ = 1.8663509, the first zero of J₋₁/₃).
BUCKLING_GAMMA = 2.25 * 1.866350858873**2
#: Δf/f = SMALL_GAMMA_COEFFICIENT γ² + O(γ⁴) for a horizontal clamp (measured here:
#: ``benchmarks/heavy_cantilever.py``; the 0.0093 of physics.md to its two digits).
SMALL_GAMMA_COEFFICIENT = 0.009299
#: Refused where d ln κ / d ln f0 exceeds this (2 for the plain law): a 1 % error of f0
#: then makes more than 20 % of κ, and the frequency measures g/L rather than κ
#: (a horizontal clamp reaches it at γ = 86.5, benchmarks/heavy_cantilever.py).
MAX_KAPPA_AMPLIFICATION = 20.0
#: Refused where a clamp set 1° off its stated angle would move κ by more than this
#: fraction (near buckling, or a snap-through of a clamp that points up).
MAX_CLAMP_SENSITIVITY = 0.05

#: Ω is accepted when two grids agree to this (relative); grids are refined up to _N_MAX.
_GRID_RTOL = 1e-10
_N_START = 32
#: the grid of the root search (Ω to 1e-12 up to γ = 1000 against 96 intervals; the
#: solution is checked on refined grids by frequency_factor)
_N_SEARCH = 48
_N_MAX = 192
#: γ above which the root search stops: Ω is then within 2 % of the hanging chain's.
_GAMMA_MAX = 1e5


class ModelRefused(ValueError):
    """The heavy-cantilever model gives no trustworthy κ; ``reason`` says why (one line)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


# ----------------------------------------------------------------------------- grid


@functools.lru_cache(maxsize=16)
def _grid(n):
    """Chebyshev–Gauss–Lobatto nodes on s ∈ [0, 1] (s[0] = 0 at the clamp) and d/ds."""
    k = np.arange(n + 1)
    x = np.cos(np.pi * k / n)
    c = np.r_[2.0, np.ones(n - 1), 2.0] * (-1.0) ** k
    dx = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (dx + np.eye(n + 1))
    D -= np.diag(D.sum(axis=1))
    s = (1.0 - x) / 2.0  # x = 1 is the clamp
    D = -2.0 * D
    s.setflags(write=False)
    D.setflags(write=False)
    return s, D


def _check_gamma(gamma):
    g = validate.finite("gamma", gamma)
    if g < 0:
        raise ValueError(f"gamma must be ≥ 0, got {gamma!r}")
    return g


def _check_angle(clamp_angle_rad):
    a = validate.finite("clamp_angle_rad", clamp_angle_rad)
    if abs(a) > np.pi / 2 + 1e-12:
        raise ValueError(f"clamp_angle_rad must lie within ±π/2 (±90° from the horizontal), "
                         f"got {clamp_angle_rad!r}")  # fmt: skip
    return float(np.clip(a, -np.pi / 2, np.pi / 2))


# ----------------------------------------------------------------------------- equilibrium


@dataclass(frozen=True)
class SaggedShape:
    """The heavy elastica in units of L (:func:`sagged_shape`).

    Attributes
    ----------
    gamma : float
        μ g L³/κ.
    clamp_angle_rad : float
        θ(0), above the horizontal.
    s, theta_rad, x, y : ndarray
        Arc length from the clamp, tangent angle and position (y up), on the grid nodes.
    """

    gamma: float
    clamp_angle_rad: float
    s: np.ndarray
    theta_rad: np.ndarray
    x: np.ndarray
    y: np.ndarray

    @property
    def tip_drop(self) -> float:
        """How far the tip lies below the straight rod's tip, in units of L."""
        return float(np.sin(self.clamp_angle_rad) - self.y[-1])


def _load_steps(gamma):
    """γ itself up to 1, else geometric steps of at most ×2 from 1 to γ."""
    if gamma <= 1.0:
        return [gamma]
    return list(np.geomspace(1.0, gamma, int(np.ceil(np.log2(gamma))) + 1))


def _equilibrium(gamma, theta0, n):
    """θ on the n-interval grid: Newton on the collocated θ'' = γ(1 − s) cos θ, continued in γ
    (steps of at most ×2 from γ = 1) so that each Newton starts near its solution."""
    s, D = _grid(n)
    D2 = D @ D
    th = np.full(n + 1, theta0)
    for g in _load_steps(gamma):
        for _ in range(60):
            F = D2 @ th - g * (1.0 - s) * np.cos(th)
            J = D2 + np.diag(g * (1.0 - s) * np.sin(th))
            F[0], J[0] = th[0] - theta0, 0.0
            J[0, 0] = 1.0
            F[-1], J[-1] = D[-1] @ th, D[-1]
            step = np.linalg.solve(J, -F)
            th = th + step
            if np.max(np.abs(step)) < 1e-12:
                break
        else:
            # collocated second derivatives round off at ~N⁴ ε: accept a stalled 1e-9
            if not np.max(np.abs(step)) < 1e-9:
                raise ModelRefused(
                    f"no sagged equilibrium found at γ = {g:.4g} (Newton did not converge: a "
                    "snap-through of a clamp that points up?)"
                )
    return s, D, th


def sagged_shape(gamma, *, clamp_angle_rad=0.0, n_intervals=48) -> SaggedShape:
    """The equilibrium of a clamped–free inextensible rod under its own weight.

    Parameters
    ----------
    gamma : float
        Gravity parameter μ g L³/κ (≥ 0).
    clamp_angle_rad : float
        Angle of the clamped end above the horizontal: 0 horizontal, π/2 pointing up, −π/2
        hanging down.
    n_intervals : int
        Chebyshev intervals (the solution is smooth: 48 give Ω to 1e-12 up to γ = 1000).

    Returns
    -------
    SaggedShape

    Raises
    ------
    ValueError
        γ < 0 or not finite, an angle beyond ±π/2; :class:`ModelRefused` when Newton finds no
        equilibrium.

    Examples
    --------
    The tip of a horizontal cantilever at γ = 1 drops by 0.1235 L (γ/8 = 0.125 in linear
    theory):

    >>> from fiberlab.heavy_cantilever import sagged_shape
    >>> f"{sagged_shape(1.0).tip_drop:.4f}"
    '0.1235'
    """
    g = _check_gamma(gamma)
    a = _check_angle(clamp_angle_rad)
    n = validate.integer("n_intervals", n_intervals, 4)
    s, D, th = _equilibrium(g, a, n)
    # x' = cos θ, y' = sin θ from the clamp: integrate with the collocation matrix
    Dint = D.copy()
    Dint[0] = 0.0
    Dint[0, 0] = 1.0
    rhs_x, rhs_y = np.cos(th), np.sin(th)
    rhs_x[0] = rhs_y[0] = 0.0
    x, y = np.linalg.solve(Dint, rhs_x), np.linalg.solve(Dint, rhs_y)
    return SaggedShape(g, a, s.copy(), th, x, y)


# ----------------------------------------------------------------------------- oscillation


def _stiffness(s, D, th, gamma):
    """Smallest eigenvalue of the second variation of the rod's energy
    E[θ] = ∫ ½ θ'² + γ (1 − s) sin θ ds about θ (φ(0) = 0, φ'(1) = 0): −φ'' − γ(1 − s) sin θ φ.
    The equilibrium is stable, and every in-plane Ω² positive, exactly when it is > 0."""
    m = s.size
    A = -(D @ D) - np.diag(gamma * (1.0 - s) * np.sin(th))
    B = np.eye(m)
    A[0], B[0] = 0.0, 0.0
    A[0, 0] = 1.0
    A[-1], B[-1] = D[-1], 0.0
    lam = scipy.linalg.eigvals(A, B)
    lam = lam[np.isfinite(lam)]
    return float(np.min(lam.real))


def _eigenvalue(gamma, theta0, n):
    """Smallest in-plane eigenvalue Ω² about the sagged shape on the n-interval grid
    (negative where the equilibrium is unstable)."""
    s, D, th = _equilibrium(gamma, theta0, n)
    stiff = _stiffness(s, D, th, gamma)
    if not stiff > 0:
        return stiff  # unstable: the sign is what matters (Ω² < 0 as the energy's)
    m = n + 1
    eye, zero = np.eye(m), np.zeros((m, m))
    S, C = np.diag(np.sin(th)), np.diag(np.cos(th))
    G = np.diag(gamma * (1.0 - s))
    # unknowns (φ, ψ, ρx, ρy, νx, νy): A q = Ω² B q
    A = np.block([
        [D, -eye, zero, zero, zero, zero],
        [G @ S, D, zero, zero, -S, C],
        [S, zero, D, zero, zero, zero],
        [-C, zero, zero, D, zero, zero],
        [zero, zero, zero, zero, D, zero],
        [zero, zero, zero, zero, zero, D],
    ])  # fmt: skip
    B = np.zeros_like(A)
    B[4 * m : 5 * m, 2 * m : 3 * m] = -eye
    B[5 * m : 6 * m, 3 * m : 4 * m] = -eye
    # each boundary condition replaces its field's equation at that end
    for field, node in ((0, 0), (2, 0), (3, 0), (1, n), (4, n), (5, n)):
        row = field * m + node
        A[row], B[row] = 0.0, 0.0
        A[row, row] = 1.0
    return _smallest_eigenvalue(A, B, gamma)


def _smallest_eigenvalue(A, B, gamma):
    """The eigenvalue of A q = λ B q nearest 0, by inverse iteration (A factorised once).

    The collocation adds spurious eigenvalues of order N⁴ and beyond; the one nearest 0 is
    the fundamental (negative where the equilibrium is unstable).  Iterates converge as
    (λ₁/λ₂)ⁿ, λ₂/λ₁ ≥ 5 for every γ (the hanging chain's (j₀,₂/j₀,₁)² = 5.27 is the least)."""
    try:
        lu = scipy.linalg.lu_factor(A, check_finite=False)
    except (ValueError, np.linalg.LinAlgError):
        raise ModelRefused(f"the in-plane problem at γ = {gamma:.4g} is singular") from None
    x = np.linspace(1.0, 2.0, A.shape[0])
    mu_old, change = np.inf, np.inf
    for _ in range(300):
        y = scipy.linalg.lu_solve(lu, B @ x, check_finite=False)
        mu = float(y @ x / (x @ x))
        x = y / np.linalg.norm(y)
        change = abs(mu - mu_old) / abs(mu)
        if change <= 1e-14:
            break
        mu_old = mu
    # near an instability A is nearly singular and the last digits wander: 1e-10 will do
    if not change <= 1e-10:
        raise ModelRefused(f"no in-plane mode found at γ = {gamma:.4g} (inverse iteration "
                           "did not converge)")  # fmt: skip
    if mu == 0.0:
        raise ModelRefused(f"no in-plane mode found at γ = {gamma:.4g}")
    return 1.0 / mu


@dataclass(frozen=True)
class FrequencyFactor:
    """Ω = ω √(μL⁴/κ) of the fundamental in-plane mode (:func:`frequency_factor`).

    Attributes
    ----------
    omega : float
        Ω (β₁² = 3.51602 at γ = 0).
    rel_error : float
        |Ω(N) − Ω(N')|/Ω between the last two grids: the model's numerical error.
    n_intervals : int
        The finer grid's.
    gamma, clamp_angle_rad : float
    """

    omega: float
    rel_error: float
    n_intervals: int
    gamma: float
    clamp_angle_rad: float

    @property
    def ratio(self) -> float:
        """(Ω/β₁²)²: how much the plain law overestimates κ at this γ."""
        return (self.omega / BETA1_SQUARED) ** 2


def _omega_at(gamma, theta0, n):
    lam = _eigenvalue(gamma, theta0, n)
    if not lam > 0:
        raise ModelRefused(
            f"the sagged equilibrium at γ = {gamma:.4g} is unstable: a clamp "
            f"at {np.degrees(theta0):.0f}° buckles under its weight"
            + (f" above γ = {BUCKLING_GAMMA:.4f}" if theta0 > np.pi / 2 - 1e-9 else "")
        )
    return float(np.sqrt(lam))


def frequency_factor(gamma, *, clamp_angle_rad=0.0) -> FrequencyFactor:
    """Ω of the fundamental in-plane oscillation about the sagged shape.

    Parameters
    ----------
    gamma : float
        μ g L³/κ (≥ 0).
    clamp_angle_rad : float
        Clamp angle above the horizontal (see :func:`sagged_shape`).

    Returns
    -------
    FrequencyFactor
        ω = Ω √(κ/(μ L⁴)); grids are refined (32, 48, 64, 96, 128, 192 intervals) until two
        agree to 1e-10.

    Raises
    ------
    ValueError
        Bad γ or angle.
    ModelRefused
        No equilibrium, an unstable one (a rod clamped pointing up above
        :data:`BUCKLING_GAMMA`), or grids that do not agree.

    Examples
    --------
    >>> from fiberlab.heavy_cantilever import frequency_factor
    >>> [f"{frequency_factor(g).omega:.6f}" for g in (0.0, 1.0, 20.0)]
    ['3.516015', '3.548173', '6.528853']
    """
    g = _check_gamma(gamma)
    a = _check_angle(clamp_angle_rad)
    grids = (_N_START, 48, 64, 96, 128, _N_MAX)
    prev = _omega_at(g, a, grids[0])
    for n in grids[1:]:
        om = _omega_at(g, a, n)
        err = abs(om - prev) / om
        if err <= _GRID_RTOL:
            break
        prev = om
    else:
        if err > 1e-6:
            raise ModelRefused(f"the in-plane frequency at γ = {g:.4g} does not converge "
                               f"(two grids differ by {err:.1e})")  # fmt: skip
    return FrequencyFactor(float(om), float(err), n, g, a)


def frequency_Hz(kappa_J_m, *, linear_density_kg_per_m, length_m, g_m_s2=9.80665,
                 clamp_angle_rad=0.0) -> float:  # fmt: skip
    """The in-plane fundamental frequency of a heavy cantilever (the forward model).

    Parameters
    ----------
    kappa_J_m, linear_density_kg_per_m, length_m : float
        κ (J·m), μ (kg/m) and the free length L (m).
    g_m_s2 : float
        Gravitational acceleration (0: the plain law).
    clamp_angle_rad : float
        Clamp angle above the horizontal.

    Returns
    -------
    float, Hz.

    Examples
    --------
    The demo's 60 mm steel-wool cantilever (κ = 1.3e-7 J·m, μ = 22 mg/m, γ = 0.36):

    >>> from fiberlab.heavy_cantilever import frequency_Hz
    >>> f"{frequency_Hz(1.3e-7, linear_density_kg_per_m=2.2e-5, length_m=0.06):.4f} Hz"
    '11.9632 Hz'
    """
    kappa = validate.positive("kappa_J_m", kappa_J_m)
    mu = validate.positive("linear_density_kg_per_m", linear_density_kg_per_m)
    L = validate.positive("length_m", length_m)
    g = validate.non_negative("g_m_s2", g_m_s2)
    om = frequency_factor(mu * g * L**3 / kappa, clamp_angle_rad=clamp_angle_rad).omega
    return float(om / (2.0 * np.pi) * np.sqrt(kappa / (mu * L**4)))


# ----------------------------------------------------------------------------- inversion


@dataclass(frozen=True)
class HeavyInversion:
    """κ from f0 with the heavy-cantilever model (:func:`invert_frequency`).

    Attributes
    ----------
    kappa_J_m : float
        κ of the model; the plain κ where the model found none (``refused`` says why; a κ
        found but not trusted is kept, with ``refused`` set).
    kappa_plain_J_m : float
        3.19344 μ L⁴ f0².
    gamma, gamma_plain : float
        μ g L³/κ with the model's κ and with the plain one.
    omega, omega_rel_error : float
        Ω at the solution and its numerical error.
    d_ln_kappa_d_ln_f0, d_ln_kappa_d_ln_length, d_ln_kappa_d_ln_density : float
        How relative errors of f0, L and μ propagate into κ (2, 4 and 1 for the plain law:
        2e, 3 + e and 1 with e = d ln γ / d ln γ_plain).
    model_rel_error : float
        κ's relative error from the model's numerics (grid and root tolerance).
    clamp_sensitivity : float
        The largest relative change of κ when the clamp is set 1° off its stated angle
        (NaN where not measured).
    clamp_angle_rad : float
    refused : str or None
        Why the model gives no trustworthy κ (None: it does).
    """

    kappa_J_m: float
    kappa_plain_J_m: float
    gamma: float
    gamma_plain: float
    omega: float
    omega_rel_error: float
    d_ln_kappa_d_ln_f0: float
    d_ln_kappa_d_ln_length: float
    d_ln_kappa_d_ln_density: float
    model_rel_error: float
    clamp_sensitivity: float
    clamp_angle_rad: float
    refused: str | None = None

    @property
    def correction(self) -> float:
        """κ_plain/κ − 1: how much the plain law overestimates κ."""
        return self.kappa_plain_J_m / self.kappa_J_m - 1.0

    def to_dict(self):
        """Plain dictionary (JSON-ready)."""
        return asdict(self)


def _residual(u, u_plain, theta0):
    """ln γ − 2 ln(Ω(γ)/β₁²) − ln γ_plain at γ = e^u (+inf past an instability: a rod that
    buckles has lost all stiffness, i.e. it would ring arbitrarily slowly)."""
    try:
        om = _omega_at(float(np.exp(u)), theta0, _N_SEARCH)
    except ModelRefused:
        return float("inf")
    return u - 2.0 * np.log(om / BETA1_SQUARED) - u_plain


def _bracket(u_plain, theta0):
    """(lo, hi) in ln γ with the residual < 0 at lo and > 0 (finite) at hi."""
    h0 = _residual(u_plain, u_plain, theta0)
    lo = hi = u_plain
    if h0 < 0:  # the sag raised f0: γ > γ_plain
        while True:
            hi += np.log(2.0)
            if hi > np.log(_GAMMA_MAX):
                raise ModelRefused(
                    f"no κ gives this frequency: γ_plain = g/(3.19344 L f0²) = "
                    f"{np.exp(u_plain):.4g} is at or above {PLAIN_GAMMA_LIMIT:.4f}, the hanging "
                    "chain's (κ → 0): f0 is below any in-plane frequency of this cantilever "
                    "(an out-of-plane swing, a wrong free length, or a tip mass?)"
                )
            h = _residual(hi, u_plain, theta0)
            if h > 0:
                break
            lo = hi
    else:
        while True:
            lo -= np.log(2.0)
            if _residual(lo, u_plain, theta0) < 0:
                break
            hi = lo
    # an instability inside the bracket: bisect until the upper end is a finite residual
    h_hi = _residual(hi, u_plain, theta0)
    while not np.isfinite(h_hi):
        mid = 0.5 * (lo + hi)
        h_mid = _residual(mid, u_plain, theta0)
        if h_mid < 0:
            lo = mid
        else:
            hi, h_hi = mid, h_mid
        if hi - lo < 1e-12:
            raise ModelRefused("no stable sagged equilibrium gives this frequency")
    return lo, hi


def _solve_gamma(u_plain, theta0):
    lo, hi = _bracket(u_plain, theta0)
    return float(np.exp(brentq(_residual, lo, hi, args=(u_plain, theta0), xtol=1e-13,
                               rtol=1e-13)))  # fmt: skip


def invert_frequency(
    f0_Hz,
    *,
    linear_density_kg_per_m,
    length_m,
    g_m_s2=9.80665,
    clamp_angle_rad=0.0,
    clamp_check=True,
) -> HeavyInversion:
    """κ of a heavy cantilever from its in-plane fundamental frequency f0.

    Solves γ (β₁²/Ω(γ))² = γ_plain in ln γ (Brent's method, bracketed from γ_plain, the
    plain law's γ), so κ = μ g L³/γ; equivalently the root in κ of f_model(κ) = f0 started
    at the plain κ.  With e = d ln γ / d ln γ_plain (1 for the plain law) the relative errors
    of f0, L and μ propagate into κ with the factors 2e, 3 + e and 1.

    Parameters
    ----------
    f0_Hz : float
        Undamped fundamental frequency of the oscillation in the plane of the sag (Hz).
    linear_density_kg_per_m, length_m : float
        μ (kg/m) and the free length L (m).
    g_m_s2 : float
        Gravitational acceleration (> 0).
    clamp_angle_rad : float
        Clamp angle above the horizontal (0 horizontal, π/2 up, −π/2 hanging down).
    clamp_check : bool
        Also invert with the clamp 1° off (two more inversions) for
        :attr:`HeavyInversion.clamp_sensitivity`, and refuse above
        :data:`MAX_CLAMP_SENSITIVITY`.

    Returns
    -------
    HeavyInversion
        With ``refused`` set (and the plain κ) where the model cannot be trusted: no κ gives
        f0 (slower than the hanging chain), d ln κ/d ln f0 above
        :data:`MAX_KAPPA_AMPLIFICATION`, a clamp 1° off moving κ by more than
        :data:`MAX_CLAMP_SENSITIVITY`, or no stable equilibrium.

    Raises
    ------
    ValueError
        A non-positive or non-finite f0, μ, L or g, an angle beyond ±π/2.

    Examples
    --------
    A horizontal cantilever at γ = 5 (κ = 1e-7 J·m, μ = 2e-5 kg/m, L = γκ/(μg) cubed-rooted):

    >>> import numpy as np
    >>> from fiberlab.heavy_cantilever import frequency_Hz, invert_frequency
    >>> L = (5.0 * 1e-7 / (2e-5 * 9.80665)) ** (1 / 3)
    >>> f0 = frequency_Hz(1e-7, linear_density_kg_per_m=2e-5, length_m=L)
    >>> r = invert_frequency(f0, linear_density_kg_per_m=2e-5, length_m=L)
    >>> f"κ = {r.kappa_J_m:.6g} J·m, plain {r.kappa_plain_J_m:.4g}", f"γ = {r.gamma:.4f}"
    ('κ = 1e-07 J·m, plain 1.37e-07', 'γ = 5.0000')
    """
    f0 = validate.positive("f0_Hz", f0_Hz)
    mu = validate.positive("linear_density_kg_per_m", linear_density_kg_per_m)
    L = validate.positive("length_m", length_m)
    g = validate.positive("g_m_s2", g_m_s2)
    a = _check_angle(clamp_angle_rad)
    kappa_plain = (2.0 * np.pi / BETA1_SQUARED) ** 2 * mu * L**4 * f0**2
    gamma_plain = mu * g * L**3 / kappa_plain
    plain = dict(kappa_J_m=kappa_plain, kappa_plain_J_m=kappa_plain, gamma=gamma_plain,
                 gamma_plain=gamma_plain, omega=float("nan"), omega_rel_error=float("nan"),
                 d_ln_kappa_d_ln_f0=2.0, d_ln_kappa_d_ln_length=4.0,
                 d_ln_kappa_d_ln_density=1.0, model_rel_error=0.0,
                 clamp_sensitivity=float("nan"), clamp_angle_rad=a)  # fmt: skip
    u_plain = float(np.log(gamma_plain))
    try:
        gamma = _solve_gamma(u_plain, a)
        ff = frequency_factor(gamma, clamp_angle_rad=a)
        # e from d ln R / d ln γ (central difference; Ω is good to 1e-10, so to ~1e-6)
        du = 1e-3
        lnR = [2.0 * np.log(_omega_at(gamma * np.exp(k * du), a, _N_SEARCH)) for k in (-1, 1)]
        slope = (lnR[1] - lnR[0]) / (2.0 * du)
        search = _omega_at(gamma, a, _N_SEARCH)
    except ModelRefused as exc:
        return HeavyInversion(**plain, refused=exc.reason)
    e = 1.0 / (1.0 - slope) if slope < 1.0 else float("inf")
    kappa = mu * g * L**3 / gamma
    out = dict(plain, kappa_J_m=kappa, gamma=gamma, omega=ff.omega,
               omega_rel_error=ff.rel_error, d_ln_kappa_d_ln_f0=2.0 * e,
               d_ln_kappa_d_ln_length=3.0 + e,
               model_rel_error=float(2.0 * e * (ff.rel_error + abs(search / ff.omega - 1.0))
                                     + 1e-12))  # fmt: skip
    # a clamp above the horizontal can map several γ to one f0 (the weight first softens the
    # rod, then, past a snap, hangs it); horizontal and downward clamps give one root
    # (benchmarks/heavy_cantilever.py scans them)
    if a > 0 and _roots_on_a_scan(u_plain, a) > 1:
        return HeavyInversion(**out, refused=(
            f"several κ give this frequency with the clamp at {np.degrees(a):.0f}° above the "
            f"horizontal (γ = {gamma:.3g} is one): the inversion is not unique"))  # fmt: skip
    if not 2.0 * e <= MAX_KAPPA_AMPLIFICATION:
        return HeavyInversion(**out, refused=(
            f"the frequency is set by gravity, not by κ: at γ = {gamma:.3g} a 1 % error of f0 "
            f"makes {2.0 * e:.3g} % of κ (refused above {MAX_KAPPA_AMPLIFICATION:g} %): "
            "measure a shorter free length"))  # fmt: skip
    if clamp_check:
        out["clamp_sensitivity"] = sens = _clamp_sensitivity(u_plain, a, gamma)
        if sens > MAX_CLAMP_SENSITIVITY:
            moved = ("would give no κ" if not np.isfinite(sens) else
                     f"would move κ by {100 * sens:.3g} % (refused above "
                     f"{100 * MAX_CLAMP_SENSITIVITY:g} %)")  # fmt: skip
            return HeavyInversion(**out, refused=(
                f"a clamp set 1° off {np.degrees(a):.0f}° {moved} at γ = {gamma:.3g}: too near "
                "buckling"))  # fmt: skip
    return HeavyInversion(**out)


def _clamp_sensitivity(u_plain, theta0, gamma):
    """max |κ(θ₀ ± 1°)/κ(θ₀) − 1| over the angles within ±90° (one-sided at ±90°), each an
    inversion of its own (inf where the tilted clamp gives no κ)."""
    one = np.radians(1.0)
    out = 0.0
    for a in (theta0 - one, theta0 + one):
        if abs(a) > np.pi / 2:
            continue
        try:
            other = _solve_gamma(u_plain, a)
        except ModelRefused:
            return float("inf")
        out = max(out, abs(gamma / other - 1.0))
    return float(out)


def _roots_on_a_scan(u_plain, theta0, n=40):
    """Sign changes of the residual over γ = 1e-2 … _GAMMA_MAX (an unstable γ counts as
    positive): more than one means several κ give the same f0."""
    u = np.linspace(np.log(1e-2), np.log(_GAMMA_MAX), n)
    h = np.array([_residual(x, u_plain, theta0) for x in u])
    return int(np.sum((h[:-1] < 0) & (h[1:] >= 0)) + np.sum((h[:-1] >= 0) & (h[1:] < 0)))


# ----------------------------------------------------------------------------- independent check


def _chain_once(gamma, theta0, n):
    """Ω of an n-link chain: link angles θ_i, node masses h (h/2 at the tip), joint springs
    κ/h (2κ/h at the clamp, half a link from the first link's mid-point)."""
    h = 1.0 / n
    m = np.full(n, h)
    m[-1] = h / 2.0
    W = np.cumsum(m[::-1])[::-1]  # mass outboard of link i's inner end
    k = np.full(n, 1.0 / h)
    k[0] = 2.0 / h
    K = np.diag(k + np.r_[k[1:], 0.0]) - np.diag(k[1:], 1) - np.diag(k[1:], -1)
    th = np.full(n, theta0)
    # potential U = Σ k_i (θ_i − θ_{i−1})²/2 + γ h Σ W_i sin θ_i, minimised by Newton,
    # continued in γ from the straight chain
    for gg in _load_steps(gamma):
        for _ in range(100):
            grad = K @ th - np.r_[k[0] * theta0, np.zeros(n - 1)] + gg * h * W * np.cos(th)
            H = K + np.diag(-gg * h * W * np.sin(th))
            step = np.linalg.solve(H, -grad)
            th = th + step
            if np.max(np.abs(step)) < 1e-13:
                break
    H = K + np.diag(-gamma * h * W * np.sin(th))
    i = np.arange(n)
    M = h * h * np.cos(th[:, None] - th[None, :]) * W[np.maximum(i[:, None], i[None, :])]
    lam = scipy.linalg.eigh(H, M, eigvals_only=True, subset_by_index=[0, 0])[0]
    if not lam > 0:
        raise ModelRefused(f"the chain's equilibrium at γ = {gamma:.4g} is unstable")
    return float(np.sqrt(lam))


def chain_frequency_factor(gamma, *, clamp_angle_rad=0.0, n_links=200) -> tuple:
    """Ω of the discretised rod: a chain of rigid links with bending springs (independent of
    :func:`frequency_factor`: no ODE, no collocation; energy minimisation and ``eigh``).

    Parameters
    ----------
    gamma : float
        μ g L³/κ.
    clamp_angle_rad : float
        Clamp angle above the horizontal.
    n_links : int
        Links of the coarser chain; the finer one has twice as many and the two are
        extrapolated as Ω(n) = Ω + c/n² (Richardson).

    Returns
    -------
    (float, float)
        The extrapolated Ω and |extrapolated − finer chain| (an upper bound on its error).

    Examples
    --------
    >>> from fiberlab.heavy_cantilever import chain_frequency_factor
    >>> f"{chain_frequency_factor(0.0)[0]:.5f}"
    '3.51602'
    """
    g = _check_gamma(gamma)
    a = _check_angle(clamp_angle_rad)
    n = validate.integer("n_links", n_links, 4)
    coarse, fine = _chain_once(g, a, n), _chain_once(g, a, 2 * n)
    best = fine + (fine - coarse) / 3.0
    return float(best), float(abs(best - fine))
