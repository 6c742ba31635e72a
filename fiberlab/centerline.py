"""Fiber detection and sub-pixel centerlines in photos.

Two stages, both pure functions of arrays:

1. :func:`detect_fibers` — flatten the background (median of a block-averaged image), threshold
   the smoothed fractional contrast at a multiple of the robust noise (floored at the
   quantisation noise), label connected components, reject (with a reason) specks, blobs,
   objects shorter or wider than the settings and illumination steps, and
   *exclude* (with a reason) objects that run along the image border or are a straight edge
   spanning the frame (a wall, a ruler or slide edge, a shadow line), and fibers that touch the
   border, contain a closed loop or branch (touch or cross another fiber).  A hook or a curl
   that folds back along its chord is an open curve and is kept (its tangent angle is
   measured, :mod:`fiberlab.intrinsic`).  Each surviving fiber comes with a seed path: the
   longest path through its skeleton.
2. :func:`refine_centerline` — sub-pixel centerline by fitting the raw pixels across the fiber
   along the local normal, one strip of pixels per point: a Gaussian for thin fibers or an
   edge-blurred bar for thick ones, plus a local constant background.  The profile shape (width,
   blur) is fitted once per fiber from the pooled, aligned profiles; each point then has three
   free parameters (centre, depth, background).  Tangents are updated from the refined points
   and the fit repeated (``passes``).  Nothing is smoothed along the fiber: each point uses only
   the pixels whose projection on the tangent lies within ±spacing/2 of it, so the point errors
   are independent and the high-q spectrum is not filtered.  The ends are found to sub-pixel
   precision by fitting a blurred step to the longitudinal profile.

Coordinates: (x, y) in pixels with (0, 0) the centre of the top-left pixel, x to the right, y
down; the pixel of row i, column j is at (j, i).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numba import njit
from scipy import ndimage
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.special import erf, erfc

from . import validate
from .errors import InputError

__all__ = [
    "Candidate",
    "Detection",
    "Centerline",
    "flatten_background",
    "estimate_noise",
    "detect_fibers",
    "skeleton_longest_path",
    "refine_centerline",
    "extract_centerlines",
    "qc_overlay",
    "qc_notes",
    "QCNotes",
    "qc_figure",
    "short_reason",
    "infer_quantum",
]

_SQRT2 = math.sqrt(2.0)


# --------------------------------------------------------------------------------------------
# Detection
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Candidate:
    """One connected component of the thresholded image and what detection decided about it.

    Attributes
    ----------
    label : int
        Its value in :attr:`Detection.labels`.
    bbox : tuple of int
        (x0, y0, x1, y1), inclusive-exclusive, in pixels.
    area_px : int
    length_px : float
        Length of the skeleton's longest path (NaN when not computed).
    width_px : float
        area / length, a threshold-dependent width estimate.
    status : str
        ``"fiber"`` (measured), ``"excluded"`` (a fiber-like object that is not measured:
        it touches or runs along the image border, is a straight edge spanning the frame,
        crosses or branches, or hooks back) or ``"rejected"`` (not a fiber: speck, blob,
        too short or too wide, illumination step).
    reason : str
        Why it was excluded or rejected ("" for fibers).
    path_px : ndarray, shape (M, 2)
        Seed path (x, y) in image pixels, ordered end to end (empty when not computed).
    """

    label: int
    bbox: tuple
    area_px: int
    length_px: float
    width_px: float
    status: str
    reason: str
    path_px: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class Detection:
    """Output of :func:`detect_fibers`.

    Attributes
    ----------
    signal : ndarray
        Flattened fractional contrast, positive on fibers (e.g. 0.4 = 40 % darker than the
        local background for dark fibers).
    background : ndarray
        Estimated illumination in the input's units.
    noise_sigma : float
        Robust per-pixel noise of ``signal`` (:func:`estimate_noise` of the image relative to
        the background level, at least the quantisation noise).
    threshold : float
        Threshold applied to the smoothed signal.
    labels : ndarray of int32
        Connected-component labels (0 = background).
    candidates : tuple of Candidate
    """

    signal: np.ndarray = field(repr=False)
    background: np.ndarray = field(repr=False)
    noise_sigma: float
    threshold: float
    labels: np.ndarray = field(repr=False)
    candidates: tuple

    @property
    def fibers(self) -> list[Candidate]:
        """Candidates accepted for measurement."""
        return [c for c in self.candidates if c.status == "fiber"]

    @property
    def excluded(self) -> list[Candidate]:
        """Fiber-like candidates left out, each with its reason."""
        return [c for c in self.candidates if c.status == "excluded"]


def flatten_background(image, *, polarity="dark", scale_px=64):
    """Fractional contrast image: (B − I)/B for dark fibers, (I − B)/B for light ones.

    The background B is a degree-4 polynomial surface fitted to medians over blocks of about
    ``scale_px``/2 of a 4× block-averaged copy, plus the smoothed residual of those medians: a
    thin fiber or a speck covers a small fraction of every block, so B follows illumination
    gradients and vignetting (up to the borders) but not the fibers.
    Dividing (rather than subtracting) makes the contrast uniform under uneven illumination;
    it needs a background well above 0, so an image whose background level is ≤ 0, under
    :data:`MIN_BACKGROUND_FRACTION` of its robust range, or under 5 % of its median over more
    than 1 % of the image raises :class:`~fiberlab.errors.InputError` (a height map, a
    background-subtracted or a dark-field image with a black background, a black field stop).

    Parameters
    ----------
    image : ndarray, shape (H, W)
        Grey image (any positive scale).
    polarity : {"dark", "light"}
    scale_px : int
        Median window (px); must be several times the fiber width.

    Returns
    -------
    signal, background : ndarray, float32
    """
    # float32 is ample for contrast (~1e-7 relative) and halves the memory traffic
    img = np.asarray(image, dtype=np.float32)
    if img.ndim != 2:
        raise ValueError("image must be 2-D grey")
    h, w = img.shape
    # 4× block average, then medians over blocks of about scale_px (cheap, and a thin fiber
    # or a speck is a minority of every block)
    f = 4 if min(h, w) >= 64 else 1
    small = cv2.resize(img, (max(w // f, 1), max(h // f, 1)), interpolation=cv2.INTER_AREA)
    # blocks of about scale_px / 2, but at least 12 of them across the short side so that the
    # polynomial below is well determined
    b = max(2, min(int(round(scale_px / (2 * f))), min(small.shape) // 12))
    hs, ws = max(small.shape[0] // b, 1), max(small.shape[1] // b, 1)
    cut = small[: hs * b, : ws * b] if small.shape[0] >= b and small.shape[1] >= b else small
    if cut is small:
        hs, ws, b = small.shape[0], small.shape[1], 1
    blocks = cut.reshape(hs, b, ws, b).transpose(0, 2, 1, 3).reshape(hs, ws, b * b)
    med = np.median(blocks, -1).astype(np.float64)
    # A smooth polynomial (degree 4) carries the illumination trend right up to the borders,
    # where a smoothing filter would flatten a gradient and bias the contrast; the filtered
    # residual adds local detail.
    deg = 4 if min(hs, ws) >= 10 else (2 if min(hs, ws) >= 5 else 0)
    ys_ = np.linspace(-1, 1, hs)
    xs_ = np.linspace(-1, 1, ws)
    Ys = np.vander(ys_, deg + 1, increasing=True)
    Xs = np.vander(xs_, deg + 1, increasing=True)
    ii, jj = np.meshgrid(np.arange(deg + 1), np.arange(deg + 1), indexing="ij")
    keep = (ii + jj) <= deg
    design = (Ys[:, None, :, None] * Xs[None, :, None, :])[:, :, keep].reshape(hs * ws, -1)
    # Robust fit: blocks dominated by a blob or a dense cluster of fibers are outliers of a
    # smooth illumination; drop them (|residual| > 3 robust σ) and refit.
    target = med.ravel()
    use = np.ones(target.size, bool)
    for _ in range(4):
        d_use = design[use]
        # normal equations: a 15×15 solve (LAPACK's lstsq is needlessly slow at this size)
        coef = np.linalg.solve(d_use.T @ d_use, d_use.T @ target[use])
        r = target - design @ coef
        scale = 1.4826 * np.median(np.abs(r[use] - np.median(r[use])))
        scale = max(scale, 1e-3 * abs(float(np.median(target))), 1e-12)
        new_use = np.abs(r) < 3.0 * scale
        if new_use.sum() < 2 * design.shape[1] or np.array_equal(new_use, use):
            break
        use = new_use
    cmat = np.zeros((deg + 1, deg + 1))
    cmat[keep] = coef
    r = np.where(use, r, 0.0).reshape(hs, ws)
    resid = cv2.GaussianBlur(r, (0, 0), 0.7)
    # evaluate the polynomial at full resolution (separable: Y C Xᵀ); block i is centred on
    # full-resolution pixel (i + 1/2) f b − 1/2
    fb_y, fb_x = f * b, f * b
    yf = ((np.arange(h) + 0.5) / fb_y - 0.5) / max(hs - 1, 1) * 2 - 1
    xf = ((np.arange(w) + 0.5) / fb_x - 0.5) / max(ws - 1, 1) * 2 - 1
    vy = np.vander(yf, deg + 1, increasing=True).astype(np.float32)
    vx = np.vander(xf, deg + 1, increasing=True).astype(np.float32)
    background = vy @ cmat.astype(np.float32) @ vx.T
    # the residual on the block grid, bilinear to full resolution (cv2.resize uses the same
    # centre convention), edge-replicated over any remainder of the cut
    up = cv2.resize(
        resid.astype(np.float32), (ws * fb_x, hs * fb_y), interpolation=cv2.INTER_LINEAR
    )
    if up.shape != (h, w):
        up = cv2.copyMakeBorder(up, 0, h - up.shape[0], 0, w - up.shape[1], cv2.BORDER_REPLICATE)
    background += up
    _check_background(img, med, background)
    floor = max(float(np.median(med)) * 1e-3, 1e-12)
    safe = np.maximum(background, floor)
    if polarity == "dark":
        signal = (safe - img) / safe
    elif polarity == "light":
        signal = (img - safe) / safe
    else:
        raise ValueError(f"polarity must be 'dark' or 'light', got {polarity!r}")
    return signal, background


#: Background levels below this fraction of the image's robust range (0.1–99.9 %) count as
#: "near 0": the fractional contrast (B − I)/B is then dominated by the noise of B itself.
MIN_BACKGROUND_FRACTION = 0.02


def _check_background(img, block_medians, background):
    """Refuse images whose background is ≤ 0 or near 0 (InputError, see docs/images.md).

    The contrast is a *ratio* to the local background (what makes the threshold and the
    reported contrast independent of exposure, gradients and vignetting).  A ratio needs a
    positive background well above 0: a float height map, a background-subtracted or a
    dark-field image with a black background is not a bright-field photo, and dividing by a
    background ≈ 0 turns its noise into huge contrast (before this check: 18 % of such an image
    ended up in the detection mask, silently).
    """
    bmed = float(np.median(block_medians))
    sub = img[:: max(1, img.shape[0] // 400), :: max(1, img.shape[1] // 400)]
    lo, hi = (float(v) for v in np.percentile(sub, [0.1, 99.9]))
    span = hi - lo
    advice = (
        "the detection divides by the background (contrast = (B − I)/B), so it needs a "
        "bright-field photo with a positive background (dark fibers on a light background, "
        "or polarity='light' for light fibers on a dimmer but positive one); offset or invert "
        "a height map or background-subtracted image first"
    )
    if not bmed > 0:
        raise InputError(f"background level {bmed:.3g} is ≤ 0: {advice}")
    if bmed < MIN_BACKGROUND_FRACTION * span:
        raise InputError(
            f"background level {bmed:.3g} is near 0 ({100 * bmed / span:.2g} % of the image's "
            f"range {lo:.3g}..{hi:.3g}; at least {100 * MIN_BACKGROUND_FRACTION:g} % needed): "
            f"{advice}"
        )
    bsub = background[:: max(1, img.shape[0] // 400), :: max(1, img.shape[1] // 400)]
    low = float(np.mean(bsub < 0.05 * bmed))
    if low > 0.01:
        raise InputError(
            f"the background falls below 5 % of its median level {bmed:.3g} over "
            f"{100 * low:.0f} % of the image (a black mask or field stop, or not a bright-field "
            f"photo; crop it to the illuminated field): {advice}"
        )


def infer_quantum(image) -> float:
    """Grey-level step of an image: the lattice its distinct levels lie on.

    1/255 for 8-bit data scaled to [0, 1], 1/65535 for 16-bit, 1 for raw counts.  Where the
    levels form no lattice (float data, colour converted to grey) the result is the safe
    default of an 8-bit image of the same scale: 1/255 of max(1, 99.9th percentile of |I|).
    """
    img = np.asarray(image)
    sub = img[:: max(1, img.shape[0] // 250), :: max(1, img.shape[1] // 250)].astype(np.float64)
    top = float(np.percentile(np.abs(sub), 99.9)) if sub.size else 1.0
    default = max(1.0, top) / 255.0
    u = np.unique(sub[np.isfinite(sub)])
    if u.size < 2:
        return default
    q = float(np.min(np.diff(u)))
    k = (u - u[0]) / q
    if q > 0 and np.max(np.abs(k - np.round(k))) < 1e-3:
        return q
    return default


def estimate_noise(values, *, quantum=None, floor=0.0) -> float:
    """Robust per-pixel noise σ from neighbour differences, at least ``floor``.

    Differences of horizontal and of vertical neighbours cancel smooth structure (the
    illumination, the slow parts of the fibers); fibers and specks are a small fraction of the
    pixels, so a robust spread of the differences ignores them: σ = spread / √2, the spread
    being 1.4826 × MAD, or, when ``quantum`` is given and the differences lie on its lattice
    (integer grey levels), the interquartile range / 1.349 of the interpolated distribution
    (each level spread uniformly over its bin, that bin's variance q²/12 removed again).  The
    MAD of integer differences is itself an integer: it is exactly 0 for noise below about
    half a grey level and jumps to 1 level above; the interpolated quantiles follow the noise
    (within 20 % for σ ≥ 0.5 level, 2 % for σ ≥ 1).

    On a clipped (saturated) or noise-free background every difference is 0: ``floor`` (the
    quantisation noise, quantum/√12 in the units of ``values``) keeps a threshold built on the
    estimate meaningful.

    Parameters
    ----------
    values : ndarray, shape (H, W)
        The image, or any map with the same noise (e.g. the flattened contrast).
    quantum : float, optional
        Grey-level step of ``values`` (1/255 for 8-bit data scaled to [0, 1]).
    floor : float
        Lower bound of the result.
    """
    s = np.asarray(values, float)
    # ~1e5 differences of each kind are plenty (and keep this cheap on big images): every
    # step-th row with its right neighbours and with the row below it
    step = max(1, int(s.size // 100_000))
    top = s[: s.shape[0] - 1 : step]
    d = np.r_[np.diff(top, axis=1).ravel(), (s[1::step][: top.shape[0]] - top).ravel()]
    d = d[np.isfinite(d)]
    if d.size == 0:
        return float(floor)
    sigma = float(1.4826 * np.median(np.abs(d - np.median(d))) / _SQRT2)
    if quantum is not None and quantum > 0:
        k = d / quantum
        kr = np.round(k)
        if np.max(np.abs(k - kr)) < 1e-3 and np.ptp(kr) < 1e6:
            sigma = _lattice_sigma(kr.astype(np.int64)) * float(quantum)
    return float(max(sigma, float(floor)))


def _lattice_sigma(k) -> float:
    """σ per pixel from integer neighbour differences k (units of the grey-level step)."""
    kmin = int(k.min())
    counts = np.bincount(k - kmin).astype(float)
    p = counts / counts.sum()
    upper = np.cumsum(p)  # F at the top of each level's bin
    lower = upper - p

    def quantile(f):
        i = int(np.searchsorted(upper, f))  # first bin whose top reaches f
        return (i + kmin) - 0.5 + (f - lower[i]) / p[i]

    iqr = quantile(0.75) - quantile(0.25)
    var_d = (iqr / 1.349) ** 2 - 1.0 / 12.0  # remove the uniform spread put into each bin
    return math.sqrt(max(var_d, 0.0) / 2.0)


def _smoothing_gain(sigma_px) -> float:
    """σ of white noise after cv2.GaussianBlur(σ) relative to before (Σ k² of the 1-D kernel)."""
    if sigma_px <= 0:
        return 1.0
    k = cv2.getGaussianKernel(int(round(sigma_px * 8 + 1)) | 1, sigma_px, cv2.CV_64F).ravel()
    return float(np.sum(k * k))


def detect_fibers(
    image,
    *,
    polarity="dark",
    threshold_sigma=5.0,
    smooth_px=1.0,
    min_area_px=40,
    min_length_px=150.0,
    max_width_px=None,
    min_elongation=12.0,
    max_branch_px=None,
    background_scale_px=64,
    quantum=None,
    max_step_asymmetry=0.15,
) -> Detection:
    """Find fibers in a grey image and decide which can be measured.

    Parameters
    ----------
    image : ndarray, shape (H, W)
        Grey image, e.g. from :func:`fiberlab.io.images.read_image`.  Its background must be
        positive and well above 0 (a bright-field photo): otherwise :class:`InputError`.
    polarity : {"dark", "light"}
        Dark fibers on a light background (default) or the reverse.
    threshold_sigma : float
        Threshold on the Gaussian-smoothed contrast, in units of its robust noise.
    smooth_px : float
        σ of that smoothing (px), for detection only.
    min_area_px : int
        Smaller components are specks.
    min_length_px : float
        Minimum fiber length (px): components whose skeleton (longest path) is shorter are
        rejected.  ``[shapes] min_length`` (a length with units) divided by the pixel size.
    max_width_px : float, optional
        Maximum fiber width (px); a component whose mean width (area / skeleton length) is
        larger is rejected (a blob, a bundle).  ``[shapes] max_width`` / pixel size; default
        no limit.
    min_elongation : float
        Skeleton length / mean width below this is a blob, whatever its bounding box (a wavy
        or curled fiber covers little of it).
    max_branch_px : float, optional
        Longest side branch off the skeleton's main path tolerated as an end spur or noise;
        default max(3 × width, 10 px).  Longer branches mean a touching or crossing fiber.
    background_scale_px : int
        Window of :func:`flatten_background`.
    quantum : float, optional
        Grey-level step of the image, in its units (1/255 for an 8-bit image scaled to
        [0, 1]).  The noise estimate is at least the quantisation noise quantum/√12 (relative
        to the background), so that a clipped or noise-free background cannot give a zero
        noise and a threshold of ~0.  Default: :func:`infer_quantum` (the lattice of the
        distinct grey levels; 1/255 of the image's scale where they form none).
    max_step_asymmetry : float
        Reject a component whose contrast, averaged along it, differs between its two flanks
        by more than this fraction of its peak: a step in the illumination, not a line.

    Returns
    -------
    Detection
    """
    img = np.asarray(image)
    signal, background = flatten_background(img, polarity=polarity, scale_px=background_scale_px)
    q = infer_quantum(img) if quantum is None else float(quantum)
    if not q >= 0:
        raise ValueError("quantum must be >= 0")
    # quantisation noise in contrast units: step/√12 relative to the background level
    b_sub = background[:: max(1, img.shape[0] // 200), :: max(1, img.shape[1] // 200)]
    b_level = float(np.median(b_sub))
    # per-pixel noise of the image (lattice-aware, floored at the quantisation noise), as a
    # fraction of the background, i.e. in the units of the contrast
    noise = estimate_noise(img, quantum=q, floor=q / math.sqrt(12.0)) / b_level
    sm = cv2.GaussianBlur(signal, (0, 0), smooth_px) if smooth_px > 0 else signal
    sub = sm[:: max(1, sm.shape[0] // 300), :: max(1, sm.shape[1] // 300)]
    # the smoothed image's own spread (includes correlated noise and left-over illumination),
    # but never below what the per-pixel noise floor gives after the smoothing
    sm_noise = 1.4826 * float(np.median(np.abs(sub - np.median(sub))))
    sm_noise = max(sm_noise, noise * _smoothing_gain(smooth_px))
    threshold = float(np.median(sub) + threshold_sigma * sm_noise)
    mask = (sm > threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = img.shape
    cands = []
    empty = np.zeros((0, 2))
    for lab in range(1, n):
        x0, y0, bw, bh, area = (int(v) for v in stats[lab])
        bbox = (x0, y0, x0 + bw, y0 + bh)
        # an 8-connected curve of length ℓ has at least ℓ/√2 pixels: cheap speck test first
        if area < min_area_px or area < min_length_px / _SQRT2:
            why = f"speck ({area} px)"
            cands.append(Candidate(lab, bbox, area, np.nan, np.nan, "rejected", why, empty))
            continue
        crop = labels[y0 : y0 + bh, x0 : x0 + bw] == lab
        cands.append(
            _classify(
                crop,
                bbox,
                area,
                lab,
                (h, w),
                sm,
                mask,
                min_length_px,
                max_width_px,
                min_elongation,
                max_branch_px,
                max_step_asymmetry,
            )  # fmt: skip
        )
    return Detection(signal, background, noise, threshold, labels, tuple(cands))


def _elongation(length_px, area_px) -> float:
    """Skeleton length over mean width (area / length): ≈ ℓ/w for a fiber of any shape.

    (The bounding-box diagonal, used before, is short for a wavy or curled fiber: a 5 px wide,
    250 px long wavy hair came out as a "blob".)
    """
    # an object is at least as long as it is wide: a compact blob whose skeleton is one pixel
    # is length/width ≈ 1, not 0 (the report said "length/width 0.0")
    area = max(area_px, 1)
    length = max(float(length_px) if length_px > 0 else 0.0, float(np.sqrt(area)))
    return float(length * length / area)


#: An object lies *along* the border where its skeleton is within this many of its own (mask)
#: widths of an image edge.  The bound before, one width + 1 px, let a wall a little inside
#: the frame through as a fiber (an 8 px dark band 22 px from the left edge, mask width 13 px:
#: measured); three widths take in an object up to about 2.5 of its widths away from the
#: edge.  Whether a real fiber merely passes near an edge is for BORDER_RUN_FRACTION to say.
BORDER_NEAR_WIDTHS = 3.0
#: Floor of that distance (px), for masks narrower than 2 px (a sharp, thin line): a line
#: 5 px from the edge is along it whatever its width.  (Blurred as in fiberlab.synth, a 1 px
#: line already has a 6.4 px wide mask, hence a 19 px distance.)
BORDER_NEAR_MIN_PX = 6.0
#: "Over most of its length": an object whose skeleton runs along the border for more than
#: this fraction of its length is excluded as "border".  A real fiber that crosses near an
#: edge (an arc whose apex comes close, an end near the frame) does so over a short part: at
#: most 5 % for the demo's 30 fibers and 12 % for the 19 hairs of the two real scans.
BORDER_RUN_FRACTION = 0.5
#: A straight edge spanning the frame: along the line through the object's chord, the
#: detection mask (this object and whatever lies in line with it: an edge broken into pieces
#: by the threshold) stays in a band of ± this many widths (at least BORDER_NEAR_MIN_PX),
#: the object's own skeleton inside that band, and the mask comes within as many widths of
#: the frame at both ends.  A band one width wide across the whole frame is straight to
#: w / frame size (< 1 % for any fiber-like object), so no separate straightness bound is
#: needed, and a short piece of a rough edge (bowing 4–5 % over its own 200 px) still counts.
#: Straightness alone would not tell an edge from a fiber (the 8 straight hairs of
#: 027_demo_nocurv bow by 0.9–2.5 %, the demo's synthetic fibers by 0.3–2.7 %); reaching
#: the frame does.  One width: the demo's diagonal fibers leave 2.4 widths or more of their
#: line uncovered at one end (their ends come to 18 px of two edges); at two widths none of
#: its 30 is taken for an edge, at three widths one is.
SPAN_END_WIDTHS = 1.0
#: ...and the line must be dark along most of its length in the frame: at least this
#: fraction lies in the mask (the slide edge of a real section photo, broken in two by the
#: threshold: 100 %; the mask along a straight demo fiber's line: 56–95 %, but far from the
#: frame).
SPAN_MIN_COVER = 0.8

_EDGES = ("left", "top", "right", "bottom")


def _border_distance_px(width_px) -> float:
    """How close to an edge (px) an object of this mask width counts as "along" it."""
    return max(BORDER_NEAR_WIDTHS * float(width_px), BORDER_NEAR_MIN_PX)


def _edge_distances(points, shape):
    """Distances (px) of (x, y) points to the left, top, right and bottom edges: (N, 4)."""
    h, w = shape
    p = np.asarray(points, float).reshape(-1, 2)
    return np.column_stack([p[:, 0], p[:, 1], w - 1 - p[:, 0], h - 1 - p[:, 1]])


def _border_run(path_img, near_px, shape):
    """Length (px) of the path within ``near_px`` of the image border, and the edge (name)
    that most of that length runs along ("" when none)."""
    if len(path_img) < 2:
        return 0.0, ""
    d = _edge_distances(path_img, shape)
    near = d.min(axis=1) <= near_px
    seg = np.hypot(*np.diff(path_img, axis=0).T)
    both = near[1:] & near[:-1]
    run = float(np.sum(seg[both]))
    if run <= 0:
        return 0.0, ""
    nearest = np.argmin(d, axis=1)[1:][both]
    return run, _EDGES[int(np.bincount(nearest, weights=seg[both], minlength=4).argmax())]


def _frame_span(path_img, band_px, mask):
    """A nearly straight object's line across the frame, and how much of it the mask covers.

    The line is the one through the path's ends; the band is ± ``band_px`` around it; a
    position along the line is covered where any mask pixel lies in the band there.

    Returns
    -------
    None when the path itself leaves the band, else (cover, (gap_a_px, gap_b_px), (edge_a,
    edge_b), offset_px): the covered fraction of the line's length in the frame, the
    uncovered length at each end of it, the frame edges where the line enters and leaves,
    and the path's largest distance from the line.
    """
    if len(path_img) < 3:
        return None
    a = path_img[0]
    chord = path_img[-1] - a
    norm = float(np.hypot(*chord))
    if norm == 0:
        return None
    d = chord / norm
    nrm = np.array([-d[1], d[0]])
    offset = float(np.max(np.abs((path_img - a) @ nrm)))
    if offset > band_px:
        return None
    h, w = mask.shape
    t_lo, t_hi = -np.inf, np.inf
    for i, top in ((0, w - 1), (1, h - 1)):
        if abs(d[i]) > 1e-12:
            t1, t2 = sorted(((0.0 - a[i]) / d[i], (top - a[i]) / d[i]))
            t_lo, t_hi = max(t_lo, t1), min(t_hi, t2)
    t = np.arange(t_lo, t_hi + 1e-9, 1.0)
    u = np.arange(-band_px, band_px + 1e-9, 1.0)
    xy = a + t[:, None, None] * d + u[None, :, None] * nrm
    xi, yi = np.rint(xy[..., 0]).astype(np.intp), np.rint(xy[..., 1]).astype(np.intp)
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    hit = np.zeros(xi.shape, bool)
    hit[inside] = mask[yi[inside], xi[inside]] > 0
    covered = np.flatnonzero(hit.any(axis=1))
    if covered.size == 0:
        return None
    gaps = (float(covered[0]), float(t.size - 1 - covered[-1]))
    ends = (int(np.argmin(_edge_distances(a + tt * d, (h, w))[0])) for tt in (t[0], t[-1]))
    edges = tuple(_EDGES[i] for i in sorted(ends))  # "left to right", whichever way it runs
    return covered.size / t.size, gaps, edges, offset


def _flank_asymmetry(sm, path_img, width):
    """(left − right flank) / peak of the contrast profile across a path, averaged along it.

    Profiles across the path (every ~3 px of its middle 80 %) are sampled on the smoothed
    contrast and their median taken; the peak is its maximum within half a width of the
    path, the flanks the medians beyond width/2 + 3 px on either side up to
    max(2 w, w/2 + 8).  A fiber (a line) has both flanks at the background level: ≈ 0.  The
    band that a brightness step leaves in the contrast has one flank on the plateau and the
    other on the far side of the step: 0.5–1.  NaN when too short or a flank is outside the
    image.
    """
    n = len(path_img)
    if n < 20:
        return float("nan")
    idx = np.arange(int(0.1 * n), int(0.9 * n), 3)
    k = max(3, int(round(width)))
    a = path_img[np.clip(idx + k, 0, n - 1)] - path_img[np.clip(idx - k, 0, n - 1)]
    a /= np.maximum(np.hypot(a[:, 0], a[:, 1]), 1e-12)[:, None]
    nrm = np.column_stack([-a[:, 1], a[:, 0]])
    reach = max(2.0 * width, 0.5 * width + 8.0)
    t = np.linspace(-reach, reach, 49)
    xy = path_img[idx][:, None, :] + t[None, :, None] * nrm[:, None, :]
    v = ndimage.map_coordinates(sm, [xy[..., 1].ravel(), xy[..., 0].ravel()], order=1,
                                mode="constant", cval=np.nan).reshape(xy.shape[:2])  # fmt: skip
    good = np.all(np.isfinite(v), axis=1)
    if good.sum() < 5:
        return float("nan")
    prof = np.median(v[good], axis=0)
    peak = float(np.max(prof[np.abs(t) <= 0.5 * width + 1.0]))
    left = float(np.median(prof[t <= -(0.5 * width + 3.0)]))
    right = float(np.median(prof[t >= 0.5 * width + 3.0]))
    if not peak > 0:
        return float("nan")
    return (left - right) / peak


def _classify(crop, bbox, area, lab, shape, sm, mask, min_length_px, max_width_px,
              min_elongation, max_branch_px, max_step_asymmetry) -> Candidate:  # fmt: skip
    x0, y0, x1, y1 = bbox
    h, w = shape
    filled = _fill_holes(crop)
    holes = filled & ~crop
    hole_area = int(holes.sum())
    path, skel, branch = skeleton_longest_path(filled)
    length = float(np.sum(np.hypot(*np.diff(path, axis=0).T))) if len(path) > 1 else 0.0
    width = area / max(length, 1.0)
    path_img = path + np.array([x0, y0], float)

    def make(status, reason):
        return Candidate(lab, bbox, area, length, width, status, reason, path_img)

    # --- not fibers (rejected)
    elong = _elongation(length, area)
    if length < min_length_px:
        if elong < 4.0:  # compact: a dust blob rather than a piece of fiber
            return make("rejected", f"blob (length/width {elong:.1f}, {area} px)")
        return make("rejected", f"too short ({length:.0f} px < min_length_px {min_length_px:g})")
    if elong < min_elongation:
        return make(
            "rejected",
            f"blob (not elongated: length/width {elong:.1f} < {min_elongation:g})",
        )
    if max_width_px is not None and width > max_width_px:
        return make("rejected", f"too wide ({width:.1f} px > max_width_px {max_width_px:g})")
    # the step test first, wherever the object lies: a flank outside the image gives NaN and
    # passes, so a band that hugs the border goes on to the border rule below
    asym = _flank_asymmetry(sm, path_img, width)
    if abs(asym) > max_step_asymmetry:
        return make(
            "rejected",
            f"illumination step: contrast profile is a step, not a line (flanks differ by "
            f"{100 * abs(asym):.0f} % of the peak)",
        )
    # --- setup artefacts at the border (excluded: drawn and named, never measured)
    near_px = _border_distance_px(width)
    run, edge = _border_run(path_img, near_px, shape)
    if run > BORDER_RUN_FRACTION * length:
        return make(
            "excluded",
            f"runs along the image border: {run:.0f} of its {length:.0f} px lie within "
            f"{near_px:.0f} px ({BORDER_NEAR_WIDTHS:g} widths) of the {edge} edge (a wall, "
            "frame, slide or scan edge, or a fiber that may go on out of the frame)",
        )
    end_px = max(SPAN_END_WIDTHS * width, BORDER_NEAR_MIN_PX)
    span = _frame_span(path_img, end_px, mask)
    if span is not None and span[0] >= SPAN_MIN_COVER and max(span[1]) <= end_px:
        cover, _, (edge_a, edge_b), _ = span
        return make(
            "excluded",
            f"straight edge spanning the frame: with what lies in line with it, within "
            f"{end_px:.0f} px of a straight line from the {edge_a} to the {edge_b} edge, "
            f"{100 * cover:.0f} % of the way dark (a wall, a ruler or slide edge, a shadow "
            "line, or a taut fiber longer than the frame)",
        )
    # --- fibers that cannot be measured reliably (excluded)
    if x0 <= 0 or y0 <= 0 or x1 >= w or y1 >= h:
        return make("excluded", "touches the image border (an end may be cut off)")
    # a closed loop leaves a hole far larger than noise pinholes inside a thick fiber
    if hole_area > max(4.0 * width * width, 25.0):
        return make("excluded", f"crosses itself (closed loop enclosing {hole_area} px)")
    limit = max(3.0 * width, 10.0) if max_branch_px is None else max_branch_px
    if branch > limit:
        return make(
            "excluded",
            f"branched skeleton (side branch {branch:.0f} px > {limit:.0f} px): touches or "
            "crosses another fiber or itself",
        )
    # a hook or a curl that folds back along its chord is an open curve like any other: its
    # tangent angle is measured (fiberlab.intrinsic), only its chord-frame ζ0(x) is not
    return make("fiber", "")


def _fill_holes(mask):
    """Binary hole filling: flood the background from outside (cv2, faster than ndimage)."""
    h, w = mask.shape
    pad = np.zeros((h + 2, w + 2), np.uint8)
    pad[1:-1, 1:-1] = mask
    flood = pad.copy()
    cv2.floodFill(flood, np.zeros((h + 4, w + 4), np.uint8), (0, 0), 2)
    return (flood != 2)[1:-1, 1:-1]


def skeleton_longest_path(mask):
    """Longest path through the skeleton of a binary mask (the seed of a centerline).

    Parameters
    ----------
    mask : ndarray of bool, shape (H, W)

    Returns
    -------
    path : ndarray, shape (M, 2)
        (x, y) of the skeleton pixels along the longest geodesic path, end to end.
    skeleton : ndarray of bool
    longest_branch_px : float
        Geodesic length of the longest skeleton branch hanging off that path (0 for a clean
        curve): end spurs are short, a touching or crossing fiber gives a long one.
    """
    from skimage.morphology import skeletonize

    # scikit-image before 0.23 refuses a view (a crop of the photo) that is not C-contiguous
    skel = skeletonize(np.ascontiguousarray(mask, bool))
    ys, xs = np.nonzero(skel)
    m = xs.size
    if m == 0:
        return np.zeros((0, 2)), skel, 0.0
    if m == 1:
        return np.array([[xs[0], ys[0]]], float), skel, 0.0
    index = -np.ones(skel.shape, np.int64)
    index[ys, xs] = np.arange(m)
    rows, cols, wts = [], [], []
    hh, ww = skel.shape
    for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
        yy, xx = ys + dy, xs + dx
        ok = (yy < hh) & (xx >= 0) & (xx < ww)
        nb = np.full(m, -1)
        nb[ok] = index[yy[ok], xx[ok]]
        good = nb >= 0
        rows.append(np.arange(m)[good])
        cols.append(nb[good])
        wts.append(np.full(good.sum(), math.hypot(dx, dy)))
    r, c, wv = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
    graph = coo_matrix((np.r_[wv, wv], (np.r_[r, c], np.r_[c, r])), shape=(m, m)).tocsr()
    ncomp, comp = connected_components(graph, directed=False)
    if ncomp > 1:  # keep the largest skeleton piece
        big = np.argmax(np.bincount(comp))
        keep = np.flatnonzero(comp == big)
        graph = graph[keep][:, keep]
        xs, ys = xs[keep], ys[keep]
        m = keep.size
    d0 = dijkstra(graph, indices=0)
    a = int(np.argmax(np.where(np.isfinite(d0), d0, -1)))
    da, pred = dijkstra(graph, indices=a, return_predecessors=True)
    b = int(np.argmax(np.where(np.isfinite(da), da, -1)))
    order = [b]
    while order[-1] != a:
        order.append(int(pred[order[-1]]))
    order = np.array(order[::-1])
    branch = 0.0
    if order.size < m:
        dpath = dijkstra(graph, indices=order, min_only=True)
        dpath = dpath[np.isfinite(dpath)]
        branch = float(dpath.max()) if dpath.size else 0.0
    return np.column_stack([xs[order], ys[order]]).astype(float), skel, branch


# --------------------------------------------------------------------------------------------
# Sub-pixel centerline
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Centerline:
    """Sub-pixel centerline of one fiber.

    Attributes
    ----------
    points_px : ndarray, shape (N, 2)
        Ordered (x, y) in image pixels; the first and last rows are the fitted ends.
    sigma_px : ndarray, shape (N,)
        1-σ uncertainty of each point perpendicular to the fiber (for the two ends, of the
        extrapolated lateral position).
    width_px : float
        Fitted bar width (``model == "bar"``) or Gaussian FWHM (``"gaussian"``).
    blur_px : float
        Fitted edge blur σ (bar) or Gaussian σ.
    model : str
        ``"bar"`` or ``"gaussian"``.
    contrast : float
        Median fitted profile depth (fraction of the background).
    noise_sigma : float
        Median per-pixel residual noise of the profile fits (same units as contrast).
    passes, half_width_px, spacing_px : int, float, float
        The knobs used.
    n_rejected_points : int
        Profile fits that failed (e.g. a speck on the fiber) and were dropped.
    end_sigma_along_px : (float, float)
        1-σ uncertainty of the two end positions along the fiber (blurred-step fit).
    """

    points_px: np.ndarray = field(repr=False)
    sigma_px: np.ndarray = field(repr=False)
    width_px: float
    blur_px: float
    model: str
    contrast: float
    noise_sigma: float
    passes: int
    half_width_px: float
    spacing_px: float
    n_rejected_points: int = 0
    end_sigma_along_px: tuple = (float("nan"), float("nan"))

    @property
    def snr(self) -> float:
        """Contrast / per-pixel noise."""
        return self.contrast / self.noise_sigma if self.noise_sigma > 0 else float("inf")

    @property
    def arc_length_px(self) -> float:
        """Polyline length through the points."""
        return float(np.sum(np.hypot(*np.diff(self.points_px, axis=0).T)))


@njit(cache=True)
def _gather(signal, px, py, ex, ey, half_width, spacing, kmax):
    """Pixels of each point's strip: |along| ≤ spacing/2, |across| ≤ half_width."""
    n = px.size
    hh, ww = signal.shape
    t_out = np.zeros((n, kmax))
    v_out = np.zeros((n, kmax))
    cnt = np.zeros(n, np.int64)
    r = int(math.ceil(half_width + spacing)) + 1
    for i in range(n):
        cx = int(round(px[i]))
        cy = int(round(py[i]))
        k = 0
        for yy in range(cy - r, cy + r + 1):
            if yy < 0 or yy >= hh:
                continue
            for xx in range(cx - r, cx + r + 1):
                if xx < 0 or xx >= ww:
                    continue
                dx = xx - px[i]
                dy = yy - py[i]
                a = dx * ex[i] + dy * ey[i]
                if abs(a) > 0.5 * spacing:
                    continue
                t = -dx * ey[i] + dy * ex[i]
                if abs(t) > half_width:
                    continue
                if k < kmax:
                    t_out[i, k] = t
                    v_out[i, k] = signal[yy, xx]
                    k += 1
        cnt[i] = k
    return t_out, v_out, cnt


def _profile_table(model, p1, p2, reach):
    """Profile g and g' tabulated every 1/200 px on [−reach, reach] (for the compiled fit)."""
    u = np.arange(-reach, reach + 0.0025, 0.005)
    g = _profile_np(u, model, p1, p2)
    if model == 0:
        dg = -u / (p1 * p1) * g
    else:
        hw, s = 0.5 * p1, p2
        c = 1.0 / (np.sqrt(2 * np.pi) * s * erf(hw / (_SQRT2 * s)))
        dg = c * (np.exp(-((u + hw) ** 2) / (2 * s * s)) - np.exp(-((u - hw) ** 2) / (2 * s * s)))
    return g, dg, float(-reach), 0.005


@njit(cache=True)
def _lookup(tab_g, tab_dg, u0, du, u):
    x = (u - u0) / du
    i = int(math.floor(x))
    if i < 0:
        return tab_g[0], 0.0
    if i >= tab_g.size - 1:
        return tab_g[-1], 0.0
    f = x - i
    return tab_g[i] + f * (tab_g[i + 1] - tab_g[i]), tab_dg[i] + f * (tab_dg[i + 1] - tab_dg[i])


def _fit_centres(t, v, cnt, model, p1, p2, max_iter, max_shift):
    """Per-strip Gauss–Newton fit of v = b + A g(t − c); returns c, A, b, (JᵀJ)⁻¹_cc, rss, ok."""
    reach = float(np.max(np.abs(t))) + max_shift + 1.0 if t.size else 1.0
    tab_g, tab_dg, u0, du = _profile_table(model, p1, p2, reach)
    return _fit_centres_kernel(t, v, cnt, tab_g, tab_dg, u0, du, max_iter, max_shift)


@njit(cache=True)
def _fit_centres_kernel(t, v, cnt, tab_g, tab_dg, u0, du, max_iter, max_shift):
    n = t.shape[0]
    c_out = np.zeros(n)
    a_out = np.zeros(n)
    b_out = np.zeros(n)
    var_out = np.full(n, np.inf)
    rss_out = np.zeros(n)
    ok = np.zeros(n, np.bool_)
    for i in range(n):
        m = cnt[i]
        if m < 6:
            continue
        # linear start at c = 0: least squares for (A, b)
        sg = 0.0
        sgg = 0.0
        sv = 0.0
        sgv = 0.0
        for j in range(m):
            g, _ = _lookup(tab_g, tab_dg, u0, du, t[i, j])
            sg += g
            sgg += g * g
            sv += v[i, j]
            sgv += g * v[i, j]
        det = m * sgg - sg * sg
        if det <= 0:
            continue
        A = (m * sgv - sg * sv) / det
        b = (sv - A * sg) / m
        c = 0.0
        good = A > 0
        for _it in range(max_iter):
            # normal equations for (c, A, b)
            h00 = h01 = h02 = h11 = h12 = h22 = 0.0
            r0 = r1 = r2 = 0.0
            for j in range(m):
                g, dg = _lookup(tab_g, tab_dg, u0, du, t[i, j] - c)
                res = v[i, j] - (b + A * g)
                j0 = -A * dg
                h00 += j0 * j0
                h01 += j0 * g
                h02 += j0
                h11 += g * g
                h12 += g
                h22 += 1.0
                r0 += j0 * res
                r1 += g * res
                r2 += res
            # 3x3 solve by cofactors
            c00 = h11 * h22 - h12 * h12
            c01 = -(h01 * h22 - h12 * h02)
            c02 = h01 * h12 - h11 * h02
            det3 = h00 * c00 + h01 * c01 + h02 * c02
            if not det3 > 0:
                good = False
                break
            c11 = h00 * h22 - h02 * h02
            c12 = -(h00 * h12 - h01 * h02)
            c22 = h00 * h11 - h01 * h01
            dc = (c00 * r0 + c01 * r1 + c02 * r2) / det3
            da = (c01 * r0 + c11 * r1 + c12 * r2) / det3
            db = (c02 * r0 + c12 * r1 + c22 * r2) / det3
            if dc > 0.5:
                dc = 0.5
            elif dc < -0.5:
                dc = -0.5
            c += dc
            A += da
            b += db
            var_out[i] = c00 / det3
            if abs(dc) < 1e-6:
                break
        if not good or not (A > 0) or abs(c) > max_shift or not math.isfinite(c):
            continue
        rss = 0.0
        for j in range(m):
            g, _ = _lookup(tab_g, tab_dg, u0, du, t[i, j] - c)
            rss += (v[i, j] - b - A * g) ** 2
        c_out[i] = c
        a_out[i] = A
        b_out[i] = b
        rss_out[i] = rss
        ok[i] = True
    return c_out, a_out, b_out, var_out, rss_out, ok


def _resample(path, spacing):
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.r_[0.0, np.cumsum(seg)]
    n = max(int(np.floor(s[-1] / spacing)), 1)
    si = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(si, s, path[:, 0]), np.interp(si, s, path[:, 1])])


