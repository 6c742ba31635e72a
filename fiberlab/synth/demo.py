"""The committed demo experiment (``sample_images/``), made by the project's own generators.

    fiberlab synth-demo sample_images

Three samples exercise every stage and the stage-skipping logic:

* ``PP1`` (polypropylene-like): photos, two stretching logs with reference photos, a Bluehill
  compression export; no oscillation (too light, as in the paper) → κ from stretching.
* ``SW1`` (steel-wool-like): photos, two oscillation CSVs and one 200 fps video, a plain
  compression log with a time column; no stretching → κ from oscillation.
* ``DEN`` (denim-thread-like): photos and a compression log with unit-named columns; no
  mechanics data → κ from ``[fiber] kappa`` in sample.toml.

The truth used to make each sample is written to ``<sample>/truth.json`` (not read by the
pipeline), so the demo doubles as an end-to-end known-answer test.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..modes import clamped_roots
from ..spectra import average_spectrum
from .compression import synth_compression_log, write_compression_csv
from .images import synth_image
from .recordings import (
    oscillation_trace,
    random_reference_shape,
    stretching_log,
    write_oscillation_video,
)
from .relaxation import synth_relaxation, write_relaxation_csv

__all__ = ["make_demo", "DEMO_SAMPLES"]

DEMO_SAMPLES = {
    "PP1": dict(
        material="polypropylene (synthetic demo)",
        alpha=3.0,
        width_px=5.0,
        pixel_size_m=20e-6,
        kappa_J_m=7.4e-9,
        linear_density_kg_per_m=7.1e-6,
        phi_exp=6.0,
        n_images=5,
        fibers_per_image=2,
        jpeg=None,
        fiber_count=900,
        mechanics=("stretching",),
        log_style="bluehill",
        weighing=True,
        relaxation=("stretched exponential", {"p_inf": 0.45, "tau": 3000.0, "beta": 0.35}),
    ),
    "SW1": dict(
        material="steel wool (synthetic demo)",
        alpha=2.5,
        width_px=6.0,
        pixel_size_m=10e-6,
        kappa_J_m=1.3e-7,
        linear_density_kg_per_m=2.2e-5,
        phi_exp=15.0,
        n_images=5,
        fibers_per_image=2,
        jpeg=92,
        fiber_count=22500,
        mechanics=("oscillation",),
        log_style="plain",
        relaxation=("logarithmic", {"a": 0.006, "tau": 2.0}),
    ),
    "DEN": dict(
        material="denim thread (synthetic demo)",
        alpha=3.5,
        width_px=8.0,
        pixel_size_m=40e-6,
        kappa_J_m=4.0e-8,
        linear_density_kg_per_m=1.5e-5,
        phi_exp=4.0,
        n_images=4,
        fibers_per_image=2,
        jpeg=90,
        fiber_count=900,
        mechanics=(),
        log_style="units",
    ),
}
# thin steel fibers are many: d0 = D0/√N must be comparable to ⟨ζ0²⟩^½ for P_self to matter
_STACK = dict(Lx_m=0.06, Ly_m=0.012, D0_m=0.02)


def _toml_value(v):
    return f'"{v}"' if isinstance(v, str) else repr(v)


def _write_toml(path: Path, data: dict):
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]

    def table(prefix, vals):
        lines.append(f"\n[{prefix}]")
        subs = []
        for k, v in vals.items():
            if isinstance(v, dict):
                subs.append((k, v))
            else:
                lines.append(f"{k} = {_toml_value(v)}")
        for k, v in subs:
            lines.append(f"\n[{prefix}.{k}]")
            lines.extend(f'"{kk}" = {_toml_value(vv)}' for kk, vv in v.items())

    for sec, vals in data.items():
        if isinstance(vals, dict):
            table(sec, vals)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _photos(folder: Path, p: dict, seed: int, image_shape, length_px):
    """Write the photos; return the drawn fibers' truth as a modes table."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for i in range(p["n_images"]):
        img = synth_image(
            shape=image_shape,
            n_fibers=p["fibers_per_image"],
            length_px=(0.8 * length_px, length_px),
            width_px=p["width_px"],
            alpha=p["alpha"],
            slope_rms=p.get("slope_rms", 0.05),
            max_tilt_rad=0.3,
            pixel_size_m=p["pixel_size_m"],
            seed=seed + i,
            n_dust=4,
            jpeg_quality=p["jpeg"],
        )
        img.save(folder / f"fiber_{i:02d}.{'jpg' if p['jpeg'] else 'png'}")
        for j, f in enumerate(img.fibers):
            k = np.arange(f.amplitudes_m.size)
            rows.append(
                pd.DataFrame(
                    {
                        "image": f"{i}",
                        "fiber": j,
                        "k": k,
                        "q_per_m": clamped_roots(k.size) / f.length_m,
                        "amplitude_m": f.amplitudes_m,
                    }
                )
            )
    return pd.concat(rows, ignore_index=True)


