"""The intrinsic description of a fiber's shape: its tangent angle θ(s) over arc length s.

The chord-frame profile ζ0(x) (:func:`fiberlab.shapes.chord_frame`) is the paper's quantity,
defined whenever the centerline is single-valued along its chord.  A fiber that folds back
(curved hair, crimped wool) has no ζ0(x), and for a steep one ζ0(x) is a distorted view of the
shape the fiber was bent into.  Its tangent angle θ(s) is defined for any open curve.

The intrinsic profile is Z(s) = ∫₀^s (θ − θ̄) ds′, where θ̄ is the mean tangent angle over
the arc length ℓ, so that Z(0) = Z(ℓ) = 0.  For small slopes θ = ζ0′ + θ̄ and s = x, so
Z(s) = ζ0(x) and the two descriptions agree; Z is projected on the same clamped basis, over
s/ℓ, by the same code as ζ0 (:func:`intrinsic_modes` calls :func:`fiberlab.shapes.fiber_modes`
on the unrolled curve (s, Z)), so its spectrum, α, noise floor, end leakage and verdicts follow
the same rules.  The noise floor is the chord frame's: a perpendicular error δν_i of point i
turns the two segments next to it by ±δν_i/h, and their contributions to Z telescope to
δν_j − δν_0 minus the tilt that θ̄ removes — the chord frame's structure (docs/images.md).

A fiber drawn through θ(s) = ζ′(s) from clamped modes ζ = Σ b_k Φ_k(s/ℓ) has Z = ζ exactly,
whatever its slopes: that is the known answer of the tests.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import validate
from .modes import clamped_modes, clamped_roots
from .shapes import FiberModes, fiber_modes

__all__ = [
    "intrinsic_frame",
    "intrinsic_modes",
    "bending_energy_ratio",
    "SlopeCheck",
    "small_slope_check",
    "SMALL_SLOPE_ENERGY_TOLERANCE",
]

#: The small-slope model is flagged when the fibers' exact bending energy, summed, is further
#: than this fraction below the small-slope energy the mean-field theory uses.
SMALL_SLOPE_ENERGY_TOLERANCE = 0.05


def intrinsic_frame(points_px):
    """Arc length s and intrinsic profile Z(s) = ∫(θ − θ̄) ds of an ordered centerline.

    Parameters
    ----------
    points_px : array_like, shape (N, 2)
        Ordered (x, y) image pixels, ends first and last.

    Returns
    -------
    s_px, z_px : ndarray
        Arc length from the first point (s_px[0] = 0, s_px[-1] = ℓ) and Z there (px);
        z_px[0] = z_px[-1] = 0.
    theta_rad : ndarray
        θ − θ̄ on each of the N − 1 segments (unwrapped: a curl keeps turning past ±π).
    mean_angle_rad : float
        θ̄, the mean tangent direction atan2(dy, dx) in the image (y down).

    Examples
    --------
    A half circle of radius 100 px, which folds back along its chord:

    >>> import numpy as np
    >>> from fiberlab.intrinsic import intrinsic_frame
    >>> t = np.linspace(0.0, np.pi, 629)
    >>> s, z, theta, mean = intrinsic_frame(np.column_stack([-100 * np.cos(t), -100 * np.sin(t)]))
    >>> f"{s[-1]:.1f} px", f"{np.degrees(theta.max() - theta.min()):.0f}°"
    ('314.2 px', '180°')
    """
    p = validate.float_array("points_px", points_px)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise ValueError(f"points_px must be an (N >= 3, 2) array, got shape {p.shape}")
    d = np.diff(p, axis=0)
    h = np.hypot(d[:, 0], d[:, 1])
    if np.any(h == 0):
        raise ValueError("points_px has repeated consecutive points (zero-length segments)")
    # y points down in an image: the angle is measured as in chord_frame, atan2(dy, dx)
    theta = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    s = np.r_[0.0, np.cumsum(h)]
    mean = float(np.sum(theta * h) / s[-1])
    theta = theta - mean
    # the left of travel in a y-down image is −y: ζ = rel · (e_y, −e_x), so Z = −∫θ ds
    z = np.r_[0.0, np.cumsum(-theta * h)]
    z[-1] = 0.0  # exactly (θ̄ makes it vanish up to rounding)
    return s, z, theta, mean


def intrinsic_modes(points_px, sigma_px, pixel_size_m, **fiber_modes_kwargs) -> FiberModes:
    """Clamped-mode amplitudes of the intrinsic profile Z(s) of one fiber.

    The unrolled curve (s, Z) of :func:`intrinsic_frame` is analysed by
    :func:`fiberlab.shapes.fiber_modes` as a chord-frame profile, so everything it returns has
    its usual meaning with the arc length ℓ in place of the chord L: ``q_per_m`` = β_k/ℓ,
    ``length_m`` = ℓ, ``x_m`` = s, ``zeta_m`` = Z, and ``max_slope`` = max |θ − θ̄| (rad,
    the largest tangent angle from the mean direction).  ``angle_rad`` is θ̄.

    Parameters
    ----------
    points_px : array_like, shape (N, 2)
        Ordered centerline (px), ends first and last; it may fold back and curl.
    sigma_px : array_like, shape (N,)
        Perpendicular 1-σ errors of the points (px).
    pixel_size_m : float
    **fiber_modes_kwargs
        ``n_modes``, ``min_wavelength_px``, ``floor_factor``, ``ends``, ``ends_sigma`` of
        :func:`~fiberlab.shapes.fiber_modes`.

    Returns
    -------
    FiberModes

    Examples
    --------
    A fiber bent through θ = ζ′ with ζ = 60 px × mode 1 over 1000 px of arc: Z is ζ, so
    the amplitude is found whatever the slopes (here up to 0.69 rad):

    >>> import numpy as np
    >>> from fiberlab.intrinsic import intrinsic_modes
    >>> from fiberlab.modes import clamped_modes
    >>> u = np.linspace(0.0, 1000.0, 4001)
    >>> theta = 60.0 * clamped_modes(u / 1000.0, 2, derivative=1)[1] / 1000.0
    >>> step = np.diff(u)
    >>> x = np.r_[0.0, np.cumsum(np.cos(0.5 * (theta[1:] + theta[:-1])) * step)]
    >>> y = np.r_[0.0, np.cumsum(-np.sin(0.5 * (theta[1:] + theta[:-1])) * step)]
    >>> fm = intrinsic_modes(np.column_stack([x, y]), np.full(u.size, 0.05), 1e-5,
    ...                      ends="clamped")
    >>> f"{fm.amplitude_m[1] / 1e-5:.2f} px", f"max angle {fm.max_slope:.2f} rad"
    ('60.00 px', 'max angle 0.69 rad')
    """
    s, z, _, mean = intrinsic_frame(points_px)
    # fiber_modes reads image coordinates (y down, ζ = −y): the unrolled curve is (s, −Z)
    fm = fiber_modes(np.column_stack([s, -z]), sigma_px, pixel_size_m, **fiber_modes_kwargs)
    return replace(fm, angle_rad=mean)


def bending_energy_ratio(amplitude_m, length_m, *, n_points=None) -> float:
    """Exact over small-slope bending energy of the chord-frame shape ζ0 = Σ a_k Φ_k(x/L).

    The exact energy is (κ/2)∫c² ds with the curvature c = ζ″/(1 + ζ′²)^{3/2} and
    ds = (1 + ζ′²)^{1/2} dx; the small-slope one, which the mean-field theory is built on, is
    (κ/2)∫ζ″² dx.  Their ratio ∫ζ″²(1 + ζ′²)^{−5/2} dx / ∫ζ″² dx is ≤ 1 and tells how far the
    theory's energy is from the fiber's at its slopes (1 − ratio ≈ (5/2)⟨ζ′²⟩ weighted by
    ζ″², for small slopes).  Evaluated on the mode sum, not on the measured points, whose
    second derivative is noise: pass the resolved amplitudes only.

    Parameters
    ----------
    amplitude_m : array_like
        Clamped amplitudes a_k (m), k = 0, 1, …
    length_m : float
        Chord length L (m).
    n_points : int, optional
        Grid points (default: 16 per half wavelength of the highest mode, at least 2001).

    Returns
    -------
    float
        The ratio; NaN for a straight shape (no bending energy).

    Examples
    --------
    >>> from fiberlab.intrinsic import bending_energy_ratio
    >>> [round(bending_energy_ratio([0.0, a], 0.01), 4) for a in (1e-6, 1e-4, 1e-3)]
    [1.0, 0.9945, 0.6939]
    """
    exact, small = _energies(amplitude_m, length_m, n_points)
    return exact / small if small > 0 else float("nan")


def _energies(amplitude_m, length_m, n_points=None):
    """(∫c² ds, ∫ζ″² dx) of the mode sum (m⁻¹): exact and small-slope bending energy / (κ/2)."""
    a = validate.float_array("amplitude_m", amplitude_m).ravel()
    L = validate.positive("length_m", length_m)
    if a.size == 0:
        raise ValueError("amplitude_m must not be empty")
    beta = clamped_roots(a.size)
    m = int(max(2001, 16 * beta[-1] / np.pi + 1)) if n_points is None else \
        validate.integer("n_points", n_points, 5)  # fmt: skip
    s = np.linspace(0.0, 1.0, m)
    d1 = a @ clamped_modes(s, a.size, derivative=1) / L
    d2 = a @ clamped_modes(s, a.size, derivative=2) / L**2
    return (float(np.trapezoid(d2**2 * (1.0 + d1**2) ** -2.5, s) * L),
            float(np.trapezoid(d2**2, s) * L))  # fmt: skip


@dataclass(frozen=True)
class SlopeCheck:
    """Whether the small-slope model holds for a sample's fibers (:func:`small_slope_check`).

    Attributes
    ----------
    n_fibers : int
    max_slope : float
        The largest max |ζ0'| over the fibers.
    rms_slope : float
        ⟨ζ0'²⟩^½ over all fibers (from their resolved modes, weighted by length).
    energy_ratio : float
        Σ exact / Σ small-slope bending energy over the fibers (resolved modes).
    energy_ratio_min : float
        The smallest ratio of one fiber.
    n_steep : int
        Fibers whose own ratio is below 1 − :data:`SMALL_SLOPE_ENERGY_TOLERANCE`.
    flag : str or None
        Why the small-slope theory (P_self, Φ_exp) is outside its range for these fibers,
        with the numbers; None when it is inside.
    """

    n_fibers: int
    max_slope: float
    rms_slope: float
    energy_ratio: float
    energy_ratio_min: float
    n_steep: int
    flag: str | None

    def record(self) -> dict:
        """The fields as JSON-ready values (``small_slope_*`` keys of results.json)."""
        return {
            "small_slope_rms_slope": self.rms_slope,
            "small_slope_energy_ratio": self.energy_ratio,
            "small_slope_energy_ratio_min": self.energy_ratio_min,
            "small_slope_n_steep": self.n_steep,
            "small_slope_flag": self.flag,
        }


def small_slope_check(fibers, *, tolerance=SMALL_SLOPE_ENERGY_TOLERANCE) -> SlopeCheck:
    """How far a sample's chord-frame fibers are from the small-slope model of the theory.

    The mean-field equation of state is built on the small-slope bending energy (κ/2)∫ζ0″²;
    a fiber's exact energy (κ/2)∫c² ds is lower where it is steep
    (:func:`bending_energy_ratio`).  The sample is flagged when the summed ratio over its
    fibers falls more than ``tolerance`` below 1: P_self and Φ_exp are then computed as for
    any sample but carry the flag (the theory's own error at such slopes is not measured
    beyond this energy ratio).

    Parameters
    ----------
    fibers : sequence of FiberModes
        Chord-frame modes (:func:`fiberlab.shapes.fiber_modes`).
    tolerance : float
        Largest accepted shortfall of the summed energy ratio (default 5 %).

    Returns
    -------
    SlopeCheck
    """
    fibers = list(fibers)
    if not fibers:
        raise ValueError("fibers must not be empty")
    tolerance = validate.positive("tolerance", tolerance)
    if tolerance >= 1:
        raise ValueError(f"tolerance must be below 1, got {tolerance!r}")
    exact, small, ratios, slope2, lengths = [], [], [], [], []
    for fm in fibers:
        n = fm.k_max_resolved + 1
        if n < 1:
            continue
        a = np.where(fm.resolved, fm.amplitude_m, 0.0)[:n]
        e, s = _energies(a, fm.length_m)
        exact.append(e)
        small.append(s)
        ratios.append(e / s if s > 0 else 1.0)
        slope2.append(float(np.sum((a * fm.q_per_m[:n]) ** 2)))  # ⟨ζ'²⟩ = Σ q² a²
        lengths.append(fm.length_m)
    if not small or sum(small) <= 0:
        return SlopeCheck(len(fibers), max(fm.max_slope for fm in fibers), 0.0, 1.0, 1.0, 0,
                          None)  # fmt: skip
    ratio = float(sum(exact) / sum(small))
    rms = float(np.sqrt(np.average(slope2, weights=lengths)))
    steep = int(sum(r < 1.0 - tolerance for r in ratios))
    max_slope = float(max(fm.max_slope for fm in fibers))
    flag = None
    if ratio < 1.0 - tolerance:
        flag = (f"outside the small-slope model: {steep} of {len(ratios)} fibers have an exact "
                f"bending energy more than {100 * tolerance:g} % below the small-slope one "
                f"(summed {ratio:.2f}×, lowest {min(ratios):.2f}×; rms slope {rms:.2f}, "
                f"largest |ζ0'| {max_slope:.2g}); P_self and Φ_exp use the small-slope theory, "
                "whose error at these slopes is not measured beyond this")  # fmt: skip
    return SlopeCheck(len(ratios), max_slope, rms, ratio, float(min(ratios)), steep, flag)
