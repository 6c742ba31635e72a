"""Which stages run for a sample, in what order, and how samples run side by side.

A sample folder is turned into a :class:`SampleResult` by :func:`analyse_sample`: each stage
runs only when its inputs exist (otherwise it is listed in ``skipped`` with the reason), and
one bad file is recorded in ``errors`` without losing the results of the good ones.
:func:`run_experiment` runs the samples in processes (``jobs``) or on a Dask cluster
(``scheduler``) and hands the results to :mod:`fiberlab.outputs`, which writes them atomically.
"""

from __future__ import annotations

import traceback
import warnings
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import validate
from .config import SampleConfig, load_sample_config
from .errors import FiberlabError, InputError, StageError
from .io.tables import LOG_EXTENSIONS
from .masses import WeighingResult
from .outputs import sha256_file
from .results import (
    RECORDERS,
    CompressionReplicate,
    CompressionResult,
    CycleFit,
    KappaResult,
    LinearDensity,
    OscillationResult,
    RelaxationResult,
    ShapesResult,
    StretchingResult,
)
from .text import decodable, printable, shown_path

__all__ = ["QUALITY", "SampleResult", "find_samples", "analyse_sample", "run_experiment", "STAGES"]

#: Speed–accuracy presets of every stage (measured by benchmarks/pipeline.py).
QUALITY = {
    "fast": {"passes": 1, "n_boot": 50, "theory": "fast", "n_spectrum_boot": 10},
    "standard": {"passes": 2, "n_boot": 200, "theory": "standard", "n_spectrum_boot": 20},
    "precise": {"passes": 3, "n_boot": 1000, "theory": "precise", "n_spectrum_boot": 100},
}


STAGES = ("weighing", "shapes", "oscillation", "stretching", "kappa", "compression", "relaxation")
IMAGE_EXT = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")
VIDEO_EXT = (".avi", ".mp4", ".mov", ".mkv")


@dataclass(repr=False)
class SampleResult:
    """Everything one sample produced; plain data (picklable for processes and Dask).

    Each stage's typed result (:mod:`fiberlab.results`) is an attribute named after the
    stage (None when it did not run or failed); results.json and the report are built from
    them.  ``tables``, ``centerlines``, ``overlays`` and ``exclusions`` are what the stages
    measured on the way, kept even when a stage fails after them (written as files).

    Its ``repr`` is a short summary (status, each stage's headline values with their errors
    and verdicts, what it holds, how many errors, warnings and notes), and a notebook shows
    it as a small table: the QC pictures (megabytes of PNG) and tables are only counted.
    """

    name: str
    folder: str
    material: str = ""
    settings: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)  # relative path → sha256
    skipped: dict = field(default_factory=dict)  # stage → reason
    errors: dict = field(default_factory=dict)  # file → message
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    tables: dict = field(default_factory=dict)  # name → DataFrame (written as CSV)
    centerlines: dict = field(default_factory=dict)  # "<stem>_<i>" → (N, 2) px
    overlays: dict = field(default_factory=dict)  # photo name → QC picture (PNG bytes)
    exclusions: list = field(default_factory=list)  # {"image", "reason"} per left-out object
    #: readable input files no stage read: relative path → why (every file is used or named)
    not_used: dict = field(default_factory=dict)
    #: "ok" (no errors), "partial" (some files or stages failed; results from the rest) or
    #: "failed" (nothing could be measured)
    status: str = "ok"
    internal: list = field(default_factory=list)  # tracebacks of internal errors (results.json)
    weighing: WeighingResult | None = None
    shapes: ShapesResult | None = None
    oscillation: OscillationResult | None = None
    stretching: StretchingResult | None = None
    kappa: KappaResult | None = None
    compression: CompressionResult | None = None
    relaxation: RelaxationResult | None = None
    #: the μ the stages used (sample.toml's, else the weighing's); None: unknown
    linear_density: LinearDensity | None = None

    @property
    def failed(self) -> bool:
        return self.status == "failed"

    def error(self, path, message, record=None):
        """The error of one input file (of one record of it, for a file of several: each
        record's error is kept, not the last one's)."""
        key = shown_path(path) if record is None else f"{shown_path(path)} {record}"
        self.errors[key] = printable(message)

    def stage_results(self) -> dict:
        """Stage name → its typed result, for the stages that produced one, in stage order."""
        return {s: getattr(self, s) for s in STAGES if getattr(self, s) is not None}

    @property
    def values(self) -> dict:
        """The measured values as in results.json (SI), built from the stage results by
        :data:`fiberlab.results.RECORDERS`."""
        out = {}
        for stage, result in self.stage_results().items():
            out.update(RECORDERS[stage](result))
        return out

    def _headlines(self) -> list:
        """(stage, one line) for each stage that produced a result, in stage order."""
        from .results import weighing_summary

        return [
            (stage, weighing_summary(r) if stage == "weighing" else r._summary())
            for stage, r in self.stage_results().items()
        ]

    def _holdings(self) -> str:
        png_MB = sum(len(b) for b in self.overlays.values()) / 1e6
        return (
            f"{len(self.inputs)} input files; {len(self.centerlines)} centerlines, "
            f"{len(self.overlays)} QC overlays ({png_MB:.1f} MB of PNG), {len(self.tables)} "
            f"tables, {len(self.exclusions)} exclusions"
        )

    def _counts(self) -> str:
        return (
            f"{len(self.errors)} errors, {len(self.warnings)} warnings, {len(self.notes)} notes"
        )

    def __repr__(self):
        lines = [f"SampleResult({self.name!r}, status={self.status!r})"
                 + (f"  {_clip(self.material, 60)}" if self.material else "")]  # fmt: skip
        lines += [f"  {stage + ':':<13}{_clip(text)}" for stage, text in self._headlines()]
        if self.skipped:
            lines.append(f"  {'skipped:':<13}" + _clip(", ".join(self.skipped), 300))
        lines.append(f"  {'holds:':<13}{self._holdings()}")
        lines.append(f"  {'messages:':<13}{self._counts()} (.errors, .warnings, .notes)")
        return "\n".join(lines)

    def _repr_html_(self):
        from .results import html_table

        rows = [("status", self.status)]
        if self.material:
            rows.append(("material", self.material))
        rows += self._headlines()
        rows += [(f"skipped: {stage}", _clip(why)) for stage, why in self.skipped.items()]
        rows += [("holds", self._holdings()), ("messages", self._counts())]
        rows += [(f"error: {_clip(where, 60)}", _clip(msg)) for where, msg in
                 list(self.errors.items())[:MAX_ERRORS_SHOWN]]  # fmt: skip
        return html_table(f"SampleResult {self.name}", rows)

    def results_json(self) -> dict:
        out = self.values
        out["status"] = self.status
        out["skipped"] = dict(self.skipped)
        out["errors"] = dict(self.errors)
        out["warnings"] = list(self.warnings)
        out["inputs_not_used"] = {k: printable(v) for k, v in self.not_used.items()}
        if self.internal:
            out["internal_errors"] = list(self.internal)
        return out


#: Errors listed in a SampleResult's notebook table (all of them are in ``errors``).
MAX_ERRORS_SHOWN = 5


