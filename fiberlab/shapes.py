"""Centerline → chord frame → clamped-mode amplitudes, noise floor, end-slope leakage, α.

Conventions (physics.md §1):

* The chord joins the two end points; x runs along it from the first end, ζ0 is the distance to
  the left of the direction of travel (in a y-down image), so ζ0(0) = ζ0(L) = 0 and L is the
  projected length.  The traversal direction is made canonical (chord pointing to +x, or to +y
  when vertical) so that amplitudes do not depend on the order the points came in; reversing a
  fiber maps a_k → −(−1)^k a_k (:func:`reverse_amplitudes`), leaving a_k² unchanged.
* Amplitudes are a_k = ∫₀¹ ζ0(sL) Φ_k(s) ds on the orthonormal clamped basis of
  :mod:`fiberlab.modes`.
* **Noise floor.** Independent perpendicular errors σ_i at points of weight w_i (in s) add
  Σ w_i² σ_i² to every ⟨a_k²⟩ (flat in k, because Σ w_i Φ_k² ≈ 1).  A lateral error of an end
  point tilts the chord and adds σ_end² (∫ ramp · Φ_k)² (falls as 1/β²).
* **End-slope leakage.** A shape with ζ(0) = ζ(L) = 0 but end slopes θ0, θ1 (dζ/dx) does not
  meet the clamped conditions; integrating by parts four times,
  a_k = L [θ0 Φ_k''(0) − θ1 Φ_k''(1)] / β_k⁴ + (1/β_k⁴)∫ζ''''Φ_k, and Φ_k''(0) ≈ 2β_k², so the
  slope part decays only as 1/β_k² (a_k² ∝ q⁻⁴).  The end slopes are measured as the modes see
  them (a weighted fit of a_k to the two leakage patterns) and turned into a per-mode leakage
  level; the automatic α range keeps only bins where the mean spectrum exceeds it 3× (a PLD
  with α > 4 is otherwise swamped at high q).
* **Resolved modes (per fiber).** A mode is resolved when its wavelength 2π/q_k is at least
  ``min_wavelength_px`` (the optical transfer limit, measured in the benchmark) and it lies in
  the longest run of modes where a running mean of a_k² stands above ``floor_factor`` ×
  (floor + leakage) — wherever the run starts, so that no single mode, ≈ 0 by chance, can
  leave a fiber without a band.  The α fit decides on the *averaged* spectrum instead (bins
  above 10 × the mean floor and 3 × the mean leakage, see :func:`auto_range`): selecting
  modes fiber by fiber would bias the bin means upward.
* **Free ends.** A snippet lying free has real end slopes of the size of its own slopes; in
  the clamped basis they leak as q⁻⁴ and swamp the spectrum.  ``ends="free"`` projects on the
  free–free modes (:func:`fiberlab.modes.free_modes`), into which slopes do not leak and
  which are orthogonal to the chord tilt; only the end curvature leaks (∝ q⁻⁶).
  ``ends="auto"`` decides per fiber from the end slopes against their errors.
  Modes beyond ``min_wavelength_px`` (``in_band = False``) are never fitted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
from numba import njit
from scipy import ndimage
from scipy.interpolate import make_interp_spline
from scipy.signal import savgol_filter

from . import validate
from .centerline import extract_centerlines
from .errors import InputError
from .modes import clamped_modes, clamped_roots, free_modes
from .spectra import (
    ALPHA_CRITERIA,
    MODES_COLUMNS,
    AlphaCriteria,
    AlphaFit,
    average_spectrum,
    fit_alpha,
    resample_fibers,
    spectrum_bins,
    withheld_fit,
)

__all__ = [
    "FiberModes",
    "chord_frame",
    "project_uniform",
    "end_slope_leakage",
    "end_curvature_leakage",
    "reverse_amplitudes",
    "fiber_modes",
    "modes_table",
    "auto_range",
    "fit_spectrum",
    "spectrum_rows",
    "spectrum_replicates",
    "theory_spectrum",
    "select_theory_modes",
    "zeta_rms_m",
    "MIN_THEORY_FIBERS",
    "measure_image",
]


@dataclass(frozen=True)
class FiberModes:
    """Mode decomposition of one fiber.

    Attributes
    ----------
    k : ndarray of int
    q_per_m : ndarray
        β_k / L.
    amplitude_m : ndarray
        a_k (m).
    floor_m2 : ndarray
        Expected ⟨a_k²⟩ from the centerline noise alone (m²).
    leakage_m2 : ndarray
        (a_k from the measured end slopes)² (m²).
    leakage_m : ndarray
        The signed leakage amplitudes themselves (m).
    resolved : ndarray of bool
    in_band : ndarray of bool
        Wavelength ≥ ``min_wavelength_px`` (the optical limit); modes outside are computed only
        to check the floor.
    length_m : float
        Projected (chord) length L.
    max_slope : float
        max |dζ0/dx| (Savitzky–Golay derivative over one shortest resolved wavelength).
    end_slopes : (float, float)
        dζ0/dx at x = 0 and x = L as seen by the clamped modes (weighted fit of the amplitudes
        to the slope-leakage pattern over the resolved band).
    end_slopes_stderr : (float, float)
        Their standard errors (inf when the band was too short to measure them).
    ends : str
        ``"clamped"``: amplitudes on the clamped modes Φ_k; ``"free"``: on the free–free modes
        Ψ_k (:func:`fiberlab.modes.free_modes`), for ends that are not held.  ``leakage_m2``
        is then the end-*curvature* leakage of that basis.
    ends_reason : str
        Why this basis: as set, or the end-slope test of ``ends="auto"``.
    plateau_ratio : float
        median a_k² / floor over the highest modes computed (≈ 1 when the floor estimate is
        right and those modes are noise dominated; NaN when no mode is signal-free).
    angle_rad : float
        Chord direction in the image.
    reversed : bool
        Whether the input points were traversed backwards to make the orientation canonical.
    x_m, zeta_m : ndarray
        The shape in the chord frame.
    """

    k: np.ndarray
    q_per_m: np.ndarray
    amplitude_m: np.ndarray
    floor_m2: np.ndarray
    leakage_m2: np.ndarray
    leakage_m: np.ndarray
    resolved: np.ndarray
    in_band: np.ndarray
    length_m: float
    max_slope: float
    end_slopes: tuple
    plateau_ratio: float
    angle_rad: float
    reversed: bool
    x_m: np.ndarray = field(repr=False)
    zeta_m: np.ndarray = field(repr=False)
    end_slopes_stderr: tuple = (np.inf, np.inf)
    ends: str = "clamped"
    ends_reason: str = ""

    #: the per-mode arrays (one entry per k), sliced together by :meth:`truncated`
    PER_MODE = ("k", "q_per_m", "amplitude_m", "floor_m2", "leakage_m2", "leakage_m", "resolved",
                "in_band")  # fmt: skip

    def truncated(self, n_modes: int) -> FiberModes:
        """The same fiber with only its first ``n_modes`` modes (``[shapes] max_modes``)."""
        if n_modes < 1:
            raise ValueError(f"n_modes must be >= 1, got {n_modes}")
        return replace(self, **{name: getattr(self, name)[:n_modes] for name in self.PER_MODE})

    @property
    def k_max_resolved(self) -> int:
        """Highest resolved mode index (−1 when none is)."""
        idx = np.flatnonzero(self.resolved)
        return int(self.k[idx[-1]]) if idx.size else -1


def chord_frame(points_px, pixel_size_m, *, canonical=True):
    """Chord-frame coordinates of an ordered centerline.

    Parameters
    ----------
    points_px : array_like, shape (N, 2)
        Ordered (x, y) image pixels; the first and last rows are the ends.
    pixel_size_m : float
    canonical : bool
        Reverse the order if needed so that the chord points to +x (+y when vertical).

    Returns
    -------
    x_m, zeta_m : ndarray
        Position along the chord and signed distance to its left (m); x_m[0] = 0,
        x_m[-1] = L, zeta_m[0] = zeta_m[-1] = 0.
    length_m : float
    angle_rad : float
        Chord direction atan2(dy, dx) (after any reversal).
    reversed : bool
    """
    p = np.asarray(points_px, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise ValueError("points must be an (N >= 3, 2) array")
    if not np.isfinite(pixel_size_m) or pixel_size_m <= 0:
        raise ValueError(f"pixel_size_m must be positive, got {pixel_size_m!r}")
    d = p[-1] - p[0]
    rev = False
    if canonical and (d[0] < 0 or (d[0] == 0 and d[1] < 0)):
        p, d, rev = p[::-1], -d, True
    length_px = float(np.hypot(*d))
    if length_px == 0:
        raise ValueError("the two ends coincide")
    e = d / length_px
    n = np.array([e[1], -e[0]])  # left of travel with y pointing down
    rel = p - p[0]
    x = rel @ e
    zeta = rel @ n
    zeta[0] = zeta[-1] = 0.0
    x[0], x[-1] = 0.0, length_px
    angle = float(np.arctan2(e[1], e[0]))
    return x * pixel_size_m, zeta * pixel_size_m, length_px * pixel_size_m, angle, rev


def project_uniform(x, zeta, n, *, samples_per_wavelength=8, basis="clamped"):
    """Fast a_k = (1/L)∫ζΦ_k dx: cubic spline → uniform grid → composite Simpson.

    ``basis`` is ``"clamped"`` (Φ_k, :func:`fiberlab.modes.clamped_modes`) or ``"free"``
    (Ψ_k, :func:`fiberlab.modes.free_modes`).

    The grid has at least as many points as the input and ``samples_per_wavelength`` per
    shortest wavelength; Simpson's error is then ≈ (2π/n)⁴/180 relative (2e-3 at 8, 4e-4 at 12
    per wavelength), so with ~1 px input spacing every mode of wavelength ≥ 12 px agrees with
    :func:`fiberlab.modes.project` to better than 1e-3, at a fraction of the cost for
    hundreds of modes.  ``zeta`` may be 2-D (one shape per row, same x): the basis is evaluated
    once.
    """
    x = np.asarray(x, float)
    zeta = np.atleast_2d(np.asarray(zeta, float))
    L = x[-1] - x[0]
    s = (x - x[0]) / L
    beta_max = clamped_roots(n)[-1]
    m = max(len(x), int(np.ceil(samples_per_wavelength * beta_max / (2 * np.pi))) + 1)
    m += 1 - m % 2  # odd for Simpson
    su = np.linspace(0.0, 1.0, m)
    zu = make_interp_spline(s, zeta.T, k=3)(su).T
    w = np.ones(m)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    w *= (su[1] - su[0]) / 3.0
    out = _basis_project(su, zu * w, n, basis)
    return out[0] if np.ndim(zeta) == 2 and out.shape[0] == 1 else out


_K_EXACT = 12  # below this mode index the basis is evaluated by modes.clamped_modes


def _basis_project(s, wz, n, basis="clamped"):
    """Σ_i wz[r, i] Φ_k(s_i) (or Ψ_k) for all rows r and k < n, without forming the basis.

    Φ = A e^{−β(1−s)} + C e^{−βs} − cos βs + σ sin βs, and the free mode Ψ = Φ''/β² differs
    only in the sign of the trigonometric part.

    For k ≥ 12, β_k = (k + 3/2)π to machine precision, so cos β_k s, sin β_k s, e^{−β_k s} and
    e^{−β_k (1−s)} follow from the previous mode by one rotation / multiplication through πs
    (no transcendental per element; a compiled loop).  Agrees with
    :func:`fiberlab.modes.clamped_modes` to ~1e-13 relative (tested).
    """
    if basis not in ("clamped", "free"):
        raise ValueError(f"basis must be 'clamped' or 'free', got {basis!r}")
    s = np.ascontiguousarray(s, dtype=float)
    wz = np.ascontiguousarray(np.atleast_2d(wz), dtype=float)
    out = np.zeros((wz.shape[0], n))
    k0 = min(n, _K_EXACT)
    exact = clamped_modes(s, k0) if basis == "clamped" else free_modes(s, k0)
    out[:, :k0] = wz @ exact.T
    if n <= k0:
        return out
    beta = clamped_roots(n)
    e1 = np.exp(-beta)
    den = 1.0 - e1 * e1 - 2.0 * e1 * np.sin(beta)
    sigma = (1.0 + e1 * e1 - 2.0 * e1 * np.cos(beta)) / den
    a_coef = (np.cos(beta) - np.sin(beta) - e1) / den
    c_coef = 0.5 * (1.0 + sigma)
    trig = -1.0 if basis == "clamped" else 1.0
    _basis_kernel(s, wz, beta[k0], k0, n, sigma, a_coef, c_coef, trig, out)
    return out


@njit(cache=True)
def _basis_kernel(s, wz, b0, k0, n, sigma, a_coef, c_coef, trig, out):
    nr = wz.shape[0]
    for i in range(s.size):
        si = s[i]
        cb = math.cos(b0 * si)
        sb = math.sin(b0 * si)
        cp = math.cos(math.pi * si)
        sp = math.sin(math.pi * si)
        el = math.exp(-b0 * si)  # e^{−βs}
        er = math.exp(-b0 * (1.0 - si))  # e^{−β(1−s)}
        fl = math.exp(-math.pi * si)
        fr = math.exp(-math.pi * (1.0 - si))
        for k in range(k0, n):
            val = a_coef[k] * er + c_coef[k] * el + trig * (cb - sigma[k] * sb)
            for r in range(nr):
                out[r, k] += wz[r, i] * val
            cb, sb = cb * cp - sb * sp, sb * cp + cb * sp
            el *= fl
            er *= fr


def end_slope_leakage(length, slope0, slope1, n) -> np.ndarray:
    """Amplitudes a_k that end slopes θ0 = dζ/dx(0), θ1 = dζ/dx(L) leak into (units of length).

    a_k = L (θ0 Φ_k''(0) − θ1 Φ_k''(1)) / β_k⁴ — exact for any shape with ζ(0) = ζ(L) = 0
    and ζ'''' ≡ 0 (e.g. θ x (1 − x/L)), the leading term for any other; |a_k| ∝ 1/β_k².
    """
    beta = clamped_roots(n)
    d2 = clamped_modes(np.array([0.0, 1.0]), n, derivative=2)
    return length * (slope0 * d2[:, 0] - slope1 * d2[:, 1]) / beta**4


def reverse_amplitudes(a) -> np.ndarray:
    """Amplitudes of the same fiber traversed backwards: a_k → −(−1)^k a_k."""
    a = np.asarray(a, float)
    return -a * (-1.0) ** np.arange(a.size)


def end_curvature_leakage(curv0, curv1, n) -> np.ndarray:
    """Amplitudes on the free modes Ψ_k that end curvatures d²ζ/ds² (s = x/L, in units of
    length) leak into: b_k = [ζ_ss Ψ_k']₀¹ / β_k⁴, so |b_k| ∝ 1/β_k³ (integration by parts
    with Ψ'' = Ψ''' = 0 at the ends; the ζ_sss term, ∝ 1/β_k⁴, is left out)."""
    beta = clamped_roots(n)
    d1 = free_modes(np.array([0.0, 1.0]), n, derivative=1)
    return (curv1 * d1[:, 1] - curv0 * d1[:, 0]) / beta**4


def _boundary_fit(a, patterns, level, floor, use):
    """Size of boundary terms in the amplitudes (one row of ``patterns`` each), with errors.

    A boundary term has a fixed, coherent pattern over k (end slopes in the clamped basis,
    end curvature in the free one), while a shape's own amplitudes have random signs, so a
    regression of a_k on the patterns (weights 1 / (local ⟨a_k²⟩ + floor)) measures it.  A
    slope fitted to the first points instead would pick up the shape's own curvature and
    roughness near the end, which the modes represent exactly.
    """
    n_par = patterns.shape[0]
    sel = np.flatnonzero(use)
    if sel.size < n_par + 4:
        return np.zeros(n_par), np.full(n_par, np.inf)
    w = 1.0 / (level[sel] + floor[sel])
    design = patterns[:, sel].T * np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(design, a[sel] * np.sqrt(w), rcond=None)
    resid = a[sel] * np.sqrt(w) - design @ coef
    # errors scaled by the fit's own scatter when it exceeds the assumed variance
    chi2 = max(1.0, float(resid @ resid) / (sel.size - n_par))
    try:
        err = np.sqrt(np.clip(np.diag(np.linalg.inv(design.T @ design)), 0.0, None) * chi2)
    except np.linalg.LinAlgError:
        err = np.full(n_par, np.inf)
    return coef, err


def _power_law_level(q, power, use):
    """The fiber's own ⟨a_k²⟩ as a power law of q fitted (in log) to ``power`` over ``use``;
    a running mean would misjudge the steep low modes, which weigh most in the end-slope
    fit.  Falls back to the running mean where fewer than 4 modes are usable."""
    sel = np.flatnonzero(use & (power > 0))
    if sel.size < 4:
        return ndimage.uniform_filter1d(power, size=min(9, power.size), mode="nearest")
    slope, icpt = np.polyfit(np.log(q[sel]), np.log(power[sel]), 1)
    return np.exp(icpt + slope * np.log(q))


def _longest_run(mask) -> np.ndarray:
    """The longest run of True in ``mask``, as a mask of the same size (all False if none)."""
    out = np.zeros(mask.size, bool)
    best, start = (0, 0), None
    for i, m in enumerate(np.r_[mask, False]):
        if m and start is None:
            start = i
        elif not m and start is not None:
            if i - start > best[0]:
                best = (i - start, start)
            start = None
    out[best[1] : best[1] + best[0]] = True
    return out


def _band(a, floor, in_band, floor_factor, patterns, significance=3.0):
    """Resolved band, boundary-term amplitudes and their fit, for one basis.

    The band is where the fiber's own spectrum (a running mean of a_k² over 9 modes, so that
    no single mode, which can be ≈ 0 by chance, decides) stands ``floor_factor`` × above
    the noise floor plus the boundary leakage: the longest such run, wherever it starts.
    Boundary terms are taken at their noise-debiased size √(c² − σ²), which averages right
    over many fibers (the returned leakage, used by the spectrum's fit range); for this
    fiber's band only those measured ``significance`` standard errors from 0 count, since an
    end term consistent with 0 would otherwise cut real modes out of a clamped fiber's band.
    """
    a2 = a * a
    level = ndimage.uniform_filter1d(a2, size=min(9, a2.size), mode="nearest")
    band0 = _longest_run((level > floor_factor * floor) & in_band)
    coef, err = _boundary_fit(a, patterns, level, floor, band0)
    size = np.sign(coef) * np.sqrt(np.clip(coef**2 - err**2, 0.0, None))
    size[~np.isfinite(size)] = 0.0
    leak_amp = size @ patterns
    real = np.abs(coef) > significance * err
    band_leak = np.where(real, size, 0.0) @ patterns
    band = _longest_run((level > floor_factor * (floor + band_leak**2)) & in_band)
    return band, leak_amp, coef, err


def fiber_modes(
    points_px,
    sigma_px,
    pixel_size_m,
    *,
    n_modes=None,
    min_wavelength_px=12.0,
    floor_factor=6.0,
    ends="auto",
    ends_sigma=4.0,
) -> FiberModes:
    """Mode amplitudes, noise floor and resolved band of one fiber.

    Parameters
    ----------
    points_px : array_like, shape (N, 2)
        Ordered centerline (x, y) in pixels, ends first and last (e.g. ``Centerline.points_px``).
    sigma_px : array_like, shape (N,)
        Perpendicular 1-σ errors of the points (px), the ends included (their lateral error
        tilts the chord).
    pixel_size_m : float
    n_modes : int, optional
        Modes to compute; default all with wavelength ≥ ``min_wavelength_px`` / 2 (the part
        beyond the resolved band serves to check the floor on the high-k plateau).
    min_wavelength_px : float
        Shortest wavelength counted as resolved (where the measured amplitude transfer is
        still ≥ 0.95).
    floor_factor : float
        A mode is resolved while the running mean of a_k² over 9 modes exceeds this ×
        (floor + leakage).  6 × in the mean is about what 3 × in a running median required
        (the median of a χ²₁ noise power is 0.455 × its mean), without a single mode ≈ 0
        deciding.
    ends : {"clamped", "free", "auto"}
        How the fiber's ends are held in the scene.  ``"clamped"``: project on the clamped
        modes; the end slopes are then leakage (∝ q⁻⁴ in a_k²).  ``"free"``: project on the
        free–free modes, which end slopes do not leak into (a snippet lying free).
        ``"auto"``: free when an end slope differs from 0 by more than ``ends_sigma``
        standard errors, else clamped (the reason is recorded in ``ends_reason``).
    ends_sigma : float
        Significance of the end-slope test of ``ends="auto"``: 4, because on clamped PLD
        fibers the test statistic spreads 1.1–1.25× wider than its nominal unit (the slope
        errors are ~20 % optimistic; measured on 360 fibers, α = 2.5–3.5, 1000–2600 px).

    Returns
    -------
    FiberModes

    Examples
    --------
    An 800 px centerline (5 µm pixels) shaped as 20 px of clamped mode 1, its ends held:

    >>> import numpy as np
    >>> from fiberlab import fiber_modes
    >>> from fiberlab.synth.images import chord_shape_px
    >>> x, zeta = chord_shape_px([0.0, 20.0], 800.0, step_px=1.0)
    >>> fm = fiber_modes(np.column_stack([x, zeta]), np.full(x.size, 0.1), 5e-6, ends="clamped")
    >>> fm.ends, f"{fm.length_m * 1e3:.3f} mm"
    ('clamped', '4.000 mm')
    >>> np.round(np.abs(fm.amplitude_m[:3]) * 1e6, 2) + 0.0  # µm; sign: chord direction
    array([  0., 100.,   0.])
    """
    pts = np.asarray(points_px, float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
        raise ValueError(f"points_px must be an (N >= 3, 2) array, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points_px must be finite (it holds NaN or inf)")
    sig = np.asarray(sigma_px, float).copy()
    if sig.shape != (len(pts),):
        raise ValueError("sigma_px must have one entry per point")
    if not np.all(np.isfinite(sig)) or np.any(sig < 0):
        raise ValueError("sigma_px must be finite and >= 0")
    validate.positive("pixel_size_m", pixel_size_m)
    if n_modes is not None:
        validate.integer("n_modes", n_modes, 1)
    validate.positive("min_wavelength_px", min_wavelength_px)
    validate.positive("floor_factor", floor_factor)
    validate.positive("ends_sigma", ends_sigma)
    validate.choice("ends", ends, ("clamped", "free", "auto"))
    x, zeta, L, angle, rev = chord_frame(pts, pixel_size_m)
    if rev:
        sig = sig[::-1]
    if np.any(np.diff(x) <= 0):
        raise ValueError(
            "it folds back along its chord (not single-valued in x): it has no chord-frame "
            "profile ζ0(x) (fiberlab.intrinsic measures its tangent angle instead)"
        )
    L_px = L / pixel_size_m
    if n_modes is None:
        n_modes = max(int(np.floor(2.5 * L_px / min_wavelength_px - 1.5)), 1)
        n_modes = min(n_modes, max(len(pts) // 3, 1))
    if ends not in ("clamped", "free", "auto"):
        raise ValueError(f"ends must be 'clamped', 'free' or 'auto', got {ends!r}")
    k = np.arange(n_modes)
    beta = clamped_roots(n_modes)
    q = beta / L
    s = x / L
    wavelength_px = 2.0 * np.pi / beta * L_px
    in_band = wavelength_px >= min_wavelength_px
    # the two chord-tilt ramps share the basis evaluation with the shape itself
    a, ramp0, ramp1 = project_uniform(x, np.vstack([zeta, 1.0 - s, s]), n_modes)
    # the free modes see neither the end slopes nor the chord tilt (a linear function)
    b = project_uniform(x, zeta, n_modes, basis="free")
    # noise floor: interior points (weights in s) plus, for the clamped modes, the chord tilt
    # from the ends' lateral errors
    w = np.gradient(s)
    interior = np.sum((w[1:-1] * sig[1:-1]) ** 2) * np.ones(n_modes) * pixel_size_m**2
    floor = interior + ((sig[0] * ramp0) ** 2 + (sig[-1] * ramp1) ** 2) * pixel_size_m**2
    slopes = np.vstack(
        [end_slope_leakage(L, 1.0, 0.0, n_modes), end_slope_leakage(L, 0.0, 1.0, n_modes)]
    )
    # End slopes with their errors, from the clamped amplitudes: the two slope patterns and
    # the two chord-tilt ramps fitted together, over the band where the fiber's own spectrum
    # (seen in the free modes, which neither leaks into) beats its noise floor
    level_free = ndimage.uniform_filter1d(b * b, size=min(9, n_modes), mode="nearest")
    use = _longest_run((level_free > floor_factor * interior) & in_band)
    shape_level = _power_law_level(q, b * b, use)
    coef, err = _boundary_fit(a, np.vstack([slopes, ramp0, ramp1]), shape_level, interior, use)
    th, th_err = coef[:2], err[:2]
    z_score = float(np.max(np.abs(th) / th_err))
    if ends == "auto":
        from .estimate import format_pm  # the report's rounding rule

        free = z_score > ends_sigma
        reason = (
            f"auto: end slopes {format_pm(th[0], th_err[0])}, {format_pm(th[1], th_err[1])} "
            f"({z_score:.1f} σ from 0, {'>' if free else '≤'} {ends_sigma:g} σ)"
        )
    else:
        free, reason = ends == "free", f"{ends} (as set)"
    if free:
        a, floor = b, interior
        curv = np.vstack(
            [end_curvature_leakage(1.0, 0.0, n_modes), end_curvature_leakage(0.0, 1.0, n_modes)]
        )
        resolved, leak_amp, _, _ = _band(a, floor, in_band, floor_factor, curv, ends_sigma)
    else:
        resolved, leak_amp, _, _ = _band(a, floor, in_band, floor_factor, slopes, ends_sigma)
    leak = leak_amp**2
    a2 = a * a
    # plateau check on the modes clearly beyond the resolved band
    hi = ~resolved & (np.arange(n_modes) >= max(resolved.sum() * 1.3, n_modes * 0.6))
    # (mean, not median: a_k² of pure noise is χ²₁-distributed, its median is 0.455 × mean)
    plateau = float(np.mean(a2[hi]) / np.mean(floor[hi])) if hi.sum() >= 5 else np.nan
    # max slope: derivative over about one shortest resolved wavelength
    win_pts = max(5, int(round(min_wavelength_px / max(np.median(np.diff(x)) / pixel_size_m,
                                                      1e-9))) | 1)  # fmt: skip
    win_pts = min(win_pts, (len(x) - 1) | 1 if len(x) % 2 == 0 else len(x))
    if win_pts >= 5 and len(x) > win_pts:
        dzeta = savgol_filter(zeta, win_pts, 3, deriv=1)
        dx = savgol_filter(x, win_pts, 3, deriv=1)
        max_slope = float(np.max(np.abs(dzeta / dx)))
    else:
        max_slope = float(np.max(np.abs(np.diff(zeta) / np.diff(x))))
    return FiberModes(
        k=k,
        q_per_m=q,
        amplitude_m=a,
        floor_m2=floor,
        leakage_m2=leak,
        leakage_m=leak_amp,
        resolved=resolved,
        in_band=in_band,
        length_m=float(L),
        max_slope=max_slope,
        end_slopes=(float(th[0]), float(th[1])),
        plateau_ratio=plateau,
        angle_rad=angle,
        reversed=bool(rev),
        x_m=x,
        zeta_m=zeta,
        end_slopes_stderr=(float(th_err[0]), float(th_err[1])),
        ends="free" if free else "clamped",
        ends_reason=reason,
    )


def modes_table(fibers) -> pd.DataFrame:
    """The modes table of many fibers.

    Parameters
    ----------
    fibers : iterable of (image, fiber, FiberModes)
        ``image`` a name (str), ``fiber`` an index within it.

    Returns
    -------
    DataFrame
        Columns ``image, fiber, k, q_per_m, amplitude_m, floor_m2, leakage_m2, resolved,
        in_band, length_m, ends`` — one row per computed mode (resolved or not).

    Examples
    --------
    >>> import numpy as np
    >>> from fiberlab import fiber_modes, modes_table
    >>> from fiberlab.synth.images import chord_shape_px
    >>> x, zeta = chord_shape_px([0.0, 20.0], 800.0, step_px=1.0)
    >>> fm = fiber_modes(np.column_stack([x, zeta]), np.full(x.size, 0.1), 5e-6, ends="clamped")
    >>> table = modes_table([("photo.png", 0, fm), ("photo.png", 1, fm)])
    >>> len(table) == 2 * fm.k.size
    True
    >>> table[["image", "fiber", "k", "ends"]].head(2)
           image  fiber  k     ends
    0  photo.png      0  0  clamped
    1  photo.png      0  1  clamped
    """
    if isinstance(fibers, (str, bytes, pd.DataFrame)) or not hasattr(fibers, "__iter__"):
        raise ValueError(
            f"fibers must be a list of (image, fiber, FiberModes), got {type(fibers).__name__}"
        )
    frames = []
    for i, item in enumerate(fibers):
        if not (isinstance(item, tuple | list) and len(item) == 3
                and isinstance(item[2], FiberModes)):  # fmt: skip
            raise ValueError(
                f"fibers[{i}] must be (image, fiber, FiberModes), got {type(item).__name__}"
            )
        image, fiber, fm = item
        frames.append(
            pd.DataFrame(
                {
                    "image": str(image),
                    "fiber": int(fiber),
                    "k": fm.k,
                    "q_per_m": fm.q_per_m,
                    "amplitude_m": fm.amplitude_m,
                    "floor_m2": fm.floor_m2,
                    "leakage_m2": fm.leakage_m2,
                    "leakage_m": fm.leakage_m,
                    "resolved": fm.resolved,
                    "in_band": fm.in_band,
                    "length_m": fm.length_m,
                    "ends": fm.ends,
                }
            )
        )
    if not frames:
        raise ValueError("no fibers")
    return pd.concat(frames, ignore_index=True)


def _bin_means(table, qb, column):
    """Mean of ``column`` over the table's rows in the bins around the q values ``qb``."""
    qt = table["q_per_m"].to_numpy(float)
    vals = table[column].to_numpy(float) if column in table.columns else np.zeros(qt.size)
    qb = np.asarray(qb, float)
    order = np.argsort(qb)
    qs = qb[order]
    mid = np.sqrt(qs[1:] * qs[:-1])
    edges = np.r_[0.0, mid, np.inf]
    idx = np.searchsorted(edges, qt, side="right") - 1
    cnt = np.bincount(idx, minlength=qs.size)[: qs.size]
    tot = np.bincount(idx, weights=vals, minlength=qs.size)[: qs.size]
    out = np.empty_like(qb)
    with np.errstate(invalid="ignore", divide="ignore"):
        out[order] = np.where(cnt > 0, tot / cnt, np.inf)
    return out


#: Bins over which the spectrum's scatter is averaged before it is compared with the noise
#: floor and the end leakage (:func:`auto_range`).
RANGE_SMOOTHING_BINS = 5


def _smoothed(q, z, window=RANGE_SMOOTHING_BINS):
    """z with its bin-to-bin scatter averaged out: the power law fitted to all bins times a
    running mean (over ``window`` bins) of z / that law.

    A bin mean of n fibers scatters by √(2/n) (35 % for 16 fibers); judged bin by bin, one
    bin below the floor or the leakage by chance cut the clean run there: of 20 populations
    of 32 clamped fibers with 0.6 px centerline noise, 12 had α withheld for a range too
    short, 5 with the smoothed spectrum (docs/benchmarks.md, coverage; issue 29 item 7).
    Relative to a power law the ratio varies slowly, so a running mean of it is not biased
    by the spectrum's steep fall where the bins are far apart in ln q.
    """
    ok = (z > 0) & np.isfinite(z)
    if ok.sum() < 3:
        return z
    lq = np.log(q[ok])
    slope, icpt = np.polyfit(lq, np.log(z[ok]), 1)
    law = np.exp(icpt + slope * lq)
    out = z.astype(float).copy()
    out[ok] = law * ndimage.uniform_filter1d(z[ok] / law, size=min(window, int(ok.sum())),
                                             mode="nearest")  # fmt: skip
    return out


def _clean_run(spectrum, noise_m2, leakage_m2, floor_factor, leakage_factor, min_fibers):
    """(first bin, number of bins) of the longest clean run (see :func:`auto_range`)."""
    z = spectrum["z_m2"].to_numpy(float)
    n = spectrum["n_fibers"].to_numpy(int)
    zs = _smoothed(spectrum["q_per_m"].to_numpy(float), z)
    good = (zs > floor_factor * noise_m2) & (zs > leakage_factor * leakage_m2)
    good &= n >= min_fibers
    good[: int(np.argmax(z))] = False
    run = np.flatnonzero(_longest_run(good))
    return (int(run[0]), int(run.size)) if run.size else (0, 0)


def auto_range(spectrum, noise_m2, leakage_m2, *, floor_factor=10.0, leakage_factor=3.0,
               min_fibers=2):  # fmt: skip
    """Fit range (q_lo, q_hi): the longest run of bins, from the spectral maximum on, where
    z > ``floor_factor`` × noise, z > ``leakage_factor`` × leakage and ≥ ``min_fibers`` fibers.

    z is judged with its bin-to-bin scatter averaged over :data:`RANGE_SMOOTHING_BINS` bins
    (a running mean about a power law): a bin mean of a few tens of fibers scatters by tens
    of percent, and judged bin by bin a single bin below a threshold by chance cut the run.

    The one automatic-range rule of the α fit (:func:`fit_spectrum` applies it, and withholds
    α instead of raising when there is no such range).

    A run, not "up to the first failure": for α < 4 the slope leakage (∝ q⁻⁴) can only matter
    at low q, for α > 4 only at high q; the longest clean run covers both cases.

    Raises
    ------
    ValueError
        Fewer than 3 such bins.
    """
    q = spectrum["q_per_m"].to_numpy(float)
    i0, length = _clean_run(spectrum, noise_m2, leakage_m2, floor_factor, leakage_factor,
                            min_fibers)  # fmt: skip
    if length < 3:
        raise ValueError(
            f"only {length} consecutive spectrum bins lie above {floor_factor:g} × the noise "
            f"floor and {leakage_factor:g} × the end leakage (3 are needed for a fit)"
        )
    return float(q[i0]), float(q[i0 + length - 1])


def spectrum_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of a modes table that enter the spectrum: within each fiber's optical band,
    and not among the :data:`FREE_LOW_MODES` lowest modes of a free-ended fiber."""
    if "in_band" in table.columns:
        table = table[table["in_band"].to_numpy(bool)]
    if "ends" in table.columns:
        low = (table["ends"].to_numpy() == "free") & (table["k"].to_numpy() < FREE_LOW_MODES)
        table = table[~low]
    return table


def theory_spectrum(table: pd.DataFrame) -> pd.DataFrame:
    """The spectrum of a modes table as :func:`fit_spectrum` makes it (same rows, bins)."""
    rows = spectrum_rows(table)
    return average_spectrum(rows, bins=spectrum_bins(rows))


def spectrum_replicates(table: pd.DataFrame, n: int, rng=None) -> list:
    """``n`` spectra of bootstrap resamples of the fibers, made like :func:`fit_spectrum`'s
    (same rows, same bins): the spectrum's own uncertainty, to carry through P_self."""
    rows = spectrum_rows(table)
    bins = spectrum_bins(rows)
    return [average_spectrum(s, bins=bins) for s in resample_fibers(rows, n, rng)]


#: Fewest clamped-end fibers whose spectrum P_self is computed from.  The free basis cannot
#: measure a free snippet's lowest modes (they are left out of its spectrum), and P_self,
#: dominated by the lowest modes, would be fitted to a spectrum without them (it gave
#: Φ_exp ≈ 1e-6 on the demo's fibers analysed as free).
MIN_THEORY_FIBERS = 5


def select_theory_modes(table: pd.DataFrame, *, min_fibers=MIN_THEORY_FIBERS):
    """The modes P_self may be built from, and why.

    All of them when every fiber is clamped; the clamped-end fibers' when some are free and
    at least ``min_fibers`` are clamped; ``None`` otherwise.

    Returns
    -------
    (DataFrame or None, str)
        The modes and a note ("" when all fibers are used).
    """
    fibers = table.groupby(["image", "fiber"])["ends"].first()
    n_free = int((fibers == "free").sum())
    n_clamped = int(fibers.size - n_free)
    if n_free == 0:
        return table, ""
    if n_clamped >= min_fibers:
        return table[table["ends"] == "clamped"], (
            f"P_self from the {n_clamped} clamped-end fibers (the {n_free} free ones lack "
            "their lowest modes)"
        )
    return None, (
        f"{n_free} of {fibers.size} fibers have free ends, whose lowest modes the free "
        f"basis cannot measure, and fewer than {min_fibers} are clamped: P_self needs those modes"
    )


def zeta_rms_m(table: pd.DataFrame) -> float:
    """⟨ζ0²⟩^½ over every in-band mode of a modes table, the free fibers' lowest modes
    included: left out of the α fit, they still carry 35–55 % of the power."""
    rows = table[table["in_band"].to_numpy(bool)] if "in_band" in table.columns else table
    return float(np.sqrt(average_spectrum(rows)["z_m2"].sum()))


#: Lowest modes of a free-ended fiber left out of the spectrum: projected on the free modes,
#: PLD shapes keep only 35–55 % of their power in k = 0–2 (the rigid motions and the end
#: conditions share that content; measured in benchmarks/ends.py), against ±26 % scatter.
FREE_LOW_MODES = 3


def fit_spectrum(
    table: pd.DataFrame,
    *,
    q_range=None,
    leakage="range",
    leakage_factor=3.0,
    n_boot=200,
    rng=None,
    subtract_floor=False,
    criteria=ALPHA_CRITERIA,
) -> AlphaFit:
    """Spectrum ⟨a_k²⟩ and power-law α with the noise floor and end-slope leakage respected.

    The α fit of fiberlab (the pipeline's, exported as ``fiberlab.fit_spectrum``): rows
    (:func:`spectrum_rows`) → :func:`~fiberlab.spectra.average_spectrum` → range
    (:func:`auto_range`'s rule) → :func:`~fiberlab.spectra.fit_alpha` over that range.

    Rows beyond each fiber's optical limit (``in_band`` False) and the
    :data:`FREE_LOW_MODES` lowest modes of free-ended fibers are dropped; rows below its noise
    floor are kept (dropping them would bias the bin means upward: only the noisy fibers
    would vanish).  The automatic range (:func:`auto_range`) is the longest run of bins where
    the mean z beats 10 × the mean noise floor and ``leakage_factor`` × the mean leakage.

    Parameters
    ----------
    table : DataFrame
        From :func:`modes_table`.
    q_range : (float, float), optional
        Fixed fit range (1/m) instead of the automatic one.
    leakage : {"range", "ignore"}
        ``"range"``: limit the automatic range as above.  ``"ignore"``: noise floor only.
        (Subtracting the estimated leakage amplitudes was tried and is worse: the end-slope
        estimate is too noisy, and biased by the shape's own curvature near the end.)
    leakage_factor : float
        Required signal / leakage ratio in the automatic range.
    n_boot : int
        Bootstrap replicates over fibers.
    rng : numpy.random.Generator or int, optional
    subtract_floor : bool
        Subtract the (bin-mean) noise floor from ⟨a_k²⟩ before fitting — in the bootstrap too.
        The automatic range is chosen on the raw spectrum either way.
    criteria : AlphaCriteria
        When α is a result.  A fit outside them, or a spectrum with fewer than 3 clean bins,
        gives an :class:`~fiberlab.spectra.AlphaFit` with ``verdict = "withheld"`` and the
        reasons; the spectrum is in it either way.

    Returns
    -------
    AlphaFit
        ``spectrum`` gains ``floor_m2`` and ``leakage_m2`` columns (bin means).

    Examples
    --------
    Thirty synthetic 800 px fibers (5 µm pixels) with α = 3 and 0.05 px centerline noise, their
    truth drawn beyond the 165 modes measured (a truth cut off inside the band would end the
    spectrum in a cliff, which no real fiber has):

    >>> import numpy as np
    >>> from fiberlab import fiber_modes, fit_spectrum, modes_table
    >>> from fiberlab.synth.images import chord_shape_px, pld_amplitudes_px
    >>> rng = np.random.default_rng(0)
    >>> fibers = []
    >>> for i in range(30):
    ...     a_px = pld_amplitudes_px(800.0, 3.0, 8.0, n_modes=170, rng=rng)
    ...     x, zeta = chord_shape_px(a_px, 800.0, step_px=1.0)
    ...     points = np.column_stack([x, zeta + rng.normal(0.0, 0.05, x.size)])
    ...     fm = fiber_modes(points, np.full(x.size, 0.05), 5e-6, ends="clamped")
    ...     fibers.append(("synthetic.png", i, fm))
    >>> fit = fit_spectrum(modes_table(fibers), n_boot=50, rng=0)
    >>> fit.verdict, f"{fit.alpha:.1f}"
    ('ok', '3.0')
    >>> bool(abs(fit.alpha - 3.0) < 3 * fit.alpha_stderr)
    True
    """
    if leakage not in ("range", "ignore"):
        raise ValueError(f"leakage must be 'range' or 'ignore', got {leakage!r}")
    validate.dataframe("table", table, MODES_COLUMNS)
    validate.positive("leakage_factor", leakage_factor)
    validate.integer("n_boot", n_boot, 0)
    validate.instance("criteria", criteria, AlphaCriteria)
    if q_range is not None:
        q_range = _q_range(q_range)
    table = spectrum_rows(table)
    spec = average_spectrum(table)
    qs = spec["q_per_m"].to_numpy(float)
    noise = _bin_means(table, qs, "floor_m2")
    leak = _bin_means(table, qs, "leakage_m2") if leakage == "range" else np.zeros(qs.size)
    spec = spec.assign(floor_m2=noise, leakage_m2=leak)
    if q_range is None:
        i0, length = _clean_run(spec, noise, leak, 10.0, leakage_factor, 2)
        if length < 3:
            return withheld_fit(
                spec,
                f"only {length} consecutive spectrum bins lie above 10 × the noise floor and "
                f"{leakage_factor:g} × the end leakage: no power-law range to fit",
            )
        q_range = (float(qs[i0]), float(qs[i0 + length - 1]))
    sub = None
    if subtract_floor:
        lq = np.log(qs)

        def sub(q):
            return np.interp(np.log(q), lq, noise)

    fit = fit_alpha(
        table, q_range=q_range, n_boot=n_boot, rng=rng, subtract_m2=sub, criteria=criteria
    )
    return replace(fit, spectrum=fit.spectrum.assign(floor_m2=noise, leakage_m2=leak))


def _q_range(q_range) -> tuple:
    """A fit range (q_lo, q_hi) in 1/m: two positive, finite, increasing numbers."""
    try:
        lo, hi = (float(v) for v in q_range)
    except (TypeError, ValueError):
        raise ValueError(f"q_range must be two numbers (q_lo, q_hi) in 1/m, got {q_range!r}") \
            from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"q_range must be 0 < q_lo < q_hi (finite, 1/m), got {q_range!r}")
    return lo, hi