def _realised_spectrum(truth_modes, p):
    """The spectrum of the fibers actually drawn, up to the modes the photos resolve.

    The compression log is made from it, so the demo's Φ_exp is recoverable: a 10-fiber
    sample's spectrum scatters by tens of percent around the PLD law it was drawn from, and
    for α ≤ 3 P_self depends on the highest mode kept (wavelength ≥ 12 px here, the image
    stage's optical limit).
    """
    spec = average_spectrum(truth_modes)
    lam_px = 2 * np.pi / spec["q_per_m"].to_numpy() / p["pixel_size_m"]
    spec = spec[lam_px >= 12.0]
    return spec["q_per_m"].to_numpy(), spec["z_m2"].to_numpy()


def make_demo(
    out, *, seed=2026, samples=None, image_shape=(520, 1150), length_px=1000.0, mechanics=None
) -> Path:
    """Write the demo experiment into ``out`` (created; existing sample folders replaced).

    Parameters
    ----------
    out : path-like
    seed : int
    samples : dict, optional
        name → parameters like :data:`DEMO_SAMPLES` (the default).
    image_shape, length_px
        Photo size (height, width) and the longest fiber chord, in pixels.
    mechanics : tuple of str, optional
        Override every sample's mechanics data ("stretching", "oscillation").
    """
    samples = DEMO_SAMPLES if samples is None else samples
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for n, (name, p) in enumerate(samples.items()):
        s = out / name
        s.mkdir(exist_ok=True)
        for old in s.rglob("*"):
            if old.is_file():
                old.unlink()
        truth_modes = _photos(s / "shapes", p, seed + 100 * n, image_shape, length_px)
        cfg = {
            "name": name,
            "material": p["material"],
            "fiber": {"linear_density": f"{p['linear_density_kg_per_m'] * 1e7:.4g} ug/cm"},
            "shapes": {"pixel_size": f"{p['pixel_size_m'] * 1e3:.4g} mm"},
            "compression": {"Lx": "60 mm", "Ly": "12 mm", "fiber_count": p["fiber_count"]},
        }
        truth = {
            "alpha": p["alpha"],
            "kappa_J_m": p["kappa_J_m"],
            "phi_exp": p["phi_exp"],
            "D0_m": _STACK["D0_m"],
        }
        mech = p["mechanics"] if mechanics is None else mechanics
        if "stretching" in mech:
            _stretching(s, p, cfg, truth, seed)
        if "oscillation" in mech:
            _oscillation(s, p, cfg, truth, seed)
        if p.get("weighing"):
            _weighing(s, p, cfg, truth, rng)
        if p.get("relaxation"):
            law, params = p["relaxation"]
            t_r, f_r = synth_relaxation(law=law, params=params, rng=rng, n_points=200)
            write_relaxation_csv(s / "relaxation" / "hold_50pct.csv", t_r, f_r)
            truth["relaxation"] = {"law": law, "params": params}
        if not mech:
            cfg["fiber"]["kappa"] = f"{p['kappa_J_m']:.3g} J*m"
            cfg["fiber"]["kappa_stderr"] = f"{0.1 * p['kappa_J_m']:.2g} J*m"
        q, z = _realised_spectrum(truth_modes, p)
        g, f, t, _ = synth_compression_log(
            q_per_m=q,
            z_m2=z,
            kappa_J_m=p["kappa_J_m"],
            phi_exp=p["phi_exp"],
            rng=rng,
            n_points=160,
            fiber_count=p["fiber_count"],
            force_noise_N=2e-5 * p["phi_exp"],
            **_STACK,
        )
        write_compression_csv(
            s / "compression" / "stack.csv",
            g,
            f,
            t if p["log_style"] == "plain" else None,
            style=p["log_style"],
        )
        if p["log_style"] == "units":
            # an instrument's "Position" may be the gap or the actuator: the sample says which
            cfg["compression"]["columns"] = {"gap": "Position (mm)"}
        _write_toml(s / "sample.toml", cfg)
        (s / "truth.json").write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    (out / "README.md").write_text(
        "# fiberlab demo experiment\n\nSynthetic data made by `fiberlab synth-demo "
        f"{out.name} --seed {seed}` (see `fiberlab/synth/demo.py`). Each sample's `truth.json` "
        "holds the values it was generated with; the pipeline does not read it.\n",
        encoding="utf-8",
    )
    return out


