"""Real photos → spectra you can trust: free ends, steep fibers, a verdict on every α fit."""

import shutil

import numpy as np
import pytest
from helpers import DEMO, REALDATA, needs_realdata, run_to_results

from fiberlab import shapes
from fiberlab.modes import clamped_modes, free_modes
from fiberlab.spectra import AlphaCriteria, fit_alpha, pld_spectrum, random_pld_amplitudes

REAL = REALDATA / "images"
PIX = 1e-6
L = 2000.0


def _points(x, zeta):
    return np.column_stack([x, -zeta])  # chord along +x, ζ to the left (y down)


def _fibers(alpha, n_fib, end_ratio, rng, ends, sigma=0.05, scale=1.0):
    """PLD fibers (rms slope 0.05) plus end slopes of rms ``end_ratio`` × 0.05: free snippets."""
    x = np.arange(0.0, L + 1)
    q, z = pld_spectrum(L, 1.0, alpha, 0, 299)
    z *= (0.05 / np.sqrt(np.sum(z * q * q))) ** 2 * scale**2
    basis = clamped_modes(x / L, 300)
    rows = []
    for i, a in enumerate(random_pld_amplitudes(z, n_fib, rng)):
        th0, th1 = rng.normal(0.0, end_ratio * 0.05, 2)
        zeta = a @ basis + th0 * x - (2 * th0 + th1) * x**2 / L + (th0 + th1) * x**3 / L**2
        zeta = zeta + rng.normal(0.0, sigma, x.size)
        fm = shapes.fiber_modes(_points(x, zeta), np.full(x.size, sigma), PIX, n_modes=300,
                                ends=ends)  # fmt: skip
        rows.append(("synthetic", i, fm))
    return rows


def test_free_modes_are_orthonormal_and_blind_to_rigid_motion():
    s = np.linspace(0.0, 1.0, 40001)
    w = np.full(s.size, 1.0 / (s.size - 1))
    w[[0, -1]] *= 0.5
    P = free_modes(s, 40)
    assert np.abs((P * w) @ P.T - np.eye(40)).max() < 1e-6
    assert np.abs(P @ w).max() < 1e-6 and np.abs(P @ (w * s)).max() < 1e-6
    ends = free_modes(np.array([0.0, 1.0]), 40, derivative=2)
    assert np.abs(ends).max() < 1e-8  # Ψ'' = 0: no end moment
    # the fast projection agrees with the exact basis
    z = np.sin(3.3 * s) + s**2 * np.cos(17.0 * s) + 0.2 * np.sin(60.0 * s + 1.0)
    fast = shapes.project_uniform(s, z, 40, basis="free")
    exact = free_modes(s, 40) @ (z * w)
    assert np.abs(fast - exact).max() < 2e-3 * np.abs(exact).max()


@pytest.mark.parametrize("alpha", [2.0, 3.0, 4.0])
def test_free_ends_give_alpha_over_a_decade(alpha):
    rows = _fibers(alpha, 20, 1.0, np.random.default_rng(int(alpha)), "auto")
    # the end test sees most of them (a snippet whose slopes are small by chance looks held)
    assert sum(fm.ends == "free" for _, _, fm in rows) >= 7
    fit = shapes.fit_spectrum(shapes.modes_table(rows), n_boot=20, rng=1)
    assert fit.ok, fit.reasons
    assert abs(fit.alpha - alpha) < 0.1
    assert fit.q_max_per_m / fit.q_min_per_m >= 10


def test_clamped_basis_cannot_measure_free_snippets_at_alpha_4():
    rows = _fibers(4.0, 20, 1.0, np.random.default_rng(4), "clamped")
    fit = shapes.fit_spectrum(shapes.modes_table(rows), n_boot=20, rng=1)
    # end slopes leak as q⁻⁴ and cover the α = 4 spectrum: no range, and α is withheld
    assert not fit.ok and fit.reasons


