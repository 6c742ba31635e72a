"""``sample.toml``: schema, unit parsing (pint) and validation into SI values.

Every value with a dimension may be written as a string with units, parsed by pint
(``"0.02 mm"``, ``"24 ug/cm"``, ``"3.2e-12 J*m"``), or as a bare number in the key's
documented SI unit (the ``unit`` column of :data:`SCHEMA`).  A string without a unit, a unit
of the wrong dimension, a negative length, an unknown key or section: each is a
:class:`~fiberlab.errors.ConfigError` that names the file and the key.  Every mistake of a
file is collected before one :class:`ConfigErrors` lists them all, so a second typo does not
wait for the next run; an unknown key gets the closest known one ("did you mean"), and a
bare number out of range the unit that would bring it in.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from . import validate
from .errors import ConfigError
from .text import has_hidden_characters, one_line, show_value
from .units import registry as _ureg

__all__ = [
    "SCHEMA",
    "ConfigErrors",
    "SampleConfig",
    "closest_name",
    "load_sample_config",
    "parse_quantity",
    "unit_factor",
    "read_toml",
    "describe_schema",
]


class ConfigErrors(ConfigError):
    """Every mistake found in one file, reported at once.

    ``problems`` holds each mistake's reason, one line each, naming the key; the message
    is that reason alone for one mistake, else ``"3 errors: (1) …; (2) …; (3) …"`` (at
    most :data:`MAX_LISTED_ERRORS` listed, then how many more).
    """

    def __init__(self, problems, path=None):
        self.problems = tuple(problems)
        if not self.problems:
            raise ValueError("ConfigErrors needs at least one problem")
        super().__init__(_list_problems(self.problems), path)


#: Most mistakes of one file listed in its message (the rest are counted).
MAX_LISTED_ERRORS = 10


def _list_problems(problems) -> str:
    if len(problems) == 1:
        return problems[0]
    shown = [f"({i}) {p}" for i, p in enumerate(problems[:MAX_LISTED_ERRORS], start=1)]
    more = len(problems) - len(shown)
    return f"{len(problems)} errors: " + "; ".join(shown) + (f"; … and {more} more" if more else "")


@dataclass(frozen=True)
class Key:
    """One sample.toml key: its kind, SI unit, constraint and help text."""

    kind: str  # "quantity", "int", "float", "str", "bool", "choice"
    unit: str | None = None
    positive: bool = True
    choices: tuple[str, ...] = ()
    doc: str = ""
    default: Any = None
    #: physical range (SI, inclusive) of a number; outside it the key is refused
    lo: float | None = None
    hi: float | None = None


#: Roles a stage's ``[<section>.columns]`` table may map to a header (see docs/sample_toml.md).
COLUMN_ROLES = {
    "compression": ("gap", "displacement", "position", "force", "time"),
    "stretching": ("length", "extension", "displacement", "force"),
    "oscillation": ("time", "position", "signal"),
    "relaxation": ("time", "force"),
    "masses": ("mass", "length"),
}
_COLUMNS_DOC = (
    "table role → header name, or role → {{ name = …, unit = … }}, for columns fiberlab "
    "does not recognise; roles: {}"
)


def _length(lo, hi, doc, **kw):
    return Key("quantity", "m", lo=lo, hi=hi, doc=doc, **kw)


# Ranges are physical, not typical: wide enough for any fiber a lab measures (nanometre pixels,
# 100 m fibers), narrow enough that a typo or a unit mix-up (D0 = "1 km") is refused by name
# instead of overflowing inside a fit.
SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key("str", doc="sample name (default: the folder name)"),
        "material": Key("str", doc="free text, shown in the report", default=""),
    },
    "fiber": {
        "linear_density": Key("quantity", "kg/m", lo=1e-10, hi=1.0, doc="mass per unit length μ"),
        "linear_density_stderr": Key(
            "quantity", "kg/m", lo=1e-16, hi=1.0, doc="its standard error"
        ),
        "kappa": Key("quantity", "J*m", lo=1e-20, hi=1.0, doc="fallback bending modulus κ"),
        "kappa_stderr": Key("quantity", "J*m", lo=1e-26, hi=1.0, doc="its standard error"),
        "length": _length(1e-5, 100.0, "fiber length (with stack_mass → fiber count)"),
        "length_stderr": _length(1e-12, 100.0, "its standard error"),
    },
    "shapes": {
        "pixel_size": _length(1e-9, 1e-2, "size of one image pixel"),
        "dpi": Key(
            "float", lo=1.0, hi=2.54e7, doc="scan resolution (dots per inch), instead of pixel_size"
        ),
        "polarity": Key(
            "choice",
            choices=("dark", "light"),
            default="dark",
            doc="dark fiber on light background, or the reverse",
        ),
        "max_modes": Key(
            "int", lo=1, hi=100_000, doc="upper bound on the modes kept per fiber (default: data)"
        ),
        "subtract_floor": Key(
            "bool", default=False, doc="subtract the noise floor from ⟨a_k²⟩ before the α fit"
        ),
        "ends": Key(
            "choice",
            choices=("auto", "free", "clamped"),
            default="auto",
            doc="how the photographed fibers' ends are held: free (lying loose: free–free "
            "modes), clamped, or auto (per fiber, from the end slopes against their errors)",
        ),
        "max_slope": Key(
            "float",
            lo=0.01,
            hi=100.0,
            doc="exclude fibers whose largest |ζ0'| is above this, by name (default: none is; "
            "steep fibers are measured, and the small-slope model is flagged, docs/images.md)",
        ),
        "alpha_min_span": Key(
            "float",
            lo=1.1,
            hi=1e4,
            default=3.0,
            doc="α is reported only when its fit spans at least this factor in q",
        ),
        "alpha_min_bins": Key(
            "int", lo=3, hi=10_000, default=5, doc="… and uses at least this many spectrum bins"
        ),
        "alpha_max_stderr": Key(
            "float", lo=1e-3, hi=100.0, default=0.5, doc="… and its bootstrap error is below this"
        ),
        "max_megapixels": Key(
            "float",
            lo=0.01,
            hi=10_000.0,
            doc="largest photo analysed (shapes and stretching reference photos); a larger "
            "one is refused before decoding (default: fiberlab.io.images.DEFAULT_MAX_MEGAPIXELS)",
        ),
    },
    "oscillation": {
        "columns": Key("columns", doc=_COLUMNS_DOC.format(", ".join(COLUMN_ROLES["oscillation"]))),
        "fps": Key(
            "quantity", "Hz", lo=1e-3, hi=1e8, doc="video frame rate (default: from the container)"
        ),
        "length": _length(1e-5, 100.0, "free length of every cantilever, or a table file → length"),
        "clamp_angle": Key(
            "quantity",
            "rad",
            positive=False,
            lo=-math.pi / 2,
            hi=math.pi / 2,
            default=0.0,
            doc='angle of the clamped end above the horizontal: 0 horizontal (default), "90 deg" '
            'pointing up, "-90 deg" hanging down; the gravity-sag correction of κ uses it '
            "(docs/mechanics.md)",
        ),
    },
    "stretching": {
        "columns": Key("columns", doc=_COLUMNS_DOC.format(", ".join(COLUMN_ROLES["stretching"]))),
        "pixel_size": _length(1e-9, 1e-2, "pixel size of the reference photos"),
        "dpi": Key("float", lo=1.0, hi=2.54e7, doc="scan resolution instead of pixel_size"),
        "polarity": Key("choice", choices=("dark", "light"), default="dark", doc="as [shapes]"),
        "method": Key(
            "choice",
            choices=("matrix", "diagonal"),
            default="matrix",
            doc="how the law's modes are summed: exact small-slope (matrix) or the paper's "
            "diagonal form (each clamped mode alone; docs/mechanics.md compares them)",
        ),
        "law": Key(
            "choice",
            choices=("rod", "paper"),
            default="rod",
            doc="stretching law: the extensible rod with a stress-free reference shape (rod) "
            "or the paper's printed formula with its κ/μ0 term (paper, to reproduce its "
            "Table 1; docs/mechanics.md measures both against the exact elastica)",
        ),
    },
    "relaxation": {
        "columns": Key("columns", doc=_COLUMNS_DOC.format(", ".join(COLUMN_ROLES["relaxation"]))),
    },
    "masses": {
        "columns": Key("columns", doc=_COLUMNS_DOC.format(", ".join(COLUMN_ROLES["masses"]))),
    },
    "compression": {
        "columns": Key("columns", doc=_COLUMNS_DOC.format(", ".join(COLUMN_ROLES["compression"]))),
        "cycle": Key(
            "cycle",
            default=1,
            doc='which loading ramp of a cyclic log is fitted: 1, 2, … or "all" (each ramp, '
            "with Φ_exp per cycle and the hysteresis)",
        ),
        "Lx": _length(1e-5, 100.0, "stack length along the fibers"),
        "Ly": _length(1e-5, 100.0, "stack width across the fibers"),
        "fiber_count": Key("float", lo=1.0, hi=1e12, doc="number of fibers N in the stack"),
        "stack_mass": Key("quantity", "kg", lo=1e-12, hi=1e4, doc="stack mass (N = mass/(μ L))"),
        "stack_mass_stderr": Key("quantity", "kg", lo=1e-15, hi=1e4, doc="its standard error"),
        "D0": _length(1e-7, 10.0, "gap at first contact (default: detected from the log)"),
        "gap_start": _length(1e-7, 10.0, "gap at the first row of a displacement-only log"),
        "wavelength": _length(1e-7, 100.0, "λ of P_ref (default: 2π/q of the first spectrum row)"),
        "planes": Key("float", lo=1.0, hi=1e9, doc="fibers per plane 𝒩 (default √N)"),
        "rho": Key(
            "quantity", "1/m", lo=1e-3, hi=1e12, doc="density of stress planes ρ (default √N/Ly)"
        ),
        "fit_min_stress": Key(
            "quantity", "Pa", lo=1e-9, hi=1e12, doc="lower stress bound of the Φ_exp fit"
        ),
        "fit_max_D0_over_D": Key(
            "float",
            lo=1.0,
            hi=1e6,
            doc="upper D0/D bound of the Φ_exp fit (D0 as given, else from a first fit)",
        ),
    },
}

#: Largest sample.toml read (a configuration is a few hundred bytes).
MAX_CONFIG_BYTES = 1 << 20
#: Longest name or material text accepted.
MAX_TEXT_CHARS = 200


# A quantity is a plain decimal number and a unit expression made of unit names with small
# integer powers: no arithmetic, so "10**400 mm" or "9**9**9 mm" is refused at once instead of
# being evaluated by pint (an OverflowError, or a 370-million-digit integer).
_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d{1,4})?"
_FACTOR = r"[^\W\d]\w*(?:\s*(?:\*\*|\^)\s*[+-]?\d)?"
_UNIT = rf"(?:1\s*)?/\s*{_FACTOR}|{_FACTOR}(?:\s*[*/·]\s*{_FACTOR}|\s+{_FACTOR})*"
_QUANTITY = re.compile(rf"\s*(?P<number>{_NUMBER})\s*(?P<unit>{_UNIT})\s*")


@lru_cache(maxsize=256)
def unit_factor(unit_text: str, target: str) -> float:
    """Factor that converts ``unit_text`` to ``target`` (pint parses only the unit expression).

    Raises
    ------
    ValueError
        Unknown unit, or a dimension other than ``target``'s (message says which).
    """
    import pint

    text = unit_text.replace("·", "*").replace("^", "**")
    try:
        q = _ureg().Quantity(1.0, text)
    except (pint.errors.PintError, ValueError, TypeError, AttributeError, KeyError) as exc:
        raise ValueError(f"unknown unit {unit_text!r}") from exc
    try:
        factor = float(q.to(target).magnitude)
    except pint.errors.DimensionalityError:
        raise ValueError(f"{unit_text!r} is not convertible to {target}") from None
    if not math.isfinite(factor) or factor <= 0:
        raise ValueError(f"unit {unit_text!r} has no finite factor to {target}")
    return factor


#: Units offered when a bare number (read in the SI unit) is out of range, the ones a lab
#: most often writes first: the first that brings the value into range is suggested.
SUGGESTED_UNITS = {
    "m": ("mm", "um", "cm", "nm"),
    "kg/m": ("ug/cm", "mg/m", "g/m"),
    "kg": ("g", "mg"),
    "1/m": ("1/mm", "1/cm"),
    "Hz": ("kHz",),
    "Pa": ("kPa", "MPa"),
}


def _unit_hint(value, unit, lo, hi) -> str:
    """For a bare number out of range: which unit it is read in, and a unit that would
    bring it into range (``did you mean "0.04 mm"?``) when one of :data:`SUGGESTED_UNITS`
    does."""
    hint = f" (a bare number is read in {unit}"
    for candidate in SUGGESTED_UNITS.get(unit, ()):
        try:
            si = float(value) * unit_factor(candidate, unit)
        except (OverflowError, ValueError):  # a 400-digit integer: no unit helps
            break
        if lo <= si <= hi:
            return hint + f': did you mean "{show_value(value)} {candidate}"?)'
    return hint + ")"


def _check_range(number, lo, hi, shown, unit, where, path, bare=None):
    """Refuse ``number`` outside [lo, hi]; ``bare``: the user's bare number, hinted at."""
    if lo is not None and hi is not None and not lo <= number <= hi:
        u = f" {unit}" if unit and unit not in ("", "1") else ""
        hint = _unit_hint(bare, unit, lo, hi) if bare is not None and u else ""
        raise ConfigError(
            f"{where} = {shown}: outside the physical range {lo:g} – {hi:g}{u}{hint}", path
        )