def _weighing(s: Path, p, cfg, truth, rng):
    """masses.csv of 8 fibers (5 % spread in μ) and the stack mass that gives N fibers."""
    length_m = 0.20
    mu = p["linear_density_kg_per_m"] * (1 + 0.05 * rng.standard_normal(8))
    lengths = length_m * (1 + 0.01 * rng.standard_normal(8))
    rows = "\n".join(
        f"{m * 1e6:.5g},{L * 1e3:.4g}" for m, L in zip(mu * lengths, lengths, strict=True)
    )
    (s / "masses.csv").write_text("mass_mg,length_mm\n" + rows + "\n", encoding="utf-8")
    stack_mass = p["fiber_count"] * p["linear_density_kg_per_m"] * length_m
    cfg["fiber"].pop("linear_density")
    cfg["fiber"]["length"] = f"{length_m * 1e3:g} mm"
    cfg["compression"].pop("fiber_count")
    cfg["compression"]["stack_mass"] = f"{stack_mass * 1e3:.5g} g"
    cfg["compression"]["stack_mass_stderr"] = "0.01 g"
    truth["fiber_count"] = p["fiber_count"]


def _stretching(s: Path, p, cfg, truth, seed):
    folder = s / "stretching"
    folder.mkdir(exist_ok=True)
    chord_px = 900.0
    mu0 = 2.0
    for i in range(2):
        shape = random_reference_shape(
            chord_m=chord_px * p["pixel_size_m"],
            n_modes=12,
            rms_slope=0.06,
            alpha=p["alpha"],
            seed=seed + 7 + i,
        )
        img = synth_image(
            shape=(420, 1050),
            n_fibers=1,
            length_px=chord_px,
            width_px=p["width_px"],
            amplitudes_px=shape.a_m / p["pixel_size_m"],
            angle_rad=0.0,
            pixel_size_m=p["pixel_size_m"],
            seed=seed + 50 + i,
        )
        img.save(folder / f"fiber_{i}.png")
        log = stretching_log(
            shape=shape,
            kappa_J_m=p["kappa_J_m"],
            mu0_N=mu0,
            n_points=60,
            max_strain=0.03,
            force_noise_fraction=0.01,
            seed=seed + i,
        )
        with open(folder / f"fiber_{i}.csv", "w", encoding="utf-8") as fh:
            fh.write("length_mm,force_N\n")
            for L, F in zip(log["length_m"], log["force_N"], strict=True):
                fh.write(f"{L * 1e3:.6f},{F:.6g}\n")
    cfg["stretching"] = {"pixel_size": f"{p['pixel_size_m'] * 1e3:.4g} mm"}
    truth["mu0_N"] = mu0


def _oscillation(s: Path, p, cfg, truth, seed):
    # the fiber sags under its own weight in the horizontal clamp: its f0 is the heavy
    # cantilever's (γ = μgL³/κ is 0.2–0.36 here, which the analysis corrects for)
    from ..heavy_cantilever import frequency_Hz

    folder = s / "oscillation"
    folder.mkdir(exist_ok=True)
    # f0 ≈ 17 Hz and 12 Hz: well below the video's Nyquist frequency (100 Hz)
    lengths = {
        "cantilever_50mm.csv": 0.050,
        "cantilever_60mm.csv": 0.060,
        "cantilever_50mm_video.avi": 0.050,
    }
    f0s = {}
    for name, L in lengths.items():
        f0 = frequency_Hz(p["kappa_J_m"], linear_density_kg_per_m=p["linear_density_kg_per_m"],
                          length_m=L)
        f0s[name] = f0
        if name.endswith(".csv"):
            tr = oscillation_trace(
                f0_Hz=f0,
                damping_ratio=0.02,
                n_periods=14,
                sample_rate_Hz=500.0,
                noise_fraction=0.02,
                seed=seed + len(name),
            )
            with open(folder / name, "w", encoding="utf-8") as fh:
                fh.write("time_s,position_mm\n")
                for t, y in zip(tr.time_s, tr.position_m, strict=True):
                    fh.write(f"{t:.5f},{y * 1e3:.5f}\n")
        else:
            write_oscillation_video(
                folder / name,
                f0_Hz=f0,
                damping_ratio=0.02,
                fps=200.0,
                n_periods=12,
                size_px=(240, 120),
                length_px=200.0,
                amplitude_px=20.0,
                seed=seed,
            )
    cfg["oscillation"] = {"fps": 200, "length": {k: f"{v * 1e3:g} mm" for k, v in lengths.items()}}
    truth["f0_Hz"] = f0s
