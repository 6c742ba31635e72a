"""Synthetic single-fiber mechanics recordings with exact truth.

* :func:`oscillation_trace` — a damped cantilever tip trace with white noise, offset and drift;
* :func:`write_oscillation_video` — a video (cv2.VideoWriter) of a horizontal cantilever
  oscillating in its first mode, drawn with sub-pixel accuracy;
* :func:`random_reference_shape` — a wavy reference shape (PLD amplitudes) with its exact
  contour length;
* :func:`stretching_log` — (length, force) points of that fiber stretched, from the
  small-slope matrix law of :mod:`fiberlab.stretching`, evenly spaced in length as a
  length-controlled experiment takes them.

All generators are deterministic given ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..modes import clamped_modes, clamped_roots
from ..pld import pld_spectrum
from ..stretching import ReferenceShape, stretching_curve
from ..theory import CANTILEVER_BETA1

__all__ = [
    "SyntheticTrace",
    "oscillation_trace",
    "cantilever_mode_shape",
    "SyntheticVideo",
    "write_oscillation_video",
    "random_reference_shape",
    "stretching_log",
]


@dataclass(frozen=True, eq=False)
class SyntheticTrace:
    """A synthetic tip trace and the parameters that made it.

    Attributes
    ----------
    time_s, position_m : ndarray
    f0_Hz : float
        Undamped frequency (the truth κ is computed from).
    fd_Hz, decay_rate_per_s, amplitude_m, phase_rad, offset_m, drift_m_s, noise_sd_m : float
    """

    time_s: np.ndarray
    position_m: np.ndarray
    f0_Hz: float
    fd_Hz: float
    decay_rate_per_s: float
    amplitude_m: float
    phase_rad: float
    offset_m: float
    drift_m_s: float
    noise_sd_m: float


def _damped(f0_Hz, damping_ratio):
    if not 0 <= damping_ratio < 1:
        raise ValueError(f"damping ratio must be in [0, 1), got {damping_ratio!r}")
    r = damping_ratio * 2.0 * np.pi * f0_Hz  # decay rate ζ ω0
    fd = f0_Hz * np.sqrt(1.0 - damping_ratio**2)
    return fd, r


def oscillation_trace(
    *,
    f0_Hz=5.0,
    damping_ratio=0.02,
    n_periods=12.0,
    sample_rate_Hz=1000.0,
    amplitude_m=2e-3,
    noise_fraction=0.02,
    offset_m=0.0,
    drift_m_s=0.0,
    phase_rad=None,
    seed=0,
):
    """A damped-oscillator tip trace A e^{−ζω0 t} cos(ω_d t + φ) + c + d t + noise.

    Parameters
    ----------
    f0_Hz : float
        Undamped frequency.
    damping_ratio : float
        ζ = 1/(2Q); decay rate ζ 2π f0, damped frequency f0 √(1 − ζ²).
    n_periods : float
        Record length in periods of f0.
    sample_rate_Hz : float
    amplitude_m : float
        Initial amplitude A.
    noise_fraction : float
        White Gaussian noise standard deviation as a fraction of A.
    offset_m, drift_m_s : float
        Rest position and its linear drift.
    phase_rad : float, optional
        Initial phase (random when None).
    seed : int

    Returns
    -------
    SyntheticTrace
    """
    rng = np.random.default_rng(seed)
    fd, r = _damped(f0_Hz, damping_ratio)
    n = int(round(n_periods / f0_Hz * sample_rate_Hz))
    t = np.arange(n) / sample_rate_Hz
    ph = float(rng.uniform(-np.pi, np.pi)) if phase_rad is None else float(phase_rad)
    y = amplitude_m * np.exp(-r * t) * np.cos(2 * np.pi * fd * t + ph) + offset_m + drift_m_s * t
    sd = noise_fraction * amplitude_m
    y = y + rng.normal(0.0, sd, n)
    return SyntheticTrace(
        t, y, float(f0_Hz), float(fd), float(r), amplitude_m, ph, offset_m, drift_m_s, float(sd)
    )


def cantilever_mode_shape(xi):
    """First clamped–free beam mode W(ξ), ξ = x/L ∈ [0, 1], normalised to W(1) = 1."""
    b = CANTILEVER_BETA1
    sig = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))

    def w(x):
        return np.cosh(b * x) - np.cos(b * x) - sig * (np.sinh(b * x) - np.sin(b * x))

    return w(np.asarray(xi, float)) / w(1.0)


@dataclass(frozen=True, eq=False)
class SyntheticVideo:
    """What :func:`write_oscillation_video` drew.

    Attributes
    ----------
    path : Path
    time_s : ndarray
        True frame times (n/fps).
    tip_px : ndarray
        True upward tip deflection in pixels per frame.
    f0_Hz, fd_Hz, decay_rate_per_s, fps, container_fps : float
    n_frames : int
    clamp_px : tuple
        (column, row) of the clamp point.
    length_px : float
    """

    path: Path
    time_s: np.ndarray
    tip_px: np.ndarray
    f0_Hz: float
    fd_Hz: float
    decay_rate_per_s: float
    fps: float
    container_fps: float
    n_frames: int
    clamp_px: tuple = field(default=(0.0, 0.0))
    length_px: float = 0.0


def write_oscillation_video(
    path,
    *,
    f0_Hz=6.0,
    damping_ratio=0.02,
    fps=200.0,
    n_periods=12.0,
    container_fps=None,
    size_px=(320, 160),
    length_px=250.0,
    amplitude_px=30.0,
    thickness_px=3.0,
    background=200.0,
    contrast=120.0,
    noise_sd=2.0,
    clamp_side="left",
    orientation="horizontal",
    codec="MJPG",
    seed=0,
):
    """Write a grey video of a horizontal cantilever fiber oscillating in its first mode.

    The fiber is a dark line of Gaussian cross-section (FWHM ``thickness_px``) whose centre
    follows y(x, t) = y_c − tip(t) W(x/L) with W the first cantilever mode, so its position
    is exact to sub-pixel level in every column; a dark block marks the clamp.

    Parameters
    ----------
    path : str or Path
        Output file (.avi for MJPG, .mp4 for mp4v).
    f0_Hz, damping_ratio : float
        Undamped frequency and damping ratio of the tip motion.
    fps : float
        True frame rate (frame times are n/fps).
    n_periods : float
        Length in periods.
    container_fps : float, optional
        Frame rate written into the container (default: ``fps``); a different value makes
        a file whose metadata disagree with the truth.
    size_px : (int, int)
        (width, height).
    length_px, amplitude_px, thickness_px : float
        Free length, initial tip amplitude and line width.
    background, contrast, noise_sd : float
        Grey levels of the background, depth of the line and noise.
    clamp_side : {"left", "right"}
        Clamp at the left or right of the (horizontal) picture.
    orientation : {"horizontal", "vertical"}
        "vertical" writes the transposed picture (clamp at the top for ``"left"``).
    codec : str
        FourCC ("MJPG", "mp4v", "FFV1").
    seed : int

    Returns
    -------
    SyntheticVideo
    """
    import cv2

    rng = np.random.default_rng(seed)
    W, H = int(size_px[0]), int(size_px[1])
    fd, r = _damped(f0_Hz, damping_ratio)
    n = int(round(n_periods / f0_Hz * fps))
    t = np.arange(n) / fps
    phase = float(rng.uniform(-np.pi, np.pi))
    tip = amplitude_px * np.exp(-r * t) * np.cos(2 * np.pi * fd * t + phase)
    cfps = float(fps if container_fps is None else container_fps)
    path = Path(path)
    vertical = orientation == "vertical"
    if orientation not in ("horizontal", "vertical"):
        raise ValueError(f"orientation must be horizontal or vertical, got {orientation!r}")
    frame_size = (H, W) if vertical else (W, H)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), cfps, frame_size, False)
    if not writer.isOpened():
        raise RuntimeError(f"cv2.VideoWriter cannot write {codec} to {path}")
    x_clamp = 20.0
    yc = H / 2.0
    cols = np.arange(W, dtype=float)
    rows = np.arange(H, dtype=float)[:, None]
    xi = (cols - x_clamp) / length_px  # distance from the clamp in free lengths
    inside = np.clip(length_px + x_clamp - cols + 0.5, 0.0, 1.0) * (xi >= 0)
    shape = cantilever_mode_shape(np.clip(xi, 0.0, 1.0))
    s = thickness_px / 2.3548
    try:
        for k in range(n):
            yk = yc - tip[k] * shape
            img = background - contrast * inside * np.exp(-0.5 * ((rows - yk) / s) ** 2)
            img[int(yc) - 15 : int(yc) + 16, : int(x_clamp)] = background - 1.2 * contrast
            img = img + rng.normal(0.0, noise_sd, img.shape)
            if clamp_side == "right":
                img = img[:, ::-1]
            if vertical:
                img = img.T
            writer.write(np.ascontiguousarray(np.clip(np.rint(img), 0, 255).astype(np.uint8)))
    finally:
        writer.release()
    cx = x_clamp if clamp_side == "left" else W - 1 - x_clamp
    return SyntheticVideo(
        path,
        t,
        tip,
        float(f0_Hz),
        float(fd),
        float(r),
        float(fps),
        cfps,
        n,
        (float(cx), float(yc)),
        float(length_px),
    )


# ----------------------------------------------------------------------------- stretching


def random_reference_shape(
    *, chord_m=0.03, n_modes=20, rms_slope=0.08, alpha=3.0, seed=0
) -> ReferenceShape:
    """A random wavy reference shape: PLD amplitudes scaled to a given RMS slope.

    Parameters
    ----------
    chord_m : float
        Chord ℓ (m).
    n_modes : int
    rms_slope : float
        RMS of ζ0' over the chord (keep ≲ 0.1 for the small-slope law).
    alpha : float
        Spectral exponent of the amplitudes' variances.
    seed : int

    Returns
    -------
    ReferenceShape
        With the exact contour length ∫√(1 + ζ0'²) dx (not its small-slope expansion).
    """
    rng = np.random.default_rng(seed)
    _, z = pld_spectrum(chord_m, 1.0, alpha, 0, n_modes - 1)
    a = rng.normal(0.0, np.sqrt(z))
    s = np.linspace(0.0, 1.0, 20001)
    slope = a @ clamped_modes(s, n_modes, derivative=1) / chord_m
    scale = rms_slope / np.sqrt(np.mean(slope**2))
    a, slope = a * scale, slope * scale
    ds = np.sqrt(1.0 + slope**2)
    L0 = chord_m * float(np.sum(0.5 * (ds[1:] + ds[:-1])) * (s[1] - s[0]))
    return ReferenceShape(L0, clamped_roots(n_modes) / chord_m, a)


def stretching_log(
    *,
    shape,
    kappa_J_m=3e-12,
    mu0_N=1.0,
    n_points=60,
    max_strain=0.03,
    length_noise_m=0.0,
    force_noise_fraction=0.0,
    length_zero_m=0.0,
    method="matrix",
    law="rod",
    seed=0,
):
    """Points (clamp distance, force) of a length-controlled stretching experiment.

    Lengths are evenly spaced from the zero-force length to (1 + max_strain) L0 as a
    translation stage takes them; forces come from inverting the law exactly at each length
    (the pairs lie on the curve; noise is added afterwards).

    Parameters
    ----------
    shape : ReferenceShape
    kappa_J_m, mu0_N : float
    n_points : int
    max_strain : float
        Largest L/L0 − 1.
    length_noise_m : float
        White noise on the lengths.
    force_noise_fraction : float
        Relative (multiplicative) force noise.
    length_zero_m : float
        Added to every length (a misplaced zero that the fit's offset absorbs).
    method : {"matrix", "diagonal"}
    law : {"rod", "paper"}
        The law the pairs lie on (:func:`fiberlab.stretching.stretching_curve`).
    seed : int

    Returns
    -------
    DataFrame with columns ``length_m``, ``force_N`` (exact values before noise in
    ``length_true_m``, ``force_true_N``).
    """
    rng = np.random.default_rng(seed)
    L0 = shape.contour_length_m
    fgrid = np.concatenate(
        [
            [0.0],
            np.geomspace(1e-6 * kappa_J_m * shape.q_per_m[0] ** 2, 2.0 * max_strain * mu0_N, 4000),
        ]
    )
    rgrid = stretching_curve(fgrid, kappa_J_m=kappa_J_m, mu0_N=mu0_N, shape=shape, method=method,
                             law=law)
    if np.any(np.diff(rgrid) <= 0):
        raise ValueError("the law is not monotonic for this shape (slope too large?)")
    targets = np.linspace(rgrid[0], 1.0 + max_strain, n_points + 1)[1:]
    # interpolate log f on the dense grid, then Newton on the law itself for exact pairs
    lf = np.interp(targets, rgrid[1:], np.log(fgrid[1:]))
    for _ in range(30):
        f = np.exp(lf)
        r0 = stretching_curve(f, kappa_J_m=kappa_J_m, mu0_N=mu0_N, shape=shape, method=method,
                             law=law)
        r1 = stretching_curve(
            f * 1.000001, kappa_J_m=kappa_J_m, mu0_N=mu0_N, shape=shape, method=method,
            law=law,
        )
        step = (r0 - targets) / ((r1 - r0) / np.log(1.000001))
        lf -= step
        if np.max(np.abs(step)) < 1e-12:
            break
    f = np.exp(lf)
    ratio = stretching_curve(f, kappa_J_m=kappa_J_m, mu0_N=mu0_N, shape=shape, method=method,
                             law=law)
    L_true = ratio * L0
    L = L_true + length_zero_m + rng.normal(0.0, length_noise_m, f.size)
    F = f * (1.0 + rng.normal(0.0, force_noise_fraction, f.size))
    return pd.DataFrame({"length_m": L, "force_N": F, "length_true_m": L_true, "force_true_N": f})