def _clip(text, n=160) -> str:
    """``text`` on one line, cut to ``n`` characters (a summary, not the record)."""
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 1] + "…"


def find_samples(experiment):
    """Sample folders of an experiment (those with sample.toml) and notes on the others."""
    experiment = Path(experiment)
    if not experiment.exists():
        raise InputError("experiment folder does not exist", experiment)
    if not experiment.is_dir():
        raise InputError("not a folder", experiment)
    if (experiment / "sample.toml").is_file():
        return [experiment], []
    samples, notes = [], []
    root = experiment.resolve()
    try:
        entries = sorted(experiment.iterdir())
    except OSError as exc:
        reason = exc.strerror or exc.__class__.__name__
        raise InputError(f"cannot list ({reason})", experiment) from None
    for sub in entries:
        try:
            if sub.name.startswith(".") or not sub.is_dir():
                continue
            shown = shown_path(sub.name)
            if not decodable(sub.name):
                notes.append(f"{shown}: skipped (the folder name is not valid UTF-8 text)")
            elif sub.is_symlink() and not _inside(sub, root):
                notes.append(
                    f"{shown}: skipped (a symbolic link to a folder outside the experiment; "
                    "not followed)"
                )
            elif (sub / "sample.toml").is_file():
                samples.append(sub)
            else:
                notes.append(f"{shown}: skipped (no sample.toml)")
        except OSError as exc:
            notes.append(
                f"{shown_path(sub.name)}: skipped (cannot be read: "
                f"{exc.strerror or exc.__class__.__name__})"
            )
    if not samples:
        raise InputError("no sample folders (sub-folders with a sample.toml) found", experiment)
    return samples, notes


def _inside(path: Path, root: Path) -> bool:
    try:
        real = path.resolve()
    except (OSError, RuntimeError):  # a loop of links
        return False
    return real == root or root in real.parents


#: What each sample sub-folder may hold (anything else there is listed as ignored).
INPUT_FOLDERS = {
    "shapes": IMAGE_EXT,
    "oscillation": LOG_EXTENSIONS + VIDEO_EXT,
    "stretching": LOG_EXTENSIONS + IMAGE_EXT,
    "compression": LOG_EXTENSIONS,
    "relaxation": LOG_EXTENSIONS,
}


#: Files larger than this are not hashed for provenance (their readers refuse them anyway).
MAX_HASH_BYTES = 4 << 30
#: At most this many "ignored" notes per sample; the rest are counted.
MAX_IGNORED_NOTES = 20


class Inventory:
    """The files of one sample folder that fiberlab may read, found once.

    Only what a stage reads is looked at: ``sample.toml``, ``masses.csv`` and the files
    directly inside the input folders (:data:`INPUT_FOLDERS`).  Every such file is hashed
    for provenance; one that cannot be read, or whose name is not valid text, is an error of
    that file only.  Links that lead outside the experiment folder are not followed, and
    anything else in an input folder (other file types, sub-folders, pipes, devices) is
    listed as ignored, so nothing is skipped without a word.
    """

    def __init__(self, folder: Path, root: Path, res: SampleResult):
        self.folder = folder
        self.usable: set[Path] = set()
        self._taken: set[Path] = set()
        self._why: dict[Path, str] = {}
        self._res = res
        self._root = root
        self._ignored = 0
        for name in ("sample.toml", "masses.csv"):
            p = folder / name
            if p.exists() or p.is_symlink():
                self._consider(p, None)
        for sub in INPUT_FOLDERS:
            d = folder / sub
            try:
                if not (d.exists() or d.is_symlink()):
                    continue
                if d.is_symlink() and not _inside(d, root):
                    self._warn(
                        d, "a symbolic link to a folder outside the experiment; not followed"
                    )
                    continue
                if not d.is_dir():
                    self._ignore(d, "not a folder")
                    continue
                entries = sorted(d.iterdir())
            except OSError as exc:
                res.error(d, f"cannot be listed ({exc.strerror or exc.__class__.__name__})")
                continue
            for p in entries:
                self._consider(p, sub)
        if self._ignored > MAX_IGNORED_NOTES:
            res.warnings.append(f"… and {self._ignored - MAX_IGNORED_NOTES} more entries ignored")

    def _warn(self, p: Path, text: str):
        # a warning, printed: a file the user put where fiberlab looks is not read
        self._res.warnings.append(f"{shown_path(p.relative_to(self.folder))}: {text}")

    def _ignore(self, p: Path, why: str):
        self._ignored += 1
        if self._ignored <= MAX_IGNORED_NOTES:
            self._warn(p, f"ignored ({why})")

    def _consider(self, p: Path, sub: str | None):
        res = self._res
        try:
            if not decodable(p.name):
                res.error(p, "the file name is not valid UTF-8 text; rename it to have it read")
                return
            if p.is_symlink() and not _inside(p, self._root):
                self._warn(p, "a symbolic link to something outside the experiment; not followed")
                return
            if not p.is_file():
                kind = "a folder" if p.is_dir() else "not a regular file"
                self._ignore(p, kind if sub else f"{kind}; fiberlab reads a file of that name")
                return
            if sub is not None and p.suffix.lower() not in INPUT_FOLDERS[sub]:
                self._ignore(p, f"a {sub}/ file must be {' '.join(INPUT_FOLDERS[sub])}")
                return
            rel = p.relative_to(self.folder).as_posix()
            size = p.stat().st_size
            res.inputs[rel] = (
                sha256_file(p) if size <= MAX_HASH_BYTES else f"not hashed ({size} bytes)"
            )
        except OSError as exc:
            res.error(p, f"cannot read ({exc.strerror or exc.__class__.__name__})")
            return
        self.usable.add(p)

    def files(self, sub: str, exts) -> list[Path]:
        """Readable files directly in ``sub/`` with one of the extensions, sorted; the stage
        that asks for them reads them (or names why not with :meth:`not_used`)."""
        d = self.folder / sub
        found = sorted(p for p in self.usable if p.parent == d and p.suffix.lower() in exts)
        self._taken.update(found)
        return found

    def has(self, path: Path) -> bool:
        """Whether ``path`` is a readable input; asking counts as reading it."""
        if path in self.usable:
            self._taken.add(path)
            return True
        return False

    def not_used(self, path: Path, why: str):
        """A file a stage was given and leaves unread, with the reason (results.json)."""
        self._taken.discard(path)
        self._why[path] = why

    def unused(self) -> dict[str, str]:
        """Every readable input no stage read: relative path → why."""
        out = {}
        for p in sorted(self.usable - self._taken):
            if p.name == "sample.toml" and p.parent == self.folder:
                continue
            why = self._why.get(p)
            if why is None and p.parent.name == "stretching":
                why = "a reference photo with no stretching log of the same name beside it"
            out[p.relative_to(self.folder).as_posix()] = why or "no stage read it"
        return out


