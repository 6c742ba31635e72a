"""Which stages run for a sample, in what order, and how samples run side by side.

A sample folder is turned into a :class:`SampleResult` by :func:`analyse_sample`: each stage
runs only when its inputs exist (otherwise it is listed in ``skipped`` with the reason), and
one bad file is recorded in ``errors`` without losing the results of the good ones.
:func:`run_experiment` runs the samples in processes (``jobs``) or on a Dask cluster
(``scheduler``) and hands the results to :mod:`fiberlab.outputs`, which writes them atomically.
"""

from __future__ import annotations

import hashlib
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .config import SampleConfig, load_sample_config
from .errors import FiberlabError, InputError, StageError

__all__ = ["QUALITY", "SampleResult", "find_samples", "analyse_sample", "run_experiment", "STAGES"]

#: Speed–accuracy presets of every stage (measured by benchmarks/pipeline.py).
QUALITY = {
    "fast": {"passes": 1, "n_boot": 50, "theory": "fast"},
    "standard": {"passes": 2, "n_boot": 200, "theory": "standard"},
    "precise": {"passes": 3, "n_boot": 1000, "theory": "precise"},
}

STAGES = ("weighing", "shapes", "oscillation", "stretching", "kappa", "compression", "relaxation")
IMAGE_EXT = (".png", ".jpg", ".jpeg", ".tif", ".tiff")
VIDEO_EXT = (".avi", ".mp4", ".mov", ".mkv")


@dataclass
class SampleResult:
    """Everything one sample produced; plain data (picklable for processes and Dask)."""

    name: str
    folder: str
    material: str = ""
    settings: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)  # relative path → sha256
    values: dict = field(default_factory=dict)  # results.json entries (SI)
    skipped: dict = field(default_factory=dict)  # stage → reason
    errors: dict = field(default_factory=dict)  # file → message
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    tables: dict = field(default_factory=dict)  # name → DataFrame (written as CSV)
    centerlines: dict = field(default_factory=dict)  # "<stem>_<i>" → (N, 2) px
    figures: dict = field(default_factory=dict)  # data the report's figures are drawn from
    failed: bool = False

    def error(self, path, message):
        self.errors[str(path)] = str(message)

    def results_json(self) -> dict:
        out = dict(self.values)
        out["skipped"] = dict(self.skipped)
        out["errors"] = dict(self.errors)
        out["warnings"] = list(self.warnings)
        return out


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
    for sub in sorted(p for p in experiment.iterdir() if p.is_dir()):
        if sub.name.startswith("."):
            continue
        if (sub / "sample.toml").is_file():
            samples.append(sub)
        else:
            notes.append(f"{sub.name}: skipped (no sample.toml)")
    if not samples:
        raise InputError("no sample folders (sub-folders with a sample.toml) found", experiment)
    return samples, notes


