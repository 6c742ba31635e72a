"""Bending modulus κ and stretching modulus μ0 of one fiber from a stretching experiment.

A wavy fiber with clamped ends is pulled by a force f; its end-to-end distance L grows first
by unfolding (floppy regime, f ≲ κ q², where κ is determined) and then by elongation (stiff
regime, L/L0 − 1 ≈ f/μ0).  The law (docs/mechanics.md, orthonormal clamped amplitudes,
c = 1/2) is

    L/L0 = 1 + f/μ0 − c (1 + 2f/μ0) S2(f̂) + c′ (κ/μ0) S1(f̂),
    S2 = Σ w/(f̂/κ + q²)²,  S1 = Σ w/(f̂/κ + q²),  w = q⁶ a²,

with L0 the rest contour length and (q, a) the reference shape.  ``law="rod"`` (default) is
the extensible Kirchhoff rod with a stress-free reference shape: nothing is stressed at
f = 0, so c′ = 0, and the modes relax under f̂ = f (1 + f/μ0); ``law="paper"`` is the
formula the paper prints (c′ = 1, f̂ = f), kept to reproduce its Table 1.  The law itself is
:func:`fiberlab.theory.stretching_law_modes`; this module supplies its modes.

Two ways to sum the modes (``method``):

``"diagonal"``
    The published form: each clamped mode relaxes on its own.  Clamped modes are not
    eigenfunctions of the tension operator, so this is an approximation — already at f = 0
    it puts the length deficit at ½Σq²a² instead of the true (1/2ℓ)∫ζ0'².
``"matrix"`` (default)
    The exact small-slope answer.  Minimising (κ/2)∫(ζ'' − ζ0'')² + (f/2)∫ζ'² over
    ζ = Σ b_k Φ_k gives (Q⁴ + (f/κ) K) b = Q⁴ a with Q⁴ = diag(q⁴) and the tension matrix
    K_jk = (1/ℓ)∫Φ_j'Φ_k' dx (ℓ the chord of the reference shape).  Then
    S2 = bᵀ K b (= (1/ℓ)∫ζ'², the projected-length deficit) and S1 = aᵀ Q⁴ b.  Writing
    K' = Q⁻² K Q⁻² = U Λ Uᵀ turns both into the diagonal sums with effective wavenumbers
    q̃² = 1/λ and weights w̃ = (Uᵀ q² a)² q̃², so the matrix law costs one eigen-
    decomposition per fiber and is exactly as cheap to fit as the diagonal one.  Extra
    zero-amplitude modes (``extra_modes``) let the stretched shape develop its clamp
    boundary layers.  The two agree when K is diagonal with K_kk = q_k².

The matrix law is evaluated on the amplitudes of a ``frame``: the rod's own, "arc" (the
tangent-angle integral Z0(s) = ∫θ0 ds along the arc length, in which the rod's energy is
quadratic, so the geometry of the expansion is exact to O(θ⁴)), or the paper's "chord"
(ζ0(x) along the chord).  On the exact elastica the arc frame brings κ with the offset fixed
from 0.97–0.98 to 0.996 of the truth (docs/mechanics.md).

The fit (:func:`fit_stretching`) uses lmfit on log κ, log μ0 and an optional offset of the
length zero, with errors in both variables: the length and force noise are estimated from
the log, and each point is compared with the curve at its foot (orthogonal distance), so a
row whose force is noise (the zero-load row) cannot decide κ by its leverage.  Length
weights follow the share of log-force each point covers, so that the decades of the floppy
regime weigh as much as those of the stiff one.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import lru_cache

import lmfit
import numpy as np
import pandas as pd
from numba import njit
from scipy.integrate import cumulative_trapezoid

from . import validate
from .errors import StageError
from .fitcheck import fit_problems
from .kappa import KappaEstimate
from .modes import clamped_modes, clamped_roots
from .replicates import ReplicateSummary, combine_replicates
from .theory import STRETCHING_LAWS, _law_core, _law_point, stretching_law_modes

__all__ = [
    "tension_matrix",
    "ReferenceShape",
    "stretching_curve",
    "fit_stretching",
    "StretchingFit",
    "StretchingSummary",
    "summarize_stretching",
    "stretching_table",
    "plot_stretching",
    "METHODS",
]

METHODS = ("diagonal", "matrix")
#: the amplitudes the matrix law is evaluated on: the chord frame ζ0(x) (the paper's) or the
#: tangent-angle integral along the arc length (the rod's own coordinates; the default)
FRAMES = ("arc", "chord")
#: each law's own frame: the rod is expanded in its tangent angle, the paper in ζ0(x)
LAW_FRAMES = {"rod": "arc", "paper": "chord"}


@lru_cache(maxsize=16)
def _tension_matrix_cached(n):
    beta_max = clamped_roots(n)[-1]
    # Φ' oscillates with wavenumber β: ≥ 2 panels of 16 Gauss nodes per half wavelength
    n_pan = int(np.ceil(2.0 * beta_max / np.pi)) + 4
    x, w = np.polynomial.legendre.leggauss(16)
    edges = np.linspace(0.0, 1.0, n_pan + 1)
    h = np.diff(edges)[:, None]
    s = (edges[:-1, None] + 0.5 * h * (x + 1.0)).ravel()
    ws = (0.5 * h * w).ravel()
    d1 = clamped_modes(np.clip(s, 0.0, 1.0), n, derivative=1)
    K = (d1 * ws) @ d1.T
    K = 0.5 * (K + K.T)
    K.setflags(write=False)
    return K


def tension_matrix(n_modes):
    """Dimensionless tension matrix K̃_jk = ∫₀¹ Φ_j'(s) Φ_k'(s) ds of the clamped modes.

    In physical units (1/ℓ)∫Φ_j'Φ_k' dx = K̃_jk/ℓ².  K̃ is symmetric positive definite; its
    diagonal is close to, but not equal to, β_k², and its off-diagonal elements between
    modes of equal parity do not vanish (the reason the diagonal law is approximate).

    Parameters
    ----------
    n_modes : int

    Returns
    -------
    ndarray, shape (n_modes, n_modes), read-only.
    """
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise ValueError(f"n_modes must be a positive integer, got {n_modes!r}")
    return _tension_matrix_cached(int(n_modes))


@dataclass(frozen=True, eq=False)
class ReferenceShape:
    """Reference (zero-force) shape of a fiber in the form the stretching law needs.

    Attributes
    ----------
    contour_length_m : float
        Rest contour length L0.
    q_per_m : ndarray
        Wavenumbers of the modes k = 0 … n−1 on the chord ℓ (β_k/ℓ).
    a_m : ndarray
        Orthonormal clamped amplitudes of the reference shape on its chord.

    Examples
    --------
    From the clamped modes of a synthetic 4 mm fiber (800 px of 5 µm) shaped as 20 px of
    mode 1:

    >>> import numpy as np
    >>> from fiberlab import ReferenceShape, fiber_modes
    >>> from fiberlab.synth.images import chord_shape_px
    >>> x, zeta = chord_shape_px([0.0, 20.0], 800.0, step_px=1.0)
    >>> fm = fiber_modes(np.column_stack([x, zeta]), np.full(x.size, 0.1), 5e-6, ends="clamped")
    >>> shape = ReferenceShape.from_modes(fm)
    >>> f"chord {shape.chord_m * 1e3:.3f} mm, L0 {shape.contour_length_m * 1e3:.4f} mm"
    'chord 4.000 mm, L0 4.0569 mm'
    >>> np.round(np.abs(shape.a_m) * 1e6, 2) + 0.0  # µm; unresolved modes zeroed
    array([  0., 100.,   0.,   0.,   0.,   0.])
    """

    contour_length_m: float
    q_per_m: np.ndarray
    a_m: np.ndarray

    def __post_init__(self):
        q = np.asarray(self.q_per_m, dtype=float).ravel()
        a = np.asarray(self.a_m, dtype=float).ravel()
        L0 = float(self.contour_length_m)
        if not np.isfinite(L0) or L0 <= 0:
            raise ValueError(f"contour length must be positive, got {self.contour_length_m!r}")
        if q.size == 0 or q.shape != a.shape:
            raise ValueError("q and a must be non-empty and of equal length")
        if not (np.all(np.isfinite(q)) and np.all(q > 0) and np.all(np.isfinite(a))):
            raise ValueError("q must be positive and finite, a finite")
        object.__setattr__(self, "contour_length_m", L0)
        object.__setattr__(self, "q_per_m", q)
        object.__setattr__(self, "a_m", a)
        object.__setattr__(self, "_arc_cache", {})

    def arc_amplitudes(self, n_modes):
        """Clamped amplitudes of Z0(s) = ∫₀^s θ0 ds′ on the arc length [0, L0].

        θ0 = arctan ζ0′ is the tangent angle of the mode sum ζ0(x) on its chord.  The
        extensible rod's energy is quadratic in θ along its arc length, so expanded in θ
        (rather than in the slope ζ0′ along the chord) the small-slope law keeps the
        geometry exact: the law of ``law="rod"`` is evaluated on these amplitudes
        (docs/mechanics.md, where the difference is measured).

        Parameters
        ----------
        n_modes : int
            Modes to project on (the transformation makes harmonics beyond the shape's own).

        Returns
        -------
        (ndarray, float)
            The amplitudes (m) and the arc length L0 of the mode sum they live on (m).
        """
        n = validate.integer("n_modes", n_modes, 1)
        if n not in self._arc_cache:
            self._arc_cache[n] = _arc_frame(self.chord_m, self.a_m, n)
        return self._arc_cache[n]

    @property
    def chord_m(self):
        """Chord ℓ inferred from q (median of β_k/q_k; checked to 1 % in the matrix law)."""
        return float(np.median(clamped_roots(self.q_per_m.size) / self.q_per_m))

    @classmethod
    def from_modes(cls, fm):
        """Reference shape from the clamped-mode decomposition of a fiber's reference photo.

        The one adapter from the image stage (:func:`fiberlab.shapes.fiber_modes`) to the
        stretching law, with its chord frame and sign of ζ0.  The modes up to the highest
        resolved one are kept; unresolved modes below it are zeroed, not dropped (noise-floor
        modes would add a false length deficit and bias κ; the matrix law needs consecutive
        modes from k = 0).  L0 is the contour length ∫₀^ℓ √(1 + ζ0'²) dx of that mode sum on
        the chord ℓ = ``fm.length_m``, not the length of the noisy polyline.

        Parameters
        ----------
        fm : fiberlab.shapes.FiberModes
            Of a fiber held by its clamps, so projected on the clamped modes
            (``fiber_modes(..., ends="clamped")``).

        Returns
        -------
        ReferenceShape

        Raises
        ------
        ValueError
            Modes of the free basis, or no mode above the noise floor.
        """
        if fm.ends != "clamped":
            raise ValueError(
                f"the reference shape needs clamped-mode amplitudes, got ends={fm.ends!r} "
                '(use fiber_modes(..., ends="clamped") for a fiber held by clamps)'
            )
        if fm.k_max_resolved < 0:
            raise ValueError("no mode of the reference shape is above its noise floor")
        n = fm.k_max_resolved + 1
        a = np.where(fm.resolved, fm.amplitude_m, 0.0)[:n]
        return cls(_contour_length(fm.length_m, a), fm.q_per_m[:n], a)

    @classmethod
    def from_centerline(cls, points_px, sigma_px, pixel_size_m, **fiber_modes_kwargs):
        """Reference shape from an ordered centerline in pixels: :func:`fiberlab.shapes.fiber_modes`
        with ``ends="clamped"``, then :meth:`from_modes`.

        Parameters
        ----------
        points_px : array_like, shape (N, 2)
            Ordered (x, y) image pixels, ends first and last (``Centerline.points_px``).
        sigma_px : array_like, shape (N,)
            Perpendicular 1-σ errors of the points (px): they set the noise floor that decides
            which modes are resolved.
        pixel_size_m : float
        **fiber_modes_kwargs
            ``n_modes``, ``min_wavelength_px``, ``floor_factor`` of :func:`fiber_modes`.

        Returns
        -------
        ReferenceShape

        Raises
        ------
        ValueError
            Fewer than 3 points, coincident ends, a shape that is not single-valued along its
            chord (a loop or hook: the small-slope law does not apply), or no resolved mode.
        """
        from .shapes import fiber_modes

        if "ends" in fiber_modes_kwargs:
            raise TypeError("from_centerline projects on the clamped modes; ends is not an option")
        fm = fiber_modes(points_px, sigma_px, pixel_size_m, ends="clamped", **fiber_modes_kwargs)
        return cls.from_modes(fm)

    def profile(self, x_m):
        """Reference shape ζ0(x) = Σ a_k Φ_k(x/ℓ) at chord positions ``x_m`` (0 … ℓ)."""
        ell = self.chord_m
        return self.a_m @ clamped_modes(np.asarray(x_m, float) / ell, self.a_m.size)


def _contour_length(chord_m, a):
    """∫₀^ℓ √(1 + ζ0'²) dx of the mode sum: a polyline through noisy centerline points would
    be longer by ~σ²/h² per unit length, as large as the waviness the law measures."""
    x, w = np.polynomial.legendre.leggauss(64)
    edges = np.linspace(0.0, 1.0, 4 * a.size + 2)
    h = np.diff(edges)[:, None]
    s_q = (edges[:-1, None] + 0.5 * h * (x + 1)).ravel()
    w_q = (0.5 * h * w).ravel()
    slope = a @ clamped_modes(s_q, a.size, derivative=1) / chord_m
    return float(chord_m * np.sum(w_q * np.sqrt(1.0 + slope**2)))


def _arc_frame(chord_m, a, n_out):
    """(amplitudes of Z0(s) = ∫θ0 ds on [0, L0], L0) for the chord-frame mode sum Σ a Φ."""
    # Φ_k oscillates with wavenumber β_k: ≥ 16 points per half wavelength of the highest
    m = int(max(8001, 16 * clamped_roots(max(n_out, a.size))[-1] / np.pi * 2 + 1))
    s = np.linspace(0.0, 1.0, m)
    slope = a @ clamped_modes(s, a.size, derivative=1) / chord_m
    ds_dx = np.sqrt(1.0 + slope**2)
    x = s * chord_m
    arc = cumulative_trapezoid(ds_dx, x, initial=0.0)
    L0 = float(arc[-1])
    z = cumulative_trapezoid(np.arctan(slope) * ds_dx, x, initial=0.0)
    # a_k = ∫₀¹ Z0 Φ_k dσ with σ = s/L0, integrated in x (dσ = s′(x) dx / L0), trapezoid
    wq = np.full(m, x[1] - x[0])
    wq[[0, -1]] *= 0.5
    out = clamped_modes(np.clip(arc / L0, 0.0, 1.0), n_out) @ (z * ds_dx * wq) / L0
    return out, L0


def _frame_of(law, frame, method):
    """The amplitudes the law is evaluated on: the law's own unless ``frame`` says; the
    diagonal law's are always the chord frame's."""
    validate.choice("law", law, tuple(STRETCHING_LAWS))
    frame = LAW_FRAMES[law] if frame is None else validate.choice("frame", frame, FRAMES)
    return "chord" if method == "diagonal" else frame


def _effective_modes(shape, method, extra_modes, frame="chord"):
    """(q², w) such that the law is Σ w/(f̂/κ + q²)^p: the modes, or the tension eigenmodes."""
    q, a = shape.q_per_m, shape.a_m
    if method == "diagonal":
        return q**2, q**6 * a**2
    if method != "matrix":
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    n = q.size
    beta = clamped_roots(n)
    ell = float(np.median(beta / q))
    if np.max(np.abs(beta / q / ell - 1.0)) > 0.01:
        raise ValueError(
            "the matrix law needs q_k = β_k/ℓ for consecutive modes k = 0 … n−1 (the "
            "given q are not the clamped wavenumbers of one chord)"
        )
    n_tot = n + int(extra_modes)
    if frame == "arc":
        # the same law on the tangent-angle integral along the arc length: its modes live
        # on [0, L0] and carry the (small) harmonics the transformation makes
        a_t, ell = shape.arc_amplitudes(n_tot)
    else:
        a_t = np.zeros(n_tot)
        a_t[:n] = a
    beta_t = clamped_roots(n_tot)
    qt2 = (beta_t / ell) ** 2
    # K' = Q⁻² K Q⁻² is dimensionless (K̃/β²β²) and well scaled for eigh
    lam, U = _tension_eigen(n_tot)
    lam = lam * ell**2  # eigenvalues of Q⁻² K Q⁻² in m²: 1/q̃²
    c = U.T @ (qt2 * a_t)
    q_eff2 = 1.0 / lam
    return q_eff2, c**2 * q_eff2


@lru_cache(maxsize=16)
def _tension_eigen(n):
    beta = clamped_roots(n)
    lam, U = np.linalg.eigh(tension_matrix(n) / np.outer(beta**2, beta**2))
    lam.setflags(write=False)
    U.setflags(write=False)
    return lam, U


def stretching_curve(force_N, *, kappa_J_m, mu0_N, shape, method="matrix", extra_modes=None,
                     law="rod", frame=None):
    """L/L0 at tension ``force_N`` for a fiber of reference ``shape``.

    Parameters
    ----------
    force_N : array_like
        Tension f ≥ 0 (N).
    kappa_J_m : float
        Bending modulus κ (J·m).
    mu0_N : float
        Stretching modulus μ0 (N).
    shape : ReferenceShape
    method : {"matrix", "diagonal"}
        See the module docstring; "matrix" (default) is the exact small-slope law.
    extra_modes : int, optional
        Zero-amplitude modes added in the matrix law (default: as many as the shape has,
        at least 20).
    law : {"rod", "paper"}
        "rod" (default): the extensible rod with a stress-free reference shape (c′ = 0, the
        modes relax under f̂ = f(1 + f/μ0)); "paper": the paper's printed form (c′ = 1 in
        orthonormal amplitudes, f̂ = f), to reproduce its Table 1
        (:data:`fiberlab.theory.STRETCHING_LAWS`, docs/mechanics.md).
    frame : {"arc", "chord"}, optional
        The amplitudes the matrix law is evaluated on: those of the tangent-angle integral
        along the arc length (:meth:`ReferenceShape.arc_amplitudes`) or the chord-frame
        ζ0(x) ones.  Default: the law's own (``LAW_FRAMES``: the rod's is "arc", the
        paper's "chord").  The diagonal law always uses the chord frame.

    Returns
    -------
    ndarray
        End-to-end distance over rest contour length.
    """
    f = np.atleast_1d(np.asarray(force_N, dtype=float))
    if np.any(~np.isfinite(f)) or np.any(f < 0):
        raise ValueError("force must be finite and >= 0")
    for nm, v in (("kappa_J_m", kappa_J_m), ("mu0_N", mu0_N)):
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f"{nm} must be positive and finite, got {v!r}")
    q2, w = _effective_modes(shape, method, _extra(shape, extra_modes),
                            _frame_of(law, frame, method))
    out = stretching_law_modes(f.ravel(), kappa=float(kappa_J_m), mu0=float(mu0_N), q2=q2, w=w,
                               law=law)  # fmt: skip
    return out.reshape(np.shape(force_N)) if np.ndim(force_N) else out


def _numbers(name, value) -> np.ndarray:
    """``value`` as a flat float array (a ValueError naming it if it is not numbers)."""
    try:
        return np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {type(value).__name__}") \
            from None


def _extra(shape, extra_modes):
    return max(shape.q_per_m.size, 20) if extra_modes is None else int(extra_modes)


# ----------------------------------------------------------------------------- fit


@dataclass(frozen=True, eq=False)
class StretchingFit:
    """κ and μ0 of one fiber, with the data and shape needed to redraw the fit.

    Attributes
    ----------
    name : str
    method : str
        "diagonal" or "matrix".
    kappa_J_m, kappa_stderr_J_m : float
        κ and its error from the fit's covariance, with the length and force noise
        estimated from the log (errors in both variables).
    mu0_N, mu0_stderr_N : float
        μ0 and its error, the same way.
    length_offset_m, length_offset_stderr_m : float
        Fitted offset δ of the length zero (the data are compared as (L + δ)/L0);
        0 ± 0 when not fitted.
    shape : ReferenceShape
    force_N, length_m : ndarray
        The points used in the fit.
    weight : ndarray
        Their relative length weights (mean 1; the length noise of a point is
        ``length_noise_m`` / √weight).
    n_excluded : int
        Points dropped (force ≤ min_force_N).
    redchi : float
        Reduced χ² of the weighted L/L0 residuals at the measured forces, in (L/L0)²: a
        scale of the misfit (a fiber the law describes poorly has a large one), not of the
        errors, which come from the noise estimated from the log.
    success : bool
    extra_modes : int
    withheld : str or None
        Why the fit is no result (:func:`fiberlab.fitcheck.fit_problems`: κ or μ0 did not
        move from its start, no covariance, no convergence), the reasons joined by "; ";
        None for a fit that is one.  :func:`summarize_stretching` leaves such a fiber out.
    law : str
        "rod" or "paper" (:data:`fiberlab.theory.STRETCHING_LAWS`).
    frame : str
        The amplitudes the law was evaluated on ("arc" or "chord").
    length_noise_m : float
        The length noise σ_L of a point of weight 1, estimated from the log (maximum
        likelihood with the force noise, errors in both variables).
    force_noise_N, force_noise_fraction : float
        The force noise σ_F² = σ_a² + (r f)² estimated from the log: its absolute part σ_a
        and its relative part r (0 when the forces were taken as exact).
    """

    name: str
    method: str
    kappa_J_m: float
    kappa_stderr_J_m: float
    mu0_N: float
    mu0_stderr_N: float
    length_offset_m: float
    length_offset_stderr_m: float
    shape: ReferenceShape
    force_N: np.ndarray
    length_m: np.ndarray
    weight: np.ndarray
    n_excluded: int
    redchi: float
    success: bool
    extra_modes: int = field(default=0)
    withheld: str | None = None
    law: str = "rod"
    frame: str = "arc"
    length_noise_m: float = float("nan")
    force_noise_N: float = 0.0
    force_noise_fraction: float = 0.0

    @property
    def length_ratio(self):
        """Measured (L + δ)/L0 at the fitted points."""
        return (self.length_m + self.length_offset_m) / self.shape.contour_length_m

    def model(self, force_N):
        """The fitted L/L0 at tension ``force_N``."""
        return stretching_curve(
            force_N,
            kappa_J_m=self.kappa_J_m,
            mu0_N=self.mu0_N,
            shape=self.shape,
            method=self.method,
            extra_modes=self.extra_modes,
            law=self.law,
            frame=self.frame,
        )

    def to_dict(self):
        """Scalar results (JSON-ready; arrays left out)."""
        return {
            "name": self.name,
            "method": self.method,
            "law": self.law,
            "kappa_J_m": self.kappa_J_m,
            "kappa_stderr_J_m": self.kappa_stderr_J_m,
            "mu0_N": self.mu0_N,
            "mu0_stderr_N": self.mu0_stderr_N,
            "length_offset_m": self.length_offset_m,
            "length_offset_stderr_m": self.length_offset_stderr_m,
            "contour_length_m": self.shape.contour_length_m,
            "n_modes": int(self.shape.q_per_m.size),
            "n_points": int(self.force_N.size),
            "n_excluded": self.n_excluded,
            "redchi": self.redchi,
            "success": self.success,
            "withheld": self.withheld,
            "length_noise_m": self.length_noise_m,
            "force_noise_N": self.force_noise_N,
            "force_noise_fraction": self.force_noise_fraction,
        }


def _log_force_weights(force):
    """Weight ∝ the span of log f each point covers (trapezoid), normalised to mean 1.

    Points sampled evenly in length crowd into the stiff regime; weighting by log-force
    span gives every decade of force the same total weight, so the few points of the
    floppy regime, which spans several decades, are not swamped.  Clipped to [0.1, 10]
    times the median so that one isolated point cannot dominate.
    """
    order = np.argsort(force)
    lf = np.log(force[order])
    if lf.size < 3 or lf[-1] == lf[0]:
        return np.ones_like(force)
    span = np.empty_like(lf)
    span[1:-1] = 0.5 * (lf[2:] - lf[:-2])
    span[0] = lf[1] - lf[0]
    span[-1] = lf[-1] - lf[-2]
    med = np.median(span[span > 0]) if np.any(span > 0) else 1.0
    span = np.clip(span, 0.1 * med, 10.0 * med)
    w = np.empty_like(span)
    w[order] = span
    return w / w.mean()


# ------------------------------------------------------------- errors in both variables


@dataclass(frozen=True)
class _Noise:
    """σ_L (in L/L0, of a point of weight 1), σ_a (N) and r of σ_F² = σ_a² + (r f)²."""

    length: float
    force: float = 0.0
    fraction: float = 0.0

    @property
    def exact_forces(self):
        return self.force == 0.0 and self.fraction == 0.0

    def force_sd(self, f):
        return np.sqrt(self.force**2 + (self.fraction * f) ** 2)


class _Law:
    """The law of one fiber as a function of force and (log10 κ, log10 μ0), held inside the
    range the forces can decide (beyond it a fit that runs away stops flat, without a
    covariance, instead of overflowing 10**log κ)."""

    def __init__(self, q2, w, law, lk_range, lm_range):
        # checked once here; the fit then calls the law's core many thousand times
        stretching_law_modes(np.zeros(1), kappa=1.0, mu0=1.0, q2=q2, w=w, law=law)
        self.q2, self.w, self.form = np.asarray(q2, float), np.asarray(w, float), \
            STRETCHING_LAWS[law]  # fmt: skip
        self.lk_range, self.lm_range = lk_range, lm_range

    def __call__(self, f, lk, lm, derivatives=0):
        lk, lm = np.clip(lk, *self.lk_range), np.clip(lm, *self.lm_range)
        return _law_core(np.asarray(f, float), 10.0**lk, 10.0**lm, self.q2, self.w, 0.5,
                         self.form["c_prime"], self.form["effective_tension"], derivatives)


def _foot_points(law, lk, lm, y, force, s_len, s_force, u_start=None):
    """The tension u ≥ 0 closest to each point (L/L0 = y, f = force) in the metric of its
    errors: u minimises h = ((m(u) − y)/s_len)² + ((u − force)/s_force)².  Returns u, m(u),
    m′(u).  A scan over ±6 s_force picks the basin (the law bends sharply where the first
    modes straighten), with ``u_start`` (the feet of a nearby curve or noise) as one more
    candidate; Newton's method (Gauss–Newton where h is not convex), with the step halved
    until h falls, converges in it."""
    lk, lm = np.clip(lk, *law.lk_range), np.clip(lm, *law.lm_range)
    start = np.zeros_like(force) if u_start is None else np.asarray(u_start, float)
    out = np.empty((3, force.size))
    _feet(law.q2, law.w, 10.0**lk, 10.0**lm, float(law.form["c_prime"]),
          bool(law.form["effective_tension"]), np.asarray(y, float), force,
          np.asarray(s_len, float), np.asarray(s_force, float), start, u_start is not None,
          out)  # fmt: skip
    return out[0], out[1], out[2]


@njit(cache=True)
def _feet(q2, w, kappa, mu0, c1, eff, y, force, s_len, s_force, start, use_start, out):
    n_grid = 17
    for i in range(force.size):
        ia = 1.0 / s_len[i] ** 2
        ib = 1.0 / s_force[i] ** 2
        lo = max(force[i] - 6.0 * s_force[i], 0.0)
        hi = force[i] + 6.0 * s_force[i]
        best_u, best_h = lo, np.inf
        for k in range(n_grid + 1):
            if k == n_grid:
                if not use_start:
                    break
                uk = max(start[i], 0.0)
            else:
                uk = lo + (hi - lo) * k / (n_grid - 1)
            mk, _, _ = _law_point(uk, kappa, mu0, q2, w, 0.5, c1, eff)
            hk = (mk - y[i]) ** 2 * ia + (uk - force[i]) ** 2 * ib
            if hk < best_h:
                best_u, best_h = uk, hk
        u, h = best_u, best_h
        m, g, g2 = _law_point(u, kappa, mu0, q2, w, 0.5, c1, eff)
        for _ in range(50):
            grad = (m - y[i]) * g * ia + (u - force[i]) * ib
            gn = g * g * ia + ib
            curv = gn + (m - y[i]) * g2 * ia
            step = grad / (curv if curv > 0.1 * gn else gn)
            # held at u = 0 by the bound, or converged: the gradient's rounding (two large
            # terms that cancel) makes steps below 1e-9 of the force noise, not progress
            if (u <= 0.0 and step > 0.0) or abs(step) <= 1e-9 * (u + s_force[i]):
                break
            moved = False
            for _half in range(12):
                u_new = max(u - step, 0.0)
                m_new, g_new, g2_new = _law_point(u_new, kappa, mu0, q2, w, 0.5, c1, eff)
                h_new = (m_new - y[i]) ** 2 * ia + (u_new - force[i]) ** 2 * ib
                if h_new < h:
                    u, m, g, g2, h = u_new, m_new, g_new, g2_new, h_new
                    moved = True
                    break
                step *= 0.5
            if not moved:
                break  # no step lowers h: at its minimum to rounding
        out[0, i], out[1, i], out[2, i] = u, m, g


def _residuals(law, lk, lm, off, ratio, force, sw, noise, jacobian=False):
    """Residuals of the points in units of their errors: length only for exact forces,
    else (length, force) at each point's foot on the curve (orthogonal distance).  With
    ``jacobian``, their derivatives in (log κ, log μ0, offset) as well: those of the
    profiled residuals, the foot moving with the curve (variable projection)."""
    y = ratio + off
    s_len = noise.length / sw
    exact = noise.exact_forces
    if exact:
        u = force
        m = law(u, lk, lm)
        res = (m - y) / s_len
    else:
        s_force = noise.force_sd(force)
        u, m, g = _foot_points(law, lk, lm, y, force, s_len, s_force)
        res = np.concatenate([(m - y) / s_len, (u - force) / s_force])
    if not jacobian:
        return res
    h = 1e-6  # in log10: central differences of the law at fixed force are exact to ~1e-12
    dm = np.stack([(law(u, lk + h, lm) - law(u, lk - h, lm)) / (2 * h),
                   (law(u, lk, lm + h) - law(u, lk, lm - h)) / (2 * h),
                   np.zeros_like(u)], axis=1)  # fmt: skip
    dy = np.array([0.0, 0.0, 1.0])
    if exact:
        return (dm - dy) / s_len[:, None]
    # the foot u* solves (m − y) g/s_L² + (u − f)/s_F² = 0; to Gauss–Newton order it moves
    # by du = −g (dm − dy)/s_L² / (g²/s_L² + 1/s_F²), and not at all where held at u = 0
    ia, ib = 1.0 / s_len**2, 1.0 / s_force**2
    du = -(g * ia)[:, None] * (dm - dy) / (g**2 * ia + ib)[:, None]
    du[u <= 0.0] = 0.0
    return np.concatenate([(dm - dy + g[:, None] * du) / s_len[:, None],
                           du / s_force[:, None]])  # fmt: skip


def _noise_nll(law, lk, lm, off, ratio, force, sw, noise, feet):
    """−2 log-likelihood of the points given the curve, each point's true force integrated
    out (Laplace): Σ d² + log(s_L² + m′² s_F²), with d the orthogonal distance.  ``feet``
    holds the last feet found (a start for the next call)."""
    y = ratio + off
    s_len = noise.length / sw
    s_force = noise.force_sd(force)
    u, m, g = _foot_points(law, lk, lm, y, force, s_len, s_force, feet.get("u"))
    feet["u"] = u
    d2 = ((m - y) / s_len) ** 2 + ((u - force) / s_force) ** 2
    return float(np.sum(d2 + np.log(s_len**2 + (g * s_force) ** 2)))


def _estimate_noise(law, lk, lm, off, ratio, force, sw, start, floors):
    """The noise (σ_L, σ_a, r) of maximum likelihood given the curve (Nelder–Mead on their
    logs from ``start``, held above ``floors``)."""
    from scipy.optimize import minimize

    lo = np.log(floors)

    def unpack(h):
        return _Noise(*np.exp(np.maximum(h, lo)))

    feet = {}

    def nll(h):
        return _noise_nll(law, lk, lm, off, ratio, force, sw, unpack(h), feet)

    h0 = np.log(np.maximum([start.length, start.force, start.fraction], floors))
    # 3 % in a noise level is far below what 3 … 1000 points can tell apart.  (Further
    # starts that put the scatter in the lengths or in the forces cost 40 % more time and
    # changed no κ of 12 fibers by 1e-4, nor the coverage over 100, docs/mechanics.md.)
    res = minimize(nll, h0, method="Nelder-Mead",
                   options={"xatol": 3e-2, "fatol": 1e-2, "maxfev": 300})  # fmt: skip
    return unpack(res.x)


def _fit_curve(law, ratio, force, sw, noise, start, fit_offset):
    """lmfit of log κ, log μ0 (and the offset) for a given noise; the covariance unscaled."""
    params = lmfit.Parameters()
    params.add("log_kappa", value=start[0])
    params.add("log_mu0", value=start[1])
    # the offset is fitted as δ/L0 (dimensionless, same scale as the residuals)
    params.add("offset", value=start[2], vary=bool(fit_offset))

    def residual(p):
        v = p.valuesdict()
        return _residuals(law, v["log_kappa"], v["log_mu0"], v["offset"], ratio, force, sw,
                          noise)  # fmt: skip

    def jacobian(p):
        v = p.valuesdict()
        jac = _residuals(law, v["log_kappa"], v["log_mu0"], v["offset"], ratio, force, sw,
                         noise, jacobian=True)  # fmt: skip
        return jac if fit_offset else jac[:, :2]

    return lmfit.minimize(residual, params, method="leastsq", scale_covar=False,
                          Dfun=jacobian)  # fmt: skip


def _alternate(model, ratio, f, sw, noise, theta, fit_offset, floors, iterations):
    """Noise given the curve, curve given the noise, at most ``iterations`` times or until
    the curve stops moving."""
    out = None
    for _ in range(iterations):
        noise = _estimate_noise(model, *theta, ratio, f, sw, noise, floors)
        out = _fit_curve(model, ratio, f, sw, noise, theta, fit_offset)
        new = _values(out)
        # 2e-4 relative in κ, 2e-5 in μ0: far inside their errors
        done = np.all(np.abs(new - theta) <= [1e-4, 1e-5, 1e-8])
        theta = new
        if done:
            break
    return out, theta, noise


def _values(out):
    p = out.params
    return np.array([p["log_kappa"].value, p["log_mu0"].value, p["offset"].value])


def fit_stretching(
    length_m,
    force_N,
    *,
    shape,
    method="matrix",
    law="rod",
    frame=None,
    fit_offset=True,
    weighting="log-force",
    force_noise="estimate",
    min_force_N=0.0,
    extra_modes=None,
    name="",
):
    """Fit κ and μ0 (and a length-zero offset) of the stretching law to one fiber's log.

    Both variables carry errors: the length noise σ_L and the force noise
    σ_F² = σ_a² + (r f)² are estimated from the log with the curve (maximum likelihood, each
    point's true force integrated out), and the curve is fitted by orthogonal distance in
    the metric of those errors.  Where the first modes straighten, far below the force
    noise, L/L0 climbs steeply with f: a force error there is a large length error, and a
    point whose force is noise (the zero-load row) is met at its foot on the curve, so it
    cannot decide κ by its leverage.

    Parameters
    ----------
    length_m : array_like
        End-to-end distance between the clamps (m).
    force_N : array_like
        Tension (N), same length.
    shape : ReferenceShape
        Rest contour length L0 and amplitudes of the same fiber's reference photo.
    method : {"matrix", "diagonal"}
        Form of the law (module docstring).  The default "matrix" is the exact small-slope
        law; "diagonal" is the published approximation (each clamped mode on its own),
        kept to reproduce the paper and to measure the difference (docs/mechanics.md).
    law : {"rod", "paper"}
        "rod" (default): the extensible rod with a stress-free reference shape (no κ/μ0
        term, the modes relax under f̂ = f(1 + f/μ0)); "paper": the paper's printed form,
        to reproduce its Table 1 (docs/mechanics.md measures the difference).
    frame : {"arc", "chord"}, optional
        See :func:`stretching_curve` (default: the law's own).
    fit_offset : bool
        Fit an offset δ of the length zero: the model is compared with (L + δ)/L0.  Needed
        when the clamp distance is measured from an arbitrary zero.
    weighting : {"log-force", "uniform"}
        "log-force" (default) gives each point a length weight ∝ the log-force span it
        covers (its length noise σ_L/√w), so that the floppy decades are not swamped.
    force_noise : {"estimate", "none"}
        "estimate" (default): the force noise is estimated from the log and enters the fit;
        "none": the forces are taken as exact (the length noise alone is estimated).
    min_force_N : float
        Points with force ≤ this are left out (slack fiber, scale offset).
    extra_modes : int, optional
        See :func:`stretching_curve`.
    name : str
        Label carried into the result.

    Returns
    -------
    StretchingFit

    Raises
    ------
    ValueError
        Fewer than 5 usable points, mismatched arrays, non-finite values.

    Examples
    --------
    A synthetic wavy fiber (3 cm chord, RMS slope 0.08) stretched to 3 % strain, with
    κ = 3e-12 J·m, μ0 = 1 N and 1 % force noise:

    >>> from fiberlab import fit_stretching
    >>> from fiberlab.synth.recordings import random_reference_shape, stretching_log
    >>> shape = random_reference_shape(seed=0)
    >>> log = stretching_log(shape=shape, kappa_J_m=3e-12, mu0_N=1.0,
    ...                      force_noise_fraction=0.01, seed=0)
    >>> fit = fit_stretching(log["length_m"], log["force_N"], shape=shape)
    >>> fit.success, f"κ = {fit.kappa_J_m:.2g} J·m", f"μ0 = {fit.mu0_N:.3f} N"
    (True, 'κ = 3e-12 J·m', 'μ0 = 1.001 N')
    >>> bool(abs(fit.kappa_J_m - 3e-12) < 3 * fit.kappa_stderr_J_m)
    True
    >>> f"force noise {fit.force_noise_fraction:.1%}"
    'force noise 1.0%'
    """
    validate.instance("shape", shape, ReferenceShape, "ReferenceShape.from_modes")
    validate.non_negative("min_force_N", min_force_N)
    validate.choice("force_noise", force_noise, ("estimate", "none"))
    frame = _frame_of(law, frame, method)
    if extra_modes is not None:
        validate.integer("extra_modes", extra_modes, 0)
    L = _numbers("length_m", length_m)
    f = _numbers("force_N", force_N)
    if L.shape != f.shape:
        raise ValueError(f"length and force differ in size ({L.size} vs {f.size})")
    if not (np.all(np.isfinite(L)) and np.all(np.isfinite(f))):
        raise ValueError("length and force must be finite")
    keep = f > float(min_force_N)
    n_excl = int(np.count_nonzero(~keep))
    L, f = L[keep], f[keep]
    n_par = 3 if fit_offset else 2
    if f.size < n_par + 3:
        raise ValueError(f"only {f.size} points with force > {min_force_N} N; need ≥ {n_par + 3}")
    if weighting == "log-force":
        w = _log_force_weights(f)
    elif weighting == "uniform":
        w = np.ones_like(f)
    else:
        raise ValueError(f"weighting must be 'log-force' or 'uniform', got {weighting!r}")
    sw = np.sqrt(w)
    L0 = shape.contour_length_m
    ratio = L / L0
    n_extra = _extra(shape, extra_modes)
    q2, wq = _effective_modes(shape, method, n_extra, frame)
    model, lk0, lm0, off0 = _law_and_start(f, ratio, w if fit_offset else None, q2, wq, law)

    # 1. forces taken as exact: the curve and the length noise it leaves
    noise = _Noise(1.0)
    out = first = _fit_curve(model, ratio, f, sw, noise, (lk0, lm0, off0), fit_offset)
    theta = _values(out)
    rms = float(np.sqrt(np.mean(np.square(out.residual)))) or 1e-12
    noise = _Noise(rms)
    if force_noise == "estimate":
        # 2. errors in both variables: the noise of greatest likelihood given the curve, the
        # curve by orthogonal distance given the noise, until neither moves
        floors = (1e-12, 1e-12 * float(f.max()), 1e-8)
        noise = _Noise(rms, 1e-3 * float(np.median(f)), 1e-3)
        out, theta, noise = _alternate(model, ratio, f, sw, noise, theta, fit_offset, floors,
                                       8)  # fmt: skip
    chi2 = float(np.sum(np.square(out.residual)))
    dof = max(f.size - n_par, 1)
    # "moved" is judged from the start of the whole fit, not of its last refinement
    out.init_values = dict(first.init_values)
    problems = fit_problems(out, names=_STRETCHING_NAMES)
    lk = float(np.clip(theta[0], *model.lk_range))
    lm = float(np.clip(theta[1], *model.lm_range))
    kappa, mu0 = 10.0**lk, 10.0**lm
    ln10 = np.log(10.0)
    cov = None if out.covar is None else np.asarray(out.covar) * chi2 / dof

    def err(name, scale):
        if cov is None or name not in out.var_names:
            return float("nan")
        v = cov[out.var_names.index(name), out.var_names.index(name)]
        return float(scale * np.sqrt(v)) if np.isfinite(v) and v >= 0 else float("nan")

    k_err, m_err = err("log_kappa", kappa * ln10), err("log_mu0", mu0 * ln10)
    problems += _undetermined(kappa, k_err, lk, model.lk_range, "κ", "J·m") \
        + _undetermined(mu0, m_err, lm, model.lm_range, "μ0", "N")  # fmt: skip
    # the length residuals at the measured forces, weighted as in the fit (a misfit scale)
    at_data = sw * (model(f, lk, lm) - ratio - theta[2])
    return StretchingFit(
        name=str(name),
        method=method,
        kappa_J_m=float(kappa),
        kappa_stderr_J_m=k_err,
        mu0_N=float(mu0),
        mu0_stderr_N=m_err,
        length_offset_m=float(theta[2] * L0),
        length_offset_stderr_m=err("offset", L0) if fit_offset else 0.0,
        shape=shape,
        force_N=f,
        length_m=L,
        weight=w,
        n_excluded=n_excl,
        redchi=float(np.sum(at_data**2) / dof),
        success=bool(out.success),
        extra_modes=n_extra,
        withheld="; ".join(problems) or None,
        law=law,
        frame=frame,
        length_noise_m=float(noise.length * L0),
        force_noise_N=float(noise.force),
        force_noise_fraction=float(noise.fraction),
    )


def _law_and_start(f, ratio, w_offset, q2, wq, law):
    """The law of the modes (q², w) held in the range the forces can decide, and the start
    values (log κ, log μ0, offset): μ0 from the stiff end, κ from a scan."""
    # μ0 start from the stiff end: slope of L/L0 against f over the top third of forces
    order = np.argsort(f)
    top = order[-max(3, f.size // 3):]
    slope = np.polyfit(f[top], ratio[top], 1)[0]
    mu0_start = 1.0 / slope if slope > 0 else 10.0 * f.max()
    lm0 = float(np.log10(mu0_start))
    # κ: scan log κ over the range where the floppy crossover f ~ κ q² can lie
    q_lo, q_hi = np.sqrt(q2.min()), np.sqrt(q2.max())
    grid = np.linspace(np.log10(f.min() / q_hi**2) - 2.0, np.log10(f.max() / q_lo**2) + 1.0, 80)
    # beyond these the forces say nothing about κ (μ0): the law is held there
    lk_range = (float(grid[0]) - 3.0, float(grid[-1]) + 3.0)
    lm_range = (lm0 - 6.0, lm0 + 6.0)
    model = _Law(q2, wq, law, lk_range, lm_range)

    def offset_for(r):
        # the offset enters linearly: its weighted least-squares value given κ, μ0
        return 0.0 if w_offset is None else float(np.sum(w_offset * r) / np.sum(w_offset))

    def cost(lk):
        r = model(f, lk, lm0) - ratio
        return float(np.sum((1.0 if w_offset is None else w_offset) * (r - offset_for(r)) ** 2))

    lk0 = float(min(grid, key=cost))
    return model, lk0, lm0, offset_for(model(f, lk0, lm0) - ratio)


#: how the fitted parameters are named in a withheld fit's reason
_STRETCHING_NAMES = {"log_kappa": "log10 κ", "log_mu0": "log10 μ0", "offset": "length offset"}


def _undetermined(value, stderr, log_value, log_range, what, unit) -> list:
    """Why the log does not determine ``what`` (beyond fit_problems): it ran out of the range
    the forces can decide, or its error exceeds its value (no floppy regime for κ)."""
    if not log_range[0] < log_value < log_range[1]:
        return [f"{what} left the range the forces can determine "
                f"({10 ** log_range[0]:.2g}–{10 ** log_range[1]:.2g} {unit})"]  # fmt: skip
    if stderr > value:
        return [f"{what} is not determined by the log: its error {stderr:.2g} {unit} exceeds "
                f"its value {value:.2g} {unit}"]  # fmt: skip
    return []


# ----------------------------------------------------------------------------- sample


@dataclass(frozen=True)
class StretchingSummary:
    """The sample's κ and μ0 from its fibers, and how they were combined.

    Attributes
    ----------
    kappa_J_m, kappa_stderr_J_m, mu0_N, mu0_stderr_N : float
        The sample's values: the fibers combined by
        :func:`fiberlab.replicates.combine_replicates` (weights 1/(s² + τ²) with each
        fiber's fit error s and the between-fiber scatter τ, which the error includes).
    kappa_mean_J_m, kappa_sd_J_m, mu0_mean_N, mu0_sd_N : float
        Plain mean and standard deviation over the same fibers (the paper's Table 1; sd is
        NaN for a single fiber): the spread of the fibers, not the sample's value.
    n : int
        Fibers combined (withheld ones are not).
    method : str
        The law's form, "matrix" or "diagonal".
    kappa_combination, mu0_combination : ReplicateSummary
        How the fibers were combined (their values, errors, τ, the fiber that disagrees).
    withheld : tuple of (str, str)
        Fibers left out, with the reason their fit is no result.
    notes, warnings : tuple of str
        One line each: how κ and μ0 were combined (notes); a fiber that disagrees with the
        others beyond its error, a withheld fiber (warnings).
    """

    kappa_J_m: float
    kappa_stderr_J_m: float
    mu0_N: float
    mu0_stderr_N: float
    kappa_mean_J_m: float
    kappa_sd_J_m: float
    mu0_mean_N: float
    mu0_sd_N: float
    n: int
    method: str
    kappa_combination: ReplicateSummary
    mu0_combination: ReplicateSummary
    withheld: tuple = ()
    notes: tuple = ()
    warnings: tuple = ()

    def kappa_estimate(self) -> KappaEstimate:
        """The sample κ as a :class:`~fiberlab.kappa.KappaEstimate` (the combined value and
        its error; the sd over the fibers)."""
        return KappaEstimate(
            "stretching", self.kappa_J_m, self.kappa_stderr_J_m, self.kappa_sd_J_m, self.n
        )

    def to_dict(self):
        """Plain dictionary (JSON-ready)."""
        return asdict(self)


def summarize_stretching(fits) -> StretchingSummary:
    """κ and μ0 of one sample from its fibers' fits.

    Each fiber's κ and μ0 come with the error of its fit, scaled by the fit's reduced χ², so a
    fiber the law describes poorly counts less.  A withheld fit (:attr:`StretchingFit.withheld`)
    is left out and named.  The rest are combined by
    :func:`fiberlab.replicates.combine_replicates`: inverse-variance weights with the
    between-fiber scatter τ (DerSimonian–Laird, when the fibers scatter beyond their errors
    at 5 %) in the weights and the error, and a fiber that disagrees with the others by more
    than 3σ named in the warnings.

    Parameters
    ----------
    fits : sequence of StretchingFit (all with the same method)

    Returns
    -------
    StretchingSummary

    Raises
    ------
    ValueError
        Not a non-empty sequence of StretchingFit of one method.
    StageError
        Every fiber's fit withheld (the reasons named).

    Examples
    --------
    Three synthetic fibers stretched with κ = 3e-12 J·m, μ0 = 1 N and 1 % force noise:

    >>> from fiberlab import fit_stretching, summarize_stretching
    >>> from fiberlab.synth.recordings import random_reference_shape, stretching_log
    >>> fits = []
    >>> for seed in (0, 1, 2):
    ...     shape = random_reference_shape(seed=seed)
    ...     log = stretching_log(shape=shape, kappa_J_m=3e-12, mu0_N=1.0,
    ...                          force_noise_fraction=0.01, seed=seed)
    ...     fits.append(fit_stretching(log["length_m"], log["force_N"], shape=shape))
    >>> s = summarize_stretching(fits)
    >>> s.n, s.method, f"κ = {s.kappa_J_m:.3g} ± {s.kappa_stderr_J_m:.1g} J·m"
    (3, 'matrix', 'κ = 3e-12 ± 9e-15 J·m')
    >>> f"μ0 = {s.mu0_N:.4f} ± {s.mu0_stderr_N:.1g} N", s.kappa_combination.method
    ('μ0 = 1.0000 ± 0.0008 N', 'weighted mean')
    """
    if isinstance(fits, str | bytes) or not hasattr(fits, "__iter__"):
        raise ValueError(f"fits must be a sequence of StretchingFit, got {type(fits).__name__}")
    fits = list(fits)
    if not fits:
        raise ValueError("no stretching fits to summarise")
    for i, ft in enumerate(fits):
        validate.instance(f"fits[{i}]", ft, StretchingFit, "fit_stretching")
    methods = {ft.method for ft in fits}
    if len(methods) != 1:
        raise ValueError(f"fits mix methods {sorted(methods)}; summarise one method at a time")
    laws = {ft.law for ft in fits}
    if len(laws) != 1:
        raise ValueError(f"fits mix laws {sorted(laws)}; summarise one law at a time")
    withheld = tuple((ft.name, ft.withheld) for ft in fits if ft.withheld is not None)
    kept = [ft for ft in fits if ft.withheld is None]
    if not kept:
        raise StageError("no stretching fit is a result: "
                         + "; ".join(f"{name}: {why}" for name, why in withheld))  # fmt: skip
    labels = [ft.name or f"fiber {i + 1}" for i, ft in enumerate(kept)]
    kc = combine_replicates([ft.kappa_J_m for ft in kept], [ft.kappa_stderr_J_m for ft in kept],
                            labels)  # fmt: skip
    mc = combine_replicates([ft.mu0_N for ft in kept], [ft.mu0_stderr_N for ft in kept], labels)
    k = np.array([ft.kappa_J_m for ft in kept])
    m = np.array([ft.mu0_N for ft in kept])
    n = k.size
    warns = [f"{name}: the stretching fit is withheld ({why}); left out of κ and μ0"
             for name, why in withheld]  # fmt: skip
    for what, comb in (("κ", kc), ("μ0", mc)):
        warns += [f"{lab} disagrees with the other fibers in {what} by {z:.2g}σ"
                  for lab, z in comb.disagreeing]  # fmt: skip
    notes = [kc.describe("κ", "J·m"), mc.describe("μ0", "N")] if n > 1 else []
    return StretchingSummary(
        kappa_J_m=kc.value,
        kappa_stderr_J_m=kc.stderr,
        mu0_N=mc.value,
        mu0_stderr_N=mc.stderr,
        kappa_mean_J_m=float(k.mean()),
        kappa_sd_J_m=float(k.std(ddof=1)) if n > 1 else float("nan"),
        mu0_mean_N=float(m.mean()),
        mu0_sd_N=float(m.std(ddof=1)) if n > 1 else float("nan"),
        n=n,
        method=methods.pop(),
        kappa_combination=kc,
        mu0_combination=mc,
        withheld=withheld,
        notes=tuple(notes),
        warnings=tuple(warns),
    )


def stretching_table(fits) -> pd.DataFrame:
    """One row per fiber with the scalar results of each :class:`StretchingFit`."""
    return pd.DataFrame([ft.to_dict() for ft in fits])


# ----------------------------------------------------------------------------- plot


def plot_stretching(fits, *, title=None, ax=None):
    """Force against L/L0 per fiber, data and fitted law (paper Fig. 8).

    Parameters
    ----------
    fits : sequence of StretchingFit
    title : str, optional
    ax : matplotlib.axes.Axes, optional
        Draw there (e.g. a notebook's subplot); default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    from .text import plain

    if ax is None:
        ax = Figure(figsize=(6.0, 4.2), layout="constrained").add_subplot()
    fig = ax.figure
    for i, ft in enumerate(fits):
        col = f"C{i % 10}"
        ax.semilogy(ft.length_ratio, ft.force_N, "o", ms=3, color=col, label=plain(ft.name) or None)
        ff = np.geomspace(ft.force_N.min(), ft.force_N.max(), 300)
        ax.semilogy(ft.model(ff), ff, "-", lw=1, color=col)
    ax.set_xlabel("L / L0")
    ax.set_ylabel("force (N)")
    if any(ft.name for ft in fits):
        ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    return fig
