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
    small = pd.read_csv(next((tmp_path / "runs" / "scale500" / "tasks").glob("*/compare.csv")))
    big = pd.read_csv(next((tmp_path / "runs" / "kmax8" / "tasks").glob("*/compare.csv")))
    np.testing.assert_allclose(big["D_over_D0"], small["D_over_D0"], rtol=1e-12)
    np.testing.assert_allclose(big["d"], 2 * small["d"], rtol=0.02)
    # the scale table is read from the record: its small side is the copy's own local Φ
    s = small.set_index("step")["phi_local"]
    np.testing.assert_allclose(scale["phi_local_small"], s.loc[scale["step"]], rtol=1e-9)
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
              "profiles.png", "phi_alpha.png", "profiles.csv"):  # fmt: skip
        assert (tmp_path / f).stat().st_size > 0, f
    # the written table has the columns fiberlab.phi_num reads
    from fiberlab import phi_num

    shipped = pd.read_csv(tmp_path / "phi_num.csv")
    # (the convention columns come from fiberlab.phi_num.with_conventions, below)
    assert set(phi_num.load_table().columns) - set(phi_num.CONVENTION_COLUMNS) <= set(
        shipped.columns)
    # tabulating without running reads the same runs back
    again = pn.production(tmp_path, run=False)
    pd.testing.assert_frame_equal(table, again)
    # the written record alone gives the same table: what outlives the run folders suffices
    rec = pd.read_csv(tmp_path / "profiles.csv")
    tab = pn.tabulate(pn.runs_from_record(rec))
    pd.testing.assert_frame_equal(tab, table[tab.columns])
    # the conventions from the same record, with this pipeline's stacks and criterion: the
    # deep window's Φ is the table's, and every convention column is there
    kw = dict(system=pn.PRODUCTION, analysis=pn.ANALYSIS)
    conv = phi_num.conventions(rec, pd.DataFrame(), **kw)
    np.testing.assert_allclose(conv["phi"], tab["phi"], rtol=1e-12)
    full = phi_num.with_conventions(tab, rec, pd.DataFrame(), conv=conv)
    assert set(phi_num.CONVENTION_COLUMNS) <= set(full.columns)
    assert np.isfinite(full["phi_fixed"]).all() and np.isfinite(full["phi_raw_gap_fixed"]).all()
    assert (full["phi_raw_gap_fixed"] > full["phi_fixed"]).all()  # a wider gap, a smaller P_self
    # the per-step record holds every step of both runs, and local_phi reads it
    assert list(rec.columns) == pn.PROFILE_COLUMNS
    assert set(rec["seed"]) == {0, 1} and (rec.groupby("seed").size() == 9).all()
    from fiberlab.phi_num import local_phi

    assert rec["phi_local_inf"].notna().sum() >= 8  # both runs were extrapolated
    good = rec[np.isfinite(rec["phi_local_inf"]) & (rec["d"] > 0)]
    y = (good["d"] / good["zeta_rms"]).median()
    lp = local_phi(3.0, [y], kmax=8, profiles=rec)
    assert np.isfinite(lp.phi[0]) and lp.n_seeds == 2
    assert pn.local_markdown(rec).splitlines()[2].startswith("| 8 | 3 | 2 |")


@pytest.fixture()
def large(pn, monkeypatch):
    """The tiny stacks with their double-size copy (256 beads, ζ = 2 σ)."""
    monkeypatch.setattr(pn, "SCALE_LARGE", dict(n_fibers=4, n_beads=256, zeta_rms=2.0, kmin=1,
                                                kappa=1000.0))  # fmt: skip
    return pn


