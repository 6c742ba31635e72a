"""``sample.toml``: schema, unit parsing (pint) and validation into SI values.

Every value with a dimension may be written as a string with units, parsed by pint
(``"0.02 mm"``, ``"24 ug/cm"``, ``"3.2e-12 J*m"``), or as a bare number in the key's
documented SI unit (the ``unit`` column of :data:`SCHEMA`).  A string without a unit, a unit
of the wrong dimension, a negative length, an unknown key or section: each is a
:class:`~fiberlab.errors.ConfigError` that names the file and the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = ["SCHEMA", "SampleConfig", "load_sample_config", "parse_quantity", "describe_schema"]


@dataclass(frozen=True)
class Key:
    """One sample.toml key: its kind, SI unit, constraint and help text."""

    kind: str  # "quantity", "int", "float", "str", "bool", "choice", "range"
    unit: str | None = None
    positive: bool = True
    choices: tuple[str, ...] = ()
    doc: str = ""
    default: Any = None


_LENGTH = dict(kind="quantity", unit="m")
SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key("str", doc="sample name (default: the folder name)"),
        "material": Key("str", doc="free text, shown in the report", default=""),
    },
    "fiber": {
        "linear_density": Key("quantity", "kg/m", doc="mass per unit length μ"),
        "linear_density_stderr": Key("quantity", "kg/m", doc="its standard error"),
        "kappa": Key("quantity", "J*m", doc="fallback bending modulus κ"),
        "kappa_stderr": Key("quantity", "J*m", doc="its standard error"),
        "length": Key(**_LENGTH, doc="fiber length (with stack_mass → fiber count)"),
        "length_stderr": Key(**_LENGTH, doc="its standard error"),
    },
    "shapes": {
        "pixel_size": Key(**_LENGTH, doc="size of one image pixel"),
        "dpi": Key("float", doc="scan resolution (dots per inch), instead of pixel_size"),
        "polarity": Key(
            "choice",
            choices=("dark", "light"),
            default="dark",
            doc="dark fiber on light background, or the reverse",
        ),
        "max_modes": Key("int", doc="upper bound on the modes kept per fiber (default: data)"),
        "subtract_floor": Key(
            "bool", default=False, doc="subtract the noise floor from ⟨a_k²⟩ before the α fit"
        ),
    },
    "oscillation": {
        "fps": Key("quantity", "Hz", doc="video frame rate (default: from the container)"),
        "length": Key(**_LENGTH, doc="free length of every cantilever, or a table file → length"),
    },
    "stretching": {
        "pixel_size": Key(**_LENGTH, doc="pixel size of the reference photos"),
        "dpi": Key("float", doc="scan resolution instead of pixel_size"),
        "polarity": Key("choice", choices=("dark", "light"), default="dark", doc="as [shapes]"),
        "method": Key(
            "choice",
            choices=("matrix", "diagonal"),
            default="matrix",
            doc="stretching law: exact small-slope (matrix) or the paper's diagonal "
            "form (κ 0.96–1.45× the matrix value, docs/mechanics.md)",
        ),
    },
    "compression": {
        "Lx": Key(**_LENGTH, doc="stack length along the fibers"),
        "Ly": Key(**_LENGTH, doc="stack width across the fibers"),
        "fiber_count": Key("float", doc="number of fibers N in the stack"),
        "stack_mass": Key("quantity", "kg", doc="stack mass (N = mass/(μ L))"),
        "stack_mass_stderr": Key("quantity", "kg", doc="its standard error"),
        "D0": Key(**_LENGTH, doc="gap at first contact (default: detected from the log)"),
        "gap_start": Key(**_LENGTH, doc="gap at the first row of a displacement-only log"),
        "wavelength": Key(**_LENGTH, doc="λ of P_ref (default: 2π/q of the first spectrum row)"),
        "planes": Key("float", doc="fibers per plane 𝒩 (default √N)"),
        "rho": Key("quantity", "1/m", doc="density of stress planes ρ (default √N/Ly)"),
        "fit_min_stress": Key("quantity", "Pa", doc="lower stress bound of the Φ_exp fit"),
        "fit_max_D0_over_D": Key(
            "float", doc="upper D0/D bound of the Φ_exp fit (D0 as given, else from a first fit)"
        ),
    },
}


@lru_cache(maxsize=1)
def _ureg():
    import pint

    return pint.UnitRegistry()


def parse_quantity(value, unit: str, *, where: str, path=None, positive=True) -> float:
    """Convert a sample.toml value to a float in ``unit``.

    Parameters
    ----------
    value : str or number
        ``"24 ug/cm"`` (pint syntax) or a bare number already in ``unit``.
    unit : str
        Target SI unit.
    where : str
        Key name for error messages, e.g. ``"[fiber] linear_density"``.
    path : path-like, optional
        File named in errors.
    positive : bool
        Reject zero and negative values.
    """
    if isinstance(value, bool):
        raise ConfigError(f"{where}: expected a quantity in {unit}, got {value!r}", path)
    if isinstance(value, (int, float)):
        number = float(value)
    elif isinstance(value, str):
        import pint

        ureg = _ureg()
        try:
            q = ureg.Quantity(value.strip())
        except (pint.errors.PintError, ValueError, TypeError, AttributeError) as exc:
            raise ConfigError(
                f"{where}: cannot parse {value!r} as a quantity ({exc})", path
            ) from exc
        if isinstance(q, (int, float)) or q.dimensionless and unit not in ("", "1"):
            raise ConfigError(f"{where}: {value!r} has no unit (expected {unit})", path)
        try:
            number = float(q.to(unit).magnitude)
        except pint.errors.DimensionalityError as exc:
            raise ConfigError(f"{where}: {value!r} is not convertible to {unit}", path) from exc
    else:
        raise ConfigError(f"{where}: expected a quantity in {unit}, got {value!r}", path)
    if not math.isfinite(number):
        raise ConfigError(f"{where}: value must be finite, got {value!r}", path)
    if positive and number <= 0:
        raise ConfigError(f"{where}: must be positive, got {value!r}", path)
    return number


def _convert(key: Key, value, where, path):
    if key.kind == "quantity":
        return parse_quantity(value, key.unit, where=where, path=path, positive=key.positive)
    if key.kind in ("int", "float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}", path)
        if key.kind == "int" and int(value) != value:
            raise ConfigError(f"{where}: expected an integer, got {value!r}", path)
        if not math.isfinite(value) or (key.positive and value <= 0):
            raise ConfigError(f"{where}: must be a positive finite number, got {value!r}", path)
        return int(value) if key.kind == "int" else float(value)
    if key.kind == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected text, got {value!r}", path)
        return value
    if key.kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}", path)
        return value
    if key.kind == "choice":
        if value not in key.choices:
            raise ConfigError(
                f"{where}: must be one of {', '.join(key.choices)}, got {value!r}", path
            )
        return value
    raise AssertionError(key.kind)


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


def parse_sample_config(data: dict, *, path=None, default_name="sample") -> SampleConfig:
    """Validate a parsed TOML mapping (see :data:`SCHEMA`) into a :class:`SampleConfig`."""
    values: dict[str, dict[str, Any]] = {sec: {} for sec in SCHEMA}
    osc_lengths: dict[str, float] = {}
    for top, val in data.items():
        if top in SCHEMA and top != "":
            if not isinstance(val, dict):
                raise ConfigError(f"[{top}] must be a table", path)
            for key, v in val.items():
                where = f"[{top}] {key}"
                if top == "oscillation" and key == "length" and isinstance(v, dict):
                    for fname, length in v.items():
                        osc_lengths[str(fname)] = parse_quantity(
                            length, "m", where=f"[oscillation.length] {fname}", path=path
                        )
                    continue
                if key not in SCHEMA[top]:
                    raise ConfigError(
                        f"unknown key {where!r} (known: {', '.join(SCHEMA[top])})", path
                    )
                values[top][key] = _convert(SCHEMA[top][key], v, where, path)
        elif top in SCHEMA[""]:
            values[""][top] = _convert(SCHEMA[""][top], val, top, path)
        else:
            known = ", ".join(list(SCHEMA[""]) + [f"[{s}]" for s in SCHEMA if s])
            raise ConfigError(f"unknown key or section {top!r} (known: {known})", path)
    for sec in ("shapes", "stretching"):
        if "pixel_size" in values[sec] and "dpi" in values[sec]:
            raise ConfigError(f"[{sec}]: give pixel_size or dpi, not both", path)
    name = values[""].get("name", default_name)
    material = values[""].get("material", "")
    return SampleConfig(
        path=None if path is None else Path(path),
        name=name,
        material=material,
        values=values,
        oscillation_lengths=osc_lengths,
    )


def load_sample_config(path) -> SampleConfig:
    """Read and validate ``sample.toml``; the sample name defaults to the folder name."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read ({exc.strerror or exc})", path) from exc
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError("not UTF-8 text", path) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"invalid TOML: {exc}", path) from exc
    return parse_sample_config(data, path=path, default_name=path.parent.name)


def describe_schema() -> str:
    """The schema as Markdown (used for docs/sample_toml.md)."""
    lines = [
        "| section | key | type | SI unit of bare numbers | meaning |",
        "|---|---|---|---|---|",
    ]
    for sec, keys in SCHEMA.items():
        for name, k in keys.items():
            kind = k.kind if k.kind != "choice" else " / ".join(f'"{c}"' for c in k.choices)
            lines.append(
                f"| {sec and f'[{sec}]'} | `{name}` | {kind} | {k.unit or '–'} | {k.doc} |"
            )
    return "\n".join(lines)
