"""Writing an experiment's outputs atomically: build everything in a hidden sibling folder,
then swap it into place, so a reader never sees a half-written report."""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["write_experiment", "atomic_dir", "to_jsonable"]


def to_jsonable(obj):
    """Plain JSON types; NaN/inf become null (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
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
        return str(obj)
    return obj


class atomic_dir:
    """Context manager: yields a temporary folder that replaces ``target`` on success only."""

    def __init__(self, target):
        self.target = Path(target)

    def __enter__(self):
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(
            tempfile.mkdtemp(prefix=f".{self.target.name}.tmp-", dir=self.target.parent)
        )
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return False
        old = None
        if self.target.exists():
            old = self.target.with_name(f".{self.target.name}.old-{os.getpid()}")
            os.replace(self.target, old)
        os.replace(self.tmp, self.target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return False


def _safe(name: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
    return keep or "sample"


_CSV_NAMES = {
    "spectrum": ["q_per_m", "z_m2", "z_sem_m2", "n_fibers"],
    "modes": ["image", "fiber", "k", "q_per_m", "amplitude_m"],
    "compression": ["gap_m", "D0_over_D", "P_Pa", "P_ref_Pa", "P_self_Pa", "P_tot_Pa"],
}


def _write_sample(folder: Path, res):
    folder.mkdir(parents=True, exist_ok=True)
    for name, table in res.tables.items():
        if not isinstance(table, pd.DataFrame):
            continue
        cols = _CSV_NAMES.get(name)
        if cols is not None:
            extra = [c for c in table.columns if c not in cols]
            table = table[cols + extra]
        if name.startswith("trace_"):
            (folder / "traces").mkdir(exist_ok=True)
            table.to_csv(folder / "traces" / f"{name[6:]}.csv", index=False)
        else:
            table.to_csv(folder / f"{name}.csv", index=False)
    if res.centerlines:
        cdir = folder / "centerlines"
        cdir.mkdir(exist_ok=True)
        for key, pts in res.centerlines.items():
            pd.DataFrame({"x_px": pts[:, 0], "y_px": pts[:, 1]}).to_csv(
                cdir / f"{key}.csv", index=False, float_format="%.4f"
            )
    overlays = res.figures.get("overlays", {})
    if overlays:
        qdir = folder / "qc"
        qdir.mkdir(exist_ok=True)
        for name, png in overlays.items():
            (qdir / f"{Path(name).stem}.png").write_bytes(png)


def write_experiment(results, *, out_dir, title, command, settings, notes=(), version="", pdf=True):
    """Write results.json, per-sample CSVs, report.html and report.pdf into ``out_dir``.

    Everything is written into a temporary sibling folder that replaces ``out_dir`` only
    when all files are complete.
    """
    from .report import render_html, render_pdf
    from .report.model import build_report

    started = datetime.now(UTC).isoformat(timespec="seconds")
    provenance = [
        ("fiberlab version", version),
        ("command", command),
        ("written", started),
        ("settings", json.dumps(to_jsonable(settings))),
    ]
    for res in results:
        provenance.append(
            (
                f"{res.name}: sample settings",
                json.dumps(to_jsonable(res.settings), ensure_ascii=False),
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
        "samples": {res.name: res.results_json() for res in results},
        "inputs": {res.name: res.inputs for res in results},
    }
    rep = build_report(results, title=title, provenance=provenance, experiment_notes=notes)
    out_dir = Path(out_dir)
    with atomic_dir(out_dir) as tmp:
        (tmp / "results.json").write_text(
            json.dumps(to_jsonable(doc), indent=2, ensure_ascii=False), encoding="utf-8"
        )
        used = set()
        for res in results:
            name = _safe(res.name)
            while name in used:
                name += "_"
            used.add(name)
            _write_sample(tmp / name, res)
        (tmp / "report.html").write_text(render_html(rep), encoding="utf-8")
        if pdf:
            (tmp / "report.pdf").write_bytes(render_pdf(rep))
    return out_dir