def test_the_double_size_copy_checks_the_extrapolation(large, tmp_path):
    """``--large`` runs the 2× copy with the production tolerance; the check record finds it
    by what it is, and the verdict follows its deviation from the prediction."""
    pn = large
    scale = pn.scale_test(tmp_path, jobs=1, large=True)
    assert set(scale["sizes"]) == {"500/1000", "1000/2000"}
    checks = pn.check_record(tmp_path)
    assert list(checks.columns) == pn.CHECK_COLUMNS
    assert (checks["n_beads"] == 256).all() and (checks["f_tol_rel"] == 0).all()
    table = pn.production(tmp_path, jobs=1, seeds=[0])
    check = pd.read_csv(tmp_path / "extrapolation_check.csv")
    assert len(check) >= 4 and (check["alpha"] == 3.0).all()
    np.testing.assert_allclose(check["predicted_2000"],  # the CSV has 6 digits
                               (3 * check["phi_local_1000"] - check["phi_local_500"]) / 2,
                               rtol=1e-5)  # fmt: skip
    big = scale[scale["sizes"] == "1000/2000"].set_index("step")["phi_local_big"]
    np.testing.assert_allclose(check["phi_local_2000"], big.loc[check["step"]], rtol=1e-5)
    row = table.iloc[0]
    if np.isfinite(row["phi"]):
        inside = check[(check["D_over_D0"] >= row["D_over_D0_lo_min"] * (1 - 1e-9))
                       & (check["D_over_D0"] <= row["D_over_D0_hi_max"] * (1 + 1e-9))]
        dev = np.abs(inside["deviation"]).max()
        want = "ok: extrapolated" if dev <= pn.SCALE_TOLERANCE else "extrapolated, but"
        assert row["verdict"].startswith(want) and f"{dev:.1%}" in row["verdict"]
    # the same copy relaxed to the stress-relative tolerance beside it: that one is compared
    pn._run(tmp_path, "rel", dict(pn.SCALE_LARGE, alpha=[3.0], kmax=8), [0], 1,
            protocol=dict(pn.PROTOCOL, f_tol_rel=pn.F_TOL_REL))  # fmt: skip
    both = pn.check_record(tmp_path)
    assert sorted(set(both["f_tol_rel"])) == [0.0, pn.F_TOL_REL]
    rel = both[both["f_tol_rel"] == pn.F_TOL_REL]
    deep = rel[rel["step"] > 0]
    assert (deep["f_max"] <= pn.F_TOL_REL * deep["P2d"] * deep["Lx"] / 256 * (1 + 1e-9)).all()
    rec = pd.read_csv(tmp_path / "profiles.csv")
    pd.testing.assert_frame_equal(pn.extrapolation_check(rec, both),
                                  pn.extrapolation_check(rec, rel))  # fmt: skip
    # a copy run with other steps is no copy of the production run: not a check
    pn._run(tmp_path, "steps", dict(pn.SCALE_LARGE, alpha=[3.0], kmax=8), [1], 1,
            protocol=dict(pn.PROTOCOL, n_steps=5))  # fmt: skip
    assert len(pn.check_record(tmp_path)) == len(both)