def closest_name(word, known) -> str | None:
    """The known name closest to ``word``, for a "did you mean" in an error message.

    Parameters
    ----------
    word : object
        The name a user wrote; anything but text (or text over 100 characters) has none.
    known : iterable of str
        The names allowed there.

    Returns
    -------
    str or None
        A known name equal to ``word`` but for case, else the closest by
        :func:`difflib.get_close_matches` (ratio ≥ 0.6), else None.

    Examples
    --------
    >>> closest_name("kapa", ["kappa", "length"]), closest_name("lx", ["Lx", "Ly"])
    ('kappa', 'Lx')
    >>> closest_name("zzz", ["kappa"]) is None
    True
    """
    if not isinstance(word, str) or len(word) > 100:
        return None
    known = list(known)
    same = [k for k in known if k.casefold() == word.casefold()]
    close = same or difflib.get_close_matches(word, known, n=1, cutoff=0.6)
    return close[0] if close else None


def _did_you_mean(word, known) -> str:
    """`` (did you mean 'kappa'?)`` for the known name closest to ``word``, or ``""``."""
    close = closest_name(word, known)
    return "" if close is None else f" (did you mean {close!r}?)"


def _elsewhere(key, here: str) -> str:
    """`` (it belongs in [fiber])`` when ``key`` is a key of another table, or ``""``."""
    homes = [s for s, keys in SCHEMA.items() if s != here and key in keys]
    if not homes:
        return ""
    where = [f"[{s}]" if s else "the top, before any [table]" for s in homes]
    return " (it belongs in " + " or ".join(where) + ")"


