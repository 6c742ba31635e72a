"""Writing an experiment's outputs: results.json, each sample's tables and QC pictures, the
report — built in a hidden sibling folder and swapped into place (:mod:`fiberlab.io.atomic`,
whose names are re-exported here), so a reader never sees a half-written report."""

from __future__ import annotations

import json
import math
from collections import Counter
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from .io.atomic import (
    REPORT_MARKER,
    SWEEP_MARKER,
    OutputFolder,
    atomic_dir,
    atomic_write_file,
    check_output_target,
    claim_folder,
    read_marker,
    remove_stale,
    sha256_file,
)
from .text import clean

__all__ = [
    "write_experiment",
    "OutputFolder",
    "atomic_dir",
    "check_output_target",
    "remove_stale",
    "claim_folder",
    "atomic_write_file",
    "sha256_file",
    "read_marker",
    "to_jsonable",
    "REPORT_MARKER",
    "SWEEP_MARKER",
]


def to_jsonable(obj):
    """Plain JSON types; NaN/inf become null (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {clean(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, str):
        return clean(obj)
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, Path):
        return clean(obj)
    return obj


_RESERVED = {"results.json", "report.html", "report.pdf", REPORT_MARKER}


#: Longest output file or folder name written (bytes of UTF-8; file systems allow 255).
_MAX_NAME_BYTES = 100


def _safe(name: str) -> str:
    """A file or folder name for the output: no separators, no leading dot ("." and ".."
    would leave the output folder), at most 100 bytes, never one of the report's own names."""
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in clean(name)).lstrip(".")
    while len(keep.encode("utf-8")) > _MAX_NAME_BYTES:
        keep = keep[:-1]
    keep = keep or "sample"
    return keep + "_" if keep.lower() in _RESERVED else keep


def _unique(names) -> dict:
    """Each name → a distinct safe file stem (also on case-insensitive file systems)."""
    used, out = set(), {}
    for name in names:
        stem = _safe(name)
        while stem.lower() in used:
            stem += "_"
        used.add(stem.lower())
        out[name] = stem
    return out


def sample_folders(names) -> dict:
    """Each sample name (in results.json's order) → its folder beside results.json."""
    return _unique(names)


def _to_csv(table: pd.DataFrame, path: Path, **kw):
    table.to_csv(path, index=False, errors="backslashreplace", **kw)


_CSV_NAMES = {
    "spectrum": ["q_per_m", "z_m2", "z_stderr_m2", "n_fibers"],
    "theory_spectrum": ["q_per_m", "z_m2", "z_stderr_m2", "n_fibers"],
    "modes": ["image", "fiber", "k", "q_per_m", "amplitude_m"],
    "compression": ["gap_m", "D0_over_D", "P_Pa", "P_ref_Pa", "P_self_Pa", "P_tot_Pa"],
}


def qc_file_names(names) -> dict:
    """Each photo's name → the file name of its full-size QC overlay in ``<sample>/qc/``:
    the photo's stem + ``.png``, unless two photos share it (fiber_01.jpg, fiber_01.png)."""
    names = list(names)
    counts = Counter(Path(n).stem for n in names)
    keys = {n: Path(n).stem if counts[Path(n).stem] == 1 else n for n in names}
    files = _unique(keys.values())
    return {n: f"{files[keys[n]]}.png" for n in names}


