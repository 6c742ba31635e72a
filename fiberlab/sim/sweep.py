"""Sweeps of compression runs (α × seeds × settings) from a SWEEP.toml file.

One task is one whole sequential D-sweep of one system realisation
(:func:`fiberlab.sim.protocol.run_compression`); it writes its own folder, so a rerun skips
finished tasks and resumes interrupted ones.  Tasks run in local processes (default) or on
a Dask cluster (``scheduler="tcp://HOST:PORT"`` or ``"local"``; needs ``dask[distributed]``,
imported only then).  Every worker runs single-threaded (NUMBA_NUM_THREADS = OMP_NUM_THREADS
= 1): the parallelism is across tasks.  Snapshots go to disk, workers return one summary row.

The sweep is validated as a whole before anything is written or run (:func:`load_sweep`):
every key's type and range (the table in docs/simulations.md), the task count, an estimate
of each task's memory against this machine's available memory (refused above half of it),
and then every task's stack is built (cheap once the sizes are known to be sane) so that a
shape the engine cannot resolve stops the sweep instead of becoming an error row.  Every
refusal is a :class:`fiberlab.errors.ConfigError` naming the file, the key, the value and
the allowed range.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ..config import read_toml
from ..errors import ConfigError, FiberlabError
from ..io.atomic import atomic_write_file
from ..text import one_line, show_value
from .minimize import FireParams
from .protocol import Protocol

if TYPE_CHECKING:
    from .analysis import PhiWindow

__all__ = [
    "load_sweep",
    "run_sweep",
    "run_task",
    "sweep_toml",
    "task_id_value",
    "SWEEP_KEYS",
    "SWEEP_RULES",
]

_SYSTEM_KEYS = {
    "ref": {"kind", "n_fibers", "n_beads", "n_waves", "d0", "kappa"},
    "smd": {"kind", "n_fibers", "n_beads", "n_waves", "amplitude", "kappa", "wavelength_spread"},
    "pld": {"kind", "n_fibers", "n_beads", "alpha", "zeta_rms", "kmin", "kmax", "kappa",
            "exact_spectrum"},
}
_REQUIRED = {
    "ref": ("n_fibers", "n_beads", "n_waves", "d0"),
    "smd": ("n_fibers", "n_beads", "n_waves", "amplitude"),
    "pld": ("n_fibers", "n_beads", "alpha", "zeta_rms"),
}
_PROTOCOL_KEYS = {"D_end_ratio", "n_steps", "spacing", "save_snapshots", "f_tol_rel"}
_FIRE_KEYS = {f.name for f in fields(FireParams)}
_SWEEP_KEYS = {"name", "out_dir", "seeds", "jobs"}
_ANALYSIS_KEYS = {"phi_range", "max_rms_log", "min_gap", "min_points"}
#: Allowed tables and keys of SWEEP.toml.
SWEEP_KEYS = {
    "sweep": _SWEEP_KEYS,
    "system": set().union(*_SYSTEM_KEYS.values()),
    "protocol": _PROTOCOL_KEYS,
    "fire": _FIRE_KEYS,
    "analysis": _ANALYSIS_KEYS,
}

#: A sweep file larger than this is refused unread (a real one is a few hundred bytes).
MAX_SWEEP_BYTES = 1 << 20
#: Most tasks one sweep may expand to, and most values in one list.
MAX_TASKS = 100_000
MAX_LIST = 10_000


@dataclass(frozen=True)
class _Rule:
    """Type and range of one key: ``kind`` is "int", "float" (an int is accepted) or "bool"."""

    kind: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def text(self) -> str:
        if self.kind == "bool":
            return "true or false"
        what = "an integer" if self.kind == "int" else "a number"

        def num(x, inf):
            if x is None:
                return inf
            return str(int(x)) if float(x).is_integer() and abs(x) < 1e7 else f"{x:g}"

        lo, hi = num(self.lo, "-inf"), num(self.hi, "inf")
        rng = f"{'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"
        return f"{what} in {rng}" + (f" {self.unit}" if self.unit else "")

    def ok(self, v) -> bool:
        if self.kind == "bool":
            return isinstance(v, bool)
        if isinstance(v, bool) or not isinstance(v, int | float):
            return False
        if self.kind == "int" and not isinstance(v, int):
            return False
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        return not (self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi))


_POS = dict(lo=0.0, lo_open=True)
#: Type and range of every key (docs/simulations.md has the same table, with the reasons).
#: Ranges are what the engine can run and the model means, not what a study usually uses;
#: the cross-key checks (beads per wavelength, kmin < kmax, slopes, the final wall gap,
#: memory) are made per task in :func:`load_sweep`.
SWEEP_RULES: dict[str, dict[str, _Rule]] = {
    "sweep": {"jobs": _Rule("int", 1, 1024)},
    "system": {
        "n_fibers": _Rule("int", 2, 100_000),
        "n_beads": _Rule("int", 16, 1_000_000),
        "n_waves": _Rule("int", 1, 125_000),
        "d0": _Rule("float", hi=1e3, unit="σ", **_POS),
        "amplitude": _Rule("float", hi=1e3, unit="σ", **_POS),
        "kappa": _Rule("float", hi=1e8, unit="ε σ", **_POS),
        "wavelength_spread": _Rule("float", 0.0, 1.0),
        "alpha": _Rule("float", 1.0, 20.0, lo_open=True),
        "zeta_rms": _Rule("float", hi=1e3, unit="σ", **_POS),
        "kmin": _Rule("int", 0, 250_000),
        "kmax": _Rule("int", 1, 250_000),
        "exact_spectrum": _Rule("bool"),
    },
    "protocol": {
        "D_end_ratio": _Rule("float", -1.0, 1.0, lo_open=True, hi_open=True),
        "n_steps": _Rule("int", 1, 10_000),
        "spacing": _Rule("float", hi=20.0, unit="σ", **_POS),
        "save_snapshots": _Rule("bool"),
        "f_tol_rel": _Rule("float", hi=1.0, **_POS),
    },
    "fire": {
        "dt": _Rule("float", hi=1.0, unit="LJ time", **_POS),
        "dt_max_factor": _Rule("float", 1.0, 1e3),
        "n_min": _Rule("int", 0, 1000),
        "f_inc": _Rule("float", 1.0, 10.0),
        "f_dec": _Rule("float", 0.0, 1.0, lo_open=True, hi_open=True),
        "alpha0": _Rule("float", 0.0, 1.0, lo_open=True, hi_open=True),
        "f_alpha": _Rule("float", 0.0, 1.0, lo_open=True, hi_open=True),
        "max_step": _Rule("float", hi=1.0, unit="σ", **_POS),
        "f_tol": _Rule("float", hi=1.0, unit="ε/σ", **_POS),
        "balance_tol": _Rule("float", hi=1.0, **_POS),
        "max_iter": _Rule("int", 1, 1_000_000_000),
        "skin": _Rule("float", hi=2.0, unit="σ", **_POS),
        "relax_box": _Rule("bool"),
        "boost": _Rule("float", 0.0, 1e3),
        "precondition": _Rule("bool"),
        "precondition_shift": _Rule("float", hi=1e3, unit="ε/σ²", **_POS),
    },
}
assert set(SWEEP_RULES["fire"]) == _FIRE_KEYS, "every FireParams field needs a rule"

# -- memory and time of one task (measured; see docs/simulations.md "Sweep limits") ---------
# Peak RSS of a warmed single-threaded worker running one task (resource.getrusage
# ru_maxrss before and after run_task, on this 2-core machine): 273 MiB before any task;
# +684 B/bead at 20 × 500, 560 at 40 × 2500, 448 at 100 × 5000, 399 at 200 × 2500 and
# 788 at 8 × 25 000 beads (long fibers: the per-fiber preconditioner build); snapshots
# add 23.8 B per bead per step (40 × 2500, 30 steps: 456 → 1194 B/bead); building a PLD
# stack holds ~32 B × (kmax + 1) × n_beads of mode tables (20 × 100 000, kmax 400: 1.45 GB).
_WORKER_BYTES = 300 * 2**20
_BYTES_PER_BEAD = 500
_BYTES_PER_FIBER_BEAD = 3000
_BYTES_PER_SNAPSHOT_BEAD = 24
_BYTES_PER_MODE_BEAD = 40
#: A task may use at most this fraction of the machine's available memory.
MEMORY_FRACTION = 0.5
# Time: default FIRE criterion, one core: 41 µs per bead per step at 4 × 200 (ref, 12 steps),
# 64 µs at 8 × 256 (PLD, 12 steps), 226 µs at 20 × 500 (PLD α 3.5, kmax 40, 30 steps to
# D/D0 = 0.05: 143 781 iterations, 70 s).  Iterations per step grow with the size, so the
# estimate is 2.3e-4 s × (beads / 10⁴)^0.6 per bead per step (rough: ×3 either way), and the
# bound when every step hits max_iter is 70 ns per bead per iteration.
_SECONDS_PER_BEAD_STEP = 2.3e-4
_SIZE_EXPONENT = 0.6
_SECONDS_PER_BEAD_ITER = 70e-9
#: run_sweep prints a note when the estimated wall time exceeds this (s); it never refuses.
LONG_SWEEP_S = 3600.0
#: The stacks are built during validation while Σ (n_beads·(n_fibers + kmax + 1)) stays
#: below this (about 20 s of building); beyond it each task checks its own stack.
_BUILD_CHECK_BUDGET = 2e8


def _fmt_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"  # pragma: no cover


def _fmt_seconds(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 2 * 3600:
        return f"{s / 60:.0f} min"
    if s < 3 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.3g} days"


def available_memory() -> int | None:
    """Bytes of memory available to new processes (MemAvailable, else free pages), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def task_memory(kind: str, params: dict, protocol: Protocol) -> int:
    """Estimated peak memory (bytes) of the worker running one task: measured constants."""
    nf, nb = int(params["n_fibers"]), int(params["n_beads"])
    n = nf * nb
    b = _WORKER_BYTES + _BYTES_PER_BEAD * n + _BYTES_PER_FIBER_BEAD * nb
    if protocol.save_snapshots:
        b += _BYTES_PER_SNAPSHOT_BEAD * n * (protocol.n_steps + 1)
    if kind == "pld":
        b += _BYTES_PER_MODE_BEAD * (int(params.get("kmax", 40)) + 1) * nb
    return int(b)