def test_auto_keeps_clamped_fibers_clamped():
    rows = _fibers(3.0, 20, 0.0, np.random.default_rng(9), "auto")
    # a 4 σ test on a statistic ~20 % wider than its unit: ~0.1 % per end
    assert sum(fm.ends == "free" for _, _, fm in rows) <= 1
    assert all("auto: end slopes" in fm.ends_reason for _, _, fm in rows)


def test_a_mode_that_is_zero_by_chance_does_not_empty_the_band():
    x = np.arange(0.0, L + 1)
    q, z = pld_spectrum(L, 1.0, 3.0, 0, 99)
    a = random_pld_amplitudes(z * (0.05 / np.sqrt(np.sum(z * q * q))) ** 2, 1,
                              np.random.default_rng(3))[0]  # fmt: skip
    a[0] = 1e-6 * a[1]  # the lowest clamped mode happens to be ≈ 0
    zeta = a @ clamped_modes(x / L, 100) + np.random.default_rng(4).normal(0, 0.05, x.size)
    fm = shapes.fiber_modes(_points(x, zeta), np.full(x.size, 0.05), PIX, n_modes=100,
                            ends="clamped")  # fmt: skip
    assert fm.k_max_resolved > 20
    assert fm.resolved[1:20].all()


def _table(alpha, n_fib, seed, **kw):
    return shapes.modes_table(_fibers(alpha, n_fib, 0.0, np.random.default_rng(seed), "clamped",
                                      **kw))  # fmt: skip


def test_alpha_is_withheld_outside_its_criteria():
    table = _table(3.0, 6, 1)
    ok = fit_alpha(table, q_range=(3e3, 1e5), n_boot=20, rng=0)
    assert ok.ok and not ok.reasons
    narrow = fit_alpha(table, q_range=(5e3, 1.2e4), n_boot=20, rng=0)
    assert not narrow.ok
    assert any("spans a factor" in r for r in narrow.reasons)
    strict = fit_alpha(table, q_range=(3e3, 1e5), n_boot=20, rng=0,
                       criteria=AlphaCriteria(max_stderr=1e-6))  # fmt: skip
    assert not strict.ok and any("standard error" in r for r in strict.reasons)


def test_a_spectrum_without_clean_bins_keeps_the_spectrum_and_says_why():
    table = _table(3.0, 4, 2, scale=1e-4)  # shapes far below the centerline noise
    fit = shapes.fit_spectrum(table, n_boot=10, rng=0)
    assert not fit.ok and np.isnan(fit.alpha)
    assert "consecutive spectrum bins" in fit.reasons[0]
    assert len(fit.spectrum) > 10 and "floor_m2" in fit.spectrum


def test_a_bent_spectrum_is_flagged():
    rows = _fibers(5.0, 30, 1.0, np.random.default_rng(7), "clamped")
    table = shapes.modes_table(rows)
    # without the leakage rule the range runs into the q⁻⁴ end-slope leakage: a bend
    fit = shapes.fit_spectrum(table, leakage="ignore", n_boot=20, rng=1)
    assert any("not one power law" in w for w in fit.warnings)