def _extend(pts, span, length, spacing):
    n_ext = int(np.ceil(length / spacing))
    k = min(span * 2, len(pts) - 1)
    e0 = pts[0] - pts[k]
    e1 = pts[-1] - pts[-1 - k]
    e0, e1 = e0 / np.hypot(*e0), e1 / np.hypot(*e1)
    steps = spacing * np.arange(1, n_ext + 1)[:, None]
    return np.vstack([pts[0] + steps[::-1] * e0, pts, pts[-1] + steps * e1])


def _tangents(points, span):
    """Unit tangents by central differences over ±span points (the positions stay untouched)."""
    n = len(points)
    i = np.arange(n)
    lo = np.clip(i - span, 0, n - 1)
    hi = np.clip(i + span, 0, n - 1)
    d = points[hi] - points[lo]
    return d / np.hypot(d[:, 0], d[:, 1])[:, None]


def _profile_np(u, model, p1, p2):
    if model == 0:
        return np.exp(-0.5 * (u / p1) ** 2)
    s2 = _SQRT2 * p2
    return 0.5 * (erf((u + 0.5 * p1) / s2) - erf((u - 0.5 * p1) / s2)) / erf(0.5 * p1 / s2)


def _fit_shape(t, v, cnt, c, a, b, ok, width0, blur0):
    """Pooled profile shape (w, σ) from aligned, normalised strips; picks bar or Gaussian."""
    idx = np.flatnonzero(ok)
    if idx.size > 400:
        idx = idx[np.linspace(0, idx.size - 1, 400).astype(int)]
    mask = np.arange(t.shape[1])[None, :] < cnt[idx, None]
    tt = (t[idx] - c[idx, None])[mask]
    vv = ((v[idx] - b[idx, None]) / a[idx, None])[mask]

    def resid(p):
        amp, off, w, s = p
        return off + amp * _profile_np(tt, 1, max(w, 1e-3), s) - vv

    p0 = [1.0, 0.0, max(width0, 0.5), max(blur0, 0.4)]
    res = least_squares(resid, p0, bounds=([0.2, -1, 0.0, 0.3], [5, 1, 60, 20]), x_scale="jac")
    _, _, w, s = res.x
    if w < 1.2 * s:  # the bar is unresolved: a Gaussian with the same second moment
        return 0, float(np.sqrt(s * s + w * w / 12.0)), 0.0
    return 1, float(w), float(s)


