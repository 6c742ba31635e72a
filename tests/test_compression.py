"""Compression logs (instrument formats) and the Φ_exp fit, against synthetic logs with truth."""

import numpy as np
import pytest
from helpers import stack_log, stack_spectrum

from fiberlab.compression import (
    detect_contact,
    fit_compression,
    read_compression_log,
    stack_geometry,
)
from fiberlab.errors import InputError, StageError
from fiberlab.synth.compression import write_compression_csv

Q, Z = stack_spectrum()


def _log(tmp_path, style="plain", phi=8.0, seed=1, **kw):
    g, f, t, truth = stack_log(phi_exp=phi, rng=seed, **kw)
    return write_compression_csv(tmp_path / f"{style}.csv", g, f, t, style=style), g, f, truth


@pytest.mark.parametrize("style", ["plain", "bluehill", "units"])
def test_instrument_formats_read_the_same(tmp_path, style):
    path, g, f, _ = _log(tmp_path, style)
    # "Position" may be the gap or the actuator: the user says which
    columns = {"gap": "Position (mm)"} if style == "units" else None
    log = read_compression_log(path, columns=columns)
    np.testing.assert_allclose(log.gap_m, g, rtol=1e-8)
    np.testing.assert_allclose(log.force_N, f, rtol=1e-7, atol=1e-12)
    assert log.time_s is not None


def test_units_in_headers_are_converted(tmp_path):
    p = tmp_path / "kN.csv"
    rows = "\n".join(f"{20 - i * 0.5},{i * 1e-3}" for i in range(20))
    p.write_text("Position (cm),Force (kN)\n" + rows + "\n")
    with pytest.raises(InputError, match=r'gap = "Position \(cm\)" or displacement'):
        read_compression_log(p)  # a Position column is not guessed
    log = read_compression_log(p, columns={"gap": "Position (cm)"})
    assert log.gap_m[0] == pytest.approx(0.20)
    assert log.force_N[-1] == pytest.approx(19.0)


def test_displacement_log_needs_a_start_gap(tmp_path):
    p = tmp_path / "disp.csv"
    rows = "\n".join(f"{i * 0.5},{i * 0.1}" for i in range(20))
    p.write_text("displacement_mm,force_N\n" + rows + "\n")
    with pytest.raises(InputError, match="gap_start"):
        read_compression_log(p)
    log = read_compression_log(p, gap_start_m=0.02)
    assert log.gap_m[0] == pytest.approx(0.02)
    assert log.gap_m[-1] == pytest.approx(0.02 - 9.5e-3)


def test_negative_forces_and_unloading_branch(tmp_path):
    p = tmp_path / "neg.csv"
    gaps = np.r_[np.linspace(20, 10, 30), np.linspace(10.5, 15, 10)]
    force = -np.r_[np.linspace(0, 3, 30), np.linspace(2.5, 0.5, 10)]
    p.write_text(
        "gap_mm,force_N\n" + "\n".join(f"{a},{b}" for a, b in zip(gaps, force, strict=True))
    )
    log = read_compression_log(p)
    assert log.force_N.max() == pytest.approx(3.0)
    assert log.gap_m.size == 30
    assert any("sign flipped" in n for n in log.notes)


@pytest.mark.parametrize(
    "content,match",
    [
        ("time_s,speed\n" + "1,2\n" * 20, "no gap or displacement or position column"),
        ("gap_mm,weight_N\n" + "1,2\n" * 20, "no force column"),
        ("gap_mm,force_N\n" + "1,2\n" * 3, "at least 10"),
        ("gap_mm,force_N\n" + "1,2\n" * 12 + "1,abc\n", "not a number"),
        ("", "empty"),
    ],
)
def test_bad_logs_name_the_file(tmp_path, content, match):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(InputError, match=match) as info:
        read_compression_log(p)
    assert "bad.csv" in str(info.value)