def task_seconds(params: dict, protocol: Protocol) -> tuple[float, float]:
    """(rough estimate, bound when every step reaches max_iter) of one task's time (s)."""
    n = int(params["n_fibers"]) * int(params["n_beads"])
    steps = protocol.n_steps + 1
    rough = _SECONDS_PER_BEAD_STEP * (n / 1e4) ** _SIZE_EXPONENT * n * steps
    return rough, _SECONDS_PER_BEAD_ITER * n * steps * protocol.fire.max_iter


def task_id_value(v) -> str:
    """A value as written in a task id: unique, and the same whatever else the list holds.

    Integers as ``str``; a float as ``f"{v:g}"`` when that text reads back as exactly ``v``
    (2.0 → "2", 0.5, 3.5, 1e-05: the ids of every sweep written before this rule), else as
    ``repr(v)``, the shortest text that reads back exactly (2.0000001 → "2.0000001").  Two
    different values can therefore never share an id.
    """
    if isinstance(v, float):
        g = f"{v:g}"
        return g if float(g) == v else repr(v)
    return str(v)


def _toml_value(v) -> str:
    if isinstance(v, np.generic):  # numpy scalars: their Python value, not their repr
        v = v.item()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        # a TOML basic string, control characters escaped (JSON's \uXXXX is TOML's too)
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    return repr(v)


