"""Synthetic fiber photos with exact truth (centerline, mode amplitudes, length, width).

A fiber is a graph ζ(x) = Σ a_k Φ_k(x/L) in its own chord frame (x from the start end to the
end end, ζ to the left of the direction of travel in a y-down image), rotated and placed in the
image.  The optical cross-profile is *not* the one the centerline code fits: by default it is the
Beer–Lambert transmission of a cylinder, blurred by a Gaussian PSF and integrated over the pixel
footprint, so a method tuned to a Gaussian or to a blurred bar gets no free lunch.  The ends are
flat cuts blurred by the same PSF (the physical end is the half-intensity point).

Everything else a real scan has is optional: illumination gradient and vignetting, shot and read
noise, 8/16-bit quantisation, JPEG compression, dust specks and blobs, colour, border-touching
fibers, several fibers per image, dark or light polarity.

Pixel convention (shared with :mod:`fiberlab.centerline`): pixel (row i, column j) has its centre
at x = j, y = i; x to the right, y down.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.interpolate import CubicSpline
from scipy.special import erf

from ..modes import clamped_modes, project
from ..pld import pld_spectrum, random_pld_amplitudes

__all__ = [
    "FiberTruth",
    "SynthImage",
    "pld_amplitudes_px",
    "render_fiber_image",
    "synth_image",
    "cross_profile",
    "cramer_rao_px",
    "make_fiber",
    "chord_shape_px",
    "snippet_shape_px",
]

_SQRT2 = np.sqrt(2.0)


@dataclass(frozen=True)
class FiberTruth:
    """Exact description of one rendered fiber.

    Attributes
    ----------
    amplitudes_m : ndarray
        Clamped-mode amplitudes a_k (m) of ζ0 in the chord frame, oriented start → end.
    length_m, length_px : float
        Projected (chord) length.
    width_px : float
        Physical diameter of the fiber in pixels.
    start_px, end_px : ndarray, shape (2,)
        (x, y) of the two ends in image pixels.
    angle_rad : float
        Direction of the chord, atan2(dy, dx) in image coordinates.
    pixel_size_m : float
    x_px, zeta_px : ndarray
        Dense samples (0.5 px; cubic-spline interpolated where needed) of the shape in the
        chord frame, in pixels.
    touches_border : bool
        Whether the rendered fiber reaches past the image edge.
    """

    amplitudes_m: np.ndarray
    length_m: float
    length_px: float
    width_px: float
    start_px: np.ndarray
    end_px: np.ndarray
    angle_rad: float
    pixel_size_m: float
    x_px: np.ndarray = field(repr=False)
    zeta_px: np.ndarray = field(repr=False)
    touches_border: bool = False

    @property
    def points_px(self) -> np.ndarray:
        """Dense truth centerline (x, y) in image pixels, ordered start → end, shape (M, 2)."""
        return self.to_image(self.x_px, self.zeta_px)

    def to_image(self, x_px, zeta_px) -> np.ndarray:
        """Chord-frame coordinates (px) → image (x, y) pixels."""
        e = np.array([np.cos(self.angle_rad), np.sin(self.angle_rad)])
        n = np.array([e[1], -e[0]])  # left of travel in a y-down image
        return self.start_px[None, :] + np.outer(x_px, e) + np.outer(zeta_px, n)

    def to_chord(self, points_px) -> tuple[np.ndarray, np.ndarray]:
        """Image (x, y) pixels → chord-frame (u, v) pixels."""
        p = np.asarray(points_px, float) - self.start_px[None, :]
        e = np.array([np.cos(self.angle_rad), np.sin(self.angle_rad)])
        n = np.array([e[1], -e[0]])
        return p @ e, p @ n

    def perpendicular_distance(self, points_px) -> np.ndarray:
        """Signed distance (px) of each point to the true centerline (positive = left side).

        Points beyond the ends are measured to the straight extension of the end tangent
        (which is the chord direction, as Φ_k'(0) = 0).
        """
        u, v = self.to_chord(points_px)
        x, d = _nearest_on_graph(self._spline(), u, v, self.length_px)
        return d

    def _spline(self) -> CubicSpline:
        return CubicSpline(self.x_px, self.zeta_px)


@dataclass(frozen=True)
class SynthImage:
    """A rendered image and its truth.

    Attributes
    ----------
    image : ndarray
        What a camera would have written: uint8 or uint16, (H, W) or (H, W, 3) BGR.
    fibers : tuple of FiberTruth
    pixel_size_m : float
    noise_sigma : float
        Noise standard deviation at the background level, in units of full scale (0..1),
        before quantisation (shot + read).
    contrast : float
        Fractional depth of the fiber profile centre relative to the local background.
    background : float
        Mean background level (0..1 of full scale).
    encoded : bytes or None
        The JPEG file content when ``jpeg_quality`` was given (``image`` is its decoding).
    """

    image: np.ndarray
    fibers: tuple
    pixel_size_m: float
    noise_sigma: float
    contrast: float
    background: float
    encoded: bytes | None = field(default=None, repr=False)

    @property
    def snr(self) -> float:
        """Contrast / noise at the background level (the SNR of the centerline targets)."""
        return self.contrast * self.background / self.noise_sigma

    def save(self, path) -> Path:
        """Write the image file (JPEG bytes as encoded, else lossless PNG/TIFF by suffix)."""
        path = Path(path)
        if self.encoded is not None:
            path.write_bytes(self.encoded)
        elif not cv2.imwrite(str(path), self.image):
            raise OSError(f"could not write {path}")
        return path


def pld_amplitudes_px(length_px, alpha, zeta_rms_px, n_modes=300, rng=None) -> np.ndarray:
    """Random PLD amplitudes (px) for one fiber (physics.md §2), Gaussian with variance z_k."""
    _, z = pld_spectrum(length_px, zeta_rms_px, alpha, 0, n_modes - 1)
    return random_pld_amplitudes(z, 1, rng)[0]


def cross_profile(d_px, width_px, blur_px, *, profile="cylinder", angle_rad=0.0) -> np.ndarray:
    """Noise-free fiber cross-profile (absorbance 0..1, 1 at the centre) vs perpendicular offset.

    The physical profile (``"cylinder"``: Beer–Lambert through a round fiber with μr = 1;
    ``"bar"``: uniform strip; ``"gaussian"``: Gaussian of FWHM = width) is convolved with the
    Gaussian PSF (σ = ``blur_px``) and with the projection of the square pixel footprint onto
    the normal (two boxes of widths |cos|, |sin| of the fiber angle).  Normalised to a peak of 1.
    """
    d_px = np.asarray(d_px, float)
    r = 0.5 * width_px
    step = 0.01
    half = r + 6.0 * blur_px + 3.0
    t = np.arange(-half, half + step / 2, step)
    if profile == "cylinder":
        chord = 2.0 * np.sqrt(np.clip(r * r - t * t, 0.0, None))
        mu = 1.0 / max(r, 1e-9)
        p = (1.0 - np.exp(-mu * chord)) / (1.0 - np.exp(-2.0))
    elif profile == "bar":
        p = (np.abs(t) <= r).astype(float)
    elif profile == "gaussian":
        s = width_px / 2.3548
        p = np.exp(-0.5 * (t / s) ** 2)
    else:
        raise ValueError(f"unknown profile {profile!r}")
    kernels = []
    if blur_px > 0:
        tk = np.arange(-5 * blur_px, 5 * blur_px + step / 2, step)
        kernels.append(np.exp(-0.5 * (tk / blur_px) ** 2))
    for w in (abs(np.cos(angle_rad)), abs(np.sin(angle_rad))):
        nbox = int(round(w / step))
        if nbox > 1:
            kernels.append(np.ones(nbox))
    for kern in kernels:
        p = np.convolve(p, kern / kern.sum(), mode="same")
    p = p / p.max()
    return np.interp(np.abs(d_px), t[t >= 0], p[t >= 0], right=0.0)


def _nearest_on_graph(spline, u, v, length):
    """Foot point x and signed distance of (u, v) to the graph ζ(x), ζ ≡ 0 outside [0, L]."""
    x = np.clip(u, 0.0, length)
    for _ in range(4):
        xc = np.clip(x, 0.0, length)
        z, z1, z2 = spline(xc), spline(xc, 1), spline(xc, 2)
        inside = (x >= 0) & (x <= length)
        z1 = np.where(inside, z1, 0.0)
        z2 = np.where(inside, z2, 0.0)
        z = np.where(inside, z, 0.0)
        f = (x - u) + (z - v) * z1
        fp = 1.0 + z1 * z1 + (z - v) * z2
        x = x - f / fp
    xc = np.clip(x, 0.0, length)
    inside = (x >= 0) & (x <= length)
    z = np.where(inside, spline(xc), 0.0)
    z1 = np.where(inside, spline(xc, 1), 0.0)
    # signed distance along the local normal of the graph (positive on the +ζ side)
    d = ((v - z) - (u - x) * z1) / np.sqrt(1.0 + z1 * z1)
    return x, d


def _fiber_layer(shape, truth: FiberTruth, blur_px, profile):
    """Absorbance map (0..1) of one fiber, computed only inside its bounding band."""
    h, w = shape
    pts = truth.points_px
    margin = 0.5 * truth.width_px + 6.0 * blur_px + 4.0
    x0 = max(int(np.floor(pts[:, 0].min() - margin)), 0)
    x1 = min(int(np.ceil(pts[:, 0].max() + margin)) + 1, w)
    y0 = max(int(np.floor(pts[:, 1].min() - margin)), 0)
    y1 = min(int(np.ceil(pts[:, 1].max() + margin)) + 1, h)
    layer = np.zeros(shape)
    if x1 <= x0 or y1 <= y0:
        return layer
    yy, xx = np.mgrid[y0:y1, x0:x1]
    u, v = truth.to_chord(np.column_stack([xx.ravel(), yy.ravel()]))
    # cheap pre-selection with the vertical offset, exact geometry only near the fiber
    zeta_u = np.interp(u, truth.x_px, truth.zeta_px, left=0.0, right=0.0)
    near = np.abs(v - zeta_u) < margin * 2.0
    near &= (u > -margin) & (u < truth.length_px + margin)
    idx = np.flatnonzero(near)
    xf, d = _nearest_on_graph(truth._spline(), u[idx], v[idx], truth.length_px)
    prof = cross_profile(d, truth.width_px, blur_px, profile=profile, angle_rad=truth.angle_rad)
    # flat-cut ends blurred by the PSF and the pixel box: the end is the half-intensity point
    se = np.sqrt(blur_px**2 + 1.0 / 12.0)
    # beyond the end the foot point sticks to the end: use the overshoot along the chord
    over = np.where(u[idx] < 0, u[idx], np.where(u[idx] > truth.length_px, u[idx], xf))
    along = 0.5 * (erf(over / (_SQRT2 * se)) - erf((over - truth.length_px) / (_SQRT2 * se)))
    flat = np.zeros(u.size)
    flat[idx] = prof * along
    layer[y0:y1, x0:x1] = flat.reshape(yy.shape)
    return layer


def render_fiber_image(
    shape,
    fibers,
    *,
    blur_px=0.7,
    profile="cylinder",
    contrast=0.5,
    background=0.75,
    gradient=0.2,
    vignetting=0.1,
    polarity="dark",
    full_well_e=20000.0,
    read_noise_e=10.0,
    bit_depth=8,
    jpeg_quality=None,
    n_dust=0,
    n_blobs=0,
    colour=False,
    pixel_size_m=5e-6,
    rng=None,
) -> SynthImage:
    """Render given fibers (FiberTruth) into a noisy camera image.

    Parameters
    ----------
    shape : (int, int)
        Image height and width in pixels.
    fibers : sequence of FiberTruth
    blur_px : float
        Gaussian PSF σ (px).
    profile : {"cylinder", "bar", "gaussian"}
    contrast : float
        Fractional absorbance at the fiber centre (0..1).
    background : float
        Mean illumination, fraction of full scale.
    gradient, vignetting : float
        Linear illumination gradient (fraction across the image, random direction) and
        radial fall-off at the corners.
    polarity : {"dark", "light"}
        Dark fiber on a light background, or the reverse.
    full_well_e, read_noise_e : float
        Electrons at full scale (sets the shot noise) and read noise (electrons rms).
    bit_depth : {8, 16}
    jpeg_quality : int, optional
        Encode as JPEG at this quality (8-bit only); ``image`` is then the decoded JPEG.
    n_dust, n_blobs : int
        Dust specks (σ 0.5–2.5 px) and larger blobs (radius 8–25 px), placed away from fibers.
    colour : bool
        Write a 3-channel BGR image with a slight tint.
    pixel_size_m : float
    rng : numpy.random.Generator or int, optional

    Returns
    -------
    SynthImage
    """
    rng = np.random.default_rng(rng)
    h, w = shape
    absorb = np.zeros(shape)
    transmit = np.ones(shape)
    for f in fibers:
        layer = _fiber_layer(shape, f, blur_px, profile)
        transmit *= 1.0 - contrast * layer
        absorb = np.maximum(absorb, layer)
    occupied = absorb > 1e-3
    if n_dust or n_blobs:
        occupied = cv2.dilate(occupied.astype(np.uint8), np.ones((41, 41), np.uint8)) > 0
    yy, xx = np.mgrid[0:h, 0:w]
    for i in range(int(n_dust) + int(n_blobs)):
        blob = i >= n_dust
        for _ in range(100):
            cx, cy = rng.uniform(0, w - 1), rng.uniform(0, h - 1)
            if not occupied[int(cy), int(cx)]:
                break
        rad = rng.uniform(8, 25) if blob else rng.uniform(0.5, 2.5)
        depth = rng.uniform(0.3, 0.9)
        r0 = int(np.ceil(4 * rad + 3))
        sy = slice(max(int(cy) - r0, 0), min(int(cy) + r0 + 1, h))
        sx = slice(max(int(cx) - r0, 0), min(int(cx) + r0 + 1, w))
        rr = np.hypot(xx[sy, sx] - cx, yy[sy, sx] - cy)
        if blob:  # irregular disk with soft edge
            ang = np.arctan2(yy[sy, sx] - cy, xx[sy, sx] - cx)
            rim = rad * (1 + 0.2 * np.sin(3 * ang + rng.uniform(0, 6)))
            spot = 0.5 * (1 - erf((rr - rim) / (_SQRT2 * max(blur_px, 0.5))))
        else:
            spot = np.exp(-0.5 * (rr / rad) ** 2)
        transmit[sy, sx] *= 1.0 - depth * spot
    theta = rng.uniform(0, 2 * np.pi)
    X = (xx / max(w - 1, 1) - 0.5) * np.cos(theta) + (yy / max(h - 1, 1) - 0.5) * np.sin(theta)
    R2 = (xx / max(w - 1, 1) - 0.5) ** 2 + (yy / max(h - 1, 1) - 0.5) ** 2
    illum = background * (1.0 + gradient * X - vignetting * 2.0 * R2)
    if polarity == "dark":
        intensity = illum * transmit
    elif polarity == "light":
        # a light fiber on a dark background: scattered light ∝ (1 − transmission)
        intensity = illum * (0.15 + (1.0 - transmit))
    else:
        raise ValueError(f"polarity must be 'dark' or 'light', got {polarity!r}")
    electrons = rng.poisson(np.clip(intensity, 0, None) * full_well_e).astype(float)
    electrons += rng.normal(0.0, read_noise_e, size=electrons.shape)
    noise_sigma = np.sqrt(background * full_well_e + read_noise_e**2) / full_well_e
    if bit_depth not in (8, 16):
        raise ValueError("bit_depth must be 8 or 16")
    top = 2**bit_depth - 1
    dn = np.clip(np.round(electrons / full_well_e * top), 0, top)
    img = dn.astype(np.uint8 if bit_depth == 8 else np.uint16)
    if colour:
        tint = np.array([0.92, 1.0, 0.97])  # B, G, R gains
        img = np.clip(np.round(dn[..., None] * tint), 0, top).astype(img.dtype)
    encoded = None
    if jpeg_quality is not None:
        if bit_depth != 8:
            raise ValueError("JPEG is 8-bit only")
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        encoded = buf.tobytes()
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    bg_level = background if polarity == "dark" else background * 0.15
    return SynthImage(
        image=img,
        fibers=tuple(fibers),
        pixel_size_m=pixel_size_m,
        noise_sigma=float(noise_sigma),
        contrast=float(contrast) if polarity == "dark" else float(contrast / 0.15),
        background=float(bg_level),
        encoded=encoded,
    )


def make_fiber(
    amplitudes_px,
    length_px,
    *,
    start_px,
    angle_rad,
    width_px,
    pixel_size_m,
    image_shape=None,
    _shape=None,
) -> FiberTruth:
    """Build a FiberTruth from chord-frame amplitudes (px) and its placement in the image."""
    amplitudes_px = np.asarray(amplitudes_px, float)
    if _shape is None:
        _shape = chord_shape_px(amplitudes_px, length_px)
    x, zeta = _shape
    start = np.asarray(start_px, float)
    end = start + length_px * np.array([np.cos(angle_rad), np.sin(angle_rad)])
    truth = FiberTruth(
        amplitudes_m=amplitudes_px * pixel_size_m,
        length_m=length_px * pixel_size_m,
        length_px=float(length_px),
        width_px=float(width_px),
        start_px=start,
        end_px=end,
        angle_rad=float(angle_rad),
        pixel_size_m=float(pixel_size_m),
        x_px=x,
        zeta_px=zeta,
    )
    if image_shape is not None:
        h, w = image_shape
        p = truth.points_px
        r = 0.5 * width_px + 2.0
        touches = (p[:, 0].min() - r < 0) | (p[:, 1].min() - r < 0)
        touches |= (p[:, 0].max() + r > w - 1) | (p[:, 1].max() + r > h - 1)
        truth = FiberTruth(**{**truth.__dict__, "touches_border": bool(touches)})
    return truth


def chord_shape_px(amplitudes_px, length_px, step_px=0.5):
    """Dense chord-frame samples (x, ζ) in px of ζ = Σ a_k Φ_k(x/L)."""
    amplitudes_px = np.asarray(amplitudes_px, float)
    x = np.linspace(0.0, length_px, int(np.ceil(length_px / step_px)) + 1)
    return x, amplitudes_px @ clamped_modes(x / length_px, amplitudes_px.size)


def snippet_shape_px(parent_amplitudes_px, parent_length_px, step_px=0.5):
    """The middle third of the clamped shape ζ = Σ a_k Φ_k(x/L_p) (amplitudes in px, chord
    L_p px) in the snippet's own chord frame.

    A piece cut out of a longer fiber: its ends are where the cut fell, so ζ(0) = ζ(L) = 0
    (the chord) but its end slopes are of the size of its own slopes, as a fiber lying free
    has them.

    Returns
    -------
    x_px, zeta_px : ndarray
        Uniform in x (spacing ``step_px`` or just below), from 0 to the snippet's chord
        length, ζ to the left of the direction of travel.
    """
    xp, zp = chord_shape_px(parent_amplitudes_px, parent_length_px, step_px=step_px)
    cut = (xp >= parent_length_px / 3.0) & (xp <= 2.0 * parent_length_px / 3.0)
    pts = np.column_stack([xp[cut], zp[cut]])
    d = pts[-1] - pts[0]
    e = d / np.hypot(*d)
    rel = pts - pts[0]
    u, v = rel @ e, rel @ np.array([-e[1], e[0]])  # along the chord, and to its left (+ζ)
    length = float(u[-1])
    x = np.linspace(0.0, length, int(np.ceil(length / step_px)) + 1)
    zeta = CubicSpline(u, v)(x)
    zeta[0] = zeta[-1] = 0.0
    return x, zeta


def synth_image(
    *,
    shape=(800, 3000),
    n_fibers=1,
    length_px=2600.0,
    width_px=4.0,
    alpha=3.0,
    zeta_rms_px=None,
    slope_rms=0.05,
    n_modes=300,
    amplitudes_px=None,
    angle_rad=None,
    max_tilt_rad=np.pi,
    touch_border=False,
    pixel_size_m=5e-6,
    seed=0,
    ends="clamped",
    **render,
) -> SynthImage:
    """One synthetic photo of ``n_fibers`` well-separated PLD fibers with exact truth.

    Parameters
    ----------
    shape : (int, int)
        Image (height, width) in pixels.
    n_fibers : int
    length_px : float or (float, float)
        Chord length, or a range to draw each fiber's length from uniformly.
    width_px : float
        Fiber diameter (px).
    alpha : float
        PLD exponent of the shapes.
    zeta_rms_px : float, optional
        ⟨ζ0²⟩^½ in pixels; by default chosen so that the rms slope is ``slope_rms``.
    slope_rms : float
        Target ⟨ζ0'²⟩^½ when ``zeta_rms_px`` is not given (small-slope regime at any α).
    n_modes : int
        Modes in the synthetic shape.
    amplitudes_px : array_like, optional
        Explicit chord-frame amplitudes (px) used for every fiber instead of random PLD ones.
    angle_rad : float, optional
        Chord direction of the first fiber; random when omitted.
    max_tilt_rad : float
        Further fibers deviate from the first one's direction by at most this.
    touch_border : bool
        Let the first fiber run past the left/top image edge.
    pixel_size_m : float
    seed : int
        Seeds everything (shapes, placement, noise).
    ends : {"clamped", "free"}
        ``"clamped"``: each shape is Σ a_k Φ_k, whose ends are held (ζ = ζ' = 0).
        ``"free"``: each shape is the middle third of a PLD fiber three times as long, in its
        own chord frame — a snippet lying free, with end slopes of the size of its own slopes
        (:func:`snippet_shape_px`); its ``amplitudes_m`` are its projection on the clamped
        modes, and its spectrum follows the same α from the fourth free mode on.
    **render
        Passed to :func:`render_fiber_image` (blur_px, profile, contrast, noise, JPEG, dust …).

    Returns
    -------
    SynthImage
    """
    if ends not in ("clamped", "free"):
        raise ValueError(f"ends must be 'clamped' or 'free', got {ends!r}")
    if ends == "free" and amplitudes_px is not None:
        raise ValueError("amplitudes_px are clamped-mode amplitudes: they need ends='clamped'")
    rng = np.random.default_rng(seed)
    h, w = shape
    fibers = []
    base_angle = rng.uniform(-np.pi, np.pi) if angle_rad is None else float(angle_rad)
    occupied = np.zeros(shape, bool)
    for i in range(int(n_fibers)):
        lo, hi = np.broadcast_to(np.asarray(length_px, float), (2,))
        L = rng.uniform(lo, hi) if hi > lo else lo
        if ends == "free":
            parent = 3.0 * L
            zr = (_zeta_rms_for_slope(parent, alpha, slope_rms, 3 * n_modes)
                  if zeta_rms_px is None else zeta_rms_px)  # fmt: skip
            dense = snippet_shape_px(pld_amplitudes_px(parent, alpha, zr, 3 * n_modes, rng),
                                     parent)
            L = float(dense[0][-1])
            amps = project(dense[0], dense[1], n_modes, spline_degree=3)
        elif amplitudes_px is None:
            zr = (
                _zeta_rms_for_slope(L, alpha, slope_rms, n_modes)
                if zeta_rms_px is None
                else zeta_rms_px
            )
            amps = pld_amplitudes_px(L, alpha, zr, n_modes, rng)
            dense = chord_shape_px(amps, L)
        else:
            amps = np.asarray(amplitudes_px, float)
            dense = chord_shape_px(amps, L)
        wiggle = np.abs(dense[1]).max()
        pad = 0.5 * width_px + 8.0
        for _attempt in range(2000):
            ang = base_angle if i == 0 else base_angle + rng.uniform(-1, 1) * max_tilt_rad
            if i == 0 and angle_rad is None and _attempt > 0:
                ang = base_angle = rng.uniform(-np.pi, np.pi)
            e = np.array([np.cos(ang), np.sin(ang)])
            if i == 0 and touch_border:
                start = np.array([-0.1 * L * abs(e[0]) - 5, -0.1 * L * abs(e[1]) - 5])
                start = np.where(e >= 0, start, np.array([w - 1, h - 1]) - start)
            else:
                # centre drawn so that the whole fiber (with its wiggles) is inside
                ext = 0.5 * L * np.abs(e) + wiggle * np.abs(e[::-1]) + pad
                room = np.array([w - 1, h - 1]) - 2 * ext
                if np.any(room <= 0):
                    continue
                centre = ext + rng.uniform(0, 1, 2) * room
                start = centre - 0.5 * L * e
            f = make_fiber(
                amps, L, start_px=start, angle_rad=ang, width_px=width_px,
                pixel_size_m=pixel_size_m, image_shape=shape, _shape=dense,
            )  # fmt: skip
            if f.touches_border and not (i == 0 and touch_border):
                continue
            foot = _footprint(shape, f, 10.0 + 2 * width_px)
            if foot.sum() == 0 or np.any(foot & occupied):
                continue
            occupied |= foot
            fibers.append(f)
            break
        else:
            raise ValueError(f"could not place fiber {i} of length {L:.0f} px in a {h}×{w} image")
    return render_fiber_image(shape, fibers, pixel_size_m=pixel_size_m, rng=rng, **render)


def _zeta_rms_for_slope(L, alpha, slope_rms, n_modes):
    q, z = pld_spectrum(L, 1.0, alpha, 0, n_modes - 1)
    return slope_rms / np.sqrt(np.sum(z * q * q))


def cramer_rao_px(
    width_px,
    blur_px,
    *,
    contrast=0.5,
    background=0.75,
    full_well_e=20000.0,
    read_noise_e=10.0,
    profile="cylinder",
    angle_rad=0.0,
    half_width_px=None,
    n_phase=16,
) -> float:
    """Cramér–Rao bound (px) on the perpendicular position of one centerline point.

    The point owns the pixels of a 1-px strip across the fiber (points every 1 px of arc); the
    unknowns are centre, depth and local background (the model the centerline fit uses, but
    with the *true* rendered profile and the true per-pixel shot + read noise).  The bound is
    the rms over sub-pixel phases of the fiber relative to the pixel grid.
    """
    hw = half_width_px if half_width_px is not None else 0.5 * width_px + 3 * blur_px + 3.0
    var = []
    for phase in (np.arange(n_phase) + 0.5) / n_phase:
        t = np.arange(-np.ceil(hw) - 1, np.ceil(hw) + 2) + phase
        t = t[np.abs(t) <= hw]
        h = 1e-4
        p = cross_profile(t, width_px, blur_px, profile=profile, angle_rad=angle_rad)
        dp = (
            cross_profile(t + h, width_px, blur_px, profile=profile, angle_rad=angle_rad)
            - cross_profile(t - h, width_px, blur_px, profile=profile, angle_rad=angle_rad)
        ) / (2 * h)
        level = background * (1 - contrast * p)  # intensity, fraction of full scale
        noise2 = (level * full_well_e + read_noise_e**2) / full_well_e**2
        # d(intensity)/d(centre, depth, background) with intensity = b (1 − c p(t − t0))
        jac = np.column_stack([background * contrast * dp, -background * p, 1 - contrast * p])
        fisher = (jac / noise2[:, None]).T @ jac
        var.append(np.linalg.inv(fisher)[0, 0])
    return float(np.sqrt(np.mean(var)))


def _footprint(shape, f: FiberTruth, radius):
    h, w = shape
    mask = np.zeros(shape, np.uint8)
    p = np.round(f.points_px[::8]).astype(np.int32)
    cv2.polylines(mask, [p.reshape(-1, 1, 2)], False, 1, thickness=int(2 * radius + 1))
    return mask.astype(bool)
