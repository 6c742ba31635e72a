"""Synthetic samples with exact truth (fiberlab.synth.samples) and the coverage benchmark's
table (benchmarks/coverage_errors.py, issue 29 item 7): the truth a sample is written with, one
small sample through the whole pipeline, and how the table counts withheld results."""

from __future__ import annotations

import importlib.util
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fiberlab.config import load_sample_config
from fiberlab.pipeline import analyse_sample
from fiberlab.spectra import pld_spectrum
from fiberlab.synth.samples import POLYPROPYLENE, SampleTruth, population_spectrum, write_sample

#: A small polypropylene-like sample (4 photos of 2 fibres, 400–460 px): seconds, not minutes.
SMALL = replace(POLYPROPYLENE, n_photos=4, image_shape=(300, 560), length_px=(400.0, 460.0),
                n_modes=120, n_dust=1, oscillation_periods=10.0)  # fmt: skip


def _benchmark():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "coverage_errors.py"
    spec = importlib.util.spec_from_file_location("fiberlab_coverage_benchmark", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_population_spectrum_of_one_length_is_the_pld_law_to_the_optical_limit():
    one = replace(SMALL, length_px=(430.0, 430.0))
    spec = population_spectrum(one, n_lengths=3)
    L_m = 430.0 * one.pixel_size_m
    q, z = pld_spectrum(L_m, 1.0, one.alpha, 0, one.n_modes - 1)
    z *= (one.slope_rms / np.sqrt(np.sum(z * q * q))) ** 2  # the rms slope the photos have
    keep = 2 * np.pi / q / one.pixel_size_m >= one.min_wavelength_px
    # every mode is a bin of its own here (one fibre length): the law itself, up to the limit
    assert len(spec) == keep.sum()
    np.testing.assert_allclose(spec["q_per_m"], q[keep], rtol=1e-12)
    np.testing.assert_allclose(spec["z_m2"], z[keep], rtol=1e-9)
    # a spread of lengths averages the law over them: between the shortest and longest fibre's
    spread = population_spectrum(SMALL, n_lengths=11)
    assert spread["z_m2"].iloc[0] == pytest.approx(z[0], rel=0.3)


def test_population_spectrum_refuses_free_snippets():
    with pytest.raises(ValueError, match="free snippets"):
        population_spectrum(replace(SMALL, ends="free"))


def test_write_sample_is_deterministic_and_writes_what_its_truth_says(tmp_path):
    spec = population_spectrum(SMALL)
    truth = write_sample(tmp_path / "a", SMALL, seed=3, spectrum=spec)
    again = write_sample(tmp_path / "b", SMALL, seed=3, spectrum=spec)
    other = write_sample(tmp_path / "c", SMALL, seed=4, spectrum=spec)
    assert isinstance(truth, SampleTruth)
    assert truth.to_dict() == again.to_dict() == other.to_dict()
    assert truth.to_dict() == {"alpha": 3.0, "kappa_J_m": 7.4e-9, "phi_exp": 6.0, "D0_m": 0.02,
                               "fiber_count": 900, "linear_density_kg_per_m": 7.1e-6}  # fmt: skip
    files = sorted(p.relative_to(tmp_path / "a").as_posix()
                   for p in (tmp_path / "a").rglob("*") if p.is_file())  # fmt: skip
    assert files == sorted(["sample.toml", "masses.csv", "compression/stack.csv",
                            *(f"shapes/fiber_{i:02d}.png" for i in range(4)),
                            "oscillation/cantilever_0_20mm.csv",
                            "oscillation/cantilever_1_20mm.csv",
                            "oscillation/cantilever_2_25mm.csv"])  # fmt: skip
    for name in files:
        a, b = ((tmp_path / d / name).read_bytes() for d in "ab")
        if name == "sample.toml":  # its name line is the folder's
            a, b = (t.replace(b'name = "a"', b"").replace(b'name = "b"', b"") for t in (a, b))
        assert a == b, name
    assert (tmp_path / "a/shapes/fiber_00.png").read_bytes() != (
        tmp_path / "c/shapes/fiber_00.png"
    ).read_bytes()
    cfg = load_sample_config(tmp_path / "a" / "sample.toml")
    assert cfg.get("shapes", "pixel_size") == pytest.approx(SMALL.pixel_size_m)
    assert cfg.get("compression", "Lx") == pytest.approx(SMALL.Lx_m)
    masses = pd.read_csv(tmp_path / "a" / "masses.csv")
    mu = masses["mass_mg"] * 1e-6 / (masses["length_mm"] * 1e-3)
    assert len(masses) == SMALL.n_weighed
    assert abs(mu.mean() / SMALL.linear_density_kg_per_m - 1) < 4 * SMALL.mu_spread / np.sqrt(8)
    with pytest.raises(ValueError, match="empty or new"):
        write_sample(tmp_path / "a", SMALL, seed=3)


def test_a_small_sample_through_the_pipeline_recovers_its_truth(tmp_path):
    truth = write_sample(tmp_path / "small", SMALL, seed=1)
    res = analyse_sample(tmp_path / "small", quality="fast")
    v = res.values
    assert res.status == "ok", (res.errors, res.warnings)
    assert v["n_fibers"] == 8 and v["kappa_source"] == "oscillation"
    # 8 fibres measure the spectrum, and so P_self, to tens of percent only (Φ_exp's budget)
    for key, err, true, most in (("alpha", "alpha_stderr", truth.alpha, 0.1),
                                 ("kappa_J_m", "kappa_stderr_J_m", truth.kappa_J_m, 0.1),
                                 ("phi_exp", "phi_exp_stderr", truth.phi_exp, 1.5)):  # fmt: skip
        assert 0 < v[err] < most * abs(v[key]), (key, v[key], v[err])
        assert abs(v[key] - true) < 4 * v[err], (key, v[key], v[err], true)
    assert abs(v["D0_m"] / truth.D0_m - 1) < 0.05


def test_the_coverage_table_counts_withheld_results_as_misses():
    cov = _benchmark()
    truth = 3.0
    rows = pd.DataFrame({
        "case": "polypropylene",
        "alpha_value": [3.0, 3.05, 3.15, 2.0, np.nan],  # |z| = 0, 0.5, 1.5, 10, withheld
        "alpha_stderr": [0.1, 0.1, 0.1, 0.1, np.nan],
        "alpha_truth": truth,
        "kappa_osc_value": [1.0, 1.0, 1.0, 1.0, 1.0],
        "kappa_osc_stderr": [0.1, 0.1, 0.1, 0.1, 0.0],  # no stated error: withheld
        "kappa_osc_truth": 1.0,
        "phi_exp_value": np.nan, "phi_exp_stderr": np.nan, "phi_exp_truth": 6.0,
    })  # fmt: skip
    t = cov.coverage_table(rows).set_index("quantity")
    assert t.loc["alpha", "n"] == 5 and t.loc["alpha", "withheld"] == 1
    assert t.loc["alpha", "within_1sigma"] == pytest.approx(2 / 5)
    assert t.loc["alpha", "within_2sigma"] == pytest.approx(3 / 5)
    assert t.loc["alpha", "median_abs_z"] == pytest.approx(1.0)  # of 0, 0.5, 1.5, 10
    assert t.loc["kappa_osc", "withheld"] == 1 and t.loc["kappa_osc", "within_1sigma"] == 0.8
    assert t.loc["phi_exp", "withheld"] == 5 and t.loc["phi_exp", "within_2sigma"] == 0.0
    text = cov.markdown(cov.coverage_table(rows))
    assert "| polypropylene | alpha | 5 | 1 | 40 % | 60 % | 1.00 |" in text and "NO" in text