def _stage_shapes(res: SampleResult, cfg: SampleConfig, inv: Inventory, q: dict):
    from .centerline import extract_centerlines, short_reason
    from .intrinsic import small_slope_check
    from .shapes import fit_spectrum, modes_table, select_theory_modes, zeta_rms_m
    from .spectra import AlphaCriteria, withheld_fit

    folder = inv.folder
    images = inv.files("shapes", IMAGE_EXT)
    if not images:
        res.skipped["shapes"] = "no photos in shapes/"
        return None
    pixel = cfg.pixel_size_m("shapes")
    if pixel is None:
        raise StageError(
            "[shapes] pixel_size or dpi is needed to put the shapes in metres", cfg.path
        )
    polarity = cfg.get("shapes", "polarity")
    max_modes = cfg.get("shapes", "max_modes")
    max_slope = cfg.get("shapes", "max_slope")
    fibers, intrinsic, overlays, exclusions, steep = [], [], {}, [], []
    stems = Counter(p.stem for p in images)  # fiber_01.jpg and fiber_01.png are two photos
    for path in images:
        label = path.stem if stems[path.stem] == 1 else path.name
        try:
            img, _ = _read_photo(path, cfg)
            lines, det = extract_centerlines(img, polarity=polarity, passes=q["passes"])
        except FiberlabError as exc:
            res.error(path, exc.reason)
            continue
        except Exception as exc:  # one photo's bug or memory error must not cost the others
            _internal_error(res, path, exc, q)
            continue
        for cand in det.candidates:
            if cand.status == "excluded":
                exclusions.append({"image": path.name, "reason": cand.reason})
        rejected = Counter(short_reason(c.reason) for c in det.candidates if c.status == "rejected")
        if rejected:
            what = ", ".join(f"{n} × {why}" for why, n in sorted(rejected.items()))
            exclusions.append({"image": path.name, "reason": f"not fibers: {what}"})
        if not lines:
            res.error(path, "no usable fiber found in the image" + _why_none(det, []))
            continue
        kept, left_out = [], []
        for i, cl in enumerate(lines):
            chord, arc, why = _fiber_descriptors(cl, pixel, cfg.get("shapes", "ends"))
            if arc is None:  # neither descriptor: the fiber is not measured
                exclusions.append({"image": path.name, "reason": f"fiber {i}: {why}"})
                left_out.append((cl, "failed"))
                continue
            if chord is not None and max_slope is not None and chord.max_slope > max_slope:
                steep.append(chord.max_slope)
                left_out.append((cl, f"slope {chord.max_slope:.2g} > {max_slope:g}"))
                exclusions.append(
                    {
                        "image": path.name,
                        "reason": f"fiber {i}: largest slope |ζ0'| = {chord.max_slope:.2g} is "
                        f"above [shapes] max_slope = {max_slope:g} (excluded as set)",
                    }
                )
                continue
            if why:  # folds back: in the intrinsic spectrum only
                exclusions.append({"image": path.name, "reason": f"fiber {i}: {why}"})
            if max_modes is not None:
                chord = chord.truncated(max_modes) if chord is not None and \
                    chord.k.size > max_modes else chord  # fmt: skip
                arc = arc.truncated(max_modes) if arc.k.size > max_modes else arc
            if chord is not None:
                fibers.append((path.name, i, chord))
            intrinsic.append((path.name, i, arc))
            res.centerlines[f"{label}_{i}"] = np.asarray(cl.points_px)
            kept.append(cl)
        overlays[path.name] = _overlay_png(img, kept, det, left_out)
        if not kept:  # said on the console: the photo gave nothing, and why
            res.warnings.append(f"{shown_path(path.relative_to(folder))}: no fiber measured"
                                + _why_none(det, [why for _, why in left_out]))  # fmt: skip
        del img, lines, det  # the next photo's peak must not stack on this one's (budget)
    # what was measured is kept (QC pictures, centerlines, modes) even when the fit fails
    res.overlays.update(overlays)
    res.exclusions.extend(exclusions)
    if not intrinsic:
        if steep:
            raise StageError(
                f"every fiber is steeper than [shapes] max_slope = {max_slope:g}: "
                f"{len(steep)} fiber(s) reach |ζ0'| up to {max(steep):.2g} (remove the key "
                "to measure them)",
                folder / "shapes",
            )
        raise StageError("no fiber could be measured in any photo", folder / "shapes")
    criteria = AlphaCriteria(
        min_span=cfg.get("shapes", "alpha_min_span"),
        min_bins=cfg.get("shapes", "alpha_min_bins"),
        max_stderr=cfg.get("shapes", "alpha_max_stderr"),
    )

    def spectrum_fit(table):
        return fit_spectrum(table, n_boot=q["n_boot"], rng=0,
                            subtract_floor=cfg.get("shapes", "subtract_floor"),
                            criteria=criteria)  # fmt: skip

    arc_table = modes_table(intrinsic)
    arc_fit = spectrum_fit(arc_table)
    res.tables["spectrum_intrinsic"] = arc_fit.spectrum
    columns = ["image", "fiber", "k", "q_per_m", "amplitude_m", "resolved", "ends"]
    if fibers:
        table = modes_table(fibers)
        fit = spectrum_fit(table)
        check = small_slope_check([fm for _, _, fm in fibers])
    else:  # every fiber folds back: no chord-frame profile, no P_self
        table = arc_table.iloc[:0]
        fit = withheld_fit(arc_fit.spectrum.iloc[:0],
                           f"no fiber is single-valued along its chord ({len(intrinsic)} "
                           "fold back): the chord-frame ζ0(x) and P_self need one; the "
                           "intrinsic spectrum is measured")  # fmt: skip
        check = None
    res.tables["modes"] = table[columns].copy()
    res.tables["spectrum"] = fit.spectrum
    n_free = sum(fm.ends == "free" for _, _, fm in fibers)
    theory, note = select_theory_modes(table) if fibers else (None, fit.withheld)
    out = ShapesResult(
        fit=fit,
        modes=table,
        n_fibers=len(fibers),
        n_free_ends=n_free,
        max_slope=float(max(fm.max_slope for _, _, fm in fibers)) if fibers else float("nan"),
        k_max_resolved=int(max(fm.k_max_resolved for _, _, fm in fibers)) if fibers else -1,
        zeta_rms_m=(fit.zeta_rms_m if n_free == 0 else zeta_rms_m(table)) if fibers else
        float("nan"),
        theory_modes=theory,
        theory_note=note,
        intrinsic_fit=arc_fit,
        intrinsic_modes=arc_table,
        n_fibers_intrinsic=len(intrinsic),
        slope_check=check,
    )
    ends = cfg.get("shapes", "ends")
    res.notes.append(
        f"shapes: {n_free} of {len(fibers)} fibers analysed with free ends, the others clamped "
        f"([shapes] ends = {ends!r}; per fiber in modes.csv)"
    )
    if not fit.ok:
        res.warnings.append(
            f"α withheld: {out.withheld} (the spectrum is still written and plotted)"
        )
    res.warnings.extend(fit.warnings)
    if not arc_fit.ok:
        res.notes.append(f"shapes: intrinsic α withheld: {arc_fit.withheld}")
    if check is not None and check.flag:
        res.warnings.append(f"shapes: {check.flag}")
    if theory is not None and note:
        res.notes.append(f"compression: {note}")
    return out