def refine_centerline(
    signal,
    seed_path_px,
    *,
    passes=2,
    half_width_px=None,
    spacing_px=1.0,
    width_guess_px=4.0,
    fit_ends=True,
) -> Centerline:
    """Sub-pixel centerline from a seed path by cross-profile fits along the normals.

    Parameters
    ----------
    signal : ndarray, shape (H, W)
        Flattened contrast, fiber positive (:attr:`Detection.signal`).
    seed_path_px : ndarray, shape (M, 2)
        Ordered (x, y) seed points within about a pixel of the centerline (skeleton path).
    passes : int
        Fit passes; each re-fits the profile shape, the centres, then the tangents.  One pass
        starts from the staircase seed's tangents; the second uses the refined ones.
    half_width_px : float, optional
        Pixels up to this distance across the fiber enter each fit.  Default: fiber half
        width + 3 × blur + 2 px (enough background for the local level).
    spacing_px : float
        Arc spacing of the points.  Each point uses the pixels within ±spacing/2 along the
        fiber, so larger spacing gives fewer, more precise points (same information).
    width_guess_px : float
        Starting width for the shape fit (detection's area/length is a good one).
    fit_ends : bool
        Locate the two ends by a blurred-step fit along the end tangents.

    Returns
    -------
    Centerline
    """
    signal = np.ascontiguousarray(signal, dtype=np.float32)
    seed = np.asarray(seed_path_px, float)
    if seed.ndim != 2 or seed.shape[1] != 2 or len(seed) < 8:
        raise ValueError("seed path must be an (M >= 8, 2) array of (x, y)")
    if passes < 1:
        raise ValueError("passes must be >= 1")
    w0 = float(width_guess_px)
    # the skeleton forks into the corners of a flat end: drop about half a width at each end
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(seed, axis=0).T))]
    trim = 0.5 * w0 + 1.0
    keep = (arc >= trim) & (arc <= arc[-1] - trim)
    if keep.sum() >= 8:
        seed = seed[keep]
    win = max(5, int(round(2 * w0)) | 1)
    smooth = ndimage.uniform_filter1d(seed, win, axis=0, mode="nearest")
    pts = _resample(smooth, spacing_px)
    span = max(2, int(round(max(w0, 3.0) / spacing_px)))
    # the seed stops short of the ends (skeleton and trim): extend it straight along the end
    # tangents so that profile fits reach the true ends; strips past the end fail or come out
    # weak and are dropped below
    pts = _extend(pts, span, w0 + 6.0, spacing_px)
    tan = _tangents(pts, span)
    model, p1, p2 = 1, max(w0, 1.0), 0.8
    hw_user = half_width_px
    n_rej = 0
    for _pass in range(int(passes)):
        ext = (0.5 * p1 if model == 1 else 1.2 * p1) + 3.0 * (p2 if model == 1 else 0.0)
        hw = hw_user if hw_user is not None else ext + 2.0 + (0.0 if _pass else 1.0)
        kmax = int((2 * hw + 3) * (spacing_px + 2)) + 8
        t, v, cnt = _gather(
            signal, pts[:, 0], pts[:, 1], tan[:, 0], tan[:, 1], hw, spacing_px, kmax
        )
        # shape from the pooled profiles at the current positions, then centres with it fixed
        # (a few iterations suffice here: these centres only align the profiles for the shape)
        c, a, b, var, rss, ok = _fit_centres(t, v, cnt, model, p1, p2, 4, 0.5 * hw)
        if ok.sum() < 8:
            raise ValueError("profile fits failed along the whole fiber (no contrast?)")
        model, p1, p2 = _fit_shape(t, v, cnt, c, a, b, ok, p1 if model else 2.35 * p1, p2)
        c, a, b, var, rss, ok = _fit_centres(t, v, cnt, model, p1, p2, 12, 0.5 * hw)
        # weak fits (ends, specks on the fiber) are dropped rather than trusted
        med_a = np.median(a[ok]) if ok.any() else 0.0
        ok &= a > 0.5 * med_a
        # near an end the profile fades (blurred end face) and a slightly tilted strip sees it
        # asymmetrically: drop the fading points at both ends, the end fit replaces them
        strong = np.flatnonzero(ok & (a > 0.9 * med_a))
        if strong.size >= 8:
            ok[: strong[0]] = False
            ok[strong[-1] + 1 :] = False
        n_rej = int((~ok).sum())
        pts = pts[ok] + c[ok, None] * np.column_stack([-tan[ok, 1], tan[ok, 0]])
        dof = np.maximum(cnt[ok] - 3, 1)
        noise_i = rss[ok] / dof
        var_i = var[ok]
        amp_i = a[ok]
        tan = _tangents(pts, span)
        # within about a half width of an end the strips see the end face and bias the points
        # and hence the tangents: there, use the tangent just inside the end zone
        wid = p1 if model == 1 else 2.3548 * p1
        z = int(np.ceil((0.5 * wid + 2.0 * (p2 if model == 1 else p1) + 1.0) / spacing_px))
        if len(pts) > 4 * z + 8:
            tan[:z] = tan[z]
            tan[-z:] = tan[-z - 1]
        if len(pts) < 8:
            raise ValueError("too few valid profile fits")
    # per-point noise from a running median of the residual variance (smoothing the noise
    # estimate, not the positions)
    noise_loc = ndimage.median_filter(noise_i, size=min(31, len(noise_i) | 1), mode="nearest")
    sigma = np.sqrt(var_i * noise_loc)
    if fit_ends:
        e0, s0, a0, pts, sigma = _end(signal, pts, sigma, 0, model, p1, p2)
        e1, s1, a1, pts, sigma = _end(signal, pts, sigma, -1, model, p1, p2)
        pts = np.vstack([e0, pts, e1])
        sigma = np.r_[s0, sigma, s1]
        end_along = (a0, a1)
    else:
        end_along = (float("nan"), float("nan"))
    width = p1 if model == 1 else 2.3548 * p1
    return Centerline(
        points_px=pts,
        sigma_px=sigma,
        width_px=float(width),
        blur_px=float(p2 if model == 1 else p1),
        model="bar" if model == 1 else "gaussian",
        contrast=float(np.median(amp_i)),
        noise_sigma=float(np.sqrt(np.median(noise_loc))),
        passes=int(passes),
        half_width_px=float(hw),
        spacing_px=float(spacing_px),
        n_rejected_points=n_rej,
        end_sigma_along_px=end_along,
    )