def sweep_toml(name: str, system: dict, seeds, *, protocol: dict, fire: dict | None = None,
               analysis: dict | None = None) -> str:
    """The text of a SWEEP.toml: the way a program writes a sweep that ``fiberlab simulate``
    (and :func:`run_sweep`) reads back with every check of :func:`load_sweep`.

    Parameters
    ----------
    name : str
    system : dict
        ``[system]`` keys (``kind`` included); a list value is swept.
    seeds : sequence of int
    protocol, fire, analysis : dict
        ``[protocol]``, ``[fire]`` and ``[analysis]`` keys; a None value is left out (the
        key's default).

    Examples
    --------
    >>> print(sweep_toml("s", dict(kind="pld", alpha=[2.0, 3.0]), [0],
    ...                  protocol=dict(n_steps=4)))
    [sweep]
    name = "s"
    seeds = [0]
    <BLANKLINE>
    [system]
    kind = "pld"
    alpha = [2.0, 3.0]
    <BLANKLINE>
    [protocol]
    n_steps = 4
    <BLANKLINE>
    """
    lines = ["[sweep]", f"name = {_toml_value(name)}", f"seeds = {_toml_value(list(seeds))}"]
    for title, table in (("system", system), ("protocol", protocol), ("fire", fire),
                         ("analysis", analysis)):  # fmt: skip
        if table:
            lines += ["", f"[{title}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()
                                           if v is not None]  # TOML has no null: the default
    return "\n".join(lines) + "\n"


def _as_list(v):
    return list(v) if isinstance(v, list) else [v]


def _check(table: str, key: str, v, path: Path, *, allow_list: bool):
    """Check one key's value (a list of values where allowed) against its rule."""
    rule = SWEEP_RULES[table][key]
    if isinstance(v, list):
        if not allow_list:
            raise ConfigError(
                f"[{table}] {key} must be a single value ({rule.text()}), not a list: only "
                f"[system] keys are sweep axes; got {show_value(v)}",
                path,
            )
        if not v:
            raise ConfigError(f"[{table}] {key} is an empty list", path)
        if len(v) > MAX_LIST:
            raise ConfigError(f"[{table}] {key} lists {len(v)} values (at most {MAX_LIST})", path)
        seen = set()
        for x in v:
            if not rule.ok(x):
                raise ConfigError(
                    f"[{table}] {key} must be {rule.text()} or a list of such values; "
                    f"got {show_value(x)} in the list",
                    path,
                )
            if x in seen:  # 2 and 2.0 are the same value
                raise ConfigError(f"[{table}] {key} lists the value {show_value(x)} twice", path)
            seen.add(x)
        return
    if not rule.ok(v):
        extra = " or a list of such values" if allow_list else ""
        raise ConfigError(
            f"[{table}] {key} must be {rule.text()}{extra}, got {show_value(v)}", path
        )


def _check_combo(kind: str, p: dict, path: Path):
    """Cross-key checks of one system (no allocation)."""
    nb = p["n_beads"]
    if "n_waves" in p and nb / p["n_waves"] < 8:
        raise ConfigError(
            f"[system] n_waves = {p['n_waves']} with n_beads = {nb} gives "
            f"{nb / p['n_waves']:.3g} beads per wavelength; need at least 8 (n_waves <= "
            f"n_beads / 8)",
            path,
        )
    if kind == "pld":
        kmin, kmax = p.get("kmin", 1), p.get("kmax", 40)
        if not kmin < kmax:
            raise ConfigError(f"[system] need kmin < kmax, got kmin = {kmin}, kmax = {kmax}", path)
        # shortest wavelength 2π L/β_kmax, β_k ≈ (k + 3/2)π: at least 8 beads
        if 2 * nb / (kmax + 1.5) < 8:
            raise ConfigError(
                f"[system] kmax = {kmax} with n_beads = {nb} leaves fewer than 8 beads per "
                f"shortest wavelength (kmax <= n_beads/4 - 1.5 = {nb / 4 - 1.5:g})",
                path,
            )