def _fiber_descriptors(cl, pixel_m, ends):
    """(chord-frame modes or None, intrinsic modes or None, why one is missing) of a
    centerline: a fiber that folds back along its chord has only the intrinsic one."""
    from .intrinsic import intrinsic_modes
    from .shapes import fiber_modes

    chord = arc = None
    why = ""
    try:
        chord = fiber_modes(cl.points_px, cl.sigma_px, pixel_m, ends=ends)
    except (ValueError, FiberlabError) as exc:
        why = (f"{exc}" if "folds" not in str(exc) else
               "folds back along its chord: no chord-frame ζ0(x), in the intrinsic spectrum "
               "only")  # fmt: skip
    try:
        arc = intrinsic_modes(cl.points_px, cl.sigma_px, pixel_m, ends=ends)
    except (ValueError, FiberlabError) as exc:
        if chord is None:
            why = f"{why}; intrinsic: {exc}" if why else str(exc)
    return chord, arc, why


def _why_none(det, left_out: list[str]) -> str:
    """``": 2 crossing, 1 border; not fibers: 3 blob"`` — why a photo gave no fiber, in the
    QC overlay's short words (empty when nothing was found at all)."""
    from .centerline import short_reason

    excluded = Counter(short_reason(c.reason) for c in det.candidates if c.status == "excluded")
    excluded.update("too steep" if why.startswith("slope") else why for why in left_out)
    rejected = Counter(short_reason(c.reason) for c in det.candidates if c.status == "rejected")

    def counted(c):
        return ", ".join(f"{n} {why}" for why, n in sorted(c.items()))

    parts = [counted(excluded)] if excluded else []
    if rejected:
        parts.append(f"not fibers: {counted(rejected)}")
    return ": " + "; ".join(parts) if parts else ""


def _overlay_png(img, centerlines, detection, excluded=(), max_px=1600):
    """The QC picture (detected centerlines, exclusions with reasons) as PNG bytes."""
    import cv2

    from .centerline import qc_overlay

    picture = qc_overlay(img, centerlines, detection, max_side_px=max_px, excluded=excluded)
    ok, buf = cv2.imencode(".png", picture)
    return buf.tobytes() if ok else b""


def _stage_weighing(res: SampleResult, cfg: SampleConfig, inv: Inventory):
    from .masses import read_masses, weighing_result

    path = inv.folder / "masses.csv"
    if not inv.has(path):
        res.skipped["weighing"] = "no masses.csv"
        return None
    w = read_masses(path, columns=cfg.get("masses", "columns"))
    wr = weighing_result(
        w,
        stack_mass_kg=cfg.get("compression", "stack_mass"),
        stack_mass_stderr_kg=cfg.get("compression", "stack_mass_stderr", 0.0),
        fiber_length_m=cfg.get("fiber", "length"),
        fiber_length_stderr_m=cfg.get("fiber", "length_stderr", 0.0),
        Ly_m=cfg.get("compression", "Ly"),
    )
    res.tables["masses"] = w.table.drop(columns="line")
    return wr


def _linear_density(cfg, weighing) -> LinearDensity | None:
    """μ: sample.toml first, else the weighing."""
    mu = cfg.get("fiber", "linear_density")
    if mu is not None:
        return LinearDensity(mu, cfg.get("fiber", "linear_density_stderr", 0.0))
    if weighing is not None:
        w = weighing
        return LinearDensity(
            w.linear_density_kg_per_m,
            w.linear_density_stderr_kg_per_m,
            w.linear_density_sd_kg_per_m,
            "masses.csv",
        )
    return None


def _stage_oscillation(res: SampleResult, cfg: SampleConfig, inv: Inventory, q: dict):
    from .io.video import track_tip
    from .oscillation import (
        combine_recordings,
        fit_damped_sinusoid,
        kappa_from_oscillation,
        oscillation_table,
        spectral_density,
    )

    folder = inv.folder
    files = inv.files("oscillation", LOG_EXTENSIONS + VIDEO_EXT)
    if not files:
        res.skipped["oscillation"] = "no recordings in oscillation/"
        return None
    mu = res.linear_density
    if mu is None:
        raise StageError(
            "[fiber] linear_density (or masses.csv) is needed to turn frequencies into κ", cfg.path
        )
    results, traces = [], {}
    for path in files:
        length = cfg.oscillation_length_m(path.name)
        if length is None:
            res.error(
                path,
                f'no free length: set [oscillation] length or [oscillation.length] "{path.name}"',
            )
            continue
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                for name, trace in _oscillation_traces(res, cfg, path, track_tip):
                    fit = fit_damped_sinusoid(trace["t"], trace["y"])
                    res.warnings.extend(f"{name}: {w}" for w in fit.warnings)
                    results.append(kappa_from_oscillation(
                        fit,
                        linear_density_kg_per_m=mu.kg_per_m,
                        length_m=length,
                        linear_density_stderr_kg_per_m=mu.stderr_kg_per_m,
                        name=name,
                        clamp_angle_rad=cfg.get("oscillation", "clamp_angle"),
                    ))  # fmt: skip
                    f, psd = spectral_density(trace["t"], trace["y"])
                    traces[name] = {**trace, "fit": fit, "f": f, "psd": psd}
            for w in caught:
                res.warnings.append(f"{path.name}: {w.message}")
        except FiberlabError as exc:
            res.error(path, exc.reason)
        except ValueError as exc:
            res.error(path, str(exc))
        except Exception as exc:
            _internal_error(res, path, exc, q)
    if not results:
        raise StageError("no oscillation recording could be analysed", folder / "oscillation")
    res.tables["oscillation"] = oscillation_table(results)
    combined = combine_recordings(results)
    res.notes.extend(f"oscillation: {n}" for n in combined.notes)
    res.warnings.extend(f"oscillation: {w}" for w in combined.warnings)
    return OscillationResult(tuple(results), combined.kappa_estimate(), traces, combined)


def _oscillation_traces(res, cfg, path, track_tip):
    """(name, trace) of each recording in one oscillation file: every record of a log (one
    name per record), or the tip tracked in a video."""
    if path.suffix.lower() not in LOG_EXTENSIONS:
        tr = track_tip(path, fps=cfg.get("oscillation", "fps"))
        res.tables[f"trace_{path.stem}"] = pd.DataFrame(
            {"time_s": tr.time_s, "position_px": tr.position_px}
        )
        return [(path.name, {"t": tr.time_s, "y": tr.position_px, "unit": "px",
                             "label": "tip position (px)"})]  # fmt: skip
    from .io.logs import read_oscillation_records

    out = []
    for log in read_oscillation_records(path, columns=cfg.get("oscillation", "columns")):
        name = path.name if log.record is None else f"{path.name} {log.record}"
        # the frequency does not depend on what the signal measures: a length is shown in
        # mm, anything else (an acceleration, a voltage) in its own unit
        if log.is_length:
            trace = {"t": log.time_s, "y": log.position_m * 1e3, "unit": "mm",
                     "label": "tip position (mm)"}  # fmt: skip
        else:
            unit = log.signal_unit or "no unit"
            trace = {"t": log.time_s, "y": log.signal, "unit": unit,
                     "label": f"{log.signal_column} ({unit})"}  # fmt: skip
        if log.table is not None:
            res.notes.extend(f"{name}: {d}" for d in log.table.describe())
        out.append((name, trace))
    return out


