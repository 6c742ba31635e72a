"""Readers and writers for the single-fiber mechanics logs (CSV), with clear errors.

Formats (one header row, comma separated, ``#`` comment lines and blank lines allowed):

* oscillation trace ``oscillation/<name>.csv``: ``time_s,position_mm`` — tip position of a
  cantilever against time; time strictly increasing.
* stretching log ``stretching/<name>.csv``: ``length_mm,force_N`` (distance between the
  clamps) or ``extension_mm,force_N`` (clamp displacement measured from the first row); the
  columns may come in either order; the length must not decrease.

Every problem — missing or unreadable file, wrong header, a cell that is not a finite
number, fewer than :data:`MIN_ROWS` data rows, time or length going backwards — raises
:class:`~fiberlab.errors.InputError` naming the file (and the line where there is one).
Values are returned in SI units (s, m, N).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .tables import check_limit, csv_rows, show_header

__all__ = [
    "MIN_ROWS",
    "OscillationLog",
    "StretchingLog",
    "read_oscillation_csv",
    "read_stretching_csv",
    "write_oscillation_csv",
    "write_stretching_csv",
]

#: Fewest data rows a log may have (a fit of 2–3 parameters needs some redundancy).
MIN_ROWS = 10

_OSC_HEADER = ("time_s", "position_mm")
_STRETCH_LENGTH = ("length_mm", "extension_mm")


@dataclass(frozen=True, eq=False)
class OscillationLog:
    """A tip trace read from ``time_s,position_mm``.

    Attributes
    ----------
    path : Path
    time_s : ndarray
    position_m : ndarray
    """

    path: Path
    time_s: np.ndarray
    position_m: np.ndarray


@dataclass(frozen=True, eq=False)
class StretchingLog:
    """A stretching log read from ``length_mm|extension_mm,force_N``.

    Attributes
    ----------
    path : Path
    force_N : ndarray
    length_column : str
        ``"length_mm"`` or ``"extension_mm"``.
    values_m : ndarray
        The length (or extension) column in metres.
    """

    path: Path
    force_N: np.ndarray
    length_column: str
    values_m: np.ndarray = field(repr=False)

    @property
    def is_extension(self):
        """True when the log gives the clamp displacement, not the clamp distance."""
        return self.length_column == "extension_mm"

    def length_m(self, first_length_m=None):
        """Clamp distance at each row (m).

        Parameters
        ----------
        first_length_m : float, optional
            Clamp distance at the first row; required for an ``extension_mm`` log (the
            extension is counted from the first row), ignored for a ``length_mm`` log.
        """
        if not self.is_extension:
            return self.values_m.copy()
        if first_length_m is None:
            raise ValueError(
                f"{self.path}: an extension_mm log needs the clamp distance of its first row"
            )
        return float(first_length_m) + (self.values_m - self.values_m[0])


def _rows(path):
    """(path, [(line number, cells)]) of the non-blank, non-comment lines of a CSV file."""
    return Path(path), csv_rows(path)


def _numeric(path, rows, ncol, names):
    data = np.empty((len(rows), ncol))
    for i, (lineno, cells) in enumerate(rows):
        if len(cells) != ncol:
            raise InputError(f"line {lineno}: expected {ncol} cells, found {len(cells)}", path)
        for j, c in enumerate(cells):
            try:
                v = float(c)
            except ValueError:
                raise InputError(f"line {lineno}, column {names[j]}: not a number", path) from None
            if not np.isfinite(v):
                raise InputError(f"line {lineno}, column {names[j]}: not finite", path)
            data[i, j] = v
    if data.shape[0] < MIN_ROWS:
        raise InputError(f"only {data.shape[0]} data rows; at least {MIN_ROWS} are needed", path)
    return data


def _header(lineno, cells):
    return tuple(c.lower() for c in cells), f"line {lineno}"


def read_oscillation_csv(path) -> OscillationLog:
    """Read an oscillation trace ``time_s,position_mm``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    OscillationLog
        Time in s, position in m.

    Raises
    ------
    InputError
        Missing file, wrong header, non-numeric cell, < 10 rows, time not increasing.
    """
    path, rows = _rows(path)
    (lineno, head), body = rows[0], rows[1:]
    names, where = _header(lineno, head)
    if names != _OSC_HEADER:
        raise InputError(
            f"{where}: expected header 'time_s,position_mm', found {show_header(head)}", path
        )
    data = _numeric(path, body, 2, _OSC_HEADER)
    t = data[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        ln = body[bad[0] + 1][0]
        raise InputError(f"line {ln}: time_s does not increase", path)
    lines = np.array([ln for ln, _ in body])
    check_limit(t, "time", lines, "time_s", path)
    return OscillationLog(path=path, time_s=t, position_m=data[:, 1] * 1e-3)


def read_stretching_csv(path) -> StretchingLog:
    """Read a stretching log ``length_mm,force_N`` or ``extension_mm,force_N``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    StretchingLog
        Force in N, length (or extension) in m.

    Raises
    ------
    InputError
        Missing file, wrong header, non-numeric cell, < 10 rows, length decreasing.
    """
    path, rows = _rows(path)
    (lineno, head), body = rows[0], rows[1:]
    names, where = _header(lineno, head)
    if len(names) != 2 or "force_n" not in names or not any(n in names for n in _STRETCH_LENGTH):
        raise InputError(
            f"{where}: expected header 'length_mm,force_N' or 'extension_mm,force_N', "
            f"found {show_header(head)}",
            path,
        )
    i_f = names.index("force_n")
    i_l = 1 - i_f
    col = names[i_l]
    data = _numeric(path, body, 2, tuple(h for h in head))
    length = data[:, i_l]
    back = np.flatnonzero(np.diff(length) < 0)
    if back.size:
        ln = body[back[0] + 1][0]
        raise InputError(
            f"line {ln}: {col} decreases; a stretching log must be monotonic",
            path,
        )
    lines = np.array([ln for ln, _ in body])
    check_limit(length * 1e-3, "length", lines, col, path)
    check_limit(data[:, i_f], "force", lines, "force_N", path)
    return StretchingLog(path=path, force_N=data[:, i_f], length_column=col, values_m=length * 1e-3)


def write_oscillation_csv(path, time_s, position_m):
    """Write a trace as ``time_s,position_mm`` (the format :func:`read_oscillation_csv` reads).

    Parameters
    ----------
    path : str or Path
    time_s, position_m : array_like
        Times (s) and positions (m; written in mm).
    """
    t = np.asarray(time_s, float)
    y = np.asarray(position_m, float) * 1e3
    with open(path, "w", newline="") as fh:
        fh.write("time_s,position_mm\n")
        for a, b in zip(t, y, strict=True):
            fh.write(f"{float(a)!r},{float(b)!r}\n")  # shortest exact round trip


def write_stretching_csv(path, length_m, force_N, *, extension=False):
    """Write a stretching log as ``length_mm,force_N`` (or ``extension_mm,force_N``).

    Parameters
    ----------
    path : str or Path
    length_m, force_N : array_like
        Clamp distance (m) and force (N).
    extension : bool
        Write the displacement from the first row instead of the distance.
    """
    L = np.asarray(length_m, float)
    f = np.asarray(force_N, float)
    col = L - L[0] if extension else L
    with open(path, "w", newline="") as fh:
        fh.write(("extension_mm" if extension else "length_mm") + ",force_N\n")
        for a, b in zip(col * 1e3, f, strict=True):
            fh.write(f"{float(a)!r},{float(b)!r}\n")
