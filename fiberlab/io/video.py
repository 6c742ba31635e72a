"""Oscillation videos: safe frame reading and a sub-pixel tracker of the fiber tip.

:func:`track_tip` reads every frame (the frame count comes from reading, not from the
container's header, which is often wrong), finds the fiber in each frame and returns the
transverse position of its free end as a trace.

Per frame: the background is the per-column median (robust to a horizontal illumination
gradient, since the fiber covers a few pixels of each column); pixels deviating by more than
``threshold_sigma`` robust noise units (MAD) in the fiber's polarity (dark on bright or the
reverse, decided on the first frame) form a mask whose largest 8-connected component is the
fiber; in every column of that component the transverse position is the centroid of the
background-subtracted intensity in a window around the mask (not of the thresholded mask,
which would snap to the pixel grid).  After all frames: the clamp is the end whose position
moves least; the tip is the other end; the trace is the mean position over a few columns
just inside the innermost tip position of the record (the very end is rounded and moves
along the fiber as it bends).  Horizontal and vertical fibers are both handled (a vertical
one is transposed).

Frame times are n/fps with fps from the caller (``[oscillation] fps``) or else from the
container; a ``UserWarning`` is issued when the two disagree or the container's time stamps
are uneven.  Errors (unopenable file, no frames, no fiber) raise
:class:`~fiberlab.errors.InputError` naming the file.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["VideoInfo", "TipTrace", "track_tip", "iter_frames", "timestamps_uneven"]


@dataclass(frozen=True)
class VideoInfo:
    """Facts about a video file found while reading it.

    Attributes
    ----------
    path : Path
    n_frames : int
        Frames actually decoded.
    header_frames : int
        Frame count claimed by the container (may differ).
    container_fps : float
        Frame rate in the container (0 when absent).
    fps : float
        Frame rate used for the time axis.
    fps_source : str
        "given" or "container".
    width, height : int
    timestamps_uneven : bool
    warnings : tuple of str
    """

    path: Path
    n_frames: int
    header_frames: int
    container_fps: float
    fps: float
    fps_source: str
    width: int
    height: int
    timestamps_uneven: bool
    warnings: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class TipTrace:
    """The tracked tip of an oscillating fiber.

    Attributes
    ----------
    time_s : ndarray
        Frame times n/fps (s).
    position_px : ndarray
        Transverse tip position (pixels; up for a horizontal fiber, right for a vertical
        one), sub-pixel.
    info : VideoInfo
    clamp_side : str
        "left", "right", "top" or "bottom" (in the original image).
    track_columns : (int, int)
        First and last pixel index along the fiber over which the position is averaged.
    n_interpolated : int
        Frames where the fiber was not found and the position was interpolated.
    """

    time_s: np.ndarray
    position_px: np.ndarray
    info: VideoInfo
    clamp_side: str
    track_columns: tuple[int, int]
    n_interpolated: int

    def position_m(self, pixel_size_m):
        """Positions in metres for a pixel size (m/px)."""
        return self.position_px * float(pixel_size_m)


def _open(path):
    import cv2

    path = Path(path)
    if not path.is_file():
        raise InputError("video file not found", path)
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise InputError("cannot open as a video (unknown container or codec)", path)
    return path, cap


def iter_frames(path):
    """Yield (grey float32 frame, container time stamp in s) for every decodable frame.

    Raises
    ------
    InputError
        The file cannot be opened.
    """
    import cv2

    path, cap = _open(path)
    try:
        while True:
            ok, frame = cap.read()
            if not ok or frame is None:
                break
            stamp = cap.get(cv2.CAP_PROP_POS_MSEC) / 1e3
            if frame.ndim == 3:
                frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            yield frame.astype(np.float32), stamp
    finally:
        cap.release()


class _FrameAnalyser:
    """Per-frame fiber detection and per-column sub-pixel centroids."""

    def __init__(self, threshold_sigma, min_fiber_pixels):
        self.k = float(threshold_sigma)
        self.min_px = int(min_fiber_pixels)
        self.polarity = None
        self.transpose = None

    def __call__(self, frame):
        import cv2

        if self.transpose:
            frame = frame.T
        d = frame - np.median(frame, axis=0, keepdims=True)
        if self.polarity is None:
            lo, hi = np.percentile(d, [0.05, 99.95])
            self.polarity = -1.0 if -lo > hi else 1.0
        d = self.polarity * d
        sigma = 1.4826 * np.median(np.abs(d - np.median(d)))
        thr = self.k * max(sigma, 0.5)  # 8-bit frames: quantisation alone gives σ ≈ 0.3
        mask = (d > thr).astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n < 2:
            return None
        big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[big, cv2.CC_STAT_AREA] < self.min_px:
            return None
        x0, y0 = stats[big, cv2.CC_STAT_LEFT], stats[big, cv2.CC_STAT_TOP]
        w, h = stats[big, cv2.CC_STAT_WIDTH], stats[big, cv2.CC_STAT_HEIGHT]
        comp = labels[y0 : y0 + h, x0 : x0 + w] == big
        dd = np.where(comp, d[y0 : y0 + h, x0 : x0 + w], 0.0)
        wsum = dd.sum(0)
        rows = np.arange(h, dtype=float)[:, None]
        coarse = (dd * rows).sum(0) / np.where(wsum > 0, wsum, 1.0) + y0
        thick = float(comp.sum()) / max(w, 1)
        half = int(np.ceil(max(3.0, 1.5 * thick)))
        # refined centroid: all (unthresholded) signal in a window around the coarse one
        cols = np.arange(x0, x0 + w)
        present = wsum > 0
        r_idx = np.rint(coarse).astype(int)[:, None] + np.arange(-half, half + 1)[None, :]
        r_idx = np.clip(r_idx, 0, d.shape[0] - 1)
        win = np.clip(d[r_idx, cols[:, None]], 0.0, None)
        den = win.sum(1)
        fine = (win * r_idx).sum(1) / np.where(den > 0, den, 1.0)
        fine = np.where(present & (den > 0), fine, np.nan)
        out = np.full(frame.shape[1], np.nan, dtype=np.float64)
        out[cols] = fine
        return out


def track_tip(
    path,
    *,
    fps=None,
    clamp_side="auto",
    threshold_sigma=5.0,
    min_fiber_pixels=30,
    track_width_px=None,
    max_missing_fraction=0.02,
):
    """Track the free end of an oscillating cantilever fiber in a video.

    Parameters
    ----------
    path : str or Path
        Video file (anything OpenCV's FFmpeg backend decodes: .avi, .mp4, …).
    fps : float, optional
        True frame rate (``[oscillation] fps``); default: the container's.
    clamp_side : {"auto", "left", "right", "top", "bottom"}
        Where the clamp is in the image; "auto" takes the end of the fiber that moves least.
    threshold_sigma : float
        Detection threshold in robust noise units.
    min_fiber_pixels : int
        Smallest fiber component accepted in a frame.
    track_width_px : int, optional
        Number of columns averaged near the tip (default: 3 % of the fiber, ≥ 5).
    max_missing_fraction : float
        Largest fraction of frames without a detected fiber that is interpolated over.

    Returns
    -------
    TipTrace

    Raises
    ------
    InputError
        Unopenable file, no frames, no fiber detected, no usable frame rate.
    """
    import cv2

    path, cap = _open(path)
    header_frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    container_fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    cap.release()

    if clamp_side not in ("auto", "left", "right", "top", "bottom"):
        raise ValueError(f"clamp_side must be auto/left/right/top/bottom, got {clamp_side!r}")
    an = _FrameAnalyser(threshold_sigma, min_fiber_pixels)
    if clamp_side in ("top", "bottom"):
        an.transpose = True
    elif clamp_side in ("left", "right"):
        an.transpose = False
    cents, stamps = [], []
    width = height = 0
    for frame, stamp in iter_frames(path):
        if an.transpose is None:
            # orientation from the first frame: the fiber lies along the longer extent of
            # the strongest deviations from the background
            height, width = frame.shape
            an.transpose = _looks_vertical(frame, threshold_sigma)
        height, width = frame.shape
        cents.append(an(frame))
        stamps.append(stamp)
    n = len(cents)
    if n == 0:
        raise InputError("video holds no decodable frame", path)

    msgs = []
    if fps is not None:
        fps_used, source = float(fps), "given"
        if container_fps > 0 and abs(container_fps / fps_used - 1.0) > 1e-3:
            msgs.append(
                f"frame rate {fps_used:g} fps given, container says {container_fps:g} fps; "
                "using the given value"
            )
    elif container_fps > 0:
        fps_used, source = container_fps, "container"
    else:
        raise InputError("no frame rate in the container; give [oscillation] fps", path)
    uneven = timestamps_uneven(stamps)
    if uneven:
        ds = np.diff(np.asarray(stamps, float))
        msgs.append(
            f"container time stamps are uneven (steps {ds.min() * 1e3:.3g}–"
            f"{ds.max() * 1e3:.3g} ms); frame times taken as n/fps"
        )
    if header_frames and header_frames != n:
        msgs.append(f"container claims {header_frames} frames, {n} were decoded")
    for m in msgs:
        warnings.warn(f"{path}: {m}", UserWarning, stacklevel=2)

    found = np.array([c is not None for c in cents])
    if not np.any(found):
        raise InputError("no fiber detected in any frame", path)
    if np.mean(~found) > max_missing_fraction:
        raise InputError(f"no fiber detected in {np.count_nonzero(~found)} of {n} frames", path)
    ncol = next(c for c in cents if c is not None).size
    C = np.full((n, ncol), np.nan)
    for i, c in enumerate(cents):
        if c is not None:
            C[i] = c
    side = _clamp_side(C, clamp_side, an.transpose, path)
    if side in ("right", "bottom"):
        C = C[:, ::-1]  # clamp on the left from here on
    present = np.isfinite(C)
    # tip per frame: farthest column from the clamp holding fiber; innermost over the record
    has = present.any(1)
    tip_col = np.where(has, ncol - 1 - np.argmax(present[:, ::-1], axis=1), -1)
    base_col = np.where(has, np.argmax(present, axis=1), ncol)
    tip_in = int(np.percentile(tip_col[has], 2))
    base = int(np.median(base_col[has]))
    length = tip_in - base
    if length < 10:
        raise InputError(f"detected fiber is only {length} px long: no fiber found", path)
    wid = int(track_width_px) if track_width_px else max(5, int(0.03 * length))
    margin = 3
    c1 = tip_in - margin
    c0 = max(base, c1 - wid + 1)
    block = C[:, c0 : c1 + 1]
    ok_cols = np.isfinite(block)
    with np.errstate(invalid="ignore"):
        pos = np.where(ok_cols.any(1), np.nansum(block, 1) / np.maximum(ok_cols.sum(1), 1), np.nan)
    bad = ~np.isfinite(pos)
    if np.mean(bad) > max_missing_fraction:
        raise InputError(f"fiber tip lost in {np.count_nonzero(bad)} of {n} frames", path)
    idx = np.arange(n)
    if bad.any():
        pos[bad] = np.interp(idx[bad], idx[~bad], pos[~bad])
    # transverse coordinate pointing up (horizontal fiber) / right (vertical, transposed)
    if not an.transpose:
        pos = (height - 1) - pos
    if side in ("right", "bottom"):
        span = (ncol - 1 - c1, ncol - 1 - c0)
    else:
        span = (c0, c1)
    info = VideoInfo(
        path, n, header_frames, container_fps, fps_used, source, width, height, uneven, tuple(msgs)
    )
    return TipTrace(idx / fps_used, pos, info, side, span, int(bad.sum()))


def timestamps_uneven(stamps_s, *, tolerance=0.05):
    """True when container time stamps step unevenly (any step off the median by > tolerance).

    Stamps that are all zero (containers without them) count as even.

    Parameters
    ----------
    stamps_s : array_like
        Time stamp of each decoded frame (s).
    tolerance : float
        Allowed relative deviation of a step from the median step.
    """
    st = np.asarray(stamps_s, float)
    if st.size < 3 or not np.any(st > 0):
        return False
    ds = np.diff(st)
    med = np.median(ds)
    return bool(med <= 0 or np.max(np.abs(ds - med)) > tolerance * med)


def _looks_vertical(frame, k):
    d = np.abs(frame - np.median(frame))
    sigma = 1.4826 * np.median(d)
    m = d > k * max(sigma, 0.5)
    if not m.any():
        return False
    rows, cols = np.nonzero(m)
    return (rows.max() - rows.min()) > (cols.max() - cols.min())


def _clamp_side(C, requested, transposed, path):
    if requested != "auto":
        return requested
    present = np.isfinite(C)
    frac = present.mean(0)
    steady = np.flatnonzero(frac > 0.9)
    if steady.size < 10:
        raise InputError("fiber not found consistently enough to locate the clamp", path)
    k = max(3, steady.size // 20)
    left, right = steady[:k], steady[-k:]
    sd_l = np.nanmean(np.nanstd(C[:, left], axis=0))
    sd_r = np.nanmean(np.nanstd(C[:, right], axis=0))
    if transposed:
        return "top" if sd_l <= sd_r else "bottom"
    return "left" if sd_l <= sd_r else "right"