def _stage_stretching(res: SampleResult, cfg: SampleConfig, inv: Inventory, q: dict):
    from .io.logs import read_stretching_records
    from .stretching import stretching_table, summarize_stretching

    folder = inv.folder
    logs = inv.files("stretching", LOG_EXTENSIONS)
    if not logs:
        res.skipped["stretching"] = "no logs in stretching/"
        return None
    pixel = cfg.pixel_size_m("stretching") or cfg.pixel_size_m("shapes")
    method, law = cfg.get("stretching", "method"), cfg.get("stretching", "law")
    fits, shapes = [], []
    for path in logs:
        try:
            records = read_stretching_records(path, columns=cfg.get("stretching", "columns"))
        except FiberlabError as exc:
            res.error(exc.path or path, exc.reason)
            continue
        for k, log in enumerate(records, start=1):
            # one reference photo per fibre: <name>.png beside a log of one record, and
            # <name>_1.png, <name>_2.png, … beside a log of several (a Dia-Stron export)
            stem = path.stem if len(records) == 1 else f"{path.stem}_{k}"
            name = path.name if log.record is None else f"{path.name} {log.record}"
            photo = next((p for p in (path.with_name(stem + e) for e in IMAGE_EXT)
                          if inv.has(p)), None)  # fmt: skip
            if photo is None:
                res.error(path, f"no reference photo {stem}.png|.jpg|.tif|.bmp beside the log",
                          log.record)  # fmt: skip
                continue
            if pixel is None:
                res.error(path, "[stretching] pixel_size (or dpi) is needed for the reference "
                          "photo")  # fmt: skip
                break
            try:
                fit, shape_xy = _stretching_fit(log, photo, name, cfg, q, (method, law), pixel)
                fits.append(fit)
                shapes.append(shape_xy)
            except FiberlabError as exc:
                res.error(exc.path or path, exc.reason, log.record)
            except ValueError as exc:
                res.error(path, str(exc), log.record)
            except Exception as exc:
                _internal_error(res, path, exc, q)
    if not fits:
        raise StageError("no stretching log could be analysed", folder / "stretching")
    res.tables["stretching"] = stretching_table(fits)
    summary = summarize_stretching(fits)
    res.notes.extend(f"stretching: {n}" for n in summary.notes)
    res.warnings.extend(f"stretching: {w}" for w in summary.warnings)
    return StretchingResult(tuple(fits), summary, tuple(shapes))


def _stretching_fit(log, photo, name, cfg, q, form, pixel):
    """One fibre's stretching fit: its reference shape from its photo, then the law fitted to
    its log.  (fit, (x_m, ζ_m) of the reference shape)."""
    from .centerline import extract_centerlines
    from .shapes import fiber_modes
    from .stretching import ReferenceShape, fit_stretching

    img, _ = _read_photo(photo, cfg)
    lines, _ = extract_centerlines(img, polarity=cfg.get("stretching", "polarity"),
                                   passes=q["passes"])  # fmt: skip
    if len(lines) != 1:
        raise InputError(f"expected one fiber in the reference photo, found {len(lines)}", photo)
    pts = np.asarray(lines[0].points_px)
    try:
        fm = fiber_modes(pts, lines[0].sigma_px, pixel, ends="clamped")  # held by clamps
    except ValueError as exc:  # a hook: the stretching law needs a chord-frame shape
        raise InputError(f"reference shape: {exc}", photo) from None
    if fm.k_max_resolved < 0:
        raise InputError("no mode of the reference shape is above its noise floor", photo)
    shape = ReferenceShape.from_modes(fm)
    length = log.length_m(first_length_m=fm.length_m)
    method, law = form  # [stretching] method and law
    fit = fit_stretching(length, log.force_N, shape=shape, method=method, law=law, name=name)
    return fit, (fm.x_m, fm.zeta_m)


def _stage_kappa(res, cfg, osc, stretch):
    from .kappa import choose_kappa

    cfg_kappa = cfg.get("fiber", "kappa")
    if osc is None and stretch is None and cfg_kappa is None:
        res.skipped["kappa"] = "no oscillation or stretching data and no [fiber] kappa: κ unknown"
        return None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        choice = choose_kappa(
            oscillation=osc.kappa if osc else None,
            stretching=stretch.kappa if stretch else None,
            config_kappa_J_m=cfg_kappa,
            config_kappa_stderr_J_m=cfg.get("fiber", "kappa_stderr"),
        )
    res.warnings.extend(str(w.message) for w in caught)
    return KappaResult(choice.kappa_J_m, choice.kappa_stderr_J_m, choice.source, choice.messages)