def _files(folder: Path, exts):
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in exts)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _stage_shapes(res: SampleResult, cfg: SampleConfig, folder: Path, q: dict):
    from .centerline import extract_centerlines
    from .io.images import read_image
    from .shapes import fiber_modes, fit_spectrum, modes_table

    images = _files(folder / "shapes", IMAGE_EXT)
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
    fibers, overlays, exclusions = [], {}, []
    for path in images:
        try:
            img, _ = read_image(path)
            lines, det = extract_centerlines(img, polarity=polarity, passes=q["passes"])
        except FiberlabError as exc:
            res.error(path, exc.reason)
            continue
        for cand in det.candidates:
            if cand.status == "excluded":
                exclusions.append({"image": path.name, "reason": cand.reason})
        n_rej = sum(c.status == "rejected" for c in det.candidates)
        if n_rej:
            exclusions.append(
                {"image": path.name, "reason": f"{n_rej} specks/blobs rejected (not fibers)"}
            )
        if not lines:
            res.error(path, "no usable fiber found in the image")
            continue
        kept = []
        for i, cl in enumerate(lines):
            try:
                fm = fiber_modes(cl.points_px, cl.sigma_px, pixel)
            except (ValueError, FiberlabError) as exc:
                exclusions.append({"image": path.name, "reason": f"fiber {i}: {exc}"})
                continue
            if max_modes is not None and fm.k.size > max_modes:
                fm = _truncate_modes(fm, max_modes)
            fibers.append((path.name, i, fm))
            res.centerlines[f"{path.stem}_{i}"] = np.asarray(cl.points_px)
            kept.append(cl)
        overlays[path.name] = _overlay_png(img, kept, det)
    if not fibers:
        raise StageError("no fiber could be measured in any photo", folder / "shapes")
    table = modes_table(fibers)
    try:
        fit = fit_spectrum(
            table, n_boot=q["n_boot"], rng=0, subtract_floor=cfg.get("shapes", "subtract_floor")
        )
    except ValueError as exc:
        raise StageError(f"power-law fit of the spectrum failed: {exc}", folder / "shapes") from exc
    spec = fit.spectrum
    res.tables["modes"] = table[
        ["image", "fiber", "k", "q_per_m", "amplitude_m", "resolved"]
    ].copy()
    res.tables["spectrum"] = spec
    slopes = [fm.max_slope for _, _, fm in fibers]
    res.values.update(
        {
            "alpha": fit.alpha,
            "alpha_stderr": fit.alpha_stderr,
            "alpha_fit_range_per_m": [fit.q_min_per_m, fit.q_max_per_m],
            "zeta_rms_m": fit.zeta_rms_m,
            "n_fibers": len(fibers),
            "max_slope": float(np.max(slopes)),
            "k_max_resolved": int(max(fm.k_max_resolved for _, _, fm in fibers)),
        }
    )
    if np.max(slopes) > 0.3:
        res.warnings.append(
            f"largest fiber slope |ζ0'| = {np.max(slopes):.2f}: the small-slope theory is stretched"
        )
    res.figures["spectrum"] = {
        "alpha": fit.alpha,
        "amplitude": fit.amplitude,
        "q_range": [fit.q_min_per_m, fit.q_max_per_m],
    }
    res.figures["overlays"] = overlays
    res.figures["exclusions"] = exclusions
    return spec


def _truncate_modes(fm, n):
    from dataclasses import replace

    sl = slice(0, n)
    return replace(
        fm,
        k=fm.k[sl],
        q_per_m=fm.q_per_m[sl],
        amplitude_m=fm.amplitude_m[sl],
        floor_m2=fm.floor_m2[sl],
        leakage_m2=fm.leakage_m2[sl],
        resolved=fm.resolved[sl],
        in_band=fm.in_band[sl],
    )


def _overlay_png(img, centerlines, detection, max_px=1600):
    """The QC picture (detected centerlines, exclusions with reasons) as PNG bytes."""
    import cv2

    from .centerline import qc_overlay

    ok, buf = cv2.imencode(".png", qc_overlay(img, centerlines, detection, max_side_px=max_px))
    return buf.tobytes() if ok else b""


def _stage_weighing(res: SampleResult, cfg: SampleConfig, folder: Path):
    from .masses import read_masses, weighing_result

    path = folder / "masses.csv"
    if not path.is_file():
        res.skipped["weighing"] = "no masses.csv"
        return None
    w = read_masses(path)
    wr = weighing_result(
        w,
        stack_mass_kg=cfg.get("compression", "stack_mass"),
        stack_mass_stderr_kg=cfg.get("compression", "stack_mass_stderr", 0.0),
        fiber_length_m=cfg.get("fiber", "length"),
        fiber_length_stderr_m=cfg.get("fiber", "length_stderr", 0.0),
        Ly_m=cfg.get("compression", "Ly"),
    )
    res.tables["masses"] = w.table.drop(columns="line")
    res.values.update(
        {
            "linear_density_kg_per_m": wr.linear_density_kg_m,
            "linear_density_stderr_kg_per_m": wr.linear_density_stderr_kg_m,
            "linear_density_sd_kg_per_m": wr.linear_density_sd_kg_m,
            "n_weighed": wr.n_weighed,
        }
    )
    if wr.fiber_count is not None:
        res.values.update(
            {"fiber_count_from_mass": wr.fiber_count, "fiber_count_stderr": wr.fiber_count_stderr}
        )
    res.figures["weighing"] = wr
    return wr


