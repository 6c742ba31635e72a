"""Whole synthetic sample folders with exact truth, for measuring whether stated errors cover.

:func:`write_sample` writes one sample as a user would bring it — shape photos, single-fibre
weighings (``masses.csv``), cantilever recordings and a compression log, with its
``sample.toml`` — from a :class:`SampleRecipe`; ``fiberlab run`` (or
:func:`fiberlab.pipeline.analyse_sample`) analyses it, and its result is compared with the
:class:`SampleTruth` it returns.  ``benchmarks/coverage_errors.py`` does that over many seeds.

What is true, and what is drawn afresh for each seed:

* **α** is the exponent the fibres' shapes are drawn from (PLD, :mod:`.images`), each photo
  with its own noise, dust and placement.
* **The spectrum** is the population's: what :func:`fiberlab.shapes.theory_spectrum`
  would give on infinitely many noise-free fibres of the recipe's length distribution
  (:func:`population_spectrum`), over the modes the photos resolve (wavelength ≥
  ``min_wavelength_px``, the image stage's optical limit: a P_self truth that kept modes no
  photo can see would make Φ_exp depend on a cut-off the sample cannot measure).  A sample's
  photographed fibres are a draw from it.
* **κ and μ** are the population's; the weighed fibres scatter around μ by ``mu_spread``
  and the stack mass is read with its stated error, so μ and N are measured with errors.
* **Φ_exp and D0**: the compression log is P_tot = ρ (P_ref + Φ P_self) of the population
  spectrum, κ and N (:func:`.compression.synth_compression_log`), with log-normal and
  additive force noise.

Every draw is deterministic given ``seed``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import validate
from ..pld import pld_spectrum
from ..spectra import average_spectrum, spectrum_bins
from ..theory import frequency_from_kappa
from .compression import synth_compression_log, write_compression_csv
from .images import synth_image
from .recordings import oscillation_trace

__all__ = ["SampleRecipe", "SampleTruth", "POLYPROPYLENE", "population_spectrum",
           "write_sample"]  # fmt: skip


@dataclass(frozen=True)
class SampleRecipe:
    """What a synthetic sample is made of (SI units; defaults: polypropylene-like, as the
    demo's PP1 in ``sample_images/PP1``).

    Attributes
    ----------
    alpha, slope_rms : float
        PLD exponent of the shapes and their rms slope ⟨ζ0'²⟩^½ (sets ⟨ζ0²⟩^½ per fibre).
    n_photos, fibers_per_photo : int
    image_shape : (int, int)
        Photo (height, width) in px.
    length_px : (float, float)
        Range the fibres' chord lengths are drawn from, uniformly.
    width_px, pixel_size_m : float
    n_modes : int
        Modes in each drawn shape (beyond the optical limit: the photo blurs them away).
    ends : {"clamped", "free"}
        Clamped shapes, or snippets lying free (:func:`.images.synth_image`).
    min_wavelength_px : float
        Shortest wavelength the truth spectrum keeps (the image stage's default optical
        limit, :func:`fiberlab.shapes.fiber_modes`).
    jpeg_quality : int or None
        Photos as JPEG of this quality (None: PNG).
    n_dust : int
        Dust specks per photo.
    kappa_J_m : float
        Bending modulus of every fibre.
    linear_density_kg_per_m, mu_spread : float
        Population μ and the relative spread of the weighed fibres around it.
    n_weighed, fiber_length_m, fiber_length_spread : int, float, float
        Weighed fibres, their nominal length and its relative spread.
    fiber_count : int
        N, fibres in the stack.
    stack_mass_stderr_kg : float
        Error of the stack's weighing (the written mass is drawn with it).
    oscillation_lengths_m : tuple of float
        Free length of each cantilever recording (exact; the pipeline has no length error).
    damping_ratio, oscillation_noise, oscillation_periods, oscillation_rate_Hz : float
        Of each recording (:func:`.recordings.oscillation_trace`).
    phi_exp, D0_m, Lx_m, Ly_m : float
        The compression truth and the stack's plate size.
    n_points, rel_noise, force_noise_N, D_min_over_D0 : int, float, float, float
        The compression log (:func:`.compression.synth_compression_log`).
    """

    alpha: float = 3.0
    slope_rms: float = 0.05
    n_photos: int = 16
    fibers_per_photo: int = 2
    image_shape: tuple = (520, 1150)
    length_px: tuple = (800.0, 1000.0)
    width_px: float = 5.0
    pixel_size_m: float = 20e-6
    n_modes: int = 300
    ends: str = "clamped"
    min_wavelength_px: float = 12.0
    jpeg_quality: int | None = None
    n_dust: int = 4
    kappa_J_m: float = 7.4e-9
    linear_density_kg_per_m: float = 7.1e-6
    mu_spread: float = 0.05
    n_weighed: int = 8
    fiber_length_m: float = 0.2
    fiber_length_spread: float = 0.01
    fiber_count: int = 900
    stack_mass_stderr_kg: float = 1e-5
    oscillation_lengths_m: tuple = (0.02, 0.02, 0.025)
    damping_ratio: float = 0.02
    oscillation_noise: float = 0.02
    oscillation_periods: float = 14.0
    oscillation_rate_Hz: float = 1000.0
    phi_exp: float = 6.0
    D0_m: float = 0.02
    Lx_m: float = 0.06
    Ly_m: float = 0.012
    n_points: int = 160
    rel_noise: float = 0.03
    force_noise_N: float = 1.2e-4
    D_min_over_D0: float = 0.2


#: The polypropylene-like sample of the coverage benchmark (the demo's PP1 values).
POLYPROPYLENE = SampleRecipe()


@dataclass(frozen=True)
class SampleTruth:
    """What a sample written by :func:`write_sample` was made with."""

    alpha: float
    kappa_J_m: float
    phi_exp: float | None  # None: no compression log (free snippets)
    D0_m: float
    fiber_count: int
    linear_density_kg_per_m: float
    spectrum: pd.DataFrame | None = field(repr=False)  # the population's (q_per_m, z_m2)

    def to_dict(self) -> dict:
        """The scalar truths (JSON-ready)."""
        return {k: v for k, v in asdict(self).items() if k != "spectrum"}


def _zeta_rms_px(length_px, recipe: SampleRecipe) -> float:
    # the rule synth_image follows: ⟨ζ0²⟩^½ such that the rms slope is slope_rms
    q, z = pld_spectrum(length_px, 1.0, recipe.alpha, 0, recipe.n_modes - 1)
    return recipe.slope_rms / float(np.sqrt(np.sum(z * q * q)))


def population_spectrum(recipe: SampleRecipe = POLYPROPYLENE, *, n_lengths=201) -> pd.DataFrame:
    """The spectrum a sample of infinitely many noise-free fibres of ``recipe`` would give.

    Each fibre length on a fine uniform grid over ``recipe.length_px`` contributes its mode
    variances z_k (the PLD law it is drawn from) as one fibre, up to the optical limit; the
    bins and averages are :func:`fiberlab.shapes.theory_spectrum`'s (the median fibre's
    clamped q grid), so this is the expectation of what the pipeline measures.

    Parameters
    ----------
    recipe : SampleRecipe
    n_lengths : int
        Grid points over the length range (≥ 3).

    Returns
    -------
    DataFrame
        ``q_per_m``, ``z_m2``, ``n_fibers``.
    """
    validate.instance("recipe", recipe, SampleRecipe)
    n_lengths = validate.integer("n_lengths", n_lengths, 3)
    if recipe.ends != "clamped":
        raise ValueError("population_spectrum is the clamped PLD law's: a recipe of free "
                         "snippets has no Φ_exp truth (their parent fibers' modes are not "
                         "the snippets')")  # fmt: skip
    lo, hi = map(float, recipe.length_px)
    rows = []
    for i, L_px in enumerate(np.linspace(lo, hi, n_lengths)):
        q, z = pld_spectrum(L_px * recipe.pixel_size_m,
                            _zeta_rms_px(L_px, recipe) * recipe.pixel_size_m,
                            recipe.alpha, 0, recipe.n_modes - 1, exact_q=True)  # fmt: skip
        keep = 2 * np.pi / q / recipe.pixel_size_m >= recipe.min_wavelength_px
        rows.append(pd.DataFrame({"fiber": i, "k": np.flatnonzero(keep), "q_per_m": q[keep],
                                  "amplitude_m": np.sqrt(z[keep])}))  # fmt: skip
    table = pd.concat(rows, ignore_index=True)
    spec = average_spectrum(table, bins=spectrum_bins(table))
    return spec[["q_per_m", "z_m2", "n_fibers"]]


def write_sample(folder, recipe: SampleRecipe = POLYPROPYLENE, *, seed=0,
                 spectrum=None) -> SampleTruth:  # fmt: skip
    """Write one synthetic sample into ``folder`` (created; it must be empty or new).

    Parameters
    ----------
    folder : path-like
    recipe : SampleRecipe
    seed : int
        Seeds every draw (shapes, photo noise, weighings, recordings, force noise).
    spectrum : DataFrame, optional
        :func:`population_spectrum` of ``recipe``, when already computed (it does not depend
        on the seed).

    Returns
    -------
    SampleTruth
    """
    validate.instance("recipe", recipe, SampleRecipe)
    seed = validate.integer("seed", seed, 0)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if any(folder.iterdir()):
        raise ValueError(f"folder must be empty or new: {folder}")
    rng = np.random.default_rng([seed, 29])
    r = recipe
    spec = None
    if r.ends == "clamped":
        spec = population_spectrum(recipe) if spectrum is None else spectrum
    _photos(folder / "shapes", r, rng)
    mu, length = _weighing(folder / "masses.csv", r, rng)
    stack_mass = r.fiber_count * r.linear_density_kg_per_m * r.fiber_length_m
    stack_mass += r.stack_mass_stderr_kg * rng.standard_normal()
    lengths = _oscillation(folder / "oscillation", r, rng)
    if spec is not None:  # free snippets have no Φ_exp truth (population_spectrum)
        gap, force, t, _ = synth_compression_log(
            q_per_m=spec["q_per_m"].to_numpy(), z_m2=spec["z_m2"].to_numpy(),
            kappa_J_m=r.kappa_J_m, fiber_count=r.fiber_count, Lx_m=r.Lx_m, Ly_m=r.Ly_m,
            D0_m=r.D0_m, phi_exp=r.phi_exp, D_min_over_D0=r.D_min_over_D0,
            n_points=r.n_points, rel_noise=r.rel_noise, force_noise_N=r.force_noise_N, rng=rng,
        )  # fmt: skip
        write_compression_csv(folder / "compression" / "stack.csv", gap, force, t)
    osc = "\n".join(f'"{name}" = "{L * 1e3:.6g} mm"' for name, L in lengths.items())
    (folder / "sample.toml").write_text(
        f'name = "{folder.name}"\nmaterial = "synthetic (fiberlab.synth.samples)"\n\n'
        f'[fiber]\nlength = "{length * 1e3:.6g} mm"\n\n'
        f'[shapes]\npixel_size = "{r.pixel_size_m * 1e3:.6g} mm"\n\n'
        f"[oscillation.length]\n{osc}\n\n"
        f'[compression]\nLx = "{r.Lx_m * 1e3:.6g} mm"\nLy = "{r.Ly_m * 1e3:.6g} mm"\n'
        f'stack_mass = "{stack_mass * 1e3:.6g} g"\n'
        f'stack_mass_stderr = "{r.stack_mass_stderr_kg * 1e3:.6g} g"\n',
        encoding="utf-8",
    )
    return SampleTruth(alpha=r.alpha, kappa_J_m=r.kappa_J_m,
                       phi_exp=r.phi_exp if spec is not None else None, D0_m=r.D0_m,
                       fiber_count=r.fiber_count, linear_density_kg_per_m=mu,
                       spectrum=spec)  # fmt: skip


def _photos(folder: Path, r: SampleRecipe, rng):
    folder.mkdir(parents=True)
    for i in range(r.n_photos):
        for _attempt in range(20):
            try:
                img = synth_image(
                    shape=r.image_shape, n_fibers=r.fibers_per_photo, length_px=r.length_px,
                    width_px=r.width_px, alpha=r.alpha, slope_rms=r.slope_rms,
                    n_modes=r.n_modes, max_tilt_rad=0.3, pixel_size_m=r.pixel_size_m,
                    seed=int(rng.integers(2**31)), n_dust=r.n_dust,
                    jpeg_quality=r.jpeg_quality, ends=r.ends,
                )  # fmt: skip
                break
            except ValueError:  # the fibers drawn did not fit side by side: draw others
                continue
        else:
            raise ValueError(f"could not place {r.fibers_per_photo} fibers of "
                             f"{r.length_px} px in a {r.image_shape} photo")  # fmt: skip
        img.save(folder / f"fiber_{i:02d}.{'jpg' if r.jpeg_quality else 'png'}")


def _weighing(path: Path, r: SampleRecipe, rng) -> tuple:
    """masses.csv of ``n_weighed`` fibres around the population μ; returns (μ, length)."""
    mu = r.linear_density_kg_per_m * (1 + r.mu_spread * rng.standard_normal(r.n_weighed))
    lengths = r.fiber_length_m * (1 + r.fiber_length_spread * rng.standard_normal(r.n_weighed))
    rows = "\n".join(f"{m * 1e6:.6g},{L * 1e3:.6g}"
                     for m, L in zip(mu * lengths, lengths, strict=True))  # fmt: skip
    path.write_text("mass_mg,length_mm\n" + rows + "\n", encoding="utf-8")
    return r.linear_density_kg_per_m, r.fiber_length_m


def _oscillation(folder: Path, r: SampleRecipe, rng) -> dict:
    folder.mkdir(parents=True)
    out = {}
    for i, L in enumerate(r.oscillation_lengths_m):
        f0 = float(frequency_from_kappa(r.kappa_J_m, linear_density=r.linear_density_kg_per_m,
                                        length=L))  # fmt: skip
        tr = oscillation_trace(f0_Hz=f0, damping_ratio=r.damping_ratio,
                               n_periods=r.oscillation_periods,
                               sample_rate_Hz=r.oscillation_rate_Hz,
                               noise_fraction=r.oscillation_noise,
                               seed=int(rng.integers(2**31)))  # fmt: skip
        name = f"cantilever_{i}_{L * 1e3:g}mm.csv"
        body = "\n".join(f"{t:.6f},{y * 1e3:.6f}" for t, y in
                         zip(tr.time_s, tr.position_m, strict=True))  # fmt: skip
        (folder / name).write_text("time_s,position_mm\n" + body + "\n", encoding="utf-8")
        out[name] = L
    return out
