"""Writing an experiment's outputs atomically: build everything in a hidden sibling folder,
then swap it into place, so a reader never sees a half-written report."""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import secrets
import shutil
import tempfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import UsageError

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


#: Marker file inside every folder ``fiberlab run`` writes: its manifest (file → sha256) is
#: what allows a later run to replace the folder, and nothing else.
REPORT_MARKER = ".fiberlab-report"
#: Marker of a ``fiberlab simulate`` output folder (resumable: added to, never replaced).
SWEEP_MARKER = ".fiberlab-sweep"
_MAX_MARKER_BYTES = 16 << 20


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    except (OSError, OverflowError):
        return False
    return True


def sha256_file(path) -> str:
    """Hex sha256 of a file, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_marker(folder, marker=REPORT_MARKER) -> dict | None:
    """The parsed marker of ``folder``, or None when it has none (or an unreadable one)."""
    path = Path(folder) / marker
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > _MAX_MARKER_BYTES:
            return None
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return doc if isinstance(doc, dict) and doc.get("written_by") == "fiberlab" else None


def _walk_files(folder: Path):
    """Relative paths of every entry below ``folder`` that is not a folder (links not followed)."""
    for root, dirs, files in os.walk(folder, followlinks=False):
        r = Path(root)
        for d in list(dirs):
            if (r / d).is_symlink():
                dirs.remove(d)
                yield (r / d).relative_to(folder)
        for f in files:
            yield (r / f).relative_to(folder)


def _not_ours(folder: Path, marker: str) -> str | None:
    """Why ``folder`` may not be replaced, or None when everything in it is fiberlab's."""
    entries = sorted(p.name for p in folder.iterdir())
    if not entries:
        return None
    doc = read_marker(folder, marker)
    if doc is None:
        if marker == REPORT_MARKER and {"results.json", "report.html"} <= set(entries):
            return (
                f"it looks like a report of a fiberlab older than 0.2, which wrote no {marker} "
                "marker; delete it yourself if it can go"
            )
        return (
            f"it holds files that fiberlab did not write (no {marker} marker; first entry "
            f"{entries[0]!r})"
        )
    manifest = doc.get("files")
    if not isinstance(manifest, dict):
        return f"its {marker} marker has no file list"
    for rel in _walk_files(folder):
        key = rel.as_posix()
        if key == marker:
            continue
        path = folder / rel
        if path.is_symlink() or not path.is_file():
            return f"{key!r} is not a file fiberlab wrote"
        if key not in manifest:
            return f"{key!r} was not written by fiberlab"
        try:
            digest = sha256_file(path)
        except OSError as exc:
            return f"{key!r} cannot be read ({exc.strerror or exc.__class__.__name__})"
        if digest != manifest[key]:
            return f"{key!r} was changed after fiberlab wrote it"
    return None


def check_output_target(
    target, *, protect=(), marker=REPORT_MARKER, replace=True, adopted=False
) -> Path:
    """Refuse an output path that could cost the user data; return it as an absolute path.

    Parameters
    ----------
    target : path-like
        The output folder asked for.
    protect : sequence of path-like
        Folders (the experiment) that the output may neither be, lie inside, nor contain.
    marker : str
        Marker file name that says a folder is fiberlab's.
    replace : bool
        True: an existing folder will be replaced, so everything in it must be listed in its
        marker's manifest, unchanged.  False (resumable sweeps): it must only carry the marker.
    adopted : bool
        The caller has recognised an unmarked folder as fiberlab's (see :func:`claim_folder`).

    Raises
    ------
    UsageError
        The target is, lies inside or contains a protected folder; is a file or a link; lies
        below a file; or is a non-empty folder that fiberlab did not write.
    """
    target = Path(os.path.abspath(Path(target).expanduser()))
    shown = str(target)
    real = target.resolve()
    for p in protect:
        pr = Path(p).resolve()
        if real == pr or pr in real.parents:
            raise UsageError(
                f"--out {shown} is inside the experiment folder {pr}: the report must be "
                "written outside the data; choose another --out"
            )
        if real in pr.parents:
            raise UsageError(
                f"--out {shown} contains the experiment folder {pr}; choose another --out"
            )
    for anc in target.parents:
        if anc.exists() or anc.is_symlink():
            if not anc.is_dir():
                raise UsageError(f"--out {shown}: {anc} is a file, not a folder")
            break
    if target.is_symlink():
        raise UsageError(f"--out {shown} is a symbolic link; give the folder it points to")
    if target.exists():
        if not target.is_dir():
            raise UsageError(
                f"--out {shown} is an existing file; fiberlab writes only into a new folder "
                "or one it wrote itself"
            )
        try:
            if replace:
                why = _not_ours(target, marker)
            elif not adopted and any(target.iterdir()) and read_marker(target, marker) is None:
                why = f"it holds files that fiberlab did not write (no {marker} marker)"
            else:
                why = None
        except OSError as exc:
            raise UsageError(
                f"--out {shown} cannot be read ({exc.strerror or exc.__class__.__name__})"
            ) from None
        if why:
            raise UsageError(
                f"--out {shown} is not a fiberlab output folder: {why}. fiberlab only replaces "
                "folders it wrote; choose a new or empty folder"
            )
    return target