def _linear_density(cfg, weighing):
    """μ and its error: sample.toml first, else the weighing."""
    mu = cfg.get("fiber", "linear_density")
    if mu is not None:
        return mu, cfg.get("fiber", "linear_density_stderr", 0.0), "sample.toml"
    if weighing is not None:
        return weighing.linear_density_kg_m, weighing.linear_density_stderr_kg_m, "masses.csv"
    return None, 0.0, None


def _stage_oscillation(res: SampleResult, cfg: SampleConfig, folder: Path, q: dict, weighing=None):
    from .io.logs import read_oscillation_csv
    from .io.video import track_tip
    from .oscillation import (
        combine_kappa,
        fit_damped_sinusoid,
        kappa_from_oscillation,
        oscillation_table,
        spectral_density,
    )

    files = _files(folder / "oscillation", (".csv",) + VIDEO_EXT)
    if not files:
        res.skipped["oscillation"] = "no recordings in oscillation/"
        return None
    mu, mu_err, _ = _linear_density(cfg, weighing)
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
                if path.suffix.lower() == ".csv":
                    log = read_oscillation_csv(path)
                    t, y, unit = log.time_s, log.position_m * 1e3, "mm"
                else:
                    tr = track_tip(path, fps=cfg.get("oscillation", "fps"))
                    t, y, unit = tr.time_s, tr.position_px, "px"
                    res.tables[f"trace_{path.stem}"] = pd.DataFrame({"time_s": t, "position_px": y})
                fit = fit_damped_sinusoid(t, y)
                kap = kappa_from_oscillation(
                    fit,
                    linear_density_kg_m=mu,
                    length_m=length,
                    linear_density_err_kg_m=mu_err,
                    name=path.name,
                )
            for w in caught:
                res.warnings.append(f"{path.name}: {w.message}")
        except FiberlabError as exc:
            res.error(path, exc.reason)
            continue
        except ValueError as exc:
            res.error(path, str(exc))
            continue
        results.append(kap)
        f, psd = spectral_density(t, y)
        traces[path.name] = {"t": t, "y": y, "unit": unit, "fit": fit, "f": f, "psd": psd}
    if not results:
        raise StageError("no oscillation recording could be analysed", folder / "oscillation")
    est = combine_kappa(results)
    res.tables["oscillation"] = oscillation_table(results)
    res.values["f0_Hz"] = [r.f0_Hz for r in results]
    res.figures["oscillation"] = traces
    return est