def test_ship_merges_the_records_and_tabulates_the_whole(large, tmp_path, monkeypatch, capsys):
    """Shipping twice changes nothing; a seed shipped later adds to the row instead of
    replacing it; a row the record does not hold is kept with its verdict judged again, and
    so is a row of more runs than the record has; a run without its half-size copy does not
    replace the shipped one."""
    pn = large
    data = tmp_path / "data"
    data.mkdir()
    for name, f in (("SHIPPED", "phi_num.csv"), ("SHIPPED_PROFILES", "phi_num_profiles.csv"),
                    ("SHIPPED_CHECKS", "phi_num_checks.csv")):  # fmt: skip
        monkeypatch.setattr(pn, name, data / f)
    first, second = tmp_path / "first", tmp_path / "second"
    pn.production(first, jobs=1, seeds=[0])
    pn.production(second, jobs=1, seeds=[1])
    pn._run(second, pn.CHECK_SWEEP, dict(pn.SCALE_LARGE, alpha=[3.0], kmax=8), [0], 1)
    # an earlier table's row, tabulated before the record existed
    earlier = pd.read_csv(first / "phi_num.csv").assign(alpha=9.0, phi=1.5, D_over_D0_lo_min=0.1,
                                                        D_over_D0_hi_max=1.0, verdict="old")
    pn._write_csv(earlier, pn.SHIPPED, pn.TABLE_FORMAT)
    pn.ship(first)
    t1 = pd.read_csv(pn.SHIPPED)
    assert list(t1["alpha"]) == [3.0, 9.0] and list(t1["n_runs"]) == [1, 1]
    assert np.isfinite(t1["phi"]).all() and t1["n_seeds"].iloc[0] == 1
    assert t1["verdict"].iloc[1].startswith("extrapolated (2 Φ_1000 − Φ_500)")
    out = pn.ship(second)
    t2 = pd.read_csv(pn.SHIPPED)
    rec = pd.read_csv(pn.SHIPPED_PROFILES)
    assert sorted(rec["seed"].unique()) == [0, 1] and t2["n_runs"].iloc[0] == 2
    assert out["n_seeds_was"].iloc[0] == 1 and out["n_seeds"].iloc[0] == 2
    # both seeds' table is what one folder of both seeds would give
    check = pn.extrapolation_check(rec, pd.read_csv(pn.SHIPPED_CHECKS))
    both = pn.tabulate(pn.runs_from_record(rec, check), check)
    assert np.isfinite(both["phi"]).all()
    np.testing.assert_allclose(t2["phi"].iloc[:1], both["phi"], rtol=1e-5)
    assert t2["verdict"].iloc[0] == both["verdict"].iloc[0]
    assert t2["verdict"].iloc[0].startswith(("ok: extrapolated", "extrapolated, but"))
    # the kept row is judged against the check at its own α only: α = 9 has none
    assert "ran at α = 3, not here" in t2["verdict"].iloc[1]
    pn.ship(second)
    pd.testing.assert_frame_equal(pd.read_csv(pn.SHIPPED), t2)
    assert not list(data.glob(".*.tmp"))
    # a run whose half-size copy is not there: the shipped record of it stays
    third = tmp_path / "third"
    pn._run(third, "kmax8", dict(pn.PRODUCTION, alpha=[3.0], kmax=8), [0], 1)
    pn.ship(third)
    assert "not shipped: α = 3, k_max 8, seed 0" in capsys.readouterr().err
    pd.testing.assert_frame_equal(pd.read_csv(pn.SHIPPED_PROFILES), rec)
    # a shipped row of more runs than the record holds is not replaced by fewer
    more = t2.copy()
    more.loc[0, ["n_runs", "n_seeds", "phi"]] = [5, 5, 0.5]
    pn._write_csv(more, pn.SHIPPED, pn.TABLE_FORMAT)
    pn.ship(second)
    assert "kept the shipped row α = 3, k_max 8: it has 5 runs, the record 2" in \
        capsys.readouterr().err
    t3 = pd.read_csv(pn.SHIPPED)
    assert t3["phi"].iloc[0] == 0.5 and t3["verdict"].iloc[0] == t2["verdict"].iloc[0]


def test_merged_record_replaces_the_runs_it_has_again():
    old = pd.DataFrame({"alpha": [2.0, 2.0, 3.0], "kmax": 40, "seed": [0, 1, 0], "step": 0,
                        "phi_local_inf": [1.0, 2.0, 3.0]})  # fmt: skip
    new = pd.DataFrame({"alpha": [2.0, 5.0], "kmax": 40, "seed": [1, 0], "step": 0,
                        "phi_local_inf": [20.0, 50.0]})  # fmt: skip
    m = pn_module().merge_records(old, new)
    got = {(r.alpha, r.seed): r.phi_local_inf for r in m.itertuples()}
    assert got == {(2.0, 0): 1.0, (2.0, 1): 20.0, (3.0, 0): 3.0, (5.0, 0): 50.0}
    assert pn_module().merge_records(None, new).shape == new.shape
    assert pn_module().merge_records(old, new.iloc[:0]).shape == old.shape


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
    assert none["verdict"] == ("extrapolated (2 Φ_1000 − Φ_500); unchecked: no 2000-bead copy "
                               "in the checks")