def _stage_compression(res, cfg, inv, q, shapes, kappa, weighing=None):
    from .compression import (
        combine_phi_exp,
        default_wavelength_m,
        fit_compression,
        fit_stress,
        phi_error_budget,
        read_compression_records,
        stack_geometry,
    )
    from .shapes import spectrum_replicates, theory_spectrum

    logs = inv.files("compression", LOG_EXTENSIONS)
    if not logs:
        res.skipped["compression"] = "no logs in compression/"
        return None
    # P(D), D0 and the peer laws need neither κ nor the spectrum: only P_self/Φ_exp do
    theory_missing = None
    if shapes is None:
        theory_missing = "no measured spectrum (the shapes stage did not run)"
    elif not shapes.ok:
        # P_self from a spectrum without a trustworthy power-law range is fitted to noise or
        # end leakage (it gave Φ_exp = 7e16 on free hair snippets)
        theory_missing = (
            f"the measured spectrum has no trustworthy power-law range (α withheld: "
            f"{shapes.withheld})"
        )
    elif shapes.theory_modes is None:
        theory_missing = shapes.theory_note
    elif kappa is None:
        theory_missing = "no bending modulus κ"
    mu = res.linear_density.kg_per_m if res.linear_density is not None else None
    n_fib = cfg.get("compression", "fiber_count")
    n_err = 0.0
    if n_fib is None and weighing is not None and weighing.fiber_count is not None:
        n_fib, n_err = weighing.fiber_count, weighing.fiber_count_stderr

    def geometry(n):
        return stack_geometry(
            Lx_m=cfg.get("compression", "Lx"),
            Ly_m=cfg.get("compression", "Ly"),
            fiber_count=n,
            stack_mass_kg=cfg.get("compression", "stack_mass"),
            linear_density_kg_per_m=mu,
            fiber_length_m=cfg.get("fiber", "length"),
            planes=cfg.get("compression", "planes"),
            rho_per_m=cfg.get("compression", "rho"),
            path=cfg.path,
        )

    geom = geometry(n_fib)
    window = {
        "D0_m": cfg.get("compression", "D0"),
        "fit_min_stress_Pa": cfg.get("compression", "fit_min_stress"),
        "fit_max_D0_over_D": cfg.get("compression", "fit_max_D0_over_D"),
    }
    theory_spec = None if theory_missing else theory_spectrum(shapes.theory_modes)
    if theory_spec is not None:  # the (q, z) P_self is built from: what-ifs start from it
        res.tables["theory_spectrum"] = theory_spec
    lam = cfg.get("compression", "wavelength")
    if lam is None and theory_spec is not None:
        lam = default_wavelength_m(theory_spec)
    kappa_J_m = kappa.kappa_J_m if kappa else None

    def fit_with(log, kappa_J_m, g, spec=None, D0_m=None):
        if theory_missing:
            return fit_stress(log, geometry=g, **window)
        spec = theory_spec if spec is None else spec
        return fit_compression(
            log,
            geometry=g,
            q_per_m=spec["q_per_m"].to_numpy(),
            z_m2=spec["z_m2"].to_numpy(),
            kappa_J_m=kappa_J_m,
            wavelength_m=lam,
            quality=q["theory"],
            **{**window, **({"D0_m": D0_m} if D0_m is not None else {})},
        )

    cycle = cfg.get("compression", "cycle")
    reps, failures = [], []
    for path in logs:
        try:
            records = read_compression_records(
                path,
                D0_m=cfg.get("compression", "D0"),
                gap_start_m=cfg.get("compression", "gap_start"),
                columns=cfg.get("compression", "columns"),
            )
        except FiberlabError as exc:
            res.error(exc.path or path, exc.reason)
            failures.append(exc.reason)
            continue
        for ramps in records:
            label = path.name if ramps.record is None else f"{path.name} {ramps.record}"
            try:
                reps.append(_compression_replicate(res, label, path, ramps, cycle, fit_with,
                                                   kappa_J_m, geom))  # fmt: skip
            except FiberlabError as exc:
                res.error(exc.path or path, exc.reason, ramps.record)
                failures.append(exc.reason if ramps.record is None
                                else f"{ramps.record}: {exc.reason}")  # fmt: skip
    if not reps:
        res.skipped["compression"] = "failed: " + (
            failures[0] if len(failures) == 1 else f"no log could be fitted ({len(failures)} "
            "failed, each named among the errors)")  # fmt: skip
        return None
    spectra = None
    if not theory_missing:
        spectra = spectrum_replicates(shapes.theory_modes, q["n_spectrum_boot"], rng=1)
    per_log, bootstrapped = [], False
    for rep in reps:
        budget = None
        if theory_missing:
            pass
        elif rep["fit"].withheld is not None:
            res.warnings.append(f"{rep['label']}: Φ_exp withheld: {rep['fit'].withheld}")
        else:
            try:
                budget = phi_error_budget(
                    rep["fit"],
                    lambda k, g, spec=None, D0_m=None, log=rep["log"]: fit_with(log, k, g, spec,
                                                                                D0_m),
                    kappa_J_m=kappa_J_m,
                    kappa_stderr_J_m=kappa.kappa_stderr_J_m,
                    geometry_for=geometry,
                    fiber_count=n_fib,
                    # with 𝒩 given, N does not enter the model
                    fiber_count_stderr=n_err if cfg.get("compression", "planes") is None else 0.0,
                    # the spectrum's part is common to every log: its bootstrap runs once
                    spectra=() if bootstrapped else spectra,
                )  # fmt: skip
            except FiberlabError as exc:
                res.warnings.append(f"{rep['label']}: {exc.reason}")
            else:
                res.warnings.extend(budget.warnings)
                bootstrapped = bootstrapped or "spectrum" in budget.parts
        per_log.append((rep["label"], rep["fit"], budget))
    if theory_missing:
        res.skipped["Φ_exp (P_self)"] = theory_missing
    budget, combined = None, None
    if not theory_missing and len(per_log) == 1:
        budget = per_log[0][2]
    elif not theory_missing:
        try:
            combined = combine_phi_exp(per_log)
        except FiberlabError as exc:
            res.warnings.append(f"compression: {exc.reason}")
        else:
            budget = combined.as_budget()
            res.notes.append(f"compression: {combined.describe()}")
            res.notes.extend(f"compression: {n}" for n in combined.notes)
            res.warnings.extend(f"compression: {w}" for w in combined.warnings)
    if budget is not None and "spectrum" in budget.parts and budget.n_resamples:
        res.notes.append(_bootstrap_note(budget))
    main = next((r for r, (_, _, b) in zip(reps, per_log, strict=True) if b is not None), reps[0])
    res.tables["compression"] = main["fit"].table.drop(columns="in_fit")
    for rep in reps:
        if rep is not main:
            name = _table_name(rep["label"])
            res.tables[f"compression_{name}"] = rep["fit"].table.drop(columns="in_fit")
    return CompressionResult(
        fit=main["fit"],
        log=main["log"],
        n_cycles=main["ramps"].n_cycles,
        theory_missing=theory_missing,
        budget=budget,
        cycles=main["cycles"],
        fiber_count_stderr=n_err,
        # an overridden ρ carries no N error
        rho_stderr_per_m=(
            weighing.rho_stderr_per_m if n_err and cfg.get("compression", "rho") is None else None
        ),
        replicates=tuple(CompressionReplicate(label=lab, fit=f, budget=b, rows_used=(
            int(r["log"].lines.min()), int(r["log"].lines.max())))
            for r, (lab, f, b) in zip(reps, per_log, strict=True)),  # fmt: skip
        combined=combined,
        model_flag=shapes.small_slope_flag if shapes is not None and budget is not None else None,
    )


def _table_name(label: str) -> str:
    """A file-name-safe form of a replicate's label (its table's CSV name)."""
    import re

    return re.sub(r"[^A-Za-z0-9._-]+", "_", label).strip("_")[:80] or "log"


def _compression_replicate(res, label, path, ramps, cycle, fit_with, kappa_J_m, geom) -> dict:
    """One compression log (or record of one): its ramp chosen, notes said, fitted."""
    first = 1 if cycle == "all" else cycle
    if first > ramps.n_cycles:
        raise InputError(
            f"[compression] cycle = {cycle}: the log holds {ramps.n_cycles} loading ramp(s)",
            path,
        )
    log = ramps.loading[first - 1]
    # what the log holds is said before the fit, which may fail on it
    res.notes.extend(f"compression: {label}: {d}" for d in ramps.description)
    res.notes.extend(f"compression: {label}: {n}" for n in ramps.notes)
    lines = f"lines {int(log.lines.min())}–{int(log.lines.max())}"
    if ramps.n_cycles > 1:
        res.warnings.append(
            f"{label}: the log holds {ramps.n_cycles} loading ramps; "
            + (
                'each is fitted ([compression] cycle = "all")'
                if cycle == "all"
                else f"ramp {first} is used ({lines}); [compression] cycle chooses another"
            )
        )
    elif ramps.unloading and ramps.unloading[0] is not None:
        res.notes.append(
            f"compression: {label}: the loading ramp ({lines}) is used, not the unloading"
        )
    fit = fit_with(log, kappa_J_m, geom)
    res.notes.extend(f"compression: {label}: {n}" for n in fit.notes)
    res.warnings.extend(f"{label}: {p.warning}" for p in fit.peers if p.warning)
    res.warnings.extend(f"{label}: {w}" for w in fit.warnings)
    cycles = []
    if cycle == "all" and ramps.n_cycles > 1:
        for i, ramp in enumerate(ramps.loading):
            where = (int(ramp.lines.min()), int(ramp.lines.max()))
            try:
                f = fit if i == first - 1 else fit_with(ramp, kappa_J_m, geom)
            except FiberlabError as exc:
                res.warnings.append(f"{label}: cycle {i + 1} could not be fitted: {exc.reason}")
                cycles.append(CycleFit(i + 1, where, ramps.hysteresis(i), error=exc.reason))
                continue
            if f.withheld is not None:
                cycles.append(CycleFit(i + 1, where, ramps.hysteresis(i),
                                       error=f"Φ_exp withheld: {f.withheld}"))  # fmt: skip
                continue
            # the fit's own error: the whole budget is cycle 1's
            phi = {} if not np.isfinite(f.phi_exp) else {"phi_exp": f.phi_exp}
            if phi:
                phi["phi_exp_fit_stderr"] = f.phi_exp_stderr
            cycles.append(CycleFit(i + 1, where, ramps.hysteresis(i), D0_m=f.D0_m, **phi))
    return {"label": label, "ramps": ramps, "log": log, "fit": fit, "cycles": tuple(cycles)}