def _stage_stretching(res: SampleResult, cfg: SampleConfig, folder: Path, q: dict):
    from .centerline import extract_centerlines
    from .io.images import read_image
    from .io.logs import read_stretching_csv
    from .shapes import fiber_modes
    from .stretching import ReferenceShape, fit_stretching, stretching_table, summarize_stretching

    logs = _files(folder / "stretching", (".csv",))
    if not logs:
        res.skipped["stretching"] = "no logs in stretching/"
        return None
    pixel = cfg.pixel_size_m("stretching") or cfg.pixel_size_m("shapes")
    method = cfg.get("stretching", "method")
    fits, shapes = [], []
    for path in logs:
        photo = next(
            (path.with_suffix(e) for e in IMAGE_EXT if path.with_suffix(e).is_file()), None
        )
        if photo is None:
            res.error(path, "no reference photo <name>.png|.jpg|.tif beside the log")
            continue
        if pixel is None:
            res.error(path, "[stretching] pixel_size (or dpi) is needed for the reference photo")
            continue
        try:
            log = read_stretching_csv(path)
            img, _ = read_image(photo)
            lines, _ = extract_centerlines(
                img, polarity=cfg.get("stretching", "polarity"), passes=q["passes"]
            )
            if len(lines) != 1:
                raise InputError(
                    f"expected one fiber in the reference photo, found {len(lines)}", photo
                )
            pts = np.asarray(lines[0].points_px)
            fm = fiber_modes(pts, lines[0].sigma_px, pixel)
            if fm.k_max_resolved < 0:
                raise InputError("no mode of the reference shape is above its noise floor", photo)
            # noise-floor modes would add a false length deficit and bias κ; the matrix law
            # needs consecutive modes from k = 0, so unresolved ones are zeroed, not dropped
            n = fm.k_max_resolved + 1
            a = np.where(fm.resolved, fm.amplitude_m, 0.0)[:n]
            shape = ReferenceShape(_contour_length(fm.length_m, a), fm.q_per_m[:n], a)
            length = log.length_m(first_length_m=fm.length_m)
            fits.append(
                fit_stretching(length, log.force_N, shape=shape, method=method, name=path.name)
            )
            shapes.append((fm.x_m, fm.zeta_m))
        except FiberlabError as exc:
            res.error(exc.path or path, exc.reason)
        except ValueError as exc:
            res.error(path, str(exc))
    if not fits:
        raise StageError("no stretching log could be analysed", folder / "stretching")
    summary = summarize_stretching(fits)
    res.tables["stretching"] = stretching_table(fits)
    res.values.update(
        {
            "mu0_N": summary.mu0_mean_N,
            "mu0_stderr_N": (
                summary.mu0_sd_N / np.sqrt(summary.n) if summary.n > 1 else fits[0].mu0_err_N
            ),
        }
    )
    res.figures["stretching"] = fits
    res.figures["stretching_shapes"] = shapes
    return summary.kappa_estimate()


def _contour_length(chord_m, a):
    """∫₀^ℓ √(1 + ζ0'²) dx of the mode sum: a polyline through noisy centerline points would
    be longer by ~σ²/h² per unit length, as large as the waviness the law measures."""
    from .modes import clamped_modes

    x, w = np.polynomial.legendre.leggauss(64)
    edges = np.linspace(0.0, 1.0, 4 * a.size + 2)
    h = np.diff(edges)[:, None]
    s_q = (edges[:-1, None] + 0.5 * h * (x + 1)).ravel()
    w_q = (0.5 * h * w).ravel()
    slope = a @ clamped_modes(s_q, a.size, derivative=1) / chord_m
    return float(chord_m * np.sum(w_q * np.sqrt(1.0 + slope**2)))


def _stage_kappa(res, cfg, osc, stretch):
    from .oscillation import choose_kappa

    cfg_kappa = cfg.get("fiber", "kappa")
    if osc is None and stretch is None and cfg_kappa is None:
        res.skipped["kappa"] = "no oscillation or stretching data and no [fiber] kappa: κ unknown"
        return None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        choice = choose_kappa(oscillation=osc, stretching=stretch, config_kappa_J_m=cfg_kappa)
    res.warnings.extend(str(w.message) for w in caught)
    err = choice.kappa_err_J_m
    if choice.source == "config":
        err = cfg.get("fiber", "kappa_stderr", float("nan"))
    res.values.update(
        {"kappa_J_m": choice.kappa_J_m, "kappa_stderr_J_m": err, "kappa_source": choice.source}
    )
    return choice