def _record(alpha, seed, phi_inf, kmax=40):
    """A recorded run of 16 steps whose extrapolated local Φ is ``phi_inf``."""
    r = 0.03 ** (np.arange(1, 17) / 16)
    P_ref, P_self = 0.5 / r, 2.0 / r**2
    return pd.DataFrame({"alpha": alpha, "kmax": kmax, "seed": seed, "step": np.arange(1, 17),
                         "D_over_D0": r, "d": 10.0 * r, "zeta_rms": 3.0,
                         "P2d": P_ref + 0.9 * np.asarray(phi_inf) * P_self, "P_ref": P_ref,
                         "P_self": P_self, "status": "converged", "phi_local": 0.9 * phi_inf,
                         "phi_local_inf": phi_inf})  # fmt: skip


def test_the_window_holds_only_the_steps_the_check_confirms(pn):
    """Production windows: the mean-field criterion among the steps where the 2000-bead copy
    confirms the extrapolation within 5 %.  A seed with no such window is withheld and says
    why; the row's verdict judges the seeds' own windows, not the span between them."""
    flat = np.full(16, 1.0)
    climb = np.where(np.arange(1, 17) >= 13, 1.0, 1.0 + 10 * (13 - np.arange(1, 17)))
    k = pn.SCALE_KMAX
    rec = pd.concat([_record(4.0, 0, flat, k), _record(4.0, 1, climb, k),
                     _record(4.0, 2, flat, k), _record(2.0, 0, flat, k)], ignore_index=True)
    r = 0.03 ** (np.arange(1, 17) / 16)
    dev = np.where(np.arange(1, 17) <= 8, -0.3, 0.01)
    dev[10] = 0.08  # step 11 fails inside the deep part: stretches 9–10 and 12–16 remain
    check = pd.DataFrame({"alpha": 4.0, "step": np.arange(1, 17), "D_over_D0": r,
                          "deviation": dev})  # fmt: skip
    assert pn.confirmed_steps(check) == {4.0: {9, 10, 12, 13, 14, 15, 16}}
    runs = pn.runs_from_record(rec, check).set_index(["alpha", "seed"])
    s0 = runs.loc[(4.0, 0)]
    assert (s0["D_over_D0_lo"], s0["D_over_D0_hi"]) == (r[15], r[11])  # steps 12–16
    assert s0["phi"] == pytest.approx(1.0) and s0["criterion"].endswith(pn.CONFIRMED)
    # the 1000-bead column keeps the mean-field criterion alone: every step is constant
    assert s0["D_over_D0_hi_1000"] == pytest.approx(r[0])
    # seed 1 is constant on steps 13–16 only, and the climb is far beyond rms ≤ 0.5
    assert runs.loc[(4.0, 1), "D_over_D0_hi"] == pytest.approx(r[12])
    # α = 2 has no check: its window is not restricted and its criterion says nothing of one
    a2 = runs.loc[(2.0, 0)]
    assert a2["D_over_D0_hi"] == pytest.approx(r[0]) and pn.CONFIRMED not in a2["criterion"]
    t = pn.tabulate(runs.reset_index(), check).set_index("alpha")
    assert t.loc[4.0, "verdict"].startswith("ok: extrapolated; the 2000-bead copy confirms it "
                                            "within 1.0% over D/D0 0.03–0.0721")  # fmt: skip
    assert "not here" in t.loc[2.0, "verdict"]
    # a seed without a window among the confirmed steps: withheld, and the row says so
    few = check.assign(deviation=np.where(np.arange(1, 17) % 3 == 0, 0.2, 0.0))
    runs2 = pn.runs_from_record(rec[rec["alpha"] == 4.0], few)
    assert "phi" not in runs2 and runs2["phi_1000"].notna().all()
    assert pn.tabulate(runs2, few)["verdict"].iloc[0].startswith("withheld: no mean-field window")
    assert (runs2["withheld"] == "no mean-field window (widest window with rms ln P ≤ 0.5, ≥ 3 "
            "steps) among the steps the 2000-bead copy confirms within 5% (D/D0 0.803–0.645, "
            "0.416–0.334, 0.216–0.173, 0.112–0.0897, 0.0579–0.0465, 0.03)").all()
    half = check.assign(deviation=np.where(np.arange(1, 17) >= 12, 0.0, 0.2))
    runs3 = pn.runs_from_record(rec[rec["alpha"] == 4.0], half)  # seed 1's climb reaches 12
    row = pn.tabulate(runs3, half).iloc[0]
    assert row["n_seeds"] == 3 and row["phi"] == pytest.approx(1.0)
    # a seed with no window even with every step allowed says that, not the restriction
    wild = _record(4.0, 5, np.exp(np.arange(16.0)), k)
    w5 = pn.runs_from_record(wild, check).iloc[0]
    assert w5["withheld"] == ("no mean-field window: no widest window with rms ln P ≤ 0.5, ≥ 3 "
                              "steps in this run")  # fmt: skip
    # one seed without a window among three: the row says which and why
    short = check.assign(deviation=np.where(np.isin(np.arange(1, 17), [12, 13, 14]), 0.0, 0.2))
    row = pn.tabulate(pn.runs_from_record(rec[rec["alpha"] == 4.0], short), short).iloc[0]
    assert row["n_seeds"] == 2 and row["n_runs"] == 3
    assert row["verdict"] == (
        "ok: extrapolated; the 2000-bead copy confirms it within 0.0% over D/D0 0.0465–0.0721; "
        "2 of 3 seeds have a value (the others: no mean-field window (widest window with rms "
        "ln P ≤ 0.5, ≥ 3 steps) among the steps the 2000-bead copy confirms within 5% (D/D0 "
        "0.0721–0.0465))")  # fmt: skip
    # a refuted step missing from a run (its copy did not converge there) still bars
    gap = rec[(rec["alpha"] == 4.0) & (rec["seed"] == 0)].copy()
    gap.loc[gap["step"] == 11, "phi_local_inf"] = np.nan
    g0 = pn.runs_from_record(gap, check).iloc[0]
    assert (g0["D_over_D0_lo"], g0["D_over_D0_hi"]) == (r[15], r[11])
    # two windows in separate confirmed stretches: the failed step between them is in none
    v = pn.verdict(4.0, 40, [(r[15], r[11]), (r[9], r[8])], check)
    assert v.startswith("ok: extrapolated; the 2000-bead copy confirms it within 1.0% over "
                        "D/D0 0.03–0.0721, 0.112–0.139")  # fmt: skip
    assert "differs by 8.0%" in pn.verdict(4.0, 40, [(r[15], r[8])], check)
    v = pn.verdict(4.0, 40, [(r[15], r[11])], check, 1, 2, why="no window")
    assert v.endswith("; 1 of 2 seeds have a value (the others: no window)")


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


