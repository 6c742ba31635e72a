"""Equations of state of fiber stacks and single-fiber mechanics (SI units throughout).

Models (see docs/theory.md and the paper):

* :func:`p_ref_2d` — ordered stack of identical sinusoids, linear law;
* :func:`p_smd_normalised` — single-mode disorder (random phases) integral;
* :func:`p_self_2d` / :func:`self_consistent_eos` — the self-consistent mean-field law built
  from a measured spectrum ⟨ζ²_{0,q}⟩;
* :func:`p_tot` — ρ (P_ref + Φ_exp P_self);
* :func:`kappa_from_frequency` / :func:`frequency_from_kappa` — cantilever oscillation;
* :func:`stretching_law` / :func:`stretching_law_modes` — extension of a wavy fiber under
  tension (the extensible rod, or the paper's printed Kabla–Mahadevan form; clamped modes or
  any set of independent modes).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np

from . import validate

__all__ = [
    "p_ref_2d",
    "p_smd_normalised",
    "p_smd_2d",
    "p_self_2d",
    "self_consistent_eos",
    "SelfConsistentEOS",
    "QUALITY_PRESETS",
    "p_tot",
    "kappa_from_frequency",
    "frequency_from_kappa",
    "CANTILEVER_BETA1",
    "CANTILEVER_FACTOR",
    "gravity_parameter",
    "stretching_law",
    "stretching_law_modes",
    "STRETCHING_LAWS",
]

# ----------------------------------------------------------------------------- ordered stack


def p_ref_2d(D, *, kappa, d0, wavelength, D0):
    """Stress of the ordered reference stack (per plane), linear in the compression.

    P_ref^(2d) = 192 κ d0 / λ⁴ · (D0 − D)/D0   for D < D0, and 0 for D ≥ D0 (no contact).

    Parameters
    ----------
    D : array_like
        Plate gap (m).
    kappa : float
        Bending modulus κ (J·m = N·m²).
    d0 : float
        Inter-fiber distance at first contact, D0/𝒩 (m).
    wavelength : float
        Wavelength λ of the first mode kept (m).
    D0 : float
        Gap at first contact (m).

    Returns
    -------
    ndarray
        P^(2d) in N/m (force per unit area of a plane times its thickness).

    Examples
    --------
    192 κ d0/λ⁴ = 1.92 mN/m for κ = 1e-9 J·m, d0 = 0.1 mm, λ = 1 cm; zero beyond D0 = 1 mm:

    >>> from fiberlab import p_ref_2d
    >>> P = p_ref_2d([1.2e-3, 1.0e-3, 0.9e-3, 0.5e-3], kappa=1e-9, d0=1e-4, wavelength=0.01,
    ...              D0=1e-3)
    >>> [f"{p:.3g}" for p in P]
    ['0', '0', '0.000192', '0.00096']
    """
    D = validate.float_array("D", D)
    kappa = validate.positive("kappa", kappa)
    d0 = validate.positive("d0", d0)
    lam = validate.positive("wavelength", wavelength)
    D0 = validate.positive("D0", D0)
    if np.any(D < 0):
        raise ValueError("gap D must be >= 0")
    return 192.0 * kappa * d0 / lam**4 * np.clip((D0 - D) / D0, 0.0, None)


# ----------------------------------------------------------------------------- single-mode disorder

_GL16 = np.polynomial.legendre.leggauss(16)


def p_smd_normalised(r):
    """Normalised single-mode-disorder stress I(r) = P λ⁴ / (192 κ D0), r = D/D0.

    I(r) = 2 ∫₀^{u_max} (1 + cos 2πu − r) / ((1 − 2u)⁴ (1 + 4u)²) du,  cos 2πu_max = r − 1,

    for 0 < r ≤ 2, and 0 for r ≥ 2 (D0 is the amplitude: contact starts at r = 2).

    Evaluated after w = 1 − 2u with the numerator written as the product
    2 sin(π(w + w0)/2) sin(π(w − w0)/2) (no cancellation), on composite Gauss–Legendre
    panels in log w; relative accuracy better than 1e-12 from r = 1e-12 to 2.
    Asymptotes: I ≈ (2√2/3π)(2 − r)^{3/2} near r = 2, I ≈ π³/(27 √(2r)) as r → 0.

    Parameters
    ----------
    r : array_like
        Reduced gap D/D0, > 0.

    Returns
    -------
    ndarray, same shape as r.

    Examples
    --------
    >>> import numpy as np
    >>> from fiberlab import p_smd_normalised
    >>> np.round(p_smd_normalised([0.5, 1.0, 1.9, 2.0, 3.0]), 5)  # zero from contact, r ≥ 2
    array([1.10927, 0.43088, 0.00977, 0.     , 0.     ])

    Close to contact it follows the (2√2/3π)(2 − r)^{3/2} asymptote:

    >>> r = 1.9999
    >>> f"{p_smd_normalised(r) / (2 * np.sqrt(2) / (3 * np.pi) * (2 - r) ** 1.5):.4f}"
    '1.0000'
    """
    r = validate.float_array("r", r)
    if np.any(r <= 0):
        raise ValueError("r = D/D0 must be > 0 (the integral diverges at r = 0)")
    flat = r.ravel()
    out = np.zeros_like(flat)
    live = flat < 2.0
    rr = flat[live]
    if rr.size:
        # w0 = arccos(1 − r)/π and its complement, each from an arcsin that keeps digits
        w0 = (2.0 / np.pi) * np.arcsin(np.sqrt(rr / 2.0))
        gap = (2.0 / np.pi) * np.arcsin(np.sqrt((2.0 - rr) / 2.0))  # 1 − w0
        t_lo = np.log(w0)
        t_len = np.where(gap < 0.5, -np.log1p(-gap), -t_lo)  # length of [log w0, 0]
        n_pan = np.maximum(1, np.ceil(t_len / 0.5)).astype(int)
        x, wts = _GL16
        for npan in np.unique(n_pan):
            sel = n_pan == npan
            L = t_len[sel][:, None, None]
            a = (np.arange(npan)[None, :, None]) * L / npan
            h = L / npan
            tau = a + 0.5 * h * (x[None, None, :] + 1.0)  # distance from t = 0 downwards
            w = np.exp(-tau)  # w from 1 down to w0
            dw_from_w0 = _w_minus_w0(w, w0[sel][:, None, None], gap[sel][:, None, None], tau)
            num = (
                2.0
                * np.sin(0.5 * np.pi * (w + w0[sel][:, None, None]))
                * np.sin(0.5 * np.pi * dw_from_w0)
            )
            f = num / (w**4 * (3.0 - 2.0 * w) ** 2) * w  # dw = w dt
            out_sel = np.sum(f * (0.5 * h * wts[None, None, :]), axis=(1, 2))
            idx = np.flatnonzero(live)[sel]
            out[idx] = out_sel
    return out.reshape(r.shape)


def _w_minus_w0(w, w0, gap, tau):
    # w − w0 without cancellation: for w near 1 use (1 − w0) − (1 − w) = gap + expm1(−tau)
    return np.where(w0 > 0.5, gap + np.expm1(-tau), w - w0)


def p_smd_2d(D, *, kappa, wavelength, D0):
    """Single-mode-disorder stress P^(2d) = 192 κ D0/λ⁴ · I(D/D0) (N/m).

    See :func:`p_smd_normalised` for I(r).
    """
    kappa = validate.positive("kappa", kappa)
    lam = validate.positive("wavelength", wavelength)
    D0 = validate.positive("D0", D0)
    return 192.0 * kappa * D0 / lam**4 * p_smd_normalised(validate.float_array("D", D) / D0)


# ------------------------------------------------------------------------- self-consistent model

#: Quadrature presets of the self-consistent solver: Gauss–Legendre nodes per panel, panel
#: width in w = asinh(√(B/B0 − 1)), relative tolerance on B0.  Accuracy and time of each
#: are measured by ``benchmarks/theory.py`` (table in docs/benchmarks.md).
QUALITY_PRESETS = {
    "fast": {"nodes": 8, "panel_width": 1.5},
    "standard": {"nodes": 12, "panel_width": 1.5},
    "precise": {"nodes": 16, "panel_width": 1.0},
}


class _Reduced:
    """The dimensionless problem: q̃ = q/q_1, ẑ = z/Σz, b̃ = 4B/(κ q_1⁴), d̃ = 2d/√Σz.

    In these units the solution depends on the spectrum's shape only (κ and the overall
    amplitude scale out exactly), which is also what makes the scaling tests exact.
    """

    def __init__(self, q, z):
        self.q1 = float(q.min())
        self.Z = float(z.sum())
        qt = q / self.q1
        self.c = qt**4  # q̃⁴
        self.wk = (z / self.Z) * qt**6  # ẑ q̃⁶
        self.c_max = float(self.c.max())

    def parts(self, b0, w):
        """g(w) (the d̃ integrand) and ΔH̃(w) at w = asinh(√(b̃/b̃0 − 1)), any shape of w."""
        w = np.asarray(w, dtype=float)
        S0 = np.sqrt(b0 + self.c)
        g, dH = _parts_kernel(float(b0), w.ravel(), self.c, self.wk, S0)
        return g.reshape(w.shape), dH.reshape(w.shape)


@numba.njit(cache=True)
def _parts_kernel(b0, w, c, wk, S0):
    # One fused pass over (node, mode): numpy's temporaries made this 3–4× slower.
    # ΔH̃ = b̃0 s² Σ w_k R_k with R_k the factored difference quotient of H (no cancellation):
    # R_k = (b b0 + c (b + b0)) / ((S + S0)(S S0 + c) S S0), S = √(b + c), S0 = √(b0 + c).
    n = w.size
    g = np.empty(n)
    dH = np.empty(n)
    sb0 = np.sqrt(b0)
    for i in range(n):
        cw = np.cosh(w[i])
        sh = np.sinh(w[i])
        b = b0 * cw * cw
        fp = 0.0
        sr = 0.0
        for k in range(c.size):
            S = np.sqrt(b + c[k])
            SS0 = S * S0[k]
            fp += wk[k] / (S * S * S)
            sr += wk[k] * (b * b0 + c[k] * (b + b0)) / ((S + S0[k]) * (SS0 + c[k]) * SS0)
        g[i] = 2.0 * sb0 * cw * fp / np.sqrt(sr)
        dH[i] = b0 * sh * sh * sr
    return g, dH


#: geometric refinement levels of the first panel, for d close to d0
_GRADE = 10
#: coarse rule for the first root-finding iterations
_COARSE = {"nodes": 6, "panel_width": 2.0}


@lru_cache(maxsize=32)
def _gauss_legendre(n):
    x, w = np.polynomial.legendre.leggauss(n)
    x.flags.writeable = False
    w.flags.writeable = False
    return x, w


@dataclass(frozen=True)
class _Panels:
    """g on Gauss–Legendre panels: w-panels on [0, w_e], then one panel for [w_e, ∞).

    The last panel uses y = e^{−(w − w_e)/2} ∈ (0, 1]: past saturation g ∝ e^{−3w/2}
    (1 + O(e^{−w})), so g dw = 2 g dy / y is a smooth function of y vanishing like y², and
    the infinite remainder is integrated to full accuracy by one panel.
    """

    edges: np.ndarray  # (P+1,) w-panel edges, edges[-1] = w_e
    x: np.ndarray  # reference nodes
    wts: np.ndarray  # reference weights
    gx: np.ndarray  # (P+1, n): integrand per unit x on every panel, tail last

    @property
    def panel_integrals(self):
        return self.gx @ self.wts


def _tail_w(w_e, x):
    return w_e - 2.0 * np.log(0.5 * (x + 1.0))


def _integrand_on_panels(red, b0, preset, *, grade=0, d_floor=None):
    """The d̃ integrand g(w) on fixed-width Gauss–Legendre panels plus the tail panel.

    The integrand's singularities nearest the real w axis sit at distance π/2 (where
    b̃ = −q̃⁴), so a fixed panel width with a fixed node count gives a uniform relative
    error.  The w-panels run to one unit past saturation (b̃ = max q̃⁴) and, when
    ``d_floor`` (smallest d̃ the curve must resolve) asks for it, further until
    d̃(w_e) < d_floor.  ``grade`` splits the first panel geometrically towards w = 0 so that
    d0 − d keeps its relative accuracy close to contact.
    """
    h = preset["panel_width"]
    x, wts = _gauss_legendre(preset["nodes"])
    w_sat = float(np.arcsinh(np.sqrt(red.c_max / b0)))
    n_body = max(1, int(np.ceil((w_sat + 1.0) / h)))

    def build(n_w):
        edges = h * np.arange(n_w + 1, dtype=float)
        if grade:
            edges = np.concatenate([[0.0], h * 0.5 ** np.arange(grade, 0, -1), edges[1:]])
        hh = np.diff(edges)[:, None]
        w = np.vstack([edges[:-1, None] + 0.5 * hh * (x + 1.0), _tail_w(edges[-1], x)])
        jac = np.vstack([np.broadcast_to(0.5 * hh, (hh.size, x.size)), 2.0 / (x + 1.0)])
        g, _ = red.parts(b0, w)
        return _Panels(edges, x, wts, g * jac)

    panels = build(n_body)
    if d_floor is not None:
        d_e = float(panels.panel_integrals[-1])
        if d_e > d_floor:
            # past saturation d ∝ e^{−3w/2}; one unit of margin
            extra = (2.0 / 3.0) * np.log(d_e / d_floor) + 1.0
            panels = build(n_body + int(np.ceil(extra / h)))
    return panels


def _solve_b0(red, d0_red, preset):
    """log b̃0 meeting the closure d̃(b̃0) = d̃0.

    D(u) = d̃0 as a function of u = log b̃0 is smooth and decreasing, with slope −2 for
    b̃0 ≪ 1 (D ≈ 2 log(2/b̃0) + C) and log-slope −3/4 for b̃0 ≫ max q̃⁴ (D ≈ π√W b̃0^(−3/4)).
    Secant iterations on log D run on a coarse rule to |Δu| < 1e-5, then on the requested
    rule to |Δu| < 1e-12.
    """
    target = np.log(d0_red)

    def phi(u, p):
        panels = _integrand_on_panels(red, float(np.exp(u)), p)
        return float(np.log(np.sum(panels.panel_integrals))) - target

    def secant(u0, f0, u1, f1, p, tol, max_iter=60):
        for _ in range(max_iter):
            if abs(f1) < 1e-15 or f1 == f0:
                return u1, f1, u0, f0
            step = -f1 * (u1 - u0) / (f1 - f0)
            step = float(np.clip(step, -8.0, 8.0))  # D is monotone: never jump wildly
            u0, f0 = u1, f1
            u1 = u1 + step
            f1 = phi(u1, p)
            if abs(step) < tol:
                return u1, f1, u0, f0
        if abs(f1) < 1e-12:  # rounding noise in D stalls the last digits: good enough
            return u1, f1, u0, f0
        raise ArithmeticError("closure condition for B0 did not converge")

    u0 = 0.0
    f0 = phi(u0, _COARSE)
    # first step from the asymptotic slopes: −3/4 in log D (stiff), −2/D in log D (soft)
    slope = -0.75 if f0 > 0 else -2.0 / np.exp(f0 + target)
    u1 = u0 - f0 / slope
    uc, fc, up, fp = secant(u0, f0, u1, phi(u1, _COARSE), _COARSE, 1e-5)
    # accurate rule: the coarse slope gives the first step
    fa = phi(uc, preset)
    slope = (fc - fp) / (uc - up) if uc != up else -0.75
    ub = uc - fa / slope
    u, _, _, _ = secant(uc, fa, ub, phi(ub, preset), preset, 1e-12)
    return u


@dataclass(frozen=True)
class SelfConsistentEOS:
    """The self-consistent equation of state of one spectrum, solved once, evaluable anywhere.

    Built by :func:`self_consistent_eos`.  ``pressure(d)`` and ``modulus(d)`` give P_self^(2d)
    (N/m) and the compression modulus B (N/m²) at inter-fiber distances 0 < d ≤ d0.

    Attributes
    ----------
    d0 : float
        Distance at which P = 0 (m).
    kappa : float
        Bending modulus (J·m).
    B0 : float
        Modulus at d0, B(d0) (N/m²); near d0, P ≈ B0 (d0 − d).
    k_max_q : float
        Largest wavenumber kept (1/m): the UV cutoff that P_self depends on for α ≤ 3.
    n_modes : int
    quality : str

    Examples
    --------
    A PLD spectrum (α = 3, 20 modes of a 2 cm fiber, 50 µm rms), κ = 1e-9 J·m, d0 = 0.2 mm:

    >>> from fiberlab import pld_spectrum, self_consistent_eos
    >>> q, z = pld_spectrum(0.02, 50e-6, 3.0, kmax=19)
    >>> eos = self_consistent_eos(q, z, kappa=1e-9, d0=2e-4, quality="fast")
    >>> eos.n_modes, f"B0 = {eos.B0:.4g} N/m²"
    (20, 'B0 = 0.1863 N/m²')
    >>> f"P(0.1 mm) = {eos.pressure(1e-4):.4g} N/m, B(0.1 mm) = {eos.modulus(1e-4):.4g} N/m²"
    'P(0.1 mm) = 4.422e-05 N/m, B(0.1 mm) = 1.262 N/m²'
    """

    d0: float
    kappa: float
    B0: float
    k_max_q: float
    n_modes: int
    quality: str
    _red: _Reduced
    _b0: float
    _panels: _Panels
    _coef: np.ndarray  # Legendre coefficients of the cumulative integral, per panel
    _cum_edges: np.ndarray  # d̃0 − d̃ at the panel edges (tail panel last)
    _tail_after: np.ndarray  # d̃ remaining after each panel
    _p_scale: float
    _d_scale: float
    _B_scale: float

    def _solve_w(self, d):
        pan = self._panels
        d_red = d / self._d_scale
        d0_red = self.d0 / self._d_scale
        delta = d0_red - d_red  # compression from contact, exact in the input
        n_pan = self._coef.shape[0]
        j = np.clip(np.searchsorted(self._cum_edges, delta, side="right") - 1, 0, n_pan - 1)
        is_tail = j == n_pan - 1
        panel_int = np.diff(self._cum_edges)[j]
        # cumulative target inside the panel; far from d0 it is taken from the remaining
        # d̃ (tail sums) to keep relative digits, close to d0 from δ
        target = np.where(
            d_red < 0.5 * d0_red,
            panel_int - (d_red - self._tail_after[j]),
            delta - self._cum_edges[j],
        )
        # the tail panel runs from w = ∞ (x = −1): its cumulative is the remaining d̃ itself
        target = np.where(is_tail, d_red, target)
        coef = self._coef[j]
        dcoef = np.polynomial.legendre.legder(coef.T).T
        frac = np.clip(target / panel_int, 0.0, 1.0)
        x = 2.0 * frac - 1.0
        for _ in range(50):
            G = _legval_rows(x, coef)
            dG = _legval_rows(x, dcoef)
            step = (G - target) / np.where(dG > 0, dG, np.inf)
            x = np.clip(x - step, -1.0, 1.0)
            if np.all(np.abs(step) < 1e-15):
                break
        edges = pan.edges
        jw = np.minimum(j, edges.size - 2)
        w_body = edges[jw] + 0.5 * (edges[jw + 1] - edges[jw]) * (x + 1.0)
        with np.errstate(divide="ignore"):
            w_tail = _tail_w(edges[-1], x)
        # contact itself is w = 0 exactly (Newton may stop a few ulp away)
        return np.where(delta <= 0, 0.0, np.where(is_tail, w_tail, w_body))

    def _check_d(self, d):
        d = validate.float_array("d", d)
        if np.any(d <= 0):
            raise ValueError("inter-fiber distance d must be > 0")
        if np.any(d > self.d0 * (1 + 1e-12)):
            raise ValueError(f"d must not exceed d0 = {self.d0:g} m (no contact beyond d0)")
        return np.minimum(d, self.d0)

    def state(self, d):
        """(P, B) at distances ``d`` (m): stress P_self^(2d) in N/m and modulus B in N/m²."""
        d = self._check_d(d)
        flat = d.ravel()
        w = self._solve_w(flat)
        g, dH = self._red.parts(self._b0, w)
        P = self._p_scale * np.sqrt(dH)
        B = self._B_scale * self._b0 * np.cosh(w) ** 2
        return P.reshape(d.shape), B.reshape(d.shape)

    def pressure(self, d):
        """P_self^(2d)(d) in N/m; 0 at d = d0, increasing as d decreases."""
        return self.state(d)[0]

    def modulus(self, d):
        """Compression modulus B(d) = −dP/dd in N/m²."""
        return self.state(d)[1]

    def curve(self, n=200, d_min_over_d0=1e-3):
        """Sampled EOS (d, P, B), d log-spaced from d_min_over_d0·d0 to d0 (for plots)."""
        d = self.d0 * np.geomspace(d_min_over_d0, 1.0, n)
        P, B = self.state(d)
        return d, P, B


def _legval_rows(x, coef):
    """Evaluate Legendre series with a coefficient row per point (Clenshaw recurrence)."""
    n = coef.shape[1]
    b1 = np.zeros_like(x)
    b2 = np.zeros_like(x)
    for k in range(n - 1, 0, -1):
        b1, b2 = coef[:, k] + (2 * k + 1) / (k + 1) * x * b1 - (k + 1) / (k + 2) * b2, b1
    return coef[:, 0] + x * b1 - 0.5 * b2


def self_consistent_eos(q, z, *, kappa, d0, quality="standard", d_min=None) -> SelfConsistentEOS:
    """Solve the self-consistent model for one spectrum and return an evaluable EOS.

    With b = 4B/κ, F(B) = d⟨e⟩ = (κ/2) Σ q⁴ (1 − q²/√(b + q⁴)) z_k, the self-consistency
    B = ∂²F/∂d² and P = −∂F/∂d with P(d0) = 0 have the first integral
    P²/2 = H(B) − H(B0), H(B) = (κ²/8) Σ z q⁶ (√(b + q⁴) − q²)²/√(b + q⁴), and
    d(B) = ∫_B^∞ F'(β)/P(β) dβ, F'(B) = Σ z q⁶ (b + q⁴)^(−3/2).  The closure d → 0 as
    B → ∞ fixes B0.  The curve is integrated in w = asinh(√(B/B0 − 1)), which removes the
    1/√ singularity at B0, with composite Gauss–Legendre panels; H − H0 is evaluated in a
    factored form.

    Parameters
    ----------
    q : array_like
        Wavenumbers (1/m) of the modes kept.
    z : array_like
        ⟨ζ²_{0,q}⟩ (m²) per mode; zero entries are dropped.
    kappa : float
        Bending modulus (J·m).
    d0 : float
        Inter-fiber distance where P = 0 (m).
    quality : {"fast", "standard", "precise"}
        Quadrature preset (:data:`QUALITY_PRESETS`).
    d_min : float, optional
        Smallest d (m) down to which the curve keeps full relative accuracy; default
        1e-4 · d0.  Below it the EOS still evaluates, from its one-panel tail.

    Returns
    -------
    SelfConsistentEOS

    Examples
    --------
    A PLD spectrum (α = 3, 100 modes of a 2 cm fiber, 50 µm rms), κ = 1e-9 J·m, d0 = 0.2 mm:

    >>> from fiberlab import pld_spectrum, self_consistent_eos
    >>> q, z = pld_spectrum(0.02, 50e-6, 3.0, kmax=99)
    >>> eos = self_consistent_eos(q, z, kappa=1e-9, d0=2e-4)
    >>> eos.n_modes, f"B0 = {eos.B0:.4g} N/m²"
    (100, 'B0 = 0.234 N/m²')
    >>> [f"{p:.4g}" for p in eos.pressure([2e-4, 1e-4, 5e-5])]  # N/m
    ['0', '5.947e-05', '0.0004528']

    Near d0 the stress is linear, P ≈ B0 (d0 − d):

    >>> d = 2e-4 * (1 - 1e-5)
    >>> f"{eos.pressure(d) / (eos.B0 * (2e-4 - d)):.3f}"
    '1.000'
    """
    q, z = validate.spectrum(q, z)
    kappa = validate.positive("kappa", kappa)
    d0 = validate.positive("d0", d0)
    if quality not in QUALITY_PRESETS:
        raise ValueError(f"quality must be one of {sorted(QUALITY_PRESETS)}, got {quality!r}")
    preset = dict(QUALITY_PRESETS[quality])
    red = _Reduced(q, z)
    d_scale = 0.5 * np.sqrt(red.Z)  # d = d_scale · d̃
    d0_red = d0 / d_scale
    b0 = float(np.exp(_solve_b0(red, d0_red, preset)))
    d_min = 1e-4 * d0 if d_min is None else validate.positive("d_min", d_min)
    d_floor = min(d_min, d0) / d_scale
    panels = _integrand_on_panels(red, b0, preset, grade=_GRADE, d_floor=d_floor)
    # Legendre series of the integrand per panel (exact discrete transform at the GL nodes),
    # integrated from x = −1
    nodes = preset["nodes"]
    V = np.polynomial.legendre.legvander(panels.x, nodes - 1)
    norm = (2 * np.arange(nodes) + 1) / 2.0
    gcoef = (panels.gx * panels.wts) @ V * norm
    icoef = np.polynomial.legendre.legint(gcoef.T, lbnd=-1).T
    panel_int = panels.panel_integrals
    # w-panels are cumulated from w = 0; the tail panel (last) holds the rest up to d̃0
    cum_edges = np.concatenate([[0.0], np.cumsum(panel_int[:-1])])
    cum_edges = np.append(cum_edges, cum_edges[-1] + panel_int[-1])
    tail_after = np.concatenate([np.cumsum(panel_int[::-1])[::-1][1:], [0.0]])
    p_scale = 0.5 * kappa * red.q1**4 * np.sqrt(red.Z)
    B_scale = 0.25 * kappa * red.q1**4
    return SelfConsistentEOS(
        d0=d0,
        kappa=kappa,
        B0=B_scale * b0,
        k_max_q=float(q.max()),
        n_modes=int(q.size),
        quality=quality,
        _red=red,
        _b0=b0,
        _panels=panels,
        _coef=icoef,
        _cum_edges=cum_edges,
        _tail_after=tail_after,
        _p_scale=p_scale,
        _d_scale=d_scale,
        _B_scale=B_scale,
    )


def p_self_2d(d, *, q, z, kappa, d0, quality="standard", return_modulus=False):
    """Self-consistent stress P_self^(2d)(d) (N/m) of a stack with spectrum (q, z).

    See :func:`self_consistent_eos` for the equations.  P(d0) = 0, P > 0 for d < d0,
    dP/dd = −B(d).  For α ≤ 3 the result depends on the UV cutoff (the largest q kept).

    Parameters
    ----------
    d : array_like
        Inter-fiber distances, 0 < d ≤ d0 (m).
    q, z : array_like
        Spectrum: wavenumbers (1/m) and ⟨ζ²_{0,q}⟩ (m²).
    kappa : float
        Bending modulus (J·m).
    d0 : float
        Distance of first contact (m).
    quality : {"fast", "standard", "precise"}
        Speed–accuracy preset, see docs/benchmarks.md.
    return_modulus : bool
        Also return B(d) (N/m²).

    Returns
    -------
    P : ndarray, or (P, B) when ``return_modulus``.

    Examples
    --------
    The same numbers as :func:`self_consistent_eos`'s example, in one call:

    >>> from fiberlab import p_self_2d, pld_spectrum
    >>> q, z = pld_spectrum(0.02, 50e-6, 3.0, kmax=99)
    >>> P, B = p_self_2d([1e-4, 5e-5], q=q, z=z, kappa=1e-9, d0=2e-4, return_modulus=True)
    >>> [f"{p:.4g}" for p in P], bool(B[1] > B[0] > 0)
    (['5.947e-05', '0.0004528'], True)
    """
    d_arr = validate.float_array("d", d)
    d_min = float(np.min(d_arr)) if d_arr.size and np.min(d_arr) > 0 else None
    eos = self_consistent_eos(q, z, kappa=kappa, d0=d0, quality=quality, d_min=d_min)
    P, B = eos.state(d_arr)
    return (P, B) if return_modulus else P


def p_tot(P_ref, P_self, *, rho, phi):
    """Total 3D stress P_tot = ρ (P_ref^(2d) + Φ_exp P_self^(2d)) in Pa.

    Parameters
    ----------
    P_ref, P_self : array_like
        2D stresses (N/m).
    rho : float
        Density of stress planes ρ = √N / L_y (1/m).
    phi : float
        The fitted factor Φ_exp (dimensionless, ≥ 0).

    Examples
    --------
    >>> from fiberlab import p_tot
    >>> [f"{p:.3g}" for p in p_tot([0.0, 1e-3], [2e-3, 4e-3], rho=1e4, phi=0.5)]  # Pa
    ['10', '30']
    """
    rho = validate.positive("rho", rho)
    phi = float(phi)
    if not np.isfinite(phi) or phi < 0:
        raise ValueError(f"phi must be finite and >= 0, got {phi!r}")
    return rho * (
        validate.float_array("P_ref", P_ref) + phi * validate.float_array("P_self", P_self)
    )


# ----------------------------------------------------------------------------- cantilever

#: First root of 1 + cos β cosh β = 0 (clamped–free beam).
CANTILEVER_BETA1 = 1.8751040687119611
#: (2π/β₁²)²: κ = CANTILEVER_FACTOR · μ L⁴ f0².
CANTILEVER_FACTOR = (2.0 * np.pi / CANTILEVER_BETA1**2) ** 2


def kappa_from_frequency(f0, *, linear_density, length):
    """Bending modulus of a clamped–free fiber from its first resonance, κ = (2π/β₁²)² μ L⁴ f0².

    Parameters
    ----------
    f0 : array_like
        Undamped first-mode frequency (Hz).
    linear_density : float
        Mass per unit length μ (kg/m) — not the total mass.
    length : float
        Free length L (m).

    Returns
    -------
    kappa : ndarray or float, J·m.

    Examples
    --------
    A 5 mm free length of 5 mg/m fiber ringing at 400 Hz:

    >>> from fiberlab import frequency_from_kappa, kappa_from_frequency
    >>> kappa = kappa_from_frequency(400.0, linear_density=5e-6, length=0.005)
    >>> f"{kappa:.4g} J·m"
    '1.597e-09 J·m'
    >>> f"{frequency_from_kappa(kappa, linear_density=5e-6, length=0.005):.6g} Hz"
    '400 Hz'
    """
    f0 = validate.float_array("f0", f0)
    if np.any(f0 <= 0) or np.any(~np.isfinite(f0)):
        raise ValueError("frequency f0 must be positive and finite")
    mu = validate.positive("linear_density", linear_density)
    L = validate.positive("length", length)
    return CANTILEVER_FACTOR * mu * L**4 * f0**2


def frequency_from_kappa(kappa, *, linear_density, length):
    """Inverse of :func:`kappa_from_frequency`: f0 = (β₁²/2π) √(κ/(μ L⁴)) in Hz.

    Examples
    --------
    A 5 mm free length of 5 mg/m fiber; four times stiffer rings twice as fast:

    >>> import numpy as np
    >>> from fiberlab import frequency_from_kappa
    >>> np.round(frequency_from_kappa([1e-9, 4e-9], linear_density=5e-6, length=0.005), 1)
    array([316.6, 633.1])
    """
    kappa = validate.float_array("kappa", kappa)
    if np.any(kappa <= 0) or np.any(~np.isfinite(kappa)):
        raise ValueError("kappa must be positive and finite")
    mu = validate.positive("linear_density", linear_density)
    L = validate.positive("length", length)
    return np.sqrt(kappa / (CANTILEVER_FACTOR * mu * L**4))


def gravity_parameter(*, kappa, linear_density, length, g=9.80665):
    """Gravity parameter γ = μ g L³/κ of a horizontal cantilever (dimensionless).

    For a horizontal clamp the first frequency rises by 0.009299 γ² relative at small γ
    (measured, :mod:`fiberlab.heavy_cantilever`, which solves the sagged rod at any γ and
    corrects κ above its threshold).
    """
    kappa = validate.positive("kappa", kappa)
    mu = validate.positive("linear_density", linear_density)
    L = validate.positive("length", length)
    return mu * g * L**3 / kappa


# ----------------------------------------------------------------------------- stretching

#: The forms of the stretching law: the prefactor c′ of its last term (κ/μ0) Σ w/(f̂/κ + q²)
#: and whether the modes relax under the effective tension f̂ = f (1 + f/μ0) or under f.
#: "rod" is the extensible Kirchhoff rod with a stress-free reference shape (docs/mechanics.md:
#: nothing is stressed at f = 0, so there is no κ/μ0 term); "paper" is the formula the paper
#: prints (its ¼ and κ/2μ0 in cosine amplitudes are ½ and c′ = 1 in orthonormal ones), kept
#: to reproduce the paper's Table 1.
STRETCHING_LAWS = {
    "rod": {"c_prime": 0.0, "effective_tension": True},
    "paper": {"c_prime": 1.0, "effective_tension": False},
}


def stretching_law(force, *, kappa, mu0, q, a, c=0.5, law="rod"):
    """Extension L/L0 of a wavy fiber under tension f (diagonal form: each clamped mode alone).

    L/L0 = 1 + f/μ0 − c (1 + 2f/μ0) Σ q⁶ a²/(f̂/κ + q²)² + c′ (κ/μ0) Σ q⁶ a²/(f̂/κ + q²)

    with L the end-to-end distance, L0 the rest contour length and, for ``law="rod"`` (the
    default, the extensible rod with a stress-free reference), c′ = 0 and f̂ = f (1 + f/μ0);
    for ``law="paper"`` (the formula printed by Kabla & Mahadevan), c′ = 1 and f̂ = f
    (:data:`STRETCHING_LAWS`).  With the orthonormal clamped amplitudes a_k of
    :func:`fiberlab.modes.project`, c = 1/2 (the paper's 1/4 is for cosine amplitudes).
    The diagonal form neglects the coupling of clamped modes by the tension term (≈ 15 % on
    κ in the floppy regime); see fiberlab.stretching for the matrix form.

    Parameters
    ----------
    force : array_like
        Tension f (N), ≥ 0.
    kappa : float
        Bending modulus (J·m).
    mu0 : float
        Stretching modulus (N).
    q : array_like
        Mode wavenumbers (1/m) of the reference shape.
    a : array_like
        Mode amplitudes (m) of the reference shape.
    c : float
        Prefactor of the geometric term (1/2 for orthonormal amplitudes).
    law : {"rod", "paper"}
        The form of the law (:data:`STRETCHING_LAWS`).

    Returns
    -------
    ndarray, L/L0 at each force.

    Examples
    --------
    Three clamped modes of a 1 cm fiber (50, 20, 10 µm), κ = 1e-9 J·m, μ0 = 1 N: the
    waviness shortens it at rest, tension pulls it straight, then stretches it:

    >>> import numpy as np
    >>> from fiberlab import stretching_law
    >>> q = np.pi * np.array([1, 2, 3]) / 0.01
    >>> a = np.array([50e-6, 20e-6, 10e-6])
    >>> ext = stretching_law([0.0, 1e-4, 1e-2], kappa=1e-9, mu0=1.0, q=q, a=a)
    >>> [f"{e - 1:.3g}" for e in ext]  # L/L0 − 1
    ['-0.000247', '-1.66e-05', '0.01']
    """
    q = validate.float_array("q", q).ravel()
    a = validate.float_array("a", a).ravel()
    if q.size == 0 or q.shape != a.shape:
        raise ValueError("q and a must be non-empty and of equal length")
    if np.any(q <= 0):
        raise ValueError("q must be positive")
    # force, κ, μ0 and the law are checked there, once
    return stretching_law_modes(force, kappa=kappa, mu0=mu0, q2=q**2, w=q**6 * a**2, c=c,
                                law=law)  # fmt: skip


def stretching_law_modes(force, *, kappa, mu0, q2, w, c=0.5, law="rod", derivative=False):
    """The law of :func:`stretching_law` over any set of independent modes.

    L/L0 = 1 + f/μ0 − c (1 + 2f/μ0) Σ w/(f̂/κ + q²)² + c′ (κ/μ0) Σ w/(f̂/κ + q²)

    (c′ and f̂ of ``law``: :data:`STRETCHING_LAWS`).  Each mode enters only through its
    squared wavenumber q² and its weight w: w = q⁶ a² for the clamped modes (the diagonal
    form, :func:`stretching_law`), or the effective wavenumbers and weights of the tension
    eigenmodes (the exact small-slope form, :func:`fiberlab.stretching.stretching_curve`
    with ``method="matrix"``).  This is the one implementation of the law; both forms call
    it.

    Parameters
    ----------
    force : array_like
        Tension f (N), ≥ 0.
    kappa : float
        Bending modulus (J·m).
    mu0 : float
        Stretching modulus (N).
    q2 : array_like
        Squared mode wavenumbers (1/m²), > 0.
    w : array_like
        Mode weights (m⁻⁴): q⁶ a² for clamped amplitudes a (m); same length as q2.
    c : float
        Prefactor of the geometric term (1/2 for orthonormal amplitudes).
    law : {"rod", "paper"}
        The form of the law (:data:`STRETCHING_LAWS`).
    derivative : {0, 1, 2}
        Also return d(L/L0)/df (1/N) (1 or True) and d²(L/L0)/df² (1/N², 2), for fits whose
        forces carry errors.

    Returns
    -------
    ndarray, L/L0 at each force (the shape of ``force``); with ``derivative``, the tuple
    (L/L0, d(L/L0)/df[, d²(L/L0)/df²]).
    """
    f = validate.float_array("force", force)
    if np.any(f < 0):
        raise ValueError("force must be >= 0 (tension)")
    kappa = validate.positive("kappa", kappa)
    mu0 = validate.positive("mu0", mu0)
    c = validate.finite("c", c)
    form = STRETCHING_LAWS[validate.choice("law", law, tuple(STRETCHING_LAWS))]
    q2 = validate.float_array("q2", q2).ravel()
    w = validate.float_array("w", w).ravel()
    if q2.size == 0 or q2.shape != w.shape:
        raise ValueError("q2 and w must be non-empty and of equal length")
    if np.any(q2 <= 0):
        raise ValueError("q2 must be positive")
    if derivative not in (0, 1, 2):  # True and False are 1 and 0
        raise ValueError(f"derivative must be 0, 1 or 2, got {derivative!r}")
    return _law_core(f, kappa, mu0, q2, w, c, form["c_prime"], form["effective_tension"],
                     int(derivative))  # fmt: skip


def _law_core(f, kappa, mu0, q2, w, c, c1, effective_tension, derivatives):
    """The law and its first ``derivatives`` (0, 1 or 2) in f, arguments already checked
    (fits call it directly, many thousand times)."""
    f = np.asarray(f, dtype=float)
    out = np.empty((3, f.size))
    _law_many(f.ravel(), float(kappa), float(mu0), np.ascontiguousarray(q2, dtype=float),
              np.ascontiguousarray(w, dtype=float), float(c), float(c1),
              bool(effective_tension), out)  # fmt: skip
    parts = tuple(o.reshape(f.shape) for o in out[: derivatives + 1])
    return parts[0] if derivatives == 0 else parts


@numba.njit(cache=True)
def _law_point(f, kappa, mu0, q2, w, c, c1, effective_tension):
    """L/L0 and its first two derivatives in f at one force (the one implementation)."""
    if effective_tension:
        # the modes relax under the tension that enters the bending balance: f (1 + f/μ0),
        # the strain's own f²/μ0 share of the tangent tension included
        f_hat, d1, d2 = f * (1.0 + f / mu0), 1.0 + 2.0 * f / mu0, 2.0 / mu0
    else:
        f_hat, d1, d2 = f, 1.0, 0.0
    s1 = s2 = s3 = s4 = 0.0
    for j in range(q2.size):
        t = f_hat / kappa + q2[j]
        x = w[j] / t
        s1 += x
        x /= t
        s2 += x
        x /= t
        s3 += x
        x /= t
        s4 += x
    stretch = 1.0 + 2.0 * f / mu0
    ratio = 1.0 + f / mu0 - c * stretch * s2 + c1 * kappa / mu0 * s1
    a = d1 / kappa
    b = d2 / kappa
    s2_1 = -2.0 * s3 * a
    s1_1 = -s2 * a
    slope = 1.0 / mu0 - 2.0 * c / mu0 * s2 - c * stretch * s2_1 + c1 * kappa / mu0 * s1_1
    s2_2 = 6.0 * s4 * a * a - 2.0 * s3 * b
    s1_2 = 2.0 * s3 * a * a - s2 * b
    curvature = -4.0 * c / mu0 * s2_1 - c * stretch * s2_2 + c1 * kappa / mu0 * s1_2
    return ratio, slope, curvature


@numba.njit(cache=True)
def _law_many(f, kappa, mu0, q2, w, c, c1, effective_tension, out):
    for i in range(f.size):
        out[0, i], out[1, i], out[2, i] = _law_point(f[i], kappa, mu0, q2, w, c, c1,
                                                     effective_tension)  # fmt: skip