def parse_quantity(
    value, unit: str, *, where: str, path=None, positive=True, lo=None, hi=None
) -> float:
    """Convert a sample.toml value to a float in ``unit``.

    Parameters
    ----------
    value : str or number
        ``"24 ug/cm"`` (a decimal number and a unit expression: names, ``*``, ``/``, small
        integer powers) or a bare number already in ``unit``.
    unit : str
        Target SI unit.
    where : str
        Key name for error messages, e.g. ``"[fiber] linear_density"``.
    path : path-like, optional
        File named in errors.
    positive : bool
        Reject zero and negative values.
    lo, hi : float, optional
        Physical range (in ``unit``, inclusive); outside it the value is refused.

    Raises
    ------
    ConfigError
        Not a number followed by a unit, unknown or wrong unit, not finite, not positive,
        outside the range; the message names the key and shows the value.
    """
    shown = show_value(value)
    if isinstance(value, bool):
        raise ConfigError(f"{where}: expected a quantity in {unit}, got {shown}", path)
    bare = None
    if isinstance(value, (int, float)):
        bare = value
        if isinstance(value, int):  # exact, before float() can overflow
            _check_range(value, lo, hi, shown, unit, where, path, bare=bare)
        number = float(value)
    elif isinstance(value, str):
        m = _QUANTITY.fullmatch(value) if len(value) <= 200 else None
        if m is None:
            if re.fullmatch(rf"\s*{_NUMBER}\s*", value[:200]):
                raise ConfigError(f"{where} = {shown} has no unit (expected {unit})", path)
            raise ConfigError(
                f"{where} = {shown}: cannot parse it as a number followed by a unit in {unit} "
                '(e.g. "60 mm" or "24 ug/cm"; no arithmetic)',
                path,
            )
        unit_text = m["unit"]
        if unit_text.startswith("/"):
            unit_text = "1" + unit_text
        try:
            factor = unit_factor(unit_text, unit)
        except ValueError as exc:
            raise ConfigError(f"{where} = {shown}: {exc}", path) from None
        number = float(m["number"]) * factor
    else:
        raise ConfigError(f"{where}: expected a quantity in {unit}, got {shown}", path)
    if not math.isfinite(number):
        raise ConfigError(f"{where} = {shown}: value must be finite", path)
    if positive and number <= 0:
        raise ConfigError(f"{where} = {shown}: must be positive", path)
    _check_range(number, lo, hi, shown, unit, where, path, bare=bare)
    return number


