"""Argument checks shared by the physics modules (theory, spectra, the simulation systems).

A bad *argument* is a :class:`ValueError` naming the argument and the value; the
:mod:`fiberlab.errors` hierarchy is for bad input *files* and configurations, which the
readers and the pipeline raise with the file's path.
"""

from __future__ import annotations

import numpy as np

__all__ = ["positive", "integer", "float_array", "spectrum"]


def positive(name, value) -> float:
    """``value`` as a float, which must be positive and finite."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def integer(name, value, minimum) -> int:
    """``value`` as an int, which must be an integer (not a bool, not a float) ≥ ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def float_array(name, value) -> np.ndarray:
    """``value`` as a float array without NaN (±inf pass: the caller decides on them)."""
    arr = np.asarray(value, dtype=float)
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} contains NaN")
    return arr


def spectrum(q, z):
    """A spectrum (q, z) as two flat float arrays, with its zero-power modes dropped.

    q must be positive and finite, z finite, ≥ 0 and not identically 0, of equal length.
    """
    q = float_array("q", q).ravel()
    z = float_array("z", z).ravel()
    if q.size == 0:
        raise ValueError("empty spectrum: q and z must hold at least one mode")
    if q.shape != z.shape:
        raise ValueError(f"q and z differ in length ({q.size} vs {z.size})")
    if np.any(~np.isfinite(q)) or np.any(q <= 0):
        raise ValueError("wavenumbers q must be positive and finite")
    if np.any(~np.isfinite(z)) or np.any(z < 0):
        raise ValueError("spectrum z must be finite and >= 0")
    if not np.any(z > 0):
        raise ValueError("spectrum z is identically zero: a flat stack has no disorder stress")
    keep = z > 0
    return q[keep], z[keep]