def test_deeper_alpha_runs_its_own_protocol_and_deepen_continues_finished_runs(
        large, tmp_path, monkeypatch, capsys):  # fmt: skip
    """An α of DEEP_ALPHAS runs DEEP_PROTOCOL in its own sweeps; the record takes only runs
    of their α's protocol; ``deepen`` seeds the deep runs with finished shallow ones and
    gives what running them afresh gives."""
    pn = large
    src, fresh, cont = tmp_path / "src", tmp_path / "fresh", tmp_path / "cont"
    pn.production(src, jobs=1, seeds=[0])  # α = 3 in PROTOCOL's 8 steps
    pn._run(src, pn.CHECK_SWEEP, dict(pn.SCALE_LARGE, alpha=[3.0], kmax=8), [0], 1)
    monkeypatch.setattr(pn, "DEEP_ALPHAS", (3.0,))
    monkeypatch.setattr(pn, "DEEP_PROTOCOL", dict(pn.PROTOCOL, D_end_ratio=0.1 ** (10 / 8),
                                                  n_steps=10))  # fmt: skip
    # the shallow runs are no longer the table's at α = 3: left out, and said so once each
    assert pn.profile_record(src).empty and pn.check_record(src).empty
    assert capsys.readouterr().err.count("not recorded") == 3
    table = pn.production(fresh, jobs=1, seeds=[0])
    assert {p.name for p in (fresh / "runs").iterdir()} == {"kmax8_deep", "scale500_deep"}
    rec = pd.read_csv(fresh / "profiles.csv")
    assert rec["step"].max() == 10 and len(rec) == 11
    seeded = pn.deepen(cont, [src], jobs=1, seeds=[0])
    assert sorted(s[0] for s in seeded) == ["kmax8_deep", "scale2000_deep", "scale500_deep"]
    again = pn.profile_record(cont)
    # the same up to the minimiser's rounding (the two protocols' steps differ by 1e-16)
    pd.testing.assert_frame_equal(again, pn.profile_record(fresh), rtol=1e-5, atol=1e-5)
    assert len(pn.check_record(cont)) == 11
    # the source is only read; a second deepen keeps what is there
    assert pn.deepen(cont, [src], jobs=1, seeds=[0]) == []
    assert len(pd.read_csv(next((src / "runs" / "kmax8" / "tasks").glob("*/run.csv")))) == 9
    assert len(table) == 1
    # a mistyped --from is one line, before anything runs
    from fiberlab.errors import UsageError

    with pytest.raises(UsageError, match="no runs/ folder"):
        pn.deepen(tmp_path / "other", [tmp_path / "typo"], jobs=1, seeds=[0])
    assert not (tmp_path / "other").exists()