def measure_image(
    path,
    pixel_size_m,
    *,
    polarity="dark",
    passes=2,
    half_width_px=None,
    spacing_px=1.0,
    min_wavelength_px=12.0,
    detect_kwargs=None,
):
    """Load one photo and measure every usable fiber in it: file → centerlines → modes.

    Parameters
    ----------
    path : str or Path
    pixel_size_m : float
    polarity : {"dark", "light"}
    passes, half_width_px, spacing_px
        Centerline knobs (:func:`fiberlab.centerline.refine_centerline`).
    min_wavelength_px : float
        Optical limit of the resolved band (:func:`fiber_modes`).
    detect_kwargs : dict, optional
        Passed to :func:`fiberlab.centerline.detect_fibers`.

    Returns
    -------
    modes : list of FiberModes
    centerlines : list of Centerline
    detection : Detection
        Includes the excluded candidates with their reasons.

    Raises
    ------
    InputError
        Unreadable file (see :func:`fiberlab.io.images.read_image`), no fiber-like object at
        all, or no measurable fiber (the message lists the exclusion reasons).

    Examples
    --------
    A synthetic photo (5 µm pixels) of one 500 px fiber, compared with its true modes:

    >>> import pathlib, tempfile
    >>> from fiberlab.synth.images import synth_image
    >>> photo = synth_image(shape=(200, 600), length_px=500.0, n_modes=20, seed=0)
    >>> folder = tempfile.TemporaryDirectory()
    >>> path = photo.save(pathlib.Path(folder.name) / "photo.png")
    >>> import numpy as np
    >>> from fiberlab import measure_image
    >>> modes, centerlines, detection = measure_image(path, 5e-6)
    >>> len(modes), f"{modes[0].length_m * 1e3:.2f} mm", len(detection.excluded)
    (1, '2.50 mm', 0)
    >>> np.round(np.abs(modes[0].amplitude_m[:4]) * 1e6, 1)  # µm
    array([1.6, 3.7, 0.4, 1.3])
    >>> np.round(np.abs(photo.fibers[0].amplitudes_m[:4]) * 1e6, 1)  # the truth
    array([1.6, 3.7, 0.4, 1.3])
    >>> folder.cleanup()
    """
    from .io.images import read_image

    path = validate.path("path", path)
    validate.positive("pixel_size_m", pixel_size_m)
    validate.positive("min_wavelength_px", min_wavelength_px)
    # the centerline knobs are checked here too: a bad one would surface as "no fiber"
    validate.integer("passes", passes, 1)
    validate.positive("spacing_px", spacing_px)
    validate.optional_positive("half_width_px", half_width_px)
    if detect_kwargs is not None:
        validate.mapping("detect_kwargs", detect_kwargs)
    image, _meta = read_image(path)
    cls, det = extract_centerlines(
        image,
        polarity=polarity,
        passes=passes,
        half_width_px=half_width_px,
        spacing_px=spacing_px,
        **(detect_kwargs or {}),
    )
    if not det.fibers:
        if det.excluded:
            why = "; ".join(sorted({c.reason for c in det.excluded}))
            raise InputError(f"no measurable fiber: {len(det.excluded)} excluded ({why})", path)
        raise InputError(
            f"no fiber found (threshold {det.threshold:.3g} on contrast; "
            f"{len(det.candidates)} specks/blobs rejected)",
            path,
        )
    modes = [
        fiber_modes(c.points_px, c.sigma_px, pixel_size_m, min_wavelength_px=min_wavelength_px)
        for c in cls
    ]
    return modes, cls, det