def _convert(key: Key, value, where, path):
    shown = show_value(value)
    if key.kind == "quantity":
        return parse_quantity(
            value, key.unit, where=where, path=path, positive=key.positive, lo=key.lo, hi=key.hi
        )
    if key.kind in ("int", "float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {shown}", path)
        if key.kind == "int" and (isinstance(value, float) and not value.is_integer()):
            raise ConfigError(f"{where}: expected an integer, got {shown}", path)
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{where} = {shown}: must be a finite number", path)
        if key.positive and value <= 0:
            raise ConfigError(f"{where} = {shown}: must be positive", path)
        _check_range(value, key.lo, key.hi, shown, "", where, path)  # exact for huge ints
        return int(value) if key.kind == "int" else float(value)
    if key.kind == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected text, got {shown}", path)
        if len(value) > MAX_TEXT_CHARS:
            raise ConfigError(
                f"{where}: text of {len(value)} characters (at most {MAX_TEXT_CHARS})", path
            )
        if has_hidden_characters(value):
            raise ConfigError(
                f"{where} = {shown}: control, line-separator or reordering characters are "
                "not allowed",
                path,
            )
        return value
    if key.kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {shown}", path)
        return value
    if key.kind == "columns":
        problems: list[str] = []
        columns = _convert_columns(value, where, path, problems)
        if problems:
            raise ConfigErrors(problems, path)
        return columns
    if key.kind == "cycle":
        if value == "all":
            return value
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 100_000:
            raise ConfigError(f'{where}: expected a cycle number ≥ 1 or "all", got {shown}', path)
        return int(value)
    if key.kind == "choice":
        if not isinstance(value, str) or value not in key.choices:
            raise ConfigError(
                f"{where}: must be one of {', '.join(key.choices)}, got {shown}"
                f"{_did_you_mean(value, key.choices)}",
                path,
            )
        return value
    raise AssertionError(key.kind)