def _check_stacks(tasks: list[dict], protocol: Protocol, path: Path):
    """Build every task's stack and its start/end gaps; refuse the sweep if any cannot run."""
    from .forces import CONTACT_DIAMETER
    from .protocol import MIN_FIBER_THICKNESS, OVERLAP_DISTANCE, contact_positions
    from .systems import make_stack

    cost = sum(
        t["params"]["n_beads"] * (t["params"]["n_fibers"] + t["params"].get("kmax", 0) + 1)
        for t in tasks
    )
    if cost > _BUILD_CHECK_BUDGET:
        return False
    bad = []
    for t in tasks:
        params = dict(t["params"])
        if t["kind"] != "ref":
            params["seed"] = t["seed"]
        try:
            stack = make_stack(t["kind"], **params)
        except FiberlabError as exc:
            bad.append(f"{t['id']}: {exc.reason}")
            continue
        z = stack.zeta0
        if protocol.spacing is not None:
            # beads share the x grid: these vertical distances are pair distances
            closest = protocol.spacing + float(np.min(z[1:] - z[:-1]))
            if closest < OVERLAP_DISTANCE:
                bad.append(
                    f"{t['id']}: [protocol] spacing = {protocol.spacing:g} σ puts beads of "
                    f"neighbouring fibers {closest:.3g} σ apart (< {OVERLAP_DISTANCE} σ)"
                )
                continue
        if protocol.D_end_ratio <= 0:
            _, gap = contact_positions(stack, protocol.spacing)
            n = stack.n_fibers
            gap_end = protocol.D_end_ratio * (gap - n * CONTACT_DIAMETER) + n * CONTACT_DIAMETER
            if gap_end < n * MIN_FIBER_THICKNESS:
                bad.append(
                    f"{t['id']}: [protocol] D_end_ratio = {protocol.D_end_ratio:g} closes the "
                    f"walls to {gap_end:.3g} σ, less than {n} fibers can fill "
                    f"({n} × {MIN_FIBER_THICKNESS} σ); raise D_end_ratio"
                )
    if bad:
        more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
        raise ConfigError(
            f"{len(bad)} of {len(tasks)} tasks cannot run: " + "; ".join(bad[:3]) + more, path
        )
    return True


def load_sweep(path, *, memory_available: int | None = -1, build_stacks: bool = True) -> dict:
    """Read and validate SWEEP.toml as a whole; return the expanded task list and settings.

    Nothing is run, written or allocated for a task before its sizes have passed their
    checks.

    Parameters
    ----------
    path : path-like
    memory_available : int or None
        Bytes a task may use twice of (default: this machine's available memory; None: no
        memory check).
    build_stacks : bool
        Build every stack (cheap) to check shapes and gaps before anything runs.

    Returns
    -------
    dict with ``tasks`` (list of dicts: id, kind, params, seed), ``protocol`` (Protocol),
    ``out_dir`` (Path), ``jobs`` (int or None), ``phi_range``, ``name``, ``task_bytes``
    (largest estimated task memory), ``task_seconds`` (list of rough estimates, one per
    task), ``max_seconds`` (sum of the max_iter bounds) and ``stacks_checked``.

    Raises
    ------
    ConfigError
        Unreadable file, unknown table or key, a value of the wrong type or out of range,
        too many tasks, a task too large for this machine, or a stack that cannot run.
    """
    path = Path(path)
    data = read_toml(path, max_bytes=MAX_SWEEP_BYTES, what="sweep")
    for table in data:
        if table not in SWEEP_KEYS:
            raise ConfigError(
                f"unknown table [{show_value(table)[1:-1]}] (allowed: {sorted(SWEEP_KEYS)})", path
            )
        if not isinstance(data[table], dict):
            raise ConfigError(
                f"{table} must be a table ([{table}]), got {show_value(data[table])}", path
            )
    system = dict(data.get("system", {}))
    kind = system.get("kind")
    if not isinstance(kind, str) or kind not in _SYSTEM_KEYS:
        raise ConfigError(
            f"[system] kind must be one of {sorted(_SYSTEM_KEYS)}, got {show_value(kind)}", path
        )
    for table, allowed in (
        ("sweep", _SWEEP_KEYS), ("system", _SYSTEM_KEYS[kind]), ("protocol", _PROTOCOL_KEYS),
        ("fire", _FIRE_KEYS), ("analysis", _ANALYSIS_KEYS),
    ):  # fmt: skip
        for key in data.get(table, {}):
            if key not in allowed:
                raise ConfigError(
                    f"unknown key {show_value(key)} in [{table}] (allowed: {sorted(allowed)})", path
                )
    for key in _REQUIRED[kind]:
        if key not in system:
            raise ConfigError(f"[system] {key} is missing (a {kind} system needs it)", path)
    for key, v in system.items():
        if key != "kind":
            _check(key=key, table="system", v=v, path=path, allow_list=True)
    for table in ("protocol", "fire"):
        for key, v in data.get(table, {}).items():
            _check(table, key, v, path, allow_list=False)
    sweep = data.get("sweep", {})
    if "jobs" in sweep:
        _check("sweep", "jobs", sweep["jobs"], path, allow_list=False)
    seeds = _as_list(sweep.get("seeds", [0]))
    if (
        not seeds
        or len(seeds) > MAX_LIST
        or not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**63 for s in seeds)
    ):
        raise ConfigError(
            "[sweep] seeds must be an integer in [0, 2^63) or a non-empty list of at most "
            f"{MAX_LIST} of them, got {show_value(sweep.get('seeds'))}",
            path,
        )
    if len(set(seeds)) != len(seeds):
        raise ConfigError("[sweep] seeds lists a seed twice", path)
    name = sweep.get("name", path.stem)
    if (
        not isinstance(name, str) or not name or len(name) > 100 or name.startswith(".")
        or re.search(r"[/\\\x00-\x1f]", name)
    ):  # fmt: skip
        raise ConfigError(
            "[sweep] name must be a file name (1–100 characters, no '/' or '\\', not starting "
            f"with '.'), got {show_value(name)}",
            path,
        )
    out_dir = sweep.get("out_dir")
    if out_dir is not None and (
        not isinstance(out_dir, str) or not out_dir or len(out_dir) > 1000 or "\x00" in out_dir
    ):
        raise ConfigError(f"[sweep] out_dir must be a folder path, got {show_value(out_dir)}", path)
    analysis = data.get("analysis", {})
    phi_window = _phi_window(analysis, path)
    try:
        fire = FireParams(**data.get("fire", {}))
        protocol = Protocol(fire=fire, **data.get("protocol", {}))
    except (TypeError, ValueError) as exc:  # the rules above should make this unreachable
        raise ConfigError(one_line(str(exc)), path) from None

    if kind == "ref":
        seeds = [0]  # the ordered stack has no randomness
    axes = {k: _as_list(v) for k, v in system.items() if k != "kind"}
    names = sorted(axes)
    n_tasks = math.prod(len(axes[k]) for k in names) * len(seeds)
    if n_tasks > MAX_TASKS:
        raise ConfigError(
            f"the sweep expands to {n_tasks} tasks (at most {MAX_TASKS}); shorten the lists "
            "or split it into several files",
            path,
        )
    limit = None
    if memory_available == -1:
        memory_available = available_memory()
    if memory_available is not None:
        limit = MEMORY_FRACTION * memory_available
    tasks, seconds = [], []
    task_bytes, max_seconds = 0, 0.0
    for combo in itertools.product(*(axes[k] for k in names)):
        params = dict(zip(names, combo, strict=True))
        _check_combo(kind, params, path)
        need = task_memory(kind, params, protocol)
        if limit is not None and need > limit:
            snaps = (
                f", n_steps = {protocol.n_steps} with save_snapshots"
                if protocol.save_snapshots else ""
            )  # fmt: skip
            raise ConfigError(
                f"a task of [system] n_fibers × n_beads = {params['n_fibers']} × "
                f"{params['n_beads']} beads{snaps} needs about {_fmt_bytes(need)} of memory, "
                f"more than {MEMORY_FRACTION:.0%} of the {_fmt_bytes(memory_available)} "
                "available on this machine; make the stack smaller",
                path,
            )
        task_bytes = max(task_bytes, need)
        rough, bound = task_seconds(params, protocol)
        for seed in seeds:
            tid = kind + "".join(
                f"_{k}{task_id_value(params[k])}" for k in names if len(axes[k]) > 1
            )
            tid += f"_s{seed}" if kind != "ref" else ""
            tasks.append({"id": tid, "kind": kind, "params": params, "seed": seed})
            seconds.append(rough)
            max_seconds += bound
    ids = [t["id"] for t in tasks]
    if len(set(ids)) != len(ids):  # values are unique per axis and ids per value: a bug
        raise ConfigError("sweep expands to duplicate task ids", path)
    checked = _check_stacks(tasks, protocol, path) if build_stacks else False
    out_dir = (path.parent / out_dir) if out_dir else (path.parent / f"{name}-runs")
    return dict(tasks=tasks, protocol=protocol, out_dir=Path(out_dir), jobs=sweep.get("jobs"),
                phi_window=phi_window, name=name, task_bytes=task_bytes, task_seconds=seconds,
                max_seconds=max_seconds, stacks_checked=checked)  # fmt: skip


