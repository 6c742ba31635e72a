"""Output folders that never lose a user's data: fiberlab replaces only what it wrote.

Every folder fiberlab writes (a report, a sweep) carries a marker with its manifest
(file → sha256); a later run may replace such a folder, and nothing else
(:func:`check_output_target`).  A report is built in a hidden sibling folder and swapped into
place (:class:`OutputFolder`); single files are replaced atomically
(:func:`atomic_write_file`).  The bottom (io) layer: the simulation's sweeps and the
report writer (:mod:`fiberlab.outputs`) both use it.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import secrets
import shutil
import socket
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path

from ..errors import UsageError
from ..text import shown_path

__all__ = [
    "OutputFolder",
    "atomic_dir",
    "check_output_target",
    "remove_stale",
    "claim_folder",
    "atomic_write_file",
    "sha256_file",
    "read_marker",
    "REPORT_MARKER",
    "SWEEP_MARKER",
]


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

    def fail(exc):  # an unreadable sub-folder may hold the user's files: never assume
        raise exc

    for root, dirs, files in os.walk(folder, followlinks=False, onerror=fail):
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


def _within(path: Path, root: Path) -> bool:
    """Whether ``path`` is ``root`` or lies below it, by file identity: also through links,
    bind mounts and case-insensitive file systems, where comparing names is not enough."""
    try:
        root_stat = os.stat(root)
    except OSError:
        return False
    for anc in [path, *path.parents]:
        try:
            st = os.stat(anc)
        except OSError:
            continue  # not there yet: its parents decide
        if (st.st_dev, st.st_ino) == (root_stat.st_dev, root_stat.st_ino):
            return True
    return False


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
    if not str(target).strip():
        raise UsageError("--out is empty; give a folder")
    target = Path(os.path.abspath(Path(target).expanduser()))
    shown = shown_path(target)
    for p in protect:
        pr = Path(p).resolve()
        if _within(target, pr):
            raise UsageError(
                f"--out {shown} is inside the experiment folder {shown_path(pr)}: the report "
                "must be written outside the data; choose another --out"
            )
        if _within(pr, target):
            raise UsageError(
                f"--out {shown} contains the experiment folder {shown_path(pr)}; "
                "choose another --out"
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
        if os.path.ismount(target):
            raise UsageError(
                f"--out {shown} is a mount point, which cannot be swapped into place; "
                "give a folder inside it"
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


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    rc = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return rc == 0


def _host() -> str:
    return socket.gethostname()


def _locked(path: Path) -> bool:
    """Whether another process holds the lock a running fiberlab keeps on its marker."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # also releases the lock just taken
    return False


def remove_stale(target) -> list[Path]:
    """Remove the temporary folders that dead fiberlab runs left beside ``target``.

    A hidden sibling ``.<name>.tmp-<pid>-*`` is removed only when its marker names the same
    pid and this host, no process holds the marker's lock (a live run elsewhere, e.g. in a
    container with its own pids, still does), and the pid no longer runs.  A leftover
    ``.<name>.old-<pid>-*`` (a replaced report) is removed only when everything in it is
    listed unchanged in its marker's manifest.
    """
    target = Path(target)
    parent = target.parent
    pattern = re.compile(rf"\.{re.escape(target.name)}\.(tmp|old)-(\d+)-")
    removed = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        m = pattern.match(entry.name)
        if m is None or entry.is_symlink() or not entry.is_dir():
            continue
        kind, pid = m.group(1), int(m.group(2))
        if pid == os.getpid() or _pid_alive(pid):
            continue
        doc = read_marker(entry, REPORT_MARKER)
        if doc is None:
            continue
        try:
            if kind == "tmp":
                ours = (
                    doc.get("pid") == pid
                    and doc.get("host") == _host()
                    and doc.get("files") is None
                    and not _locked(entry / REPORT_MARKER)
                )
            else:
                ours = _not_ours(entry, REPORT_MARKER) is None
        except OSError:
            ours = False
        if ours:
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
        self._lock: int | None = None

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
            # held for the life of the run: remove_stale() of another run (another pid
            # namespace, another host on a shared disk) sees this folder is in use
            self._lock = os.open(self.tmp / REPORT_MARKER, os.O_RDONLY)
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            self.abort()
            raise UsageError(
                f"--out {shown_path(self.target)}: cannot create it "
                f"({exc.strerror or exc.__class__.__name__})"
            ) from None
        return self.tmp

    def _write_marker(self, folder: Path, files):
        doc = {
            "written_by": "fiberlab",
            "fiberlab_version": self.version,
            "pid": os.getpid(),
            "host": _host(),
            "written": datetime.now(UTC).isoformat(timespec="seconds"),
            "files": files,
        }
        # in place (same inode), so that the lock taken in reserve() stays on it
        with open(folder / REPORT_MARKER, "r+" if files is not None else "w") as fh:
            fh.truncate(0)
            fh.write(json.dumps(doc, indent=1))

    def _unlock(self):
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def _keep_aside(self, why: str):
        """The output is complete but cannot replace the target: keep it, say where."""
        aside = self.target.with_name(
            f"{self.target.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
        )
        os.replace(self.tmp, aside)
        self.tmp = None
        self._unlock()
        raise UsageError(f"{why}; this run's output was written to {shown_path(aside)}")

    def commit(self) -> Path:
        """Swap the filled temporary folder into place; return the target path."""
        if self.tmp is None:
            raise RuntimeError("commit() before reserve()")
        tmp, target = self.tmp, self.target
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a report is not
        files = {
            rel.as_posix(): sha256_file(tmp / rel)
            for rel in sorted(_walk_files(tmp))
            if rel.as_posix() != REPORT_MARKER
        }
        self._write_marker(tmp, files)
        try:
            check_output_target(target, protect=self.protect)  # it may have changed meanwhile
        except UsageError as exc:
            self._keep_aside(exc.reason)
        try:
            old = self._swap_in(tmp, target)
        except OSError as exc:
            self._keep_aside(
                f"--out {shown_path(target)} could not be replaced "
                f"({exc.strerror or exc.__class__.__name__})"
            )
        self.tmp = None
        self._unlock()
        self._made = []  # the parents now hold the output
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)  # the replaced report, checked to be ours
        return target

    def _swap_in(self, tmp: Path, target: Path) -> Path | None:
        """Put ``tmp`` at ``target``; return where the replaced folder now is (or None).

        On Linux one ``renameat2(RENAME_EXCHANGE)`` swaps the two folders atomically, so no
        interruption can leave the target missing; elsewhere two renames, undone if anything
        (Ctrl-C, SIGTERM) interrupts them.  The replaced folder is checked once more after
        the swap, in case files were written into it since :func:`check_output_target`.
        """
        if not target.exists():
            os.replace(tmp, target)
            return None
        if _exchange(tmp, target):
            old = tmp
        else:
            old = target.with_name(f".{target.name}.old-{os.getpid()}-{secrets.token_hex(4)}")
            try:
                os.replace(target, old)
                os.replace(tmp, target)
            except BaseException:
                if old.exists() and not target.exists():
                    os.replace(old, target)
                raise
        why = _not_ours(old, REPORT_MARKER)
        if why is not None:  # someone wrote into it meanwhile: put it back, keep ours aside
            if old == tmp:
                _exchange(tmp, target)
            else:
                os.replace(target, tmp)
                os.replace(old, target)
            self._keep_aside(f"--out {shown_path(target)} changed during the run: {why}")
        return old

    def abort(self):
        """Remove the temporary folder and the parents this object created (when empty)."""
        self._unlock()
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