def _bootstrap_note(budget) -> str:
    """The spectrum bootstrap as what it is, a diagnostic of the one reported Φ_exp (its
    mean is not a second Φ_exp; its sd is the budget's "spectrum" part)."""
    from .report.format import format_pm
    from .results import value_and_error

    mean, sd = value_and_error(budget.resample_mean, budget.parts["spectrum"])
    return (
        f"compression (diagnostic): Φ_exp refitted on {budget.n_resamples} bootstrap "
        f"resamples of the fibers has mean {mean} and sd {sd}; that sd is the 'spectrum' part "
        f"of Φ_exp = {format_pm(budget.phi_exp, budget.stderr)}"
    )


def _stage_relaxation(res, cfg, inv, q, compression):
    from .relaxation import MAX_RELAXATION, fit_relaxation, read_relaxation_log, strain_rate_check

    folder = inv.folder
    logs = inv.files("relaxation", LOG_EXTENSIONS)
    if not logs:
        res.skipped["relaxation"] = "no logs in relaxation/"
        return None
    fits = []
    for path in logs:
        try:
            log = read_relaxation_log(path, columns=cfg.get("relaxation", "columns"))
            fits.append(fit_relaxation(log, name=path.name))
        except FiberlabError as exc:
            res.error(exc.path or path, exc.reason)
        except Exception as exc:
            _internal_error(res, path, exc, q)
    if not fits:
        raise StageError("no relaxation log could be analysed", folder / "relaxation")
    for fit in fits:
        if fit.withheld is not None:
            res.warnings.append(f"{fit.name}: {fit.withheld}")
        else:
            res.notes.extend(f"relaxation: {fit.name}: {law} law withheld: {why}"
                             for law, why in fit.law_withheld.items())  # fmt: skip
    usable = [f for f in fits if f.withheld is None]
    if compression is None or not usable:
        return RelaxationResult(tuple(fits))
    log = compression.log
    if log.time_s is None:
        res.notes.append(
            "relaxation: the compression log has no time column; strain-rate check not done"
        )
        return RelaxationResult(tuple(fits))
    chk = strain_rate_check(
        usable[0], time_s=log.time_s, gap_m=log.gap_m, D0_m=compression.fit.D0_m
    )
    if not chk.valid:
        res.warnings.append(
            f"the compression lasted {chk.duration_s:.3g} s (strain rate "
            f"{chk.strain_rate_per_s:.3g}/s); the sample's relaxation law ({usable[0].best}) "
            f"loses {100 * chk.predicted_relaxation:.1f} % of the stress in that time "
            f"(> {100 * MAX_RELAXATION:.0f} %): compress faster"
        )
    return RelaxationResult(tuple(fits), chk)


def _internal_error(res: SampleResult, where, exc: BaseException, q: dict, stage=None):
    """Record an unexpected exception (a bug, or a resource limit) as the error of ``where``."""
    if q.get("debug"):
        raise exc
    text = str(exc).splitlines()[0] if str(exc) else ""
    text = text if len(text) <= 120 else text[:117] + "..."
    scope = f" in stage {stage}" if stage else ""
    res.error(
        where,
        f"internal error{scope}: {type(exc).__name__}{': ' + text if text else ''} "
        "(the traceback is in results.json; run with --debug to see it)",
    )
    res.internal.append(traceback.format_exc(limit=8))


def _read_photo(path: Path, cfg: SampleConfig):
    from .io.images import read_image

    budget = cfg.get("shapes", "max_megapixels")
    return read_image(path) if budget is None else read_image(path, max_megapixels=budget)


def _measured(outputs: dict) -> list[str]:
    """The stages that measured something (a κ taken from sample.toml alone is not a
    measurement)."""
    return [
        stage
        for stage, out in outputs.items()
        if out is not None and not (stage == "kappa" and out.source == "config")
    ]


def _status(res: SampleResult, outputs: dict) -> str:
    """ok / partial / failed.  ``ok`` needs at least one stage that measured something and
    no error; a sample where nothing was measured is ``failed`` with the reason, also when
    nothing went wrong (every stage skipped, every file ignored): ``ok`` with nothing behind
    it would read as a result."""
    if not _measured(outputs):
        if not res.errors:
            res.error(Path(res.folder), _nothing_measured(res))
        return "failed"
    return "partial" if res.errors else "ok"


def _nothing_measured(res: SampleResult) -> str:
    why = "; ".join(f"{stage}: {reason}" for stage, reason in res.skipped.items())
    ignored = [w for w in res.warnings if "ignored (" in w or "not followed" in w]
    extra = f"; {len(ignored)} file(s) not read (see the warnings)" if ignored else ""
    return f"no usable input: no stage measured anything ({why}){extra}"


def analyse_sample(
    folder, quality="standard", *, root=None, debug=False, on_stage=None
) -> SampleResult:
    """Run every stage whose inputs exist on one sample folder.

    Never raises for bad data, nor for a bug in a stage (unless ``debug``): errors go to
    ``errors`` (per file, the key named where there is one), and ``status`` is ``"ok"``,
    ``"partial"`` (some files or stages failed, results from the rest) or ``"failed"``
    (unusable configuration, or nothing could be measured).
    Symbolic links are followed only while they stay inside ``root`` (the experiment
    folder; default: the sample folder itself).
    ``on_stage(sample_folder_name, stage)`` is called after each stage (progress display).

    Examples
    --------
    A tiny synthetic sample (two 200 × 600 px photos of one fiber each and a compression
    log; κ from sample.toml), made with the demo generator:

    >>> import pathlib, tempfile
    >>> from fiberlab import analyse_sample
    >>> from fiberlab.synth.demo import DEMO_SAMPLES, make_demo
    >>> folder = tempfile.TemporaryDirectory()
    >>> tiny = {"TINY": {**DEMO_SAMPLES["DEN"], "n_images": 2, "fibers_per_image": 1,
    ...                  "jpeg": None}}
    >>> root = make_demo(folder.name, samples=tiny, image_shape=(200, 600), length_px=500.0)
    >>> res = analyse_sample(root / "TINY", quality="fast")
    >>> res.status, res.errors, res.values["n_fibers"], res.values["kappa_source"]
    ('ok', {}, 2, 'config')
    >>> f"D0 = {res.values['D0_m'] * 1e3:.1f} mm"  # the truth: 20 mm
    'D0 = 19.8 mm'
    >>> sorted(res.skipped)  # no data for these; too few fibers for α, so no Φ_exp
    ['oscillation', 'relaxation', 'stretching', 'weighing', 'Φ_exp (P_self)']
    >>> folder.cleanup()
    """
    folder = validate.path("folder", folder)
    validate.choice("quality", quality, tuple(QUALITY))
    root = Path(root if root is not None else folder).resolve()
    q = {**QUALITY[quality], "debug": debug}
    res = SampleResult(name=folder.name, folder=str(folder))
    done = []

    def tick(stage):
        done.append(stage)
        if on_stage:
            on_stage(folder.name, stage)

    outputs = {}
    try:
        _run_stages(res, folder, root, q, outputs, tick)
    except Exception as exc:  # loading the sample itself went wrong: contain it here
        _internal_error(res, folder, exc, q)
        res.status = "failed"
    else:
        res.status = "failed" if res.status == "failed" else _status(res, outputs)
    for stage in STAGES[len(done) :]:
        tick(stage)
    return res