def _phi_window(analysis: dict, path: Path) -> PhiWindow:
    """The [analysis] table as a :class:`~fiberlab.sim.analysis.PhiWindow`.

    ``phi_range`` = [lo, hi] fixes the window; otherwise the mean-field criterion chooses it
    (``max_rms_log``, ``min_gap`` in σ, ``min_points``).  The two are exclusive.
    """
    from .analysis import PhiWindow

    def number(key, lo, hi, default, *, integer=False):
        v = analysis.get(key, default)
        kind = int if integer else (int, float)
        if not isinstance(v, kind) or isinstance(v, bool) or not (lo <= v <= hi):
            what = "an integer" if integer else "a number"
            raise ConfigError(f"[analysis] {key} must be {what} in [{lo}, {hi}], got "
                              f"{show_value(v)}", path)  # fmt: skip
        return v

    if "phi_range" in analysis:
        rng = analysis["phi_range"]
        if not (
            isinstance(rng, list) and len(rng) == 2
            and all(isinstance(x, int | float) and not isinstance(x, bool) for x in rng)
            and 0 < rng[0] < rng[1] <= 1
        ):  # fmt: skip
            raise ConfigError(
                "[analysis] phi_range must be two increasing numbers in (0, 1], got "
                f"{show_value(rng)}",
                path,
            )
        given = sorted({"max_rms_log", "min_gap", "min_points"} & set(analysis))
        if given:
            raise ConfigError(
                f"[analysis] phi_range fixes the window; {', '.join(given)} choose it by the "
                "mean-field criterion: give one or the other",
                path,
            )
        return PhiWindow(fixed=(float(rng[0]), float(rng[1])))
    return PhiWindow(
        max_rms_log=float(number("max_rms_log", 0.001, 10.0, PhiWindow.max_rms_log)),
        min_gap=float(number("min_gap", 0.0, 1000.0, PhiWindow.min_gap)),
        min_points=int(number("min_points", 2, 10_000, PhiWindow.min_points, integer=True)),
    )