def remove_stale(target) -> list[Path]:
    """Remove the temporary folders that dead fiberlab runs left beside ``target``.

    Only hidden siblings named ``.<name>.tmp-<pid>-*`` or ``.<name>.old-<pid>-*`` whose
    process no longer runs and that carry a fiberlab marker are removed.
    """
    target = Path(target)
    parent = target.parent
    pattern = re.compile(rf"\.{re.escape(target.name)}\.(?:tmp|old)-(\d+)-")
    removed = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        m = pattern.match(entry.name)
        if m is None or entry.is_symlink() or not entry.is_dir():
            continue
        pid = int(m.group(1))
        if pid == os.getpid() or _pid_alive(pid):
            continue
        if read_marker(entry, REPORT_MARKER) is None:
            continue
        shutil.rmtree(entry, ignore_errors=True)
        removed.append(entry)
    return removed


class OutputFolder:
    """An output folder that appears whole or not at all, and never replaces the user's files.

    The target is checked when the object is made (:func:`check_output_target`).
    :meth:`reserve` creates a hidden sibling ``.<name>.tmp-<pid>-*`` (proving the path can
    be written before any analysis) and removes those of dead runs; the caller fills it;
    :meth:`commit` checks the target again, writes the marker with the manifest of what was
    written, and swaps the folder into place; :meth:`abort` removes only what this object
    made.  As a context manager it reserves on entry and commits on success (aborts on any
    exception, KeyboardInterrupt included).
    """

    def __init__(self, target, *, protect=(), version=""):
        self.protect = tuple(protect)
        self.target = check_output_target(target, protect=self.protect)
        self.version = version
        self.tmp: Path | None = None
        self.removed_stale: list[Path] = []
        self._made: list[Path] = []

    def reserve(self) -> Path:
        """Create the hidden temporary folder (and missing parents); return it."""
        if self.tmp is not None:
            return self.tmp
        missing = [a for a in [self.target.parent, *self.target.parent.parents] if not a.exists()]
        try:
            for d in reversed(missing):
                d.mkdir()
                self._made.append(d)
            self.removed_stale = remove_stale(self.target)
            self.tmp = Path(
                tempfile.mkdtemp(
                    prefix=f".{self.target.name}.tmp-{os.getpid()}-", dir=self.target.parent
                )
            )
            self._write_marker(self.tmp, files=None)
        except OSError as exc:
            self.abort()
            raise UsageError(
                f"--out {self.target}: cannot create it ({exc.strerror or exc.__class__.__name__})"
            ) from None
        return self.tmp

    def _write_marker(self, folder: Path, files):
        doc = {
            "written_by": "fiberlab",
            "fiberlab_version": self.version,
            "pid": os.getpid(),
            "written": datetime.now(UTC).isoformat(timespec="seconds"),
            "files": files,
        }
        (folder / REPORT_MARKER).write_text(json.dumps(doc, indent=1), encoding="utf-8")

    def commit(self) -> Path:
        """Swap the filled temporary folder into place; return the target path."""
        if self.tmp is None:
            raise RuntimeError("commit() before reserve()")
        tmp, target = self.tmp, self.target
        files = {
            rel.as_posix(): sha256_file(tmp / rel)
            for rel in sorted(_walk_files(tmp))
            if rel.as_posix() != REPORT_MARKER
        }
        self._write_marker(tmp, files)
        try:
            check_output_target(target, protect=self.protect)  # it may have changed meanwhile
        except UsageError as exc:
            aside = target.with_name(
                f"{target.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
            )
            os.replace(tmp, aside)
            self.tmp = None
            raise UsageError(f"{exc.reason}; this run's output was written to {aside}") from None
        old = None
        if target.exists():
            old = target.with_name(f".{target.name}.old-{os.getpid()}-{secrets.token_hex(4)}")
            os.replace(target, old)
        os.replace(tmp, target)
        self.tmp = None
        self._made = []  # the parents now hold the output
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return target

    def abort(self):
        """Remove the temporary folder and the parents this object created (when empty)."""
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        for d in reversed(self._made):
            try:
                d.rmdir()
            except OSError:
                break
        self._made = []

    def __enter__(self) -> Path:
        return self.reserve()

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.abort()
        return False


