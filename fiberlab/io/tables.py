"""Unit-aware CSV tables: columns recognised by name and unit, values converted to SI.

Instrument exports name their columns in many ways; a column is matched by a *role* (a set
of accepted names) and its unit is read from the header — ``gap_mm``, ``Position (mm)``,
``Load [kN]``, or Instron Bluehill's two header rows (``Gap,Load`` then ``(mm),(N)``).
Preamble lines before the header (instrument metadata) are skipped.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = [
    "Column",
    "read_table",
    "csv_rows",
    "show_header",
    "check_limit",
    "ROLE_NAMES",
    "ROLE_LIMITS",
    "MAX_LOG_BYTES",
]

#: accepted column names per role (lower case, without unit)
ROLE_NAMES = {
    "gap": ("gap", "position", "height", "distance", "thickness", "d", "gap_distance"),
    "displacement": ("displacement", "extension", "compression", "deformation", "travel"),
    "force": ("force", "load", "f", "compressive_load", "compressive_force"),
    "time": ("time", "t", "elapsed_time", "test_time"),
    "mass": ("mass", "m", "weight"),
    "length": ("length", "l", "fiber_length"),
}
#: SI unit per role, and the unit assumed when a header gives none (documented per file type)
ROLE_UNITS = {
    "gap": "m",
    "displacement": "m",
    "force": "N",
    "time": "s",
    "mass": "kg",
    "length": "m",
}

#: Largest |value| per role in SI units: beyond it a value is a unit mix-up or a corrupt
#: export, and it would overflow the fits downstream (a 1 MN frame, a 10 m gap, 30 years).
ROLE_LIMITS = {
    "gap": 10.0,
    "displacement": 10.0,
    "force": 1e7,
    "time": 1e9,
    "mass": 1e3,
    "length": 100.0,
}
#: Largest log file read (a 20-cycle export of 24 000 rows is ~1 MB).
MAX_LOG_BYTES = 256 << 20

_UNIT_RE = re.compile(r"^\s*(?P<name>.*?)\s*(?:[\(\[](?P<u1>[^\)\]]*)[\)\]])?\s*$")


@dataclass(frozen=True)
class Column:
    role: str
    header: str
    unit: str
    values_si: np.ndarray
    lines: np.ndarray  # file line number of each value (for error messages)


@lru_cache(maxsize=1)
def _ureg():
    import pint

    return pint.UnitRegistry()


def _split_name_unit(cell: str):
    """'Load (kN)' → ('load', 'kN'); 'gap_mm' → ('gap', 'mm'); 'Force' → ('force', None)."""
    m = _UNIT_RE.match(cell)
    name, unit = m.group("name").strip(), m.group("u1")
    if unit is None and "_" in name:
        base, _, tail = name.rpartition("_")  # the unit keeps its case: N, not n
        if _is_unit(tail):
            name, unit = base, tail
    name = name.lower().replace(" ", "_").replace("-", "_")
    return name, (unit.strip() if unit else None)


@lru_cache(maxsize=256)
def _is_unit(text: str) -> bool:
    import pint

    if not text or text.isdigit():
        return False
    try:
        q = _ureg().Quantity(1, text)
    except (pint.errors.PintError, ValueError, TypeError, AttributeError, KeyError):
        return False
    return not q.dimensionless


def _factor(unit: str, si: str, path, header) -> float:
    import pint

    try:
        return float(_ureg().Quantity(1.0, unit).to(si).magnitude)
    except (pint.errors.PintError, ValueError, TypeError, AttributeError, KeyError):
        raise InputError(
            f"column {show_header([header])}: its unit is not convertible to {si}", path
        ) from None


def show_header(cells, *, max_cells=12, max_chars=30) -> str:
    """Header cells for an error message: printable characters only, each cut short.

    Messages never echo data values or raw bytes of a file; the column names are shown
    because they are what the user has to rename or map.
    """
    shown = []
    for c in list(cells)[:max_cells]:
        c = "".join(ch if ch.isprintable() else "?" for ch in str(c))
        shown.append(c if len(c) <= max_chars else c[: max_chars - 1] + "…")
    more = f",… ({len(cells)} cells)" if len(cells) > max_cells else ""
    return repr(",".join(shown) + more)


def check_limit(values_si, role, lines, header, path):
    """Refuse a column whose values exceed the physical limit of its role (names the line)."""
    limit = ROLE_LIMITS.get(role)
    if limit is None:
        return
    bad = np.flatnonzero(~(np.abs(values_si) <= limit))
    if bad.size:
        raise InputError(
            f"line {lines[bad[0]]}, column {show_header([header])}: a value beyond the physical "
            f"range of a {role} (|{role}| ≤ {limit:g} {ROLE_UNITS[role]}); check the unit",
            path,
        )


def csv_rows(path):
    """(line number, stripped cells) of the non-blank, non-``#`` lines of a CSV file.

    The delimiter is sniffed (``,``, ``;`` or tab); quotes are removed.  Shared by every
    log reader so that all of them fail the same way on unreadable or empty files.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_LOG_BYTES:
            raise InputError(
                f"{size / 2**20:.0f} MiB is larger than a log may be "
                f"({MAX_LOG_BYTES / 2**20:.0f} MiB)",
                path,
            )
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except UnicodeDecodeError:
        raise InputError("cannot read as UTF-8 text", path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc.__class__.__name__})", path) from None
    sample = text[:4096]
    if sample.count(";") > sample.count(","):
        delim = ";"
    elif "\t" in sample and "," not in sample:
        delim = "\t"
    else:
        delim = ","
    rows = []
    for lineno, cells in enumerate(csv.reader(text.splitlines(), delimiter=delim), start=1):
        cells = [c.strip().strip('"') for c in cells]
        if not cells or all(not c for c in cells) or cells[0].startswith("#"):
            continue
        rows.append((lineno, cells))
    if not rows:
        raise InputError("file is empty (no header, no data)", path)
    return rows


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def read_table(path, roles, *, required=(), min_rows=10, default_units=None):
    """Read a CSV and return the columns that play the given roles, in SI units.

    Parameters
    ----------
    path : path-like
    roles : sequence of str
        Roles to look for (keys of :data:`ROLE_NAMES`).
    required : sequence of str or of tuples
        Roles that must be present; a tuple means "one of these".
    min_rows : int
        Fewest numeric data rows accepted.
    default_units : dict, optional
        Unit assumed per role when the header names none (else the SI unit).

    Returns
    -------
    dict role → :class:`Column`

    Raises
    ------
    InputError
        Unreadable file, no recognisable header, missing required column, non-numeric cell,
        too few rows, unknown unit.
    """
    path = Path(path)
    rows = csv_rows(path)
    default_units = default_units or {}
    # header: the last non-numeric row before the first all-numeric row
    first_data = next(
        (i for i, (_, c) in enumerate(rows) if all(_is_number(x) for x in c if x)), None
    )
    if first_data is None or first_data == 0:
        raise InputError("no header row naming the columns was found", path)
    head_idx = first_data - 1
    head_line, header = rows[head_idx]
    unit_row = None
    if head_idx >= 1 and all(re.fullmatch(r"\(.*\)|\[.*\]", c) or not c for c in header):
        # Bluehill: names on one row, "(mm),(N)" on the next
        unit_row = [c.strip("()[] ") or None for c in header]
        head_line, header = rows[head_idx - 1]
    found = {}
    for j, cell in enumerate(header):
        name, unit = _split_name_unit(cell)
        if unit_row is not None and j < len(unit_row) and unit_row[j]:
            unit = unit_row[j]
        for role in roles:
            if role not in found and name in ROLE_NAMES[role]:
                found[role] = (j, cell, unit)
    for req in required:
        options = (req,) if isinstance(req, str) else tuple(req)
        if not any(o in found for o in options):
            want = " or ".join(options)
            accepted = ", ".join(sorted({n for o in options for n in ROLE_NAMES[o]}))
            raise InputError(
                f"line {head_line}: no {want} column in header {show_header(header)} "
                f"(accepted names: {accepted})",
                path,
            )
    body = rows[first_data:]
    if len(body) < min_rows:
        raise InputError(f"only {len(body)} data rows; at least {min_rows} are needed", path)
    out = {}
    for role, (j, cell, unit) in found.items():
        vals = np.empty(len(body))
        for i, (lineno, cells) in enumerate(body):
            col = show_header([cell])
            if j >= len(cells):
                raise InputError(f"line {lineno}: missing a value for column {col}", path)
            try:
                v = float(cells[j])
            except ValueError:
                raise InputError(f"line {lineno}, column {col}: not a number", path) from None
            if not np.isfinite(v):
                raise InputError(f"line {lineno}, column {col}: not finite", path)
            vals[i] = v
        si = ROLE_UNITS[role]
        unit = unit or default_units.get(role, si)
        lines = np.array([ln for ln, _ in body])
        with np.errstate(over="ignore"):
            values_si = vals * _factor(unit, si, path, cell)
        check_limit(values_si, role, lines, cell, path)
        out[role] = Column(role, cell, unit, values_si, lines)
    return out
