"""Compression logs as instruments write them: cycles, column mapping, no κ, huge logs."""

import shutil

import numpy as np
import pytest
from helpers import DEMO, run_to_results, stack_log, stack_spectrum

from fiberlab.compression import (
    MAX_FIT_POINTS,
    fit_compression,
    fit_stress,
    read_compression_log,
    read_compression_ramps,
    split_ramps,
    stack_geometry,
)
from fiberlab.errors import InputError
from fiberlab.spectra import pld_spectrum

Q, Z = stack_spectrum()
GEO = stack_geometry(Lx_m=0.06, Ly_m=0.012, fiber_count=900)


def cyclic_log(path, n_cycles=5, phi=8.0, seed=3):
    """n loading ramps, each followed by an unloading ramp with less force (hysteresis)."""
    rng = np.random.default_rng(seed)
    gaps, forces = [], []
    for _ in range(n_cycles):
        g, f, _, truth = stack_log(phi_exp=phi, rng=rng)
        gaps += [g, g[::-1][1:]]
        forces += [f, 0.7 * f[::-1][1:]]
    gap, force = np.concatenate(gaps), np.concatenate(forces)
    t = np.arange(gap.size) * 0.01
    rows = "\n".join(
        f"{a:.6f},{b * 1e3:.9g},{c * 1e3:.6f}" for a, b, c in zip(t, force, gap, strict=True)
    )
    path.write_text("Time (s),Load (mN),Gap (mm)\n" + rows + "\n")
    return truth


def test_split_ramps_ignores_noise_and_finds_reversals():
    g = np.r_[np.linspace(10, 2, 50), np.linspace(2, 8, 30), np.linspace(8, 1, 40)]
    g = g + np.random.default_rng(0).normal(0, 0.01, g.size)
    ramps = split_ramps(g)
    assert [r[2] for r in ramps] == [-1, 1, -1]
    assert ramps[0][1] == pytest.approx(50, abs=2) and ramps[-1][1] == g.size


def test_a_cyclic_log_uses_its_first_ramp_and_says_how_many(tmp_path):
    p = tmp_path / "cyclic.csv"
    cyclic_log(p)
    log = read_compression_log(p, D0_m=None)
    assert log.n_cycles == 5 and log.cycle == 1
    assert np.all(np.diff(log.gap_m) <= 0)  # one monotone ramp, not a zig-zag
    assert log.lines.max() < 220  # the first ramp's rows only
    assert any("5 loading ramp(s)" in n and "ramp 1 used" in n for n in log.notes)
    third = read_compression_log(p, cycle=3)
    assert third.lines.min() > log.lines.max()
    with pytest.raises(InputError, match="cycle = 9"):
        read_compression_log(p, cycle=9)


def test_every_cycle_gives_phi_within_its_error_of_the_truth(tmp_path):
    p = tmp_path / "cyclic.csv"
    truth = cyclic_log(p, phi=8.0)
    ramps = read_compression_ramps(p)
    assert ramps.n_cycles == 5
    for i, ramp in enumerate(ramps.loading):
        fit = fit_compression(ramp, geometry=GEO, q_per_m=Q, z_m2=Z, kappa_J_m=3e-9, D0_m=0.02)
        assert abs(fit.phi_exp - truth.phi_exp) < 3 * fit.phi_exp_stderr, (i, fit.phi_exp)
        # the unloading ramp carries 70 % of the loading force: 30 % of the work is lost
        assert ramps.hysteresis(i) == pytest.approx(0.3, abs=0.03)


def test_without_kappa_or_spectrum_the_stress_curve_and_peer_laws_remain(tmp_path):
    g, f, _, truth = stack_log(phi_exp=8.0, rng=1)
    from fiberlab.compression import CompressionLog

    order = np.argsort(-g)
    fit = fit_stress(CompressionLog("x", g[order], f[order]), geometry=GEO)
    assert np.isnan(fit.phi_exp)
    # the contact detector is late (the stress rises from zero): D0 is bounded, not exact
    assert 0.7 * truth.D0_m < fit.D0_m <= truth.D0_m
    assert any("contact detector" in n for n in fit.notes)
    assert {p.name for p in fit.peers} == {"van Wyk", "Toll"}
    assert np.isfinite(fit.table["P_Pa"]).all()


def test_a_huge_log_is_fitted_on_bins_in_log_d(tmp_path):
    from fiberlab.compression import CompressionLog

    rng = np.random.default_rng(5)
    g, f, _, truth = stack_log(phi_exp=8.0, rng=rng, n_points=60_000)
    order = np.argsort(-g)
    log = CompressionLog("big", g[order], f[order])
    fit = fit_compression(log, geometry=GEO, q_per_m=Q, z_m2=Z, kappa_J_m=3e-9, D0_m=0.02)
    assert len(fit.table) <= MAX_FIT_POINTS
    assert any("bins equal in log D" in n for n in fit.notes)
    # binning moved Φ_exp by -0.1 to -0.2 % on such logs (3 seeds): far inside any real
    # error budget (κ alone is known to a few %), but more than this fit's own error
    assert abs(fit.phi_exp - truth.phi_exp) < 3 * fit.phi_exp_stderr + 0.005 * truth.phi_exp


