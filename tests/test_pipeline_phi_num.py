"""pipelines/phi_num.py on tiny stacks: scale test, production, verdicts, the shipped format."""

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]


def pn_module():
    path = ROOT / "pipelines" / "phi_num.py"
    spec = importlib.util.spec_from_file_location("phi_num_pipeline", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture()
def pn(monkeypatch):
    mod = pn_module()
    monkeypatch.setattr(mod, "ALPHAS", [3.0])
    monkeypatch.setattr(mod, "KMAX", [8])
    monkeypatch.setattr(mod, "SCALE_KMAX", 8)
    monkeypatch.setattr(mod, "PRODUCTION", dict(n_fibers=4, n_beads=128, zeta_rms=1.0, kmin=1,
                                                kappa=1000.0))  # fmt: skip
    monkeypatch.setattr(mod, "SCALE_SMALL", dict(n_fibers=4, n_beads=64, zeta_rms=0.5, kmin=1,
                                                 kappa=1000.0))  # fmt: skip
    monkeypatch.setattr(mod, "PROTOCOL", dict(D_end_ratio=0.1, n_steps=8, save_snapshots=False))
    monkeypatch.setattr(mod, "ANALYSIS", dict(max_rms_log=0.5, min_gap=0.0, min_points=3))
    return mod


def test_scale_test_production_and_table(pn, tmp_path):
    scale = pn.scale_test(tmp_path, jobs=1)
    assert set(scale["sizes"]) == {"500/1000"} and (scale["alpha"] == 3.0).all()
    # the copy is exact: same D/D0 steps, every gap doubled
    np.testing.assert_allclose(scale["d_big"], 2 * scale["d_small"], rtol=0.02)
    table = pn.production(tmp_path, jobs=1, seeds=[0, 1])
    assert len(table) == 1
    row = table.iloc[0]
    assert row["n_runs"] == 2 and row["n_beads"] == 128 and row["kmax"] == 8
    assert np.isfinite(row["phi_1000"])
    if row["n_seeds"] > 0:  # the extrapolated runs found a window
        assert row["rms_log_max"] <= 0.5 and np.isfinite(row["phi"])
        assert row["verdict"].startswith("extrapolated")  # no 2000-bead check here
    runs = pd.read_csv(tmp_path / "runs.csv")
    assert set(runs["seed"]) == {0, 1}
    for f in ("phi_num.csv", "phi_num.md", "runs.csv", "scale.csv", "scale.png",
              "profiles.png", "phi_alpha.png"):  # fmt: skip
        assert (tmp_path / f).stat().st_size > 0, f
    # the written table has the columns fiberlab.phi_num reads
    from fiberlab import phi_num

    shipped = pd.read_csv(tmp_path / "phi_num.csv")
    assert set(phi_num.load_table().columns) <= set(shipped.columns)
    # tabulating without running reads the same runs back
    again = pn.production(tmp_path, run=False)
    pd.testing.assert_frame_equal(table, again)
    # the per-step record holds every step of both runs, and local_phi reads it
    rec = pn.profile_record(tmp_path)
    assert list(rec.columns) == pn.PROFILE_COLUMNS
    assert set(rec["seed"]) == {0, 1} and (rec.groupby("seed").size() == 9).all()
    from fiberlab.phi_num import local_phi

    assert rec["phi_local_inf"].notna().sum() >= 8  # both runs were extrapolated
    good = rec[np.isfinite(rec["phi_local_inf"]) & (rec["d"] > 0)]
    y = (good["d"] / good["zeta_rms"]).median()
    lp = local_phi(3.0, [y], kmax=8, profiles=rec)
    assert np.isfinite(lp.phi[0]) and lp.n_seeds == 2
    assert pn.local_markdown(rec).splitlines()[2].startswith("| 8 | 3 | 2 |")


def test_merged_record_replaces_the_runs_it_has_again():
    old = pd.DataFrame({"alpha": [2.0, 2.0, 3.0], "kmax": 40, "seed": [0, 1, 0], "step": 0,
                        "phi_local_inf": [1.0, 2.0, 3.0]})  # fmt: skip
    new = pd.DataFrame({"alpha": [2.0, 5.0], "kmax": 40, "seed": [1, 0], "step": 0,
                        "phi_local_inf": [20.0, 50.0]})  # fmt: skip
    m = pn_module().merge_profiles(old, new)
    got = {(r.alpha, r.seed): r.phi_local_inf for r in m.itertuples()}
    assert got == {(2.0, 0): 1.0, (2.0, 1): 20.0, (3.0, 0): 3.0, (5.0, 0): 50.0}
    assert pn_module().merge_profiles(None, new).shape == new.shape


def _compare(x, phi_local, status="converged"):
    P_ref, P_self = 0.1 / x, 1.0 / x**2
    return pd.DataFrame({"step": np.arange(x.size), "D_over_D0": x, "d": 5 * x,
                         "status": status, "P_ref": P_ref, "P_self": P_self,
                         "P2d": P_ref + phi_local * P_self})  # fmt: skip


def test_extrapolation_is_first_order_richardson():
    """A stress error that falls as 1/size: the half-size copy has twice the error, and
    2 Φ_big − Φ_small is the exact Φ."""
    from fiberlab.sim.analysis import extrapolate_resolution, fit_phi_window

    x = np.geomspace(0.03, 0.8, 16)
    true = np.where(x < 0.15, 1.2, 1.2 * (0.15 / x) ** 1.5)
    err = 0.2 * np.exp(-x / 0.05)  # large deep, as bead nesting is
    big, small = _compare(x, true - err), _compare(x, true - 2 * err)
    ext = extrapolate_resolution(big, small)
    np.testing.assert_allclose(ext["phi_local_inf"], true, rtol=1e-12)
    fit = fit_phi_window(ext)  # the plateau, with the foot of the climb that rms ≤ 0.1 admits
    assert fit.phi == pytest.approx(1.2, rel=0.05) and fit.window[1] >= 0.14
    # an unconverged step of either run is left out
    small.loc[3, "status"] = "max_iter"
    assert len(extrapolate_resolution(big, small)) == x.size - 1


def test_verdicts(pn):
    runs = pd.DataFrame({"alpha": [2.0, 2.0, 3.0], "kmax": 40, "seed": [0, 1, 0],
                         "phi": [1.1, 1.2, np.nan], "rms_log": 0.05, "D_over_D0_lo": 0.03,
                         "D_over_D0_hi": 0.15, "d_lo": 0.2, "phi_1000": [0.9, 0.95, 0.9],
                         "withheld": [np.nan, np.nan, "no half-size copy of this run yet"],
                         "zeta_rms_realised": 2.9, "n_fibers": 20, "n_beads": 1000, "kmin": 1,
                         "kappa": 2000.0, "zeta_rms": 3.0, "criterion": "c"})  # fmt: skip
    check = pd.DataFrame({"alpha": 2.0, "D_over_D0": [0.2, 0.1, 0.05, 0.03],
                          "deviation": [0.2, 0.01, -0.02, 0.03]})  # fmt: skip
    t = pn.tabulate(runs, check)
    r2, r3 = t.iloc[0], t.iloc[1]
    assert r2["phi"] == pytest.approx(1.15) and r2["n_seeds"] == 2
    assert r2["phi_stderr"] == pytest.approx(0.05)
    # the check counts only inside the window (the 20 % at D/D0 = 0.2 is outside it)
    assert r2["verdict"].startswith("ok: extrapolated; the 2000-bead copy confirms it within 3.0%")
    assert r3["verdict"] == "withheld: no half-size copy of this run yet"
    assert np.isnan(r3["phi"]) and r3["phi_1000"] == pytest.approx(0.9)
    bad = pn.tabulate(runs, check.assign(deviation=0.08)).iloc[0]
    assert bad["verdict"].startswith("extrapolated, but the 2000-bead copy differs by 8.0%")
    none = pn.tabulate(runs, None).iloc[0]
    assert "ran at α = no α" in none["verdict"]


def test_tolerance_check_compares_the_relative_and_absolute_runs(pn, tmp_path, monkeypatch):
    """The tolerance stage reruns a stack with f_tol_rel and sets its local Φ and its
    f_max/(P σ) beside the absolute-tolerance run's, step by step."""
    monkeypatch.setattr(pn, "TOLERANCE_ALPHA", 3.0)
    monkeypatch.setattr(pn, "TOLERANCE_SIZES", {128: pn.PRODUCTION})
    monkeypatch.setattr(pn, "F_TOL_REL", 1e-5)
    pn._run(tmp_path, "kmax8", dict(pn.PRODUCTION, alpha=[3.0], kmax=8), [0], 1)
    t = pn.tolerance_check(tmp_path, jobs=1, sizes=(128,))
    assert len(t) >= 8 and (t["n_beads"] == 128).all()
    deep = t[t["step"] > 0]
    assert (deep["f_over_load_rel"] <= 1e-5 * (1 + 1e-9)).all()
    assert (deep["f_over_load_abs"] > 1e-5).any()  # the absolute tolerance alone is looser
    assert deep["iterations_rel"].sum() > deep["iterations_abs"].sum()
    np.testing.assert_allclose(deep["phi_ratio"], 1.0, atol=0.05)
    assert (tmp_path / "tolerance.csv").is_file()