def _single_thread_env():
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def _warm_worker():
    """Single-thread the worker and compile (or load from the numba cache) the engine once."""
    _single_thread_env()
    from .protocol import StackModel, contact_positions
    from .systems import ref_stack

    st = ref_stack(2, 32, n_waves=2, d0=1.0, kappa=10.0)
    pos, gap = contact_positions(st)
    StackModel(st).minimize(pos, gap)
    return True


def _error_text(exc: BaseException) -> str:
    if isinstance(exc, FiberlabError):
        return str(exc)
    return one_line(f"{exc.__class__.__name__}: {exc}", 300)


def run_task(task: dict, protocol_dict: dict, out_dir: str, phi_window=None) -> dict:
    """Run (or read back) one task and return its summary row; safe to call in a worker.

    Every failure of the task (a FiberlabError, or anything else the engine raises, out of
    memory included) becomes ``status = "error"`` with the reason, so one task never costs
    the others.  It writes only inside ``out_dir/tasks/<id>/``.
    """
    _single_thread_env()
    from .analysis import (
        PhiWindow,
        compare_pld,
        compare_ref,
        compare_smd,
        fit_phi_window,
        phi_profile,
    )
    from .protocol import run_compression
    from .systems import make_stack

    phi_window = PhiWindow() if phi_window is None else phi_window

    params = _task_params(task)
    row = {"task": task["id"], "kind": task["kind"], "seed": task["seed"], **task["params"]}
    folder = Path(out_dir) / "tasks" / task["id"]
    t0 = time.perf_counter()
    if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
        row.update(status="error", seconds=0.0, error=f"{folder} is a link or a file, not a "
                   "task folder fiberlab made; move it away to run this task")  # fmt: skip
        return row
    try:
        stack = make_stack(task["kind"], **params)
        already = (folder / "final.npz").exists()
        run = run_compression(stack, Protocol.from_dict(protocol_dict), out_dir=folder)
    except Exception as exc:  # noqa: BLE001 - recorded in the summary, the sweep goes on
        row.update(status="error", error=_error_text(exc), seconds=time.perf_counter() - t0)
        return row
    row.update(
        status="converged" if (run["status"] == "converged").all() else "partial",
        n_steps=len(run), n_unconverged=int((run["status"] != "converged").sum()),
        iterations=int(run["iterations"].sum()), D0=float(run["D"].iloc[0]),
        seconds=float(run["seconds"].sum()), wall_seconds=time.perf_counter() - t0,
        skipped=already, folder=str(folder),
    )  # fmt: skip
    try:
        if task["kind"] == "pld":
            table = compare_pld(run, stack)
        else:
            table = (compare_ref if task["kind"] == "ref" else compare_smd)(run, stack)
        table.insert(0, "task", task["id"])
        if task["kind"] == "pld":
            prof = phi_profile(table).set_index("D_over_D0")["phi_local"]
            table["phi_local"] = table["D_over_D0"].map(prof)
        atomic_write_file(folder / "compare.csv", lambda t: table.to_csv(t, index=False))
        if task["kind"] == "pld":
            row.update(zeta_rms=table["zeta_rms"].iloc[0], phi_window=phi_window.describe())
            try:
                fit = fit_phi_window(table, phi_window)
            except ValueError as exc:  # no window: Φ withheld, the profile still drawn
                row["phi_withheld"] = str(exc)
                fit = None
            if fit is not None:
                row.update(phi=fit.phi, phi_rms_log=fit.rms_log, phi_n_points=fit.n_points,
                           phi_D_over_D0_lo=fit.window[0], phi_D_over_D0_hi=fit.window[1],
                           phi_d_lo=fit.d_range[0], phi_d_hi=fit.d_range[1])  # fmt: skip
            atomic_write_file(folder / "phi_profile.png",
                              lambda t: _profile_figure(table, fit, task["id"], t))  # fmt: skip
        else:
            lin = table[(table["D_over_D0"] < 1) & (table["D_over_D0"] >= 0.3)]
            dev = np.abs(lin["ratio"] - 1)
            row["max_rel_dev"] = float(np.nanmax(dev)) if len(lin) else np.nan
    except (ValueError, OSError) as exc:  # the run is kept; only its comparison failed
        row.update(error=f"analysis: {_error_text(exc)}")
    return row


# Files a sweep folder written before the .fiberlab-sweep marker existed may hold.
_LEGACY_TOP = {"tasks", "summary.csv", "summary.png"}
_LEGACY_TASK_FILE = re.compile(
    r"(meta\.json|run\.csv|state\.npz|final\.npz|compare\.csv)([A-Za-z0-9_]{1,16}\.tmp)?"
)


def is_legacy_sweep_folder(out: Path) -> bool:
    """Whether ``out`` is a sweep folder written before the ``.fiberlab-sweep`` marker existed.

    Only a folder that holds nothing but ``summary.csv``, ``summary.png`` and ``tasks/<id>/``
    folders of run files (meta.json, run.csv, state.npz, final.npz, compare.csv) is one;
    :func:`fiberlab.io.atomic.claim_folder` then marks it, so that it stays resumable.
    """
    try:
        if out.is_symlink() or not out.is_dir():
            return False
        top = {p.name: p for p in out.iterdir()}
        if not top or not set(top) <= _LEGACY_TOP or "tasks" not in top:
            return False
        for p in top.values():
            if p.is_symlink() or (p.name == "tasks") != p.is_dir():
                return False
        for task in top["tasks"].iterdir():
            if task.is_symlink() or not task.is_dir() or not (task / "meta.json").is_file():
                return False
            for f in task.iterdir():
                if f.is_symlink() or not f.is_file() or not _LEGACY_TASK_FILE.fullmatch(f.name):
                    return False
    except OSError:
        return False
    return True