def test_compression_alone_gives_d0_and_peer_laws_and_says_why_no_phi(tmp_path, capsys):
    s = tmp_path / "exp" / "S"
    s.mkdir(parents=True)
    shutil.copytree(DEMO / "DEN" / "compression", s / "compression")
    (s / "sample.toml").write_text(
        '[compression]\nLx = "60 mm"\nLy = "12 mm"\nfiber_count = 900\n'
        '[compression.columns]\ngap = "Position (mm)"\n'
    )
    code, text, doc = run_to_results(tmp_path, capsys, tmp_path / "exp")
    v = doc["samples"]["S"]
    assert code == 0 and v["status"] == "ok"
    assert v["D0_m"] > 0 and set(v["peer_laws"]) == {"van Wyk", "Toll"}
    assert "phi_exp" not in v
    assert (
        "Φ_exp (P_self)" in v["skipped"]
        and "no measured spectrum" in v["skipped"]["Φ_exp (P_self)"]
    )
    assert (tmp_path / "out" / "S" / "compression.csv").is_file()


def test_a_mapped_displacement_in_kn_and_cycles_all(tmp_path, capsys):
    s = tmp_path / "exp" / "S"
    (s / "compression").mkdir(parents=True)
    gap = np.r_[np.linspace(23, 15, 60), np.linspace(15, 20, 30), np.linspace(20, 14, 60)]
    force_kN = np.where(gap < 19.5, (19.5 - gap) ** 3 * 1e-4, 0.0)
    force_kN = force_kN + np.random.default_rng(2).normal(0, 1e-7, gap.size)
    disp = 23 - gap  # WaveMatrix: the actuator position, growing into the stack
    rows = "\n".join(f"{a:.6f},{b:.9g}" for a, b in zip(disp, force_kN, strict=True))
    (s / "compression" / "wm.csv").write_text("Position (mm),Force (kN)\n" + rows + "\n")
    (s / "sample.toml").write_text(
        '[compression]\nLx = "60 mm"\nLy = "12 mm"\nfiber_count = 900\ngap_start = "23 mm"\n'
        'cycle = "all"\n[compression.columns]\ndisplacement = "Position (mm)"\n'
        'force = { name = "Force (kN)", unit = "kN" }\n'
    )
    code, text, doc = run_to_results(tmp_path, capsys, tmp_path / "exp")
    v = doc["samples"]["S"]
    assert v["status"] == "ok", v["errors"]
    assert v["compression_cycles_in_log"] == 2 and len(v["compression_cycles"]) == 2
    assert "2 loading ramps" in text
    assert v["D0_m"] == pytest.approx(0.0195, rel=0.05)
    html = (tmp_path / "out" / "report.html").read_text()
    assert "displacement ← &#x27;Position (mm)&#x27;" in html  # which column for which role


def test_a_mapped_column_that_is_missing_names_the_columns(tmp_path, capsys):
    s = tmp_path / "exp" / "S"
    shutil.copytree(DEMO / "DEN" / "compression", s / "compression")
    (s / "sample.toml").write_text(
        '[compression]\nLx = "60 mm"\nLy = "12 mm"\nfiber_count = 900\n'
        '[compression.columns]\ngap = "Spalt (mm)"\n'
    )
    code, text, doc = run_to_results(tmp_path, capsys, tmp_path / "exp")
    assert code == 1
    assert "Spalt (mm)" in text and "Position (mm)" in text and "Load (N)" in text


def test_a_law_that_does_not_follow_the_data_is_flagged():
    from fiberlab.compression import CompressionLog

    g, f, _, _ = stack_log(phi_exp=8.0, rng=0)
    log = CompressionLog("x", g[np.argsort(-g)], f[np.argsort(-g)])
    right = fit_compression(log, geometry=GEO, q_per_m=Q, z_m2=Z, kappa_J_m=3e-9)
    assert right.warnings == () and right.rms_log_residual < 0.1
    q5, z5 = pld_spectrum(0.05, 3e-4, 5.0, 0, 149, exact_q=True)  # not this stack's spectrum
    wrong = fit_compression(log, geometry=GEO, q_per_m=q5, z_m2=z5, kappa_J_m=3e-9)
    assert wrong.rms_log_residual > 0.3
    assert any("does not follow the data" in w for w in wrong.warnings)


def test_noise_on_the_gap_is_not_taken_for_cycles():
    rng = np.random.default_rng(4)
    g = np.linspace(0.023, 0.004, 5000)
    assert len([r for r in split_ramps(g + rng.normal(0, 8e-5, g.size)) if r[2] < 0]) == 1


def test_a_hold_is_left_out_of_the_loading_ramp(tmp_path):
    gap, f, _, truth = stack_log(phi_exp=8.0, rng=5)
    gaps = np.r_[gap, np.full(2000, gap[-1])]
    forces = np.r_[f, f[-1] * np.linspace(1.0, 0.75, 2000)]  # relaxation while held
    p = tmp_path / "hold.csv"
    p.write_text("gap_mm,force_N\n" + "\n".join(f"{a * 1e3:.7f},{b:.9g}" for a, b in
                                                zip(gaps, forces, strict=True)) + "\n")  # fmt: skip
    ramps = read_compression_ramps(p)
    assert ramps.n_cycles == 1 and any("a hold" in n for n in ramps.notes)
    fit = fit_compression(ramps.loading[0], geometry=GEO, q_per_m=Q, z_m2=Z, kappa_J_m=3e-9,
                          D0_m=0.02)  # fmt: skip
    assert abs(fit.phi_exp - truth.phi_exp) < 3 * fit.phi_exp_stderr + 0.01 * truth.phi_exp