def test_the_shipped_table_is_what_the_shipped_records_give():
    """fiberlab/data/phi_num.csv re-tabulates from phi_num_profiles.csv and
    phi_num_checks.csv row for row, verdicts included; a row that no record holds yet
    carries the verdict the current checks give its window."""
    pn = pn_module()
    rec, checks = pd.read_csv(pn.SHIPPED_PROFILES), pn._read_csv(pn.SHIPPED_CHECKS)
    check = pn.extrapolation_check(rec, checks)
    again = pn.tabulate(pn.runs_from_record(rec, check), check)
    shipped = pd.read_csv(pn.SHIPPED)
    m = shipped.merge(again, on=["alpha", "kmax"], suffixes=("", "_again"))
    assert len(m) == len(again) >= 6
    for c in ("phi", "phi_stderr", "rms_log_max", "D_over_D0_hi_max", "phi_1000", "zeta_rms"):
        np.testing.assert_allclose(m[c], m[f"{c}_again"], rtol=1e-5, err_msg=c)  # 6 digits
    assert (m["n_seeds"] == m["n_seeds_again"]).all()
    assert (m["verdict"] == m["verdict_again"]).all()
    kept = shipped[~shipped.set_index(["alpha", "kmax"]).index.isin(m.set_index(
        ["alpha", "kmax"]).index)]
    for r in kept.itertuples():
        assert r.verdict == pn.verdict(r.alpha, r.kmax, [(r.D_over_D0_lo_min,
                                       r.D_over_D0_hi_max)], check, r.n_seeds, r.n_runs), (
            r.alpha, r.kmax)


def test_scale_markdown_puts_each_step_in_one_column():
    """Two α whose protocol puts the same steps at D/D0 equal only to rounding."""
    x = np.array([0.8031933025143414, 0.1])
    scale = pd.DataFrame({"alpha": [2.0, 2.0, 3.0, 3.0], "sizes": "500/1000",
                          "D_over_D0": [x[0], x[1], x[0] * (1 + 2e-16), x[1]],
                          "ratio": [1.1, 1.2, 1.3, 1.4]})  # fmt: skip
    table = pd.DataFrame(columns=["kmax"])
    text = pn_module().markdown_parts(table, scale)["SCALE_TABLE"].splitlines()
    assert text[2] == "| α | 0.803 | 0.1 |"
    assert text[4:] == ["| 2 | +10 | +20 |", "| 3 | +30 | +40 |"]