def _short_floats(obj):
    """``obj`` with each float cut to 12 significant digits, for the report's provenance: a
    unit conversion's 1.4999999999999999e-05 is shown as 1.5e-05 (results.json keeps it)."""
    if isinstance(obj, float):
        return float(f"{obj:.12g}")
    if isinstance(obj, dict):
        return {k: _short_floats(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_short_floats(v) for v in obj]
    return obj


def _write_sample(folder: Path, res):
    folder.mkdir(parents=True, exist_ok=True)
    traces = {n: n[6:] for n in res.tables if n.startswith("trace_")}
    trace_files = _unique(traces.values())
    for name, table in res.tables.items():
        if not isinstance(table, pd.DataFrame):
            continue
        cols = _CSV_NAMES.get(name)
        if cols is not None:
            extra = [c for c in table.columns if c not in cols]
            table = table[cols + extra]
        if name in traces:
            (folder / "traces").mkdir(exist_ok=True)
            _to_csv(table, folder / "traces" / f"{trace_files[traces[name]]}.csv")
        else:
            _to_csv(table, folder / f"{_safe(name)}.csv")
    if res.centerlines:
        cdir = folder / "centerlines"
        cdir.mkdir(exist_ok=True)
        for key, stem in _unique(res.centerlines).items():
            pts = res.centerlines[key]
            _to_csv(
                pd.DataFrame({"x_px": pts[:, 0], "y_px": pts[:, 1]}),
                cdir / f"{stem}.csv",
                float_format="%.4f",
            )
    overlays = res.overlays
    if overlays:
        qdir = folder / "qc"
        qdir.mkdir(exist_ok=True)
        for name, file in qc_file_names(overlays).items():
            (qdir / file).write_bytes(overlays[name])


def write_experiment(
    results, *, out_dir, title="fiberlab report", command="", settings=None, notes=(),
    version=None, pdf=True,
):  # fmt: skip
    """Write results.json, per-sample CSVs, report.html and report.pdf into ``out_dir``.

    Parameters
    ----------
    out_dir : path-like or OutputFolder
        Where to write.  A path is checked first (:class:`OutputFolder`: new, empty, or a
        folder fiberlab wrote); an :class:`OutputFolder` already reserved (the CLI does so
        before the analysis) is filled and committed.

    Everything is written into a temporary sibling folder that replaces the target only
    when all files are complete; on any error the target is left as it was.
    """
    from .report import render_html, render_pdf
    from .report.html import overlay_href
    from .report.model import build_report

    if version is None:
        from . import __version__ as version
    settings = {} if settings is None else settings
    started = datetime.now(UTC).isoformat(timespec="seconds")
    provenance = [
        ("fiberlab version", version),
        ("command", command),
        ("written", started),
        ("settings", json.dumps(_short_floats(to_jsonable(settings)))),
    ]
    for res in results:
        provenance.append(
            (
                f"{res.name}: sample settings",
                json.dumps(_short_floats(to_jsonable(res.settings)), ensure_ascii=False),
            )
        )
        for rel, digest in res.inputs.items():
            provenance.append((f"{res.name}: sha256 {rel}", digest))
        for w in res.warnings:
            provenance.append((f"{res.name}: warning", w))
    doc = {
        "fiberlab_version": version,
        "command": command,
        "written": started,
        "settings": settings,
        "notes": list(notes),
        "samples": {},
        "inputs": {res.name: res.inputs for res in results},
    }
    out = out_dir if isinstance(out_dir, OutputFolder) else OutputFolder(out_dir, version=version)
    with out as tmp:
        # the samples' own files first: one that cannot be written is named in the report
        folders = _unique(res.name for res in results)
        written = set()
        for res in results:
            try:
                _write_sample(tmp / folders[res.name], res)
            except (OSError, ValueError) as exc:
                res.error(
                    f"{folders[res.name]}/ (output)",
                    f"this sample's tables could not be written "
                    f"({getattr(exc, 'strerror', None) or exc.__class__.__name__})",
                )
            else:
                written.add(res.name)
        doc["samples"] = {res.name: res.results_json() for res in results}
        rep = build_report(results, title=title, provenance=provenance, experiment_notes=notes)
        (tmp / "results.json").write_text(
            json.dumps(to_jsonable(doc), indent=2, ensure_ascii=False), encoding="utf-8"
        )
        # each embedded (small) overlay links to the full-size one written above
        links = {
            s.name: {
                image: overlay_href(folders[s.name], "qc", file)
                for image, file in qc_file_names(s.overlays).items()
            }
            for s in rep.samples
            if s.name in written
        }
        # undecodable bytes of a path (the experiment's own folder name) never stop the report
        (tmp / "report.html").write_text(
            render_html(rep, overlay_links=links), encoding="utf-8", errors="backslashreplace"
        )
        if pdf:
            (tmp / "report.pdf").write_bytes(render_pdf(rep))
    return out.target