def _stage_compression(res, cfg, folder, q, spectrum, kappa, weighing=None):
    from .compression import fit_compression, read_compression_log, stack_geometry

    logs = _files(folder / "compression", (".csv",))
    if not logs:
        res.skipped["compression"] = "no logs in compression/"
        return None
    if spectrum is None:
        res.skipped["compression"] = "no measured spectrum (the shapes stage did not run)"
        return None
    if kappa is None:
        res.skipped["compression"] = "no bending modulus κ"
        return None
    if len(logs) > 1:
        res.notes.append(
            f"compression: {len(logs)} logs, fitting {logs[0].name}; others listed as not used"
        )
    mu, _, _ = _linear_density(cfg, weighing)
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
            linear_density_kg_m=mu,
            fiber_length_m=cfg.get("fiber", "length"),
            planes=cfg.get("compression", "planes"),
            rho_per_m=cfg.get("compression", "rho"),
            path=cfg.path,
        )

    geom = geometry(n_fib)
    path = logs[0]

    def fit_with(kappa_J_m, g):
        return fit_compression(
            log,
            geometry=g,
            q_per_m=spectrum["q_per_m"].to_numpy(),
            z_m2=spectrum["z_m2"].to_numpy(),
            kappa_J_m=kappa_J_m,
            D0_m=cfg.get("compression", "D0"),
            wavelength_m=cfg.get("compression", "wavelength"),
            quality=q["theory"],
            fit_min_stress_Pa=cfg.get("compression", "fit_min_stress"),
            fit_max_D0_over_D=cfg.get("compression", "fit_max_D0_over_D"),
        )

    try:
        log = read_compression_log(
            path, D0_m=cfg.get("compression", "D0"), gap_start_m=cfg.get("compression", "gap_start")
        )
        fit = fit_with(kappa.kappa_J_m, geom)
    except FiberlabError as exc:
        res.error(exc.path or path, exc.reason)
        res.skipped["compression"] = f"failed: {exc.reason}"
        return None
    # Φ_exp's error includes κ and N (hence 𝒩, ρ and d): first-order propagation with
    # sensitivities from refits at ±1σ of each input, added in quadrature to the fit error.
    parts = {"fit": fit.phi_exp_stderr}
    k_err = res.values.get("kappa_stderr_J_m")  # as resolved by the kappa stage
    try:
        if k_err and np.isfinite(k_err) and k_err > 0:
            hi = fit_with(kappa.kappa_J_m + k_err, geom).phi_exp
            lo = fit_with(kappa.kappa_J_m - k_err, geom).phi_exp
            parts["kappa"] = abs(hi - lo) / 2
        if n_err and n_err > 0 and cfg.get("compression", "planes") is None:
            hi = fit_with(kappa.kappa_J_m, geometry(n_fib + n_err)).phi_exp
            lo = fit_with(kappa.kappa_J_m, geometry(n_fib - n_err)).phi_exp
            parts["fiber_count"] = abs(hi - lo) / 2
    except FiberlabError as exc:
        res.warnings.append(f"Φ_exp error propagation incomplete: {exc.reason}")
    phi_err = float(np.sqrt(sum(v**2 for v in parts.values() if np.isfinite(v))))
    res.notes.extend(f"compression: {n}" for n in fit.notes)
    res.tables["compression"] = fit.table.drop(columns="in_fit")
    res.values.update(
        {
            "phi_exp": fit.phi_exp,
            "phi_exp_stderr": phi_err,
            "phi_exp_stderr_parts": parts,
            "rho_per_m": geom.rho_per_m,
            "fiber_count": geom.fiber_count,
            "planes_count": geom.planes_count,
            "d0_m": fit.d0_m,
            "D0_m": fit.D0_m,
            "D0_detected": fit.D0_detected,
            "wavelength_m": fit.wavelength_m,
            "p_self_k_max_per_m": fit.k_max_per_m,
            "p_self_n_modes": fit.n_modes,
            "compression_aic": fit.aic,
            "peer_laws": {
                p.name: {"params": p.params, "stderr": p.stderr, "aic": p.aic} for p in fit.peers
            },
        }
    )
    if n_err:
        res.values["fiber_count_stderr"] = n_err
        if cfg.get("compression", "rho") is None:  # an overridden ρ carries no N error
            res.values["rho_stderr_per_m"] = weighing.rho_stderr_per_m
    res.figures["compression"] = fit
    return log, fit