def _run_stages(res: SampleResult, folder: Path, root: Path, q: dict, outputs: dict, tick):
    inv = Inventory(folder, root, res)
    toml = folder / "sample.toml"
    if not inv.has(toml):
        if shown_path(toml) not in res.errors:  # else the read error is already there
            res.error(toml, _unread_config_reason(toml, res))
        res.status = "failed"
        return
    try:
        cfg = load_sample_config(folder / "sample.toml")
    except FiberlabError as exc:
        res.error(exc.path or folder / "sample.toml", exc.reason)
        res.status = "failed"
        return
    res.name, res.material = cfg.name, cfg.material
    res.settings = cfg.to_dict()

    def guarded(stage, fn, *args):
        try:
            outputs[stage] = fn(*args)
            setattr(res, stage, outputs[stage])
        except FiberlabError as exc:
            res.error(exc.path or folder, exc.reason)
            res.skipped.setdefault(stage, f"failed: {exc.reason}")
            outputs[stage] = None
        except Exception as exc:  # a bug must not lose the other stages' or samples' results
            _internal_error(res, folder, exc, q, stage=stage)
            res.skipped.setdefault(stage, "failed: internal error")
            outputs[stage] = None
        tick(stage)

    guarded("weighing", _stage_weighing, res, cfg, inv)
    res.linear_density = _linear_density(cfg, outputs["weighing"])
    guarded("shapes", _stage_shapes, res, cfg, inv, q)
    guarded("oscillation", _stage_oscillation, res, cfg, inv, q)
    guarded("stretching", _stage_stretching, res, cfg, inv, q)
    guarded("kappa", _stage_kappa, res, cfg, outputs["oscillation"], outputs["stretching"])
    guarded(
        "compression",
        _stage_compression,
        res,
        cfg,
        inv,
        q,
        outputs["shapes"],
        outputs["kappa"],
        outputs["weighing"],
    )
    guarded("relaxation", _stage_relaxation, res, cfg, inv, q, outputs["compression"])
    res.not_used.update(inv.unused())


def _unread_config_reason(toml: Path, res: SampleResult) -> str:
    """Why a sample's sample.toml was not read, in its error itself (the inventory's warning
    about it, when it left one)."""
    if not (toml.exists() or toml.is_symlink()):
        return (
            "missing: a sample folder needs a sample.toml (its keys: docs/sample_toml.md); "
            "sample not analysed"
        )
    prefix = f"{shown_path(toml.name)}: "
    said = [w[len(prefix) :] for w in res.warnings if w.startswith(prefix)]
    return f"not read ({said[0] if said else 'not a readable file'}); sample not analysed"


def _one_thread_per_worker():
    import os

    # one process = one core: BLAS/numba threads would oversubscribe the pool
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def _analyse_in_worker(folder, quality, debug, root=None, queue=None):
    on_stage = None if queue is None else (lambda name, stage: queue.put((name, stage)))
    return analyse_sample(folder, quality, root=root, debug=debug, on_stage=on_stage)


def _lost_worker(folder, exc) -> SampleResult:
    """The result of a sample whose worker process died (killed, out of memory)."""
    res = SampleResult(name=Path(folder).name, folder=str(folder), status="failed")
    res.error(
        folder,
        f"the process analysing this sample died ({type(exc).__name__}); "
        "out of memory? try --jobs 1 or a smaller [shapes] max_megapixels",
    )
    return res


def _unique_names(results):
    """Results are keyed by sample name: two folders with the same name are both kept, named
    after their folders, and so on until every name is unique (a third folder may already be
    called "DEN (C)")."""
    taken = set()
    counts = {}
    for r in results:
        counts[r.name] = counts.get(r.name, 0) + 1
    for r in results:
        name = r.name
        if counts[name] > 1:
            name = f"{r.name} ({Path(r.folder).name})"
        base, k = name, 2
        while name in taken:
            name, k = f"{base} #{k}", k + 1
        if name != r.name:
            why = "is used by more than one folder" if counts[r.name] > 1 else "is taken"
            r.warnings.append(f"sample name {r.name!r} {why}; reported as {name!r}")
            r.name = name
        taken.add(name)


def run_experiment(
    experiment, *, quality="standard", jobs=1, scheduler=None, progress=None, debug=False
):
    """Analyse every sample of an experiment folder.

    Parameters
    ----------
    experiment : path-like
        Folder of sample folders (or one sample folder).
    quality : {"fast", "standard", "precise"}
    jobs : int
        Worker processes (1: in this process).
    scheduler : str, optional
        ``"local"`` or ``"tcp://HOST:PORT"``: run the samples on a Dask cluster (``dask`` extra;
        check it first with :func:`fiberlab.parallel.check_scheduler`).
    progress : callable(done, total, label), optional
        Called after every stage of every sample (``total`` = samples × stages).

    Returns
    -------
    (list of SampleResult, list of notes)
    """
    experiment = validate.path("experiment", experiment)
    validate.choice("quality", quality, tuple(QUALITY))
    if jobs is not None:  # None: Dask's choice (with a scheduler), else this process
        validate.integer("jobs", jobs, 1)
    from .parallel import run_all

    samples, notes = find_samples(experiment)
    root = Path(experiment).resolve()
    results = [None] * len(samples)
    total = len(samples) * len(STAGES)
    count = {"n": 0}
    ticks = Counter()

    def tick(name, stage):
        ticks[name] += 1
        count["n"] += 1
        if progress:
            progress(min(count["n"], total), total, f"{name}: {stage}")

    def done(i, r):
        results[i] = r
        # a remote or lost worker reports per sample, not per stage
        for stage in STAGES[ticks[samples[i].name] :]:
            tick(samples[i].name, stage)

    run_all(
        _analyse_in_worker,
        [(str(s), quality, debug, str(root)) for s in samples],
        done=done,
        lost=lambda i, exc: _lost_worker(samples[i], exc),
        jobs=jobs,
        scheduler=scheduler,
        worker_setup=_one_thread_per_worker,
        report=tick,
    )
    _unique_names(results)
    return results, notes