def _convert_columns(value, where, path, problems: list) -> dict:
    """A ``[<section>.columns]`` table: role → (header name, unit or None).

    The reason of each bad role is appended to ``problems``; the good roles are returned.
    """
    section = where.strip("[]").split("]")[0]
    if not isinstance(value, dict):
        problems.append(f"{where} must be a table ([{section}.columns])")
        return {}
    out: dict = {}
    for role, spec in value.items():
        try:
            out[role] = _convert_column(section, role, spec, out, path)
        except ConfigError as exc:
            problems.append(exc.reason)
    return out


def _convert_column(section, role, spec, mapped: dict, path) -> tuple:
    """One role of ``[<section>.columns]`` → (header name, unit or None)."""
    from .io.tables import ROLE_ALIASES, ROLE_UNITS

    allowed = COLUMN_ROLES[section]
    at = f"[{section}.columns] {show_value(role)}"
    if role not in allowed:
        hint = _did_you_mean(role, allowed) or f" (known: {', '.join(allowed)})"
        raise ConfigError(f"unknown role {at}{hint}", path)
    if isinstance(spec, str):
        name, unit = spec, None
    elif isinstance(spec, dict) and set(spec) <= {"name", "unit"} and "name" in spec:
        name, unit = spec["name"], spec.get("unit")
    else:
        raise ConfigError(
            f"{at}: expected a header name or {{ name = …, unit = … }}, got {show_value(spec)}",
            path,
        )
    if not isinstance(name, str) or not name.strip() or len(name) > MAX_TEXT_CHARS:
        raise ConfigError(f"{at}: the header name must be non-empty text", path)
    si = ROLE_UNITS.get(ROLE_ALIASES.get(role, role))
    if unit is not None:
        if not isinstance(unit, str) or si is None:
            raise ConfigError(f"{at}: a unit is text, and only for roles that have one", path)
        try:
            unit_factor(unit, si)
        except ValueError as exc:
            raise ConfigError(f"{at}: {exc}", path) from None
    if any(name.strip().casefold() == n.strip().casefold() for n, _ in mapped.values()):
        raise ConfigError(f"{at}: the column {show_value(name)} is mapped twice", path)
    return name, unit