@needs_realdata("images/027_demo_nocurv.tiff", "images/004_demo_curv.tiff")
def test_real_hair_scans_end_with_a_verdict_or_the_slope(tmp_path, capsys):
    exp = tmp_path / "exp"
    for name, scan in (("STRAIGHT", "027_demo_nocurv.tiff"), ("CURVED", "004_demo_curv.tiff")):
        (exp / name / "shapes").mkdir(parents=True)
        shutil.copy(REAL / scan, exp / name / "shapes" / scan)
        (exp / name / "sample.toml").write_text(
            f'name = "{name}"\n[shapes]\npixel_size = "7.576 um"\nends = "free"\n'
        )
    code, text, doc = run_to_results(tmp_path, capsys, exp)
    straight, curved = doc["samples"]["STRAIGHT"], doc["samples"]["CURVED"]
    # straight snippets: an α that meets its criteria, or none, with the reason
    if straight["alpha"] is None:
        assert straight["alpha_withheld"] and "α withheld" in text
    else:
        lo, hi = straight["alpha_fit_range_per_m"]
        assert hi / lo >= 3 and straight["alpha_stderr"] < 0.5
    assert straight["n_fibers"] == 8 and straight["n_fibers_free_ends"] == 8
    # curved snippets: measured (issue 32).  Every open hair is traced, the one that folds
    # back along its chord in the intrinsic spectrum only; the small-slope model is flagged
    # by number, and each α is a result or withheld with its precise reason
    assert curved["status"] != "failed", curved.get("errors")
    assert curved["n_fibers_intrinsic"] == 9 and curved["n_fibers"] == 7
    for key in ("alpha", "alpha_intrinsic"):
        assert curved[key] is not None or curved[f"{key}_withheld"]
    assert curved["small_slope_flag"].startswith("outside the small-slope model")
    assert "rms slope" in curved["small_slope_flag"]
    assert (tmp_path / "out" / "CURVED" / "qc" / "004_demo_curv.png").is_file()
    assert (tmp_path / "out" / "CURVED" / "spectrum_intrinsic.csv").is_file()


def test_steep_fibers_are_measured_flagged_or_excluded_by_name_as_set(tmp_path, capsys):
    from fiberlab.synth.images import synth_image

    shapes_dir = tmp_path / "exp" / "S" / "shapes"
    shapes_dir.mkdir(parents=True)
    for name, slope in (("gentle.png", 0.05), ("steep.png", 0.3)):
        synth_image(shape=(500, 1400), n_fibers=2, length_px=1100, width_px=5, seed=3,
                    pixel_size_m=2e-5, slope_rms=slope).save(shapes_dir / name)  # fmt: skip
    toml = tmp_path / "exp" / "S" / "sample.toml"
    toml.write_text('[shapes]\npixel_size = "0.02 mm"\n')
    # by default every fiber is measured, the steep ones included, and the model flagged
    code, text, doc = run_to_results(tmp_path, capsys, tmp_path / "exp")
    s = doc["samples"]["S"]
    assert s["n_fibers"] == 4 and s["max_slope"] > 0.5
    assert s["small_slope_n_steep"] >= 1 and s["small_slope_energy_ratio"] < 1.0
    # [shapes] max_slope excludes the steep ones, each by name
    toml.write_text('[shapes]\npixel_size = "0.02 mm"\nmax_slope = 0.5\n')
    shutil.rmtree(tmp_path / "out")
    code, text, doc = run_to_results(tmp_path, capsys, tmp_path / "exp")
    s = doc["samples"]["S"]
    assert s["n_fibers"] == 2 and s["max_slope"] <= 0.5  # the gentle photo's two fibers
    html = (tmp_path / "out" / "report.html").read_text()
    assert html.count("above [shapes] max_slope = 0.5 (excluded as set)") == 2
    # all steep: the sample fails with the slopes and the bound in one line
    (shapes_dir / "gentle.png").unlink()
    shutil.rmtree(tmp_path / "out")
    code, text, doc = run_to_results(tmp_path, capsys, tmp_path / "exp")
    assert code == 1 and "every fiber is steeper than [shapes] max_slope = 0.5: 2 fiber(s)" in text


def test_free_ended_fibers_do_not_feed_p_self(tmp_path, capsys):
    exp = tmp_path / "exp"
    shutil.copytree(DEMO / "DEN", exp / "DEN")
    toml = exp / "DEN" / "sample.toml"
    toml.write_text(toml.read_text().replace("[shapes]\n", '[shapes]\nends = "free"\n'))
    code, text, doc = run_to_results(tmp_path, capsys, exp)
    s = doc["samples"]["DEN"]
    assert s["alpha"] is not None  # α from the free modes is a result
    assert "phi_exp" not in s  # P_self from a spectrum without its lowest modes is not
    assert "lowest modes" in s["skipped"]["Φ_exp (P_self)"]
    assert s["D0_m"] > 0 and s["peer_laws"]  # the stress curve is still analysed