def _n_workers(jobs, cfg, path) -> int:
    n_jobs = jobs or cfg["jobs"] or os.cpu_count() or 1
    n_jobs = max(1, min(int(n_jobs), len(cfg["tasks"])))
    avail = available_memory()
    if avail is not None and n_jobs > 1:
        fit = max(1, int(MEMORY_FRACTION * avail // max(1, cfg["task_bytes"])))
        if fit < n_jobs:
            print(
                f"note: {path}: running {fit} workers instead of {n_jobs}: each task needs "
                f"about {_fmt_bytes(cfg['task_bytes'])} and {_fmt_bytes(avail)} is available",
                file=sys.stderr,
            )
            n_jobs = fit
    return n_jobs


def _time_note(cfg, workers, path):
    secs = cfg["task_seconds"]
    # the longest task bounds the wall time from below, the sum over workers on average
    wall = max(max(secs), sum(secs) / max(1, workers))
    if wall > LONG_SWEEP_S:
        bound = cfg["max_seconds"] / max(1, workers)
        print(
            f"note: {path}: {len(secs)} tasks on {workers} worker(s), estimated "
            f"~{_fmt_seconds(wall)} (rough; up to {_fmt_seconds(bound)} if every step "
            "reaches max_iter); finished tasks are kept, so it can be stopped and resumed",
            file=sys.stderr,
        )


def run_sweep(sweep_path, *, out_dir=None, jobs=None, scheduler=None, progress=True):
    """Run every task of SWEEP.toml; write ``summary.csv`` and ``summary.png``.

    Everything is checked before the first task runs and before anything is written: the
    sweep (:func:`load_sweep`), the scheduler (:func:`fiberlab.parallel.check_scheduler`)
    and the output folder (:func:`fiberlab.io.atomic.claim_folder`: new, empty, or a sweep
    folder fiberlab made; it is added to, never replaced or cleaned).

    Parameters
    ----------
    sweep_path : path
        The sweep file (schema in docs/simulations.md).
    out_dir : path, optional
        Output folder; default ``[sweep] out_dir`` or ``<name>-runs`` next to the file.
    jobs : int, optional
        Local worker processes; default ``[sweep] jobs`` or the CPU count (capped by the
        number of tasks, and by the memory: each worker gets at most half of what is
        available).  1 runs in this process.
    scheduler : str, optional
        ``"tcp://HOST:PORT"`` of a Dask scheduler, or ``"local"`` for a local Dask cluster.
    progress : bool
        A one-line progress display on stderr (only when stderr is a terminal).

    Returns
    -------
    DataFrame: one summary row per task (task, kind, seed, the system parameters, status
    ("converged", "partial": some step hit max_iter, or "error"), n_unconverged steps, total
    FIRE iterations, D0 (σ), seconds (minimisation time of the run, also when read back),
    wall_seconds (this call), skipped, folder, and phi, phi_rms_log, zeta_rms for PLD or
    max_rel_dev (largest |P/P_theory − 1| for 0.3 ≤ D/D0 < 1) for ref/SMD; ``error`` holds
    the reason of a failed task).

    Raises
    ------
    ConfigError
        The sweep file (see :func:`load_sweep`).
    UsageError
        The scheduler or the output folder.
    """
    from .. import __version__
    from ..errors import UsageError
    from ..io.atomic import SWEEP_MARKER, claim_folder
    from ..parallel import check_scheduler, run_all
    from ..progress import ProgressBar

    cfg = load_sweep(sweep_path)
    scheduler = check_scheduler(scheduler)
    out = Path(out_dir) if out_dir is not None else cfg["out_dir"]
    out = claim_folder(out, marker=SWEEP_MARKER, version=__version__, adopt=is_legacy_sweep_folder)
    tasks = cfg["tasks"]
    proto = cfg["protocol"].to_dict()
    bar = ProgressBar(len(tasks), unit="task", enabled=progress, desc="fiberlab simulate")
    rows = []

    def done(i, row):
        rows.append(row)
        bar.step(row["task"])

    def failed(i, exc):  # a worker that died (or could not be reached) is one error row
        task = tasks[i]
        return {"task": task["id"], "kind": task["kind"], "seed": task["seed"],
                **task["params"], "status": "error", "error": _error_text(exc)}  # fmt: skip

    if scheduler is not None:
        n_jobs = jobs or cfg["jobs"]
        _time_note(cfg, n_jobs or os.cpu_count() or 1, sweep_path)
    else:
        n_jobs = _n_workers(jobs, cfg, sweep_path)
        _time_note(cfg, n_jobs, sweep_path)
    foreign = _foreign_tasks(tasks, proto, out)
    if foreign:
        # those task folders are another sweep's: running into them would mix two sweeps
        raise UsageError(
            f"{out} holds runs of a different sweep (tasks {', '.join(foreign[:3])}"
            f"{' …' if len(foreign) > 3 else ''} have another system or protocol): run this "
            "sweep into another folder; nothing was run or changed"
        )
    saved = {v: os.environ.get(v) for v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
    if scheduler is None and n_jobs > 1:
        _single_thread_env()  # inherited by the spawned workers before they import numba
    try:
        run_all(
            run_task,
            [(t, proto, str(out), cfg["phi_window"]) for t in tasks],
            done=done,
            lost=failed,
            jobs=n_jobs,
            scheduler=scheduler,
            worker_setup=_warm_worker,
            mp_context="spawn",
        )
    finally:
        for v, val in saved.items():
            if val is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = val
    order = {t["id"]: i for i, t in enumerate(tasks)}
    summary = pd.DataFrame(rows).sort_values("task", key=lambda s: s.map(order))
    summary = summary.reset_index(drop=True)
    try:
        atomic_write_file(out / "summary.csv", lambda t: summary.to_csv(t, index=False))
    except OSError as exc:
        raise UsageError(
            f"cannot write {out / 'summary.csv'} ({exc.strerror or exc.__class__.__name__}); "
            "the tasks' results are kept in tasks/"
        ) from None
    try:
        atomic_write_file(out / "summary.png", lambda t: _summary_figure(summary, t))
    except Exception as exc:  # noqa: BLE001 - the figure is a view of summary.csv
        print(f"note: summary.png not written: {_error_text(exc)}", file=sys.stderr)
    return summary


def _task_params(task) -> dict:
    """The ``make_stack`` keywords of a task: its parameters and, but for ref, its seed."""
    params = dict(task["params"])
    if task["kind"] != "ref":
        params["seed"] = task["seed"]
    return params


def _foreign_tasks(tasks, protocol_dict, out) -> list:
    """Ids of the tasks whose folder in ``out`` already holds a run of another system or
    protocol (the check :func:`fiberlab.sim.protocol.run_compression` makes, made for every
    task before any runs)."""
    from .protocol import _meta, _same_run
    from .systems import make_stack

    foreign = []
    proto = Protocol.from_dict(protocol_dict)
    for task in tasks:
        meta = Path(out) / "tasks" / task["id"] / "meta.json"
        if not meta.is_file():
            continue
        try:
            old = json.loads(meta.read_text())
            stack = make_stack(task["kind"], **_task_params(task))
        except (OSError, ValueError, TypeError):
            continue  # unreadable or unbuildable: the task itself says so in its error row
        if not _same_run(old, _meta(stack, proto)):
            foreign.append(task["id"])
    return foreign


def _profile_figure(table: pd.DataFrame, fit, title: str, path):
    """The local Φ, (P_sim − P_ref)/P_self, over the whole compression of one PLD task, with
    the fit window shaded and its Φ_num drawn across it (PNG at ``path``)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    from .analysis import phi_profile

    prof = phi_profile(table)
    fig = Figure(figsize=(5.0, 3.4))
    ax = fig.subplots()
    ax.semilogx(prof["D_over_D0"], prof["phi_local"], "o-", ms=3, lw=0.8, color="C0",
                label="(P_sim − P_ref)/P_self")  # fmt: skip
    if fit is not None:
        lo, hi = fit.window
        ax.axvspan(lo, hi, color="0.85", lw=0, zorder=0)
        ax.plot([lo, hi], [fit.phi, fit.phi], "-", color="C3", lw=1.5,
                label=f"Φ_num = {fit.phi:.3f} (rms ln P {fit.rms_log:.3f})")  # fmt: skip
        ax.set_title(f"{title}\n{fit.criterion}", fontsize=8)
    else:
        ax.set_title(f"{title}\nno mean-field window: Φ_num withheld", fontsize=8)
    ax.set_xlabel("D/D0")
    ax.set_ylabel("local Φ")
    ax.xaxis.set_minor_formatter(NullFormatter())  # the minor labels of a short log axis collide
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")


def _summary_figure(summary: pd.DataFrame, path):
    """Stress curves of every task (and Φ_num vs α for PLD sweeps) as one PNG page.

    Drawn on a bare :class:`matplotlib.figure.Figure`, which needs no pyplot and no backend:
    the caller's backend (a notebook's, say) is left as it is.
    """
    from matplotlib.figure import Figure

    has_phi = "phi" in summary and summary["phi"].notna().any() and "alpha" in summary
    fig = Figure(figsize=(10 if has_phi else 5.5, 4.2))
    axes = fig.subplots(1, 2 if has_phi else 1, squeeze=False)
    ax = axes[0, 0]
    for _, row in summary.iterrows():
        f = Path(str(row.get("folder", ""))) / "compare.csv"
        if row.get("status") == "error" or not f.exists():
            continue
        try:
            t = pd.read_csv(f)
            t = t[t["P2d"] > 0]
        except (OSError, ValueError, KeyError):  # a damaged compare.csv: leave the curve out
            continue
        ax.loglog(1.0 / t["D_over_D0"], t["P2d"], ".-", lw=0.8, ms=3, label=row["task"])
    ax.set_xlabel("D0/D")
    ax.set_ylabel("P$^{(2d)}$ (ε/σ²)")
    if len(summary) <= 12 and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=6)
    if has_phi:
        g = summary.groupby("alpha")["phi"]
        m, s, n = g.mean(), g.std(ddof=1), g.count()
        axes[0, 1].errorbar(m.index, m.values, yerr=(s / np.sqrt(n)).fillna(0).values,
                            fmt="o", capsize=3)  # fmt: skip
        axes[0, 1].set_xlabel("α")
        axes[0, 1].set_ylabel("Φ_num (mean ± s.e. over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