@dataclass(frozen=True)
class SampleConfig:
    """A validated sample.toml: ``values[section][key]`` in SI units, plus where it came from.

    ``get("compression", "Lx")`` returns the value or the schema default (None if none).
    ``oscillation_lengths`` maps a recording file name to its free length (m).
    """

    path: Path | None
    name: str
    material: str
    values: dict[str, dict[str, Any]] = field(default_factory=dict)
    oscillation_lengths: dict[str, float] = field(default_factory=dict)

    def get(self, section: str, key: str, default=None):
        v = self.values.get(section, {}).get(key)
        if v is not None:
            return v
        spec = SCHEMA[section][key]
        return spec.default if spec.default is not None else default

    def pixel_size_m(self, section: str) -> float | None:
        """Pixel size of a photo section ("shapes" or "stretching"), from pixel_size or dpi."""
        px = self.get(section, "pixel_size")
        if px is not None:
            return px
        dpi = self.get(section, "dpi")
        return None if dpi is None else 0.0254 / dpi

    def oscillation_length_m(self, file_name: str) -> float | None:
        """Free length of the cantilever recorded in ``file_name`` (per-file table first)."""
        return self.oscillation_lengths.get(file_name, self.get("oscillation", "length"))

    def to_dict(self) -> dict:
        """Resolved settings (SI), for provenance."""
        out = {"name": self.name, "material": self.material}
        for sec, vals in self.values.items():
            if sec and vals:
                out[sec] = dict(vals)
        if self.oscillation_lengths:
            out.setdefault("oscillation", {})["length_per_file"] = dict(self.oscillation_lengths)
        return out