def test_phi_recovered_with_known_D0(tmp_path):
    path, *_ = _log(tmp_path, phi=8.0)
    geo = stack_geometry(Lx_m=0.06, Ly_m=0.012, fiber_count=900)
    fit = fit_compression(
        read_compression_log(path), geometry=geo, q_per_m=Q, z_m2=Z, kappa_J_m=3e-9, D0_m=0.02
    )
    assert fit.phi_exp == pytest.approx(8.0, abs=3 * fit.phi_exp_stderr + 0.05)
    assert fit.geometry.rho_per_m == pytest.approx(30 / 0.012)
    t = fit.table
    np.testing.assert_allclose(t["P_tot_Pa"], t["P_ref_Pa"] + fit.phi_exp * t["P_self_Pa"])
    assert (t.loc[t["gap_m"] >= 0.02, ["P_ref_Pa", "P_self_Pa"]] == 0).all().all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_phi_and_D0_recovered_when_D0_is_fitted(tmp_path, seed):
    path, *_ = _log(tmp_path, phi=8.0, seed=seed)
    geo = stack_geometry(Lx_m=0.06, Ly_m=0.012, fiber_count=900)
    fit = fit_compression(
        read_compression_log(path), geometry=geo, q_per_m=Q, z_m2=Z, kappa_J_m=3e-9
    )
    assert fit.D0_detected
    # measured over 12 seeds: D0 scatters by 6 % (the stress near contact is below noise)
    assert fit.D0_m == pytest.approx(0.02, rel=0.15)
    assert fit.phi_exp == pytest.approx(8.0, rel=0.05)
    names = [p.name for p in fit.peers]
    assert names == ["van Wyk", "Toll"]
    assert fit.aic < min(p.aic for p in fit.peers)  # the true law wins on its own data


def test_contact_detector_is_after_true_contact_but_close():
    gap = np.linspace(0.03, 0.01, 400)
    force = np.where(gap < 0.02, 50.0 * (0.02 - gap), 0.0)
    force = force + 1e-4 * np.random.default_rng(0).standard_normal(gap.size)
    D0, base, noise = detect_contact(gap, force)
    assert D0 == pytest.approx(0.02, abs=5e-5)
    assert noise == pytest.approx(1e-4, rel=0.3)


def test_geometry_from_stack_mass_and_errors():
    g = stack_geometry(
        Lx_m=0.06, Ly_m=0.01, stack_mass_kg=1.0e-3, linear_density_kg_per_m=1e-5, fiber_length_m=0.1
    )
    assert g.fiber_count == pytest.approx(1000)
    assert g.planes_count == pytest.approx(np.sqrt(1000))
    with pytest.raises(StageError, match="fiber_count"):
        stack_geometry(Lx_m=0.06, Ly_m=0.01)
    with pytest.raises(StageError, match="Lx and Ly"):
        stack_geometry(Lx_m=None, Ly_m=0.01, fiber_count=10)


def test_flat_log_without_contact_is_an_error(tmp_path):
    p = tmp_path / "flat.csv"
    rng = np.random.default_rng(0)
    p.write_text(
        "gap_mm,force_N\n" + "\n".join(f"{20 - i * 0.1},{rng.normal() * 1e-3}" for i in range(50))
    )
    geo = stack_geometry(Lx_m=0.06, Ly_m=0.012, fiber_count=900)
    with pytest.raises(StageError):
        fit_compression(read_compression_log(p), geometry=geo, q_per_m=Q, z_m2=Z, kappa_J_m=1e-9)


def test_fit_window_upper_bound(tmp_path):
    path, *_ = _log(tmp_path, phi=8.0)
    geo = stack_geometry(Lx_m=0.06, Ly_m=0.012, fiber_count=900)
    log = read_compression_log(path)
    for D0 in (0.02, None):
        fit = fit_compression(
            log, geometry=geo, q_per_m=Q, z_m2=Z, kappa_J_m=3e-9, D0_m=D0, fit_max_D0_over_D=2.0
        )
        used = fit.table[fit.table["in_fit"]]
        # with D0 fitted the window comes from a first fit's D0, a few % from the final one
        assert used["D0_over_D"].max() <= 2.0 * (1.0 if D0 else 1.05)
        assert 0 < len(used) < (fit.table["D0_over_D"] > 1).sum()
        assert fit.phi_exp == pytest.approx(8.0, rel=0.1)