def claim_folder(target, *, protect=(), marker=SWEEP_MARKER, version="", adopt=None) -> Path:
    """Create (or reuse) a resumable output folder that fiberlab adds to but never replaces.

    An existing folder is accepted only when it is empty or carries ``marker``; the marker is
    written on first use.  ``adopt(folder) -> bool``, when given, recognises a folder that
    an older fiberlab wrote before the marker existed (it is then marked and accepted).
    Returns the absolute path.

    Raises
    ------
    UsageError
        As :func:`check_output_target`, or the folder cannot be created.
    """
    absolute = Path(os.path.abspath(Path(target).expanduser()))
    note = None
    if adopt is not None and read_marker(absolute, marker) is None and adopt(absolute):
        note = "written before the marker existed; adopted"
    target = check_output_target(
        target, protect=protect, marker=marker, replace=False, adopted=note is not None
    )
    try:
        target.mkdir(parents=True, exist_ok=True)
        if read_marker(target, marker) is None:
            doc = {"written_by": "fiberlab", "fiberlab_version": version, "pid": os.getpid()}
            if note:
                doc["adopted"] = note
            (target / marker).write_text(json.dumps(doc, indent=1), encoding="utf-8")
    except OSError as exc:
        raise UsageError(
            f"--out {target}: cannot create it ({exc.strerror or exc.__class__.__name__})"
        ) from None
    return target


def atomic_write_file(path, writer):
    """``writer(tmp_path)`` fills a temporary file beside ``path``, which then replaces it.

    Readers see the old file or the new one, never half of one; on any error the temporary
    file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        writer(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_dir(target, *, protect=(), version=""):
    """``with atomic_dir(path) as tmp:`` fill ``tmp``; it replaces ``path`` on success only.

    ``path`` must be new, empty, or a folder fiberlab wrote (see :class:`OutputFolder`).
    """
    return OutputFolder(target, protect=protect, version=version)


_RESERVED = {"results.json", "report.html", "report.pdf", REPORT_MARKER}


def _safe(name: str) -> str:
    """A sample's folder name in the output: no separators, no leading dot ("." and ".."
    would leave the output folder), never one of the report's own file names."""
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in name).lstrip(".")
    keep = keep[:100] or "sample"
    return keep + "_" if keep.lower() in _RESERVED else keep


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
    out = out_dir if isinstance(out_dir, OutputFolder) else OutputFolder(out_dir, version=version)
    with out as tmp:
        (tmp / "results.json").write_text(
            json.dumps(to_jsonable(doc), indent=2, ensure_ascii=False), encoding="utf-8"
        )
        used = set()
        for res in results:
            name = _safe(res.name)
            while name.lower() in used:  # also distinct on case-insensitive file systems
                name += "_"
            used.add(name.lower())
            _write_sample(tmp / name, res)
        (tmp / "report.html").write_text(render_html(rep), encoding="utf-8")
        if pdf:
            (tmp / "report.pdf").write_bytes(render_pdf(rep))
    return out.target