def _stage_relaxation(res, cfg, folder, compression):
    from .relaxation import MAX_RELAXATION, fit_relaxation, read_relaxation_log, strain_rate_check

    logs = _files(folder / "relaxation", (".csv",))
    if not logs:
        res.skipped["relaxation"] = "no logs in relaxation/"
        return
    fits = []
    for path in logs:
        try:
            fits.append(fit_relaxation(read_relaxation_log(path), name=path.name))
        except FiberlabError as exc:
            res.error(exc.path or path, exc.reason)
    if not fits:
        raise StageError("no relaxation log could be analysed", folder / "relaxation")
    res.values["relaxation"] = {
        f.name: {
            "law": f.best,
            "params": {k: v[0] for k, v in f.params[f.best].items()},
            "params_stderr": {k: v[1] for k, v in f.params[f.best].items()},
            "aic": f.aic,
            "relaxed_at_20s": f.relaxed_at_20s,
            "relaxed_at_end": f.relaxed_at_end,
            "duration_s": f.duration_s,
        }
        for f in fits
    }
    res.figures["relaxation"] = fits
    if compression is None:
        return
    log, fit = compression
    if log.time_s is None:
        res.notes.append(
            "relaxation: the compression log has no time column; strain-rate check not done"
        )
        return
    chk = strain_rate_check(fits[0], time_s=log.time_s, gap_m=log.gap_m, D0_m=fit.D0_m)
    res.values["compression_duration_s"] = chk.duration_s
    res.values["compression_strain_rate_per_s"] = chk.strain_rate_per_s
    res.values["relaxation_over_compression"] = chk.predicted_relaxation
    if not chk.valid:
        res.warnings.append(
            f"the compression lasted {chk.duration_s:.3g} s (strain rate "
            f"{chk.strain_rate_per_s:.3g}/s); the sample's relaxation law ({fits[0].best}) "
            f"loses {100 * chk.predicted_relaxation:.1f} % of the stress in that time "
            f"(> {100 * MAX_RELAXATION:.0f} %): compress faster"
        )


def analyse_sample(folder, quality="standard", *, debug=False, on_stage=None) -> SampleResult:
    """Run every stage whose inputs exist on one sample folder.

    Never raises for bad data: errors go to ``errors`` (per file) and ``failed`` is set when
    the sample's configuration is unusable or a stage that had inputs could not run at all.
    ``on_stage(sample_folder_name, stage)`` is called after each stage (progress display).
    """
    folder = Path(folder)
    q = QUALITY[quality]
    res = SampleResult(name=folder.name, folder=str(folder))
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            res.inputs[str(p.relative_to(folder))] = _sha256(p)
    try:
        cfg = load_sample_config(folder / "sample.toml")
    except FiberlabError as exc:
        res.error(exc.path or folder / "sample.toml", exc.reason)
        res.failed = True
        if on_stage:
            for stage in STAGES:
                on_stage(folder.name, stage)
        return res
    res.name, res.material = cfg.name, cfg.material
    res.settings = cfg.to_dict()
    outputs = {}

    def guarded(stage, fn, *args):
        try:
            outputs[stage] = fn(*args)
        except FiberlabError as exc:
            res.error(exc.path or folder, exc.reason)
            res.skipped.setdefault(stage, f"failed: {exc.reason}")
            res.failed = True
            outputs[stage] = None
        except Exception as exc:  # a bug must not lose the other samples' results
            if debug:
                raise
            res.error(
                folder,
                f"internal error in stage {stage}: {exc!r} (run with --debug for the traceback)",
            )
            res.notes.append(traceback.format_exc(limit=3))
            res.skipped.setdefault(stage, "failed: internal error")
            res.failed = True
            outputs[stage] = None
        if on_stage:
            on_stage(folder.name, stage)

    guarded("weighing", _stage_weighing, res, cfg, folder)
    guarded("shapes", _stage_shapes, res, cfg, folder, q)
    guarded("oscillation", _stage_oscillation, res, cfg, folder, q, outputs["weighing"])
    guarded("stretching", _stage_stretching, res, cfg, folder, q)
    guarded("kappa", _stage_kappa, res, cfg, outputs["oscillation"], outputs["stretching"])
    guarded(
        "compression",
        _stage_compression,
        res,
        cfg,
        folder,
        q,
        outputs["shapes"],
        outputs["kappa"],
        outputs["weighing"],
    )
    guarded("relaxation", _stage_relaxation, res, cfg, folder, outputs["compression"])
    if res.errors:
        res.failed = True
    return res