def _end(signal, pts, sigma, which, model, p1, p2):
    """Fit a blurred step to the longitudinal profile at one end; trim points beyond it."""
    width = p1 if model == 1 else 2.3548 * p1
    blur = p2 if model == 1 else p1
    n_fit = min(len(pts) // 4, max(8, int(3 * width)))
    seg = pts[:n_fit] if which == 0 else pts[-n_fit:][::-1]
    tip = seg[0]
    d = seg[0] - seg[-1]
    e = d / np.hypot(*d)  # outward
    nrm = np.array([-e[1], e[0]])
    reach_out = width + 6.0 * blur + 8.0
    reach_in = max(3.0 * width, 8.0)
    tau = np.arange(-reach_in, reach_out, 0.5)
    half = 0.5 * width + 2.0 * blur + 0.5
    off = np.arange(-half, half + 1e-9, 0.5)
    # matched filter across the fiber: weight each normal offset by the fitted profile
    wgt = _profile_np(off, model, p1, p2) if model == 0 else _profile_np(off, 1, p1, p2)
    wgt = wgt / wgt.sum()
    xy = tip[None, None, :] + tau[:, None, None] * e + off[None, :, None] * nrm
    vals = ndimage.map_coordinates(signal, [xy[..., 1].ravel(), xy[..., 0].ravel()], order=1)
    prof = vals.reshape(len(tau), len(off)) @ wgt

    def resid(p):
        amp, base, t0, s = p
        return base + amp * 0.5 * erfc((tau - t0) / (_SQRT2 * s)) - prof

    amp0 = float(np.median(prof[tau < -1])) - float(np.median(prof[tau > reach_out - 6]))
    p0 = [max(amp0, 1e-3), float(np.median(prof[tau > reach_out - 6])), 0.0, max(blur, 0.5)]
    try:
        res = least_squares(resid, p0, x_scale="jac")
        t0 = float(res.x[2])
        jac = res.jac
        dof = max(len(tau) - 4, 1)
        # samples every 0.5 px along with bilinear interpolation: about 2 per independent pixel
        cov = np.linalg.inv(jac.T @ jac) * (2.0 * np.sum(res.fun**2) / dof)
        s_end = float(np.sqrt(max(cov[2, 2], 0.0)))
        if not (-reach_in < t0 < reach_out) or res.x[0] <= 0:
            raise ValueError
    except (ValueError, np.linalg.LinAlgError):
        t0, s_end = 0.0, float("nan")
    # Lateral position of the end: the end point fixes the chord, and a lateral error there
    # tilts it and leaks into every mode (∝ 1/β).  The last ~1.5 px before the end cannot be
    # measured across (the profile fades); extrapolate a weighted straight line through the
    # last max(w, 5) px.  (Compared on synthetic fibers: a quadratic over 8–16 px or a line
    # over 8 px had larger errors, because the shape itself can curve sharply near an end;
    # this choice is as good as the last point on noise and better on curved ends.)
    rel = (pts if which == 0 else pts[::-1]) - tip
    sig = sigma if which == 0 else sigma[::-1]
    tau_p, lat_p = rel @ e, rel @ nrm
    # the last max(w, 5) px before the end: along the end tangent *and* along the path (a
    # curled fiber has other parts of itself in the same half-plane)
    arc_p = np.r_[0.0, np.cumsum(np.hypot(*np.diff(rel, axis=0).T))]
    near = (tau_p >= -max(width, 5.0)) & (arc_p <= max(width, 5.0) + 2.0)
    lat, s_lat = 0.0, float(sig[0])
    if near.sum() >= 3:
        x_fit = tau_p[near] - t0
        wts = 1.0 / np.maximum(sig[near], 1e-6)
        design = np.column_stack([np.ones(x_fit.size), x_fit]) * wts[:, None]
        coef, *_ = np.linalg.lstsq(design, lat_p[near] * wts, rcond=None)
        cov = np.linalg.pinv(design.T @ design)
        lat, s_lat = float(coef[0]), float(np.sqrt(max(cov[0, 0], 0.0)))
    end = tip + t0 * e + lat * nrm
    # drop fitted points that lie beyond (or within half a pixel of) the fitted end
    # (only near this end along the path: a curled fiber has other parts in that half-plane)
    along = (pts - end) @ (-e)
    arc_tip = arc_p if which == 0 else arc_p[::-1]
    keep = (along > 0.5) | (arc_tip > reach_out + reach_in)
    return end, s_lat, s_end, pts[keep], sigma[keep]


def extract_centerlines(
    image,
    *,
    polarity="dark",
    passes=2,
    half_width_px=None,
    spacing_px=1.0,
    min_length_px=150.0,
    max_width_px=None,
    quantum=None,
    **detect_kwargs,
):
    """Detect fibers and refine each accepted one: ``(centerlines, detection)``.

    Parameters
    ----------
    image : ndarray, shape (H, W)
        Grey image (float, e.g. :func:`fiberlab.io.images.read_image`'s [0, 1] of full scale)
        with a positive background; :class:`~fiberlab.errors.InputError` if its background
        is ≤ 0 or near 0 (see :func:`flatten_background`).
    polarity : {"dark", "light"}
    passes, half_width_px, spacing_px
        See :func:`refine_centerline`.
    min_length_px : float
        Minimum fiber length in pixels, measured along the skeleton (so a wavy or curled
        fiber counts its full length); shorter objects are rejected.  From sample.toml:
        ``[shapes] min_length`` (m) / pixel size (m).
    max_width_px : float, optional
        Maximum mean width in pixels (area / skeleton length of the detection mask, which is
        the fiber's width plus about 2 × blur + 2 px); wider objects are rejected.  From
        sample.toml: ``[shapes] max_width`` (m) / pixel size (m).  Default: no limit.
    quantum : float, optional
        Grey-level step of ``image`` in its units: 1/(2^bits − 1) for an integer image scaled
        to [0, 1] (1/255 for 8-bit, 1/65535 for 16-bit).  It sets the floor of the noise
        estimate (quantum/√12).  Default: inferred from the distinct grey levels
        (:func:`infer_quantum`; 1/255 of the image's scale when they form no lattice, e.g.
        after a colour → grey conversion: pass 1/65535 there for 16-bit colour files).
    **detect_kwargs
        Passed to :func:`detect_fibers` (threshold_sigma, smooth_px, min_area_px,
        min_elongation, max_branch_px, background_scale_px, max_step_asymmetry).

    Returns
    -------
    centerlines : list of Centerline
        One per entry of ``detection.fibers`` (same order); a fiber whose profile fits fail
        is moved to ``detection.excluded`` with the reason instead of raising.
    detection : Detection

    Examples
    --------
    A synthetic 8-bit photo of one 500 px dark fiber, 4 px wide, scaled to [0, 1]:

    >>> import numpy as np
    >>> from fiberlab import extract_centerlines
    >>> from fiberlab.synth.images import synth_image
    >>> photo = synth_image(shape=(200, 600), length_px=500.0, n_modes=20, seed=0)
    >>> centerlines, detection = extract_centerlines(photo.image / 255.0)
    >>> len(centerlines), len(detection.excluded)
    (1, 0)
    >>> cl = centerlines[0]
    >>> cl.model, f"{cl.arc_length_px:.0f} px long", f"contrast {cl.contrast:.2f}"
    ('bar', '500 px long', 'contrast 0.50')
    >>> bool(np.abs(photo.fibers[0].perpendicular_distance(cl.points_px)).max() < 0.1)  # px
    True
    """
    # checked here, not only in refine_centerline: there a bad setting would read as every
    # fiber's fit failing, and each fiber would be excluded instead of the call refused
    shape = np.shape(image)
    if len(shape) != 2 or 0 in shape:
        raise ValueError(f"image must be a non-empty 2-D array, got shape {shape}")
    passes = validate.integer("passes", passes, 1)
    spacing_px = validate.positive("spacing_px", spacing_px)
    min_length_px = validate.non_negative("min_length_px", min_length_px)
    max_width_px = validate.optional_positive("max_width_px", max_width_px)
    half_width_px = validate.optional_positive("half_width_px", half_width_px)
    det = detect_fibers(
        image,
        polarity=polarity,
        min_length_px=min_length_px,
        max_width_px=max_width_px,
        quantum=quantum,
        **detect_kwargs,
    )
    out, cands, changed = [], [], False
    for cand in det.candidates:
        if cand.status == "fiber":
            try:
                out.append(
                    refine_centerline(
                        det.signal,
                        cand.path_px,
                        passes=passes,
                        half_width_px=half_width_px,
                        spacing_px=spacing_px,
                        width_guess_px=cand.width_px,
                    )
                )
            except ValueError as exc:  # e.g. too faint to fit: exclude it, keep the others
                cand = Candidate(**{**cand.__dict__, "status": "excluded",
                                    "reason": f"centerline fit failed: {exc}"})  # fmt: skip
                changed = True
        cands.append(cand)
    if changed:
        det = Detection(**{**det.__dict__, "candidates": tuple(cands)})
    return out, det


_SHORT_REASONS = (
    # (start of the reason, label drawn in the QC overlay; "{n}" = first number in the reason)
    ("touches the image border", "border"),
    ("runs along the image border", "border"),
    ("straight edge spanning the frame", "border"),
    ("crosses itself", "loop"),
    ("branched skeleton", "crossing"),
    ("not single-valued", "hook"),  # a stretching reference photo must be single-valued
    ("centerline fit failed", "fit failed"),
    ("speck", "speck"),
    ("too short", "short {n}px"),
    ("blob", "blob"),
    ("too wide", "wide {n}px"),
    ("illumination step", "step"),
)


def short_reason(reason: str) -> str:
    """A few words for the QC overlay from a candidate's reason (``"short 36px"``, ``"hook"``)."""
    for start, label in _SHORT_REASONS:
        if reason.startswith(start):
            if "{n}" in label:
                num = next((t for t in reason.replace("(", " ").split() if t[:1].isdigit()), "")
                return label.format(n=num.rstrip(".,"))
            return label
    return reason[:24]


#: Rejected objects the QC picture does not draw, only counts in its legend: on a scan with
#: hundreds of dust specks, a label on each hid the fibers (issue 29).
_NOT_DRAWN = ("speck", "blob")
#: How the legend counts each kind of rejected object (singular, plural)
_KIND_WORDS = {
    "speck": ("speck", "specks"),
    "blob": ("blob", "blobs"),
    "short": ("too short", "too short"),
    "wide": ("too wide", "too wide"),
    "step": ("step", "steps"),
}


def _rejected_kind(reason: str) -> str:
    """One word for a rejected object (speck, blob, short, wide, step), from its reason."""
    return short_reason(reason).split(" ")[0] or "other"


def _count_words(counts: dict) -> str:
    """'412 specks, 3 blobs' from {"speck": 412, "blob": 3} (in the order of the dict)."""
    parts = []
    for kind, n in counts.items():
        one, many = _KIND_WORDS.get(kind, (kind, kind))
        parts.append(f"{n} {one if n == 1 else many}")
    return ", ".join(parts)


@dataclass(frozen=True)
class QCNotes:
    """The words of a QC picture (:func:`qc_overlay`): one label per candidate fiber, and a
    legend that counts everything else.

    Attributes
    ----------
    labels : tuple of (str, (float, float), str)
        (text, anchor (x, y) in image pixels, kind): kind ``"excluded"`` for an excluded
        candidate or a traced fiber a later stage left out (text: its reason in a few words,
        :func:`short_reason`), ``"fiber"`` for a measured one (text: its name in
        ``fiber_labels``; none without them).  Rejected objects have no label.
    legend : tuple of str
        Its lines: what is measured and excluded, which rejected objects have a grey box
        (too short, too wide, steps) and which are not drawn at all (specks, blobs), with
        their counts, e.g. ``"not drawn: 412 specks, 3 blobs"``.
    """

    labels: tuple
    legend: tuple


def qc_notes(centerlines, detection, *, excluded=(), fiber_labels=None) -> QCNotes:
    """The labels and legend that :func:`qc_overlay` writes (see :class:`QCNotes`).

    Parameters
    ----------
    centerlines, detection, excluded
        As for :func:`qc_overlay`.
    fiber_labels : sequence of str, optional
        A name for each centerline (e.g. the numbers the caller reports them by).

    Returns
    -------
    QCNotes
    """
    if fiber_labels is not None and len(fiber_labels) != len(centerlines):
        raise ValueError(
            f"fiber_labels has {len(fiber_labels)} names for {len(centerlines)} centerlines"
        )
    labels = []
    n_excluded = 0
    drawn, not_drawn = {}, {}
    for c in detection.candidates:
        if c.status == "excluded":
            n_excluded += 1
            anchor = c.path_px[len(c.path_px) // 2] if len(c.path_px) > 1 else c.bbox[:2]
            labels.append((short_reason(c.reason), tuple(float(v) for v in anchor), "excluded"))
        elif c.status == "rejected":
            kind = _rejected_kind(c.reason)
            into = not_drawn if kind in _NOT_DRAWN else drawn
            into[kind] = into.get(kind, 0) + 1
    for c, why in excluded:
        n_excluded += 1
        mid = c.points_px[len(c.points_px) // 2]
        labels.append((str(why), tuple(float(v) for v in mid), "excluded"))
    if fiber_labels is not None:
        for c, name in zip(centerlines, fiber_labels, strict=True):
            mid = c.points_px[len(c.points_px) // 2]
            labels.append((str(name), tuple(float(v) for v in mid), "fiber"))
    head = f"{len(centerlines)} measured (green)"
    if n_excluded:
        head += f", {n_excluded} excluded (red, with the reason)"
    legend = [head]
    if drawn:
        legend.append(f"grey, not fibers: {_count_words(drawn)}")
    if not_drawn:
        # specks first, then blobs: the order of _NOT_DRAWN, whatever the image's order
        ordered = {k: not_drawn[k] for k in _NOT_DRAWN if k in not_drawn}
        legend.append(f"not drawn: {_count_words(ordered)}")
    return QCNotes(tuple(labels), tuple(legend))


def qc_overlay(
    image,
    centerlines,
    detection,
    *,
    max_side_px=None,
    labels=True,
    excluded=(),
    fiber_labels=None,
    return_notes=False,
):
    """QC picture: the photo with measured centerlines (green), their ends (yellow), excluded
    candidates' seed paths (red, labelled with their reason in a few words,
    :func:`short_reason`) and a legend that counts what else was found.

    Only candidate fibers are labelled.  Rejected objects that look like pieces of fiber (too
    short, too wide, illumination steps) get a grey box without a label; specks and blobs are
    not drawn at all.  The legend counts each kind (e.g. "not drawn: 412
    specks, 3 blobs"), so a scan full of dust stays readable.

    Parameters
    ----------
    image : ndarray, shape (H, W)
        Grey image (any scale; shown with a robust 0.5–99.5 % stretch).
    centerlines : sequence of Centerline
    detection : Detection
    max_side_px : int, optional
        Downscale so that the longer side is at most this (the lines are drawn at full
        resolution first, with sub-pixel coordinates).
    labels : bool
        Write the labels and the legend.  They are drawn after the downscaling, on a light
        (or, on a dark picture, dark) veil, at a text height of max(12, longer side / 110) px
        of the returned picture; the legend goes in the corner that covers the fewest
        candidate fibers, and a label is moved down where it would overlap another or the
        legend.
    excluded : sequence of (Centerline, str)
        Traced fibers that a later stage left out, drawn red with their few-word reason
        (e.g. a slope above the small-slope bound).
    fiber_labels : sequence of str, optional
        A name written beside each measured centerline (default: none).
    return_notes : bool
        Also return the :class:`QCNotes` drawn.

    Returns
    -------
    ndarray, uint8, shape (H', W', 3)
        BGR picture (write it with ``cv2.imwrite``); with ``return_notes``, ``(picture,
        notes)``.
    """
    notes = qc_notes(centerlines, detection, excluded=excluded, fiber_labels=fiber_labels)
    img = np.asarray(image, dtype=np.float64)
    lo, hi = np.percentile(img[:: max(1, img.shape[0] // 500), :: max(1, img.shape[1] // 500)],
                           [0.5, 99.5])  # fmt: skip
    grey = np.clip((img - lo) / max(hi - lo, 1e-12) * 255, 0, 255).astype(np.uint8)
    out = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    f = 1.0
    if max_side_px is not None and max(out.shape[:2]) > max_side_px:
        f = max_side_px / max(out.shape[:2])
    shift = 4  # sub-pixel drawing: coordinates in 1/16 px
    # lines at least ~1.5 px wide in the returned picture
    thick = max(1, int(round(max(img.shape) / 1500)), int(math.ceil(1.5 / f)))

    def poly(points, colour):
        # pixel centres at integer coordinates, as everywhere in fiberlab
        p = np.round(np.asarray(points) * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [p], False, colour, thick, cv2.LINE_AA, shift)

    keep_clear = []  # (x0, y0, x1, y1) of candidate fibers, full-resolution px
    for c in detection.candidates:
        if c.status == "rejected":
            if _rejected_kind(c.reason) in _NOT_DRAWN:
                continue
            x0, y0, x1, y1 = c.bbox
            cv2.rectangle(out, (x0, y0), (x1 - 1, y1 - 1), (150, 150, 150), thick)
        elif c.status == "excluded":
            keep_clear.append(c.bbox)
            if len(c.path_px) > 1:
                poly(c.path_px, (0, 0, 255))
        else:
            keep_clear.append(c.bbox)
    for c, _why in excluded:
        poly(c.points_px, (0, 0, 255))
    for c in centerlines:
        poly(c.points_px, (0, 200, 0))
        for end in (c.points_px[0], c.points_px[-1]):
            centre = tuple(int(v) for v in np.round(end * (1 << shift)))
            cv2.circle(out, centre, (3 * thick) << shift, (0, 220, 255), thick, cv2.LINE_AA, shift)
    if f < 1.0:
        size = (max(1, int(out.shape[1] * f)), max(1, int(out.shape[0] * f)))
        out = cv2.resize(out, size, interpolation=cv2.INTER_AREA)
    if labels:
        clear = [tuple(v * f for v in b) for b in keep_clear]
        placed = [_draw_legend(out, notes.legend, clear)] if notes.legend else []
        ink = {"excluded": (0, 0, 230), "fiber": (0, 130, 0)}
        _draw_labels(out, [(a, t, ink[k]) for t, a, k in notes.labels], f, placed)
    return (out, notes) if return_notes else out


def _text_style(out):
    """Font, scale, stroke and text height (px) for labels on this picture."""
    text_h = max(12.0, max(out.shape[:2]) / 110.0)
    # Hershey simplex: cap height ≈ 22 px at scale 1
    return cv2.FONT_HERSHEY_SIMPLEX, text_h / 22.0, max(1, int(round(text_h / 12))), text_h


def _veil(out, box):
    """Lighten (or, on a dark picture, darken) the region behind text; True when light."""
    hh, ww = out.shape[:2]
    x0, y0 = max(int(box[0]), 0), max(int(box[1]), 0)
    x1, y1 = min(int(box[2]), ww), min(int(box[3]), hh)
    region = out[y0:y1, x0:x1]
    bright = region.size == 0 or float(region.mean()) > 110
    veil = 255.0 if bright else 0.0
    out[y0:y1, x0:x1] = (0.35 * region + 0.65 * veil).astype(np.uint8)
    return bright


def _overlap(a, b) -> float:
    """Area of the intersection of two (x0, y0, x1, y1) boxes."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def _draw_legend(out, lines, keep_clear):
    """The legend's lines on a veil, in the corner covering the least of ``keep_clear``
    (boxes in picture px); returns its box."""
    hh, ww = out.shape[:2]
    font, scale, tw, _ = _text_style(out)
    sizes = [cv2.getTextSize(t, font, scale, tw) for t in lines]
    step = max(h + b for (_, h), b in sizes) + 4
    bw = max(w for (w, _), _ in sizes) + 8
    bh = step * len(lines) + 4
    corners = [(2, 2), (ww - bw - 2, 2), (2, hh - bh - 2), (ww - bw - 2, hh - bh - 2)]
    boxes = [(max(x, 0), max(y, 0), max(x, 0) + bw, max(y, 0) + bh) for x, y in corners]
    # the first corner (top left) wins a tie
    box = min(boxes, key=lambda b: sum(_overlap(b, k) for k in keep_clear))
    bright = _veil(out, box)
    ink = (40, 40, 40) if bright else (230, 230, 230)
    for i, ((_, h_t), _base) in enumerate(sizes):
        y = int(box[1] + 2 + i * step + h_t + 2)
        cv2.putText(out, lines[i], (int(box[0]) + 4, y), font, scale, ink, tw, cv2.LINE_AA)
    return box


def _draw_labels(out, notes, f, placed=None):
    """Labels next to their objects on a veil; moved down past labels (and any boxes in
    ``placed``) where they would overlap."""
    hh, ww = out.shape[:2]
    font, scale, tw, _ = _text_style(out)
    placed = list(placed or [])
    for (ax, ay), text, colour in notes:
        (w_t, h_t), base = cv2.getTextSize(text, font, scale, tw)
        x = int(np.clip(ax * f + 4, 2, max(2, ww - w_t - 2)))
        y = int(np.clip(ay * f - base - 3, h_t + 2, max(h_t + 2, hh - base - 2)))
        for _ in range(6):  # step down past labels already there
            box = (x - 2, y - h_t - 2, x + w_t + 2, y + base + 1)
            if not any(_overlap(b, box) > 0 for b in placed):
                break
            y = min(y + h_t + base + 4, hh - base - 2)
        box = (x - 2, y - h_t - 2, x + w_t + 2, y + base + 1)
        placed.append(box)
        bright = _veil(out, box)
        ink = colour if bright else tuple(min(255, v + 140) for v in colour)
        cv2.putText(out, text, (x, y), font, scale, ink, tw, cv2.LINE_AA)


def qc_figure(image, centerlines, detection, *, ax=None, max_side_px=1600, **overlay_kwargs):
    """The QC picture of :func:`qc_overlay` as a matplotlib figure (for a notebook).

    Parameters
    ----------
    image, centerlines, detection
        As for :func:`qc_overlay`.
    ax : matplotlib.axes.Axes, optional
        Draw there; default a new figure sized to the picture.
    max_side_px : int
        Longer side of the picture drawn.
    **overlay_kwargs
        ``labels``, ``excluded``, ``fiber_labels`` of :func:`qc_overlay`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    picture = qc_overlay(image, centerlines, detection, max_side_px=max_side_px, **overlay_kwargs)
    if ax is None:
        h, w = picture.shape[:2]
        ax = Figure(figsize=(8.0, max(2.0, 8.0 * h / w)), layout="constrained").add_subplot()
    ax.imshow(picture[..., ::-1])  # OpenCV's BGR → RGB
    ax.set_axis_off()
    return ax.figure