class _Collector:
    """The mistakes of one file: each check runs, and its reason is kept instead of raised."""

    def __init__(self, path):
        self.path = path
        self.problems: list[str] = []

    def add(self, exc: ConfigError):
        self.problems.extend(exc.problems if isinstance(exc, ConfigErrors) else [exc.reason])

    def convert(self, key: Key, value, where, into: dict, name: str):
        """``into[name]`` = the converted value, or the mistake kept."""
        try:
            into[name] = _convert(key, value, where, self.path)
        except ConfigError as exc:
            self.add(exc)

    def done(self):
        if self.problems:
            raise ConfigErrors(self.problems, self.path)


def _unknown_top(top) -> str:
    sections = [s for s in SCHEMA if s]
    close = closest_name(top, list(SCHEMA[""]) + sections)
    if close is not None:
        hint = f" (did you mean {f'[{close}]' if close in sections else repr(close)}?)"
    else:
        known = ", ".join(list(SCHEMA[""]) + [f"[{s}]" for s in sections])
        hint = _elsewhere(top, "") or f" (known: {known})"
    return f"unknown key or section {show_value(top)}{hint}"


def _unknown_key(top, key) -> str:
    hint = _did_you_mean(key, SCHEMA[top]) or _elsewhere(key, top)
    known = f" (known: {', '.join(SCHEMA[top])})"
    return f"unknown key {show_value(f'[{top}] {key}')}" + (hint or known)


def parse_sample_config(data: dict, *, path=None, default_name="sample") -> SampleConfig:
    """Validate a parsed TOML mapping (see :data:`SCHEMA`) into a :class:`SampleConfig`.

    Raises
    ------
    ConfigErrors
        Every mistake in ``data`` at once (unknown keys and sections with the closest known
        name, bad values), one reason each, naming the key.
    """
    values: dict[str, dict[str, Any]] = {sec: {} for sec in SCHEMA}
    osc_lengths: dict[str, float] = {}
    found = _Collector(path)
    for top, val in data.items():
        if top in SCHEMA and top != "":
            if not isinstance(val, dict):
                found.problems.append(f"[{top}] must be a table")
                continue
            for key, v in val.items():
                if top == "oscillation" and key == "length" and isinstance(v, dict):
                    _oscillation_lengths(v, found, osc_lengths)
                elif key not in SCHEMA[top]:
                    found.problems.append(_unknown_key(top, key))
                else:
                    found.convert(SCHEMA[top][key], v, f"[{top}] {key}", values[top], key)
        elif top in SCHEMA[""]:
            found.convert(SCHEMA[""][top], val, top, values[""], top)
        else:
            found.problems.append(_unknown_top(top))
    for sec in ("shapes", "stretching"):
        if "pixel_size" in values[sec] and "dpi" in values[sec]:
            found.problems.append(f"[{sec}]: give pixel_size or dpi, not both")
    found.done()
    name = values[""].get("name", default_name)
    material = values[""].get("material", "")
    return SampleConfig(
        path=None if path is None else Path(path),
        name=name,
        material=material,
        values=values,
        oscillation_lengths=osc_lengths,
    )


def _oscillation_lengths(table: dict, found: _Collector, into: dict):
    """``[oscillation.length]``: recording file name → free length (m)."""
    spec = SCHEMA["oscillation"]["length"]
    for fname, length in table.items():
        try:
            into[str(fname)] = parse_quantity(
                length,
                "m",
                where=f"[oscillation.length] {show_value(fname)}",
                path=found.path,
                lo=spec.lo,
                hi=spec.hi,
            )
        except ConfigError as exc:
            found.add(exc)