def _analyse_in_worker(folder, quality, debug, queue=None):
    import os

    # one process = one core: BLAS/numba threads would oversubscribe the pool
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    on_stage = None if queue is None else (lambda name, stage: queue.put((name, stage)))
    return analyse_sample(folder, quality, debug=debug, on_stage=on_stage)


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
        ``"local"`` or ``"tcp://HOST:PORT"``: run the samples on a Dask cluster (``dask`` extra).
    progress : callable(done, total, label), optional
        Called after every stage of every sample (``total`` = samples × stages).

    Returns
    -------
    (list of SampleResult, list of notes)
    """
    if quality not in QUALITY:
        raise ValueError(f"quality must be one of {', '.join(QUALITY)}")
    samples, notes = find_samples(experiment)
    results = [None] * len(samples)
    total = len(samples) * len(STAGES)
    count = {"n": 0}

    def tick(name, stage):
        count["n"] += 1
        if progress:
            progress(min(count["n"], total), total, f"{name}: {stage}")

    def done(i, r):
        results[i] = r

    if scheduler:
        try:
            from dask.distributed import Client, LocalCluster, as_completed
        except ImportError as exc:
            raise FiberlabError(
                "--scheduler needs the dask extra: pip install 'fiberlab[dask]'"
            ) from exc
        cluster = (
            LocalCluster(n_workers=max(1, jobs), threads_per_worker=1, processes=True)
            if scheduler == "local"
            else None
        )
        with Client(cluster if cluster is not None else scheduler) as client:
            futs = {
                client.submit(_analyse_in_worker, str(s), quality, debug, pure=False): i
                for i, s in enumerate(samples)
            }
            for fut in as_completed(futs):
                r = fut.result()
                done(futs[fut], r)
                for stage in STAGES:  # a remote worker reports per sample
                    tick(Path(r.folder).name, stage)
        if cluster is not None:
            cluster.close()
    elif jobs > 1 and len(samples) > 1:
        import multiprocessing as mp
        import queue as queue_mod
        from concurrent.futures import ProcessPoolExecutor, wait

        with (
            mp.Manager() as manager,
            ProcessPoolExecutor(max_workers=min(jobs, len(samples))) as pool,
        ):
            q = manager.Queue()
            futs = {
                pool.submit(_analyse_in_worker, str(s), quality, debug, q): i
                for i, s in enumerate(samples)
            }
            pending = set(futs)
            while pending:
                finished, pending = wait(pending, timeout=0.2)
                while True:
                    try:
                        tick(*q.get_nowait())
                    except queue_mod.Empty:
                        break
                for fut in finished:
                    done(futs[fut], fut.result())
    else:
        for i, s in enumerate(samples):
            done(i, analyse_sample(s, quality, debug=debug, on_stage=tick))
    seen = {}
    for r in results:
        seen.setdefault(r.name, []).append(r)
    for name, group in seen.items():
        if len(group) > 1:  # results are keyed by name: keep every sample, say so
            for r in group:
                r.name = f"{name} ({Path(r.folder).name})"
                r.warnings.append(
                    f"sample name {name!r} is used by {len(group)} folders; reported as {r.name!r}"
                )
    return results, notes