def read_toml(path, *, max_bytes: int = MAX_CONFIG_BYTES, what: str = "configuration") -> dict:
    """Read a TOML file safely: bounded size, UTF-8, bounded nesting, one-line errors.

    Used for sample.toml and for simulation sweep files.

    Raises
    ------
    ConfigError
        Missing, not a file, larger than ``max_bytes``, unreadable, not UTF-8, not TOML,
        nested too deeply, or an integer beyond Python's digit limit.
    """
    path = Path(path)
    try:
        st = path.stat()
        if not path.is_file():
            raise ConfigError(f"is not a file (expected a {what} file)", path)
        if st.st_size > max_bytes:
            raise ConfigError(
                f"is {st.st_size:,} bytes, too large for a {what} (at most {max_bytes:,})",
                path,
            )
        with open(path, "rb") as fh:
            raw = fh.read(max_bytes + 1)
    except FileNotFoundError:
        raise ConfigError(f"{what} file not found", path) from None
    except OSError as exc:
        raise ConfigError(f"cannot read ({exc.strerror or exc.__class__.__name__})", path) from None
    if len(raw) > max_bytes:
        raise ConfigError(f"is larger than {max_bytes:,} bytes", path)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"not UTF-8 text (byte {exc.start} is 0x{raw[exc.start]:02x}); save it as UTF-8",
            path,
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"invalid TOML: {one_line(exc)}", path) from None
    except RecursionError:
        raise ConfigError("invalid TOML: arrays or tables nested too deeply", path) from None
    except ValueError as exc:  # e.g. an integer beyond Python's digit limit
        raise ConfigError(f"invalid TOML: {one_line(exc)}", path) from None


def load_sample_config(path) -> SampleConfig:
    """Read and validate ``sample.toml``; the sample name defaults to the folder name.

    Examples
    --------
    Values are converted to SI; a pixel size may be given as a dpi:

    >>> import pathlib, tempfile
    >>> from fiberlab import load_sample_config
    >>> folder = tempfile.TemporaryDirectory()
    >>> sample = pathlib.Path(folder.name) / "PP2"
    >>> sample.mkdir()
    >>> _ = (sample / "sample.toml").write_text(
    ...     'material = "polypropylene"\\n[fiber]\\nlinear_density = "71 ug/cm"\\n'
    ...     '[shapes]\\ndpi = 1200\\n[compression]\\nLx = "60 mm"\\nLy = "12 mm"\\n')
    >>> cfg = load_sample_config(sample / "sample.toml")
    >>> cfg.name, cfg.material, cfg.get("fiber", "linear_density")  # kg/m
    ('PP2', 'polypropylene', 7.1e-06)
    >>> f"{cfg.pixel_size_m('shapes') * 1e6:.2f} µm", cfg.get("compression", "Lx")
    ('21.17 µm', 0.06)
    >>> folder.cleanup()

    Raises
    ------
    ConfigError
        The file cannot be read as TOML (:func:`read_toml`: its first syntax error), or, as
        :class:`ConfigErrors`, every mistake in its keys and values at once.
    """
    path = validate.path("path", path)
    data = read_toml(path, what="sample.toml")
    return parse_sample_config(data, path=path, default_name=path.parent.name)


def describe_schema() -> str:
    """The schema as Markdown (used for docs/sample_toml.md)."""
    lines = [
        "| section | key | type | SI unit of bare numbers | allowed range (SI) | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for sec, keys in SCHEMA.items():
        for name, k in keys.items():
            kind = k.kind if k.kind != "choice" else " / ".join(f'"{c}"' for c in k.choices)
            rng = "–" if k.lo is None else f"{k.lo:g} – {k.hi:g}"
            if k.kind == "str":
                rng = f"≤ {MAX_TEXT_CHARS} characters, no control or reordering characters"
            lines.append(
                f"| {sec and f'[{sec}]'} | `{name}` | {kind} | {k.unit or '–'} | {rng} | {k.doc} |"
            )
    return "\n".join(lines)
