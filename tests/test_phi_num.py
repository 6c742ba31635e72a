"""fiberlab.phi_num: the shipped Φ_num(α) table and its interpolation."""

import numpy as np
import pandas as pd
import pytest

from fiberlab import phi_num
from fiberlab.phi_num import curve, load_table


def _table():
    return pd.DataFrame(
        {
            "alpha": [2.0, 3.0, 4.0, 5.0, 2.0, 3.0, 4.0],
            "kmax": [40, 40, 40, 40, 20, 20, 20],
            "phi": [0.8, 1.0, np.nan, 1.2, 1.1, 1.3, np.nan],
            "phi_stderr": [0.02, 0.04, np.nan, 0.05, 0.03, 0.03, np.nan],
        }
    )


def test_interpolates_linearly_with_its_error():
    e = phi_num.phi_num(2.5, kmax=40, table=_table())
    assert e.value == pytest.approx(0.9) and e.stderr == pytest.approx(0.03)
    assert phi_num.phi_num(3.0, kmax=20, table=_table()).value == pytest.approx(1.3)
    # an optimiser's α a rounding past an end (α = 3 is the last value at k_max 20) is the end
    assert phi_num.phi_num(3.0 + 3e-7, kmax=20, table=_table()).value == pytest.approx(1.3)
    assert phi_num.phi_num(2.0 - 3e-7, kmax=20, table=_table()).value == pytest.approx(1.1)


@pytest.mark.parametrize(
    "alpha, kmax, match",
    [
        (1.5, 40, "outside the α range"),
        (4.5, 40, "withheld at α = 4"),
        (3.5, 40, "withheld at α = 4"),
        (3.0, 30, "no Φ_num measured at k_max = 30"),
        # a withheld end of the range: said so, not "outside the measured range"
        (3.5, 20, r"withheld at α = 4 \(k_max = 20; its verdict says why\); it has a value at "
                  r"α = 2–3 only"),
        (0.5, 20, "outside the α range where Φ_num was measured at k_max = 20"),
    ],
)
def test_refuses_what_was_not_measured(alpha, kmax, match):
    with pytest.raises(ValueError, match=match):
        phi_num.phi_num(alpha, kmax=kmax, table=_table())


def test_the_shipped_table_carries_its_settings_and_verdicts():
    t = load_table()
    assert set(t[t["kmax"] == 40]["alpha"]) == {2.0, 2.5, 3.0, 3.5, 4.0, 5.0}
    for col in ("n_fibers", "n_beads", "zeta_rms_design", "kmin", "criterion", "n_runs",
                "verdict", "phi_1000"):  # fmt: skip
        assert t[col].notna().all(), col
    have = t[t["phi"].notna()]
    assert (have["n_seeds"] >= 1).all() and (have["n_seeds"] <= have["n_runs"]).all()
    assert (have["rms_log_max"] <= 0.1 + 1e-9).all()  # the window criterion held
    kinds = ("ok: extrapolated", "extrapolated", "withheld")
    assert all(v.startswith(kinds) for v in t["verdict"]), set(t["verdict"])
    assert not curve(40).empty
    # where a 2000-bead copy checked the extrapolation, it held within 5 %
    ok = t[t["verdict"].str.startswith("ok")]
    assert len(ok) >= 1


def test_verdict_follows_the_neighbouring_rows():
    t = _table().assign(verdict=["ok", "bead-limited: x", "ok", "ok", "ok", "ok", "withheld"])
    assert phi_num.verdict(2.0, table=t) == "ok"
    assert phi_num.verdict(2.5, table=t) == "α = 3: bead-limited: x"
    assert phi_num.verdict(5.0, table=t) == "ok"


# ---------------------------------------------------------------------------- local Φ profiles


def _profiles():
    """Two α, two seeds each; ζ = 2, so d/ζ = d/2; local Φ linear in ln d per seed."""
    rows = []
    for a, base in ((2.0, 1.0), (4.0, 2.0)):
        for seed, off in ((0, -0.1), (1, 0.1)):
            for step, d in enumerate([8.0, 4.0, 2.0, 1.0]):
                rows.append(dict(alpha=a, kmax=40, seed=seed, step=step, d=d, zeta_rms=2.0,
                                 phi_local_inf=base + off + 0.5 * np.log(d / 2.0)))
    return pd.DataFrame(rows)


def test_local_phi_is_the_seed_mean_linear_in_alpha_and_log_gap():
    p = _profiles()
    y = np.array([0.5, 1.0, 2.0 ** 0.5, 4.0])  # d/ζ on, and between, the steps
    lp = phi_num.local_phi(2.0, y, profiles=p)
    np.testing.assert_allclose(lp.phi, 1.0 + 0.5 * np.log(y), rtol=1e-12)
    np.testing.assert_allclose(lp.std, np.std([-0.1, 0.1], ddof=1), rtol=1e-12)
    np.testing.assert_allclose(lp.stderr, lp.std / np.sqrt(2))
    assert lp.inside.all() and lp.n_seeds == 2
    assert lp.d_over_zeta_range == pytest.approx((0.5, 4.0))
    mid = phi_num.local_phi(3.0, y, profiles=p)
    np.testing.assert_allclose(mid.phi, 1.5 + 0.5 * np.log(y), rtol=1e-12)


def test_local_phi_holds_the_ends_and_says_so():
    lp = phi_num.local_phi(2.0, [0.1, 10.0], profiles=_profiles())
    np.testing.assert_allclose(lp.phi, [1.0 + 0.5 * np.log(0.5), 1.0 + 0.5 * np.log(4.0)])
    assert not lp.inside.any()


@pytest.mark.parametrize("alpha, kmax, match", [(1.5, 40, "outside the α"),
                                                (3.0, 30, "no local-Φ profile")])
def test_local_phi_refuses_what_was_not_recorded(alpha, kmax, match):
    with pytest.raises(ValueError, match=match):
        phi_num.local_phi(alpha, [1.0], kmax=kmax, profiles=_profiles())


def test_local_phi_between_alpha_of_unequal_seeds_and_ranges():
    """Three seeds at α = 2 (spread s), two at α = 4 over a narrower range (spread 2s): the
    blend's spread is linear in α, the standard errors add in quadrature, and `inside` is
    the intersection of both α's ranges."""
    rows = []
    for a, offs, ds in ((2.0, (-0.1, 0.0, 0.1), (8.0, 4.0, 2.0, 1.0)),
                        (4.0, (-0.2, 0.2), (4.0, 2.0))):  # fmt: skip
        for seed, off in enumerate(offs):
            for step, d in enumerate(ds):
                rows.append(dict(alpha=a, kmax=40, seed=seed, step=step, d=d, zeta_rms=1.0,
                                 phi_local_inf=1.0 + off))  # fmt: skip
    p = pd.DataFrame(rows)
    lp = phi_num.local_phi(2.5, [1.0, 3.0], profiles=p)
    s2, s4 = 0.1, np.std([-0.2, 0.2], ddof=1)
    np.testing.assert_allclose(lp.phi, 1.0, atol=1e-12)
    np.testing.assert_allclose(lp.std, 0.75 * s2 + 0.25 * s4)
    np.testing.assert_allclose(lp.stderr, np.sqrt((0.75 * s2) ** 2 / 3 + (0.25 * s4) ** 2 / 2))
    assert lp.n_seeds == 2 and lp.inside.tolist() == [False, True]
    assert lp.d_over_zeta_range == pytest.approx((2.0, 4.0))
    assert phi_num.profile_alphas(40, profiles=p) == [2.0, 4.0]


# ------------------------------------------------------------------ the scale test's verdicts


def _checked_record(dev):
    """α = 4, seed 0 (k_max 40), 8 steps with d/ζ = 4, 2, 1, …; a 2000-bead copy whose local
    Φ the extrapolation predicts with the deviation ``dev`` per step; local Φ_∞ = 1."""
    steps = np.arange(1, 9)
    r = 0.5 ** steps
    rec = pd.DataFrame({"alpha": 4.0, "kmax": 40, "seed": 0, "step": steps, "D_over_D0": r,
                        "d": 8.0 * r * 2, "zeta_rms": 2.0, "status": "converged",
                        "phi_local": 0.9, "phi_local_inf": 1.0})  # fmt: skip
    predicted = (3 * 0.9 - 0.8) / 2  # Φ_500 = 2 Φ_1000 − Φ_∞ = 0.8
    checks = pd.DataFrame({"alpha": 4.0, "kmax": 40, "seed": 0, "n_beads": 2000,
                           "f_tol_rel": 0.0, "step": steps, "D_over_D0": r,
                           "status": "converged",
                           "phi_local": predicted / (1 + np.asarray(dev))})  # fmt: skip
    return rec, checks


def test_the_extrapolation_check_and_its_confirmed_steps():
    dev = [0.3, 0.2, 0.04, -0.01, 0.0, 0.08, 0.02, 0.01]
    rec, checks = _checked_record(dev)
    check = phi_num.extrapolation_check(rec, checks)
    np.testing.assert_allclose(check["deviation"], dev, atol=1e-12)
    np.testing.assert_allclose(check["phi_local_500"], 0.8)
    assert phi_num.confirmed_steps(check) == {4.0: {3, 4, 5, 7, 8}}
    assert phi_num.confirmed_steps(check, tolerance=0.1) == {4.0: {3, 4, 5, 6, 7, 8}}
    # the 500/1000 pair at every α, the 1000/2000 pair where the copy is
    scale = phi_num.scale_test(rec, checks)
    assert sorted(set(scale["sizes"])) == ["1000/2000", "500/1000"]
    assert phi_num.scale_test(rec, checks.iloc[:0])["sizes"].unique().tolist() == ["500/1000"]
    with pytest.raises(ValueError, match="not run with the production protocol"):
        phi_num.extrapolation_check(rec, checks.assign(D_over_D0=checks["D_over_D0"] * 1.01))
    # the local Φ is confirmed between consecutive confirmed steps and at a lone one
    y = np.array([2.0, 0.5, 0.35, 0.25, 0.125, 0.09, 0.0625, 0.05, 0.03125])  # d/ζ = 8 · 0.5^step
    lp = phi_num.local_phi(4.0, y, profiles=rec, checks=checks)
    assert lp.confirmed.tolist() == [False, True, True, True, False, False, True, True, True]
    # without checks nothing is confirmed; the shipped record comes with the shipped checks
    assert not phi_num.local_phi(4.0, y, profiles=rec).confirmed.any()


def test_the_shipped_local_phi_is_confirmed_where_the_shipped_check_holds():
    ok = phi_num.confirmed_steps()
    p = phi_num.load_profiles()
    for a, steps in ok.items():
        g = p[(p["alpha"] == a) & (p["kmax"] == 40) & (p["seed"] == 0)].set_index("step")
        y = (g["d"] / g["zeta_rms"]).to_numpy()
        lp = phi_num.local_phi(a, y)
        inner = [s in steps for s in g.index]
        # at the seeds' mean gap of each step, not seed 0's: compare away from the edges
        agree = np.asarray(inner) == lp.confirmed
        assert agree.mean() >= 0.8, (a, inner, lp.confirmed.tolist())
    unchecked = [a for a in phi_num.profile_alphas(40) if a not in ok]
    for a in unchecked:
        assert not phi_num.local_phi(a, [0.5, 1.0]).confirmed.any()


def test_the_shipped_local_phi_is_not_interpolated_across_an_alpha_it_lacks(monkeypatch):
    """The record holds α = 2, 3, 5 at k_max 30 while the table also has α = 4 there: the
    local Φ stops at 3 until α = 4 is recorded; a record passed in is taken as it is."""
    rows = [dict(alpha=a, kmax=30, seed=s, step=i, d=y, zeta_rms=1.0, phi_local_inf=1.0)
            for a in (2.0, 3.0, 5.0) for s in (0, 1) for i, y in enumerate((2.0, 1.0, 0.5))]
    rec = pd.DataFrame(rows)
    monkeypatch.setattr(phi_num, "_read_profiles", lambda: rec)
    monkeypatch.setattr(phi_num, "_read_checks", pd.DataFrame)
    monkeypatch.setattr(phi_num, "_table_alphas", lambda kmax: [2.0, 2.5, 3.0, 4.0, 5.0]
                        if kmax == 30 else [])  # fmt: skip
    assert phi_num.profile_alphas(30) == [2.0]  # 2.5 is in the table, not in the record
    monkeypatch.setattr(phi_num, "_table_alphas", lambda kmax: [2.0, 3.0, 4.0, 5.0])
    phi_num._SPLIT.clear()
    assert phi_num.profile_alphas(30) == [2.0, 3.0]
    with pytest.raises(ValueError, match="outside the α where local-Φ profiles were recorded"):
        phi_num.local_phi(4.0, [1.0], kmax=30)
    assert phi_num.local_phi(2.5, [1.0], kmax=30).phi[0] == pytest.approx(1.0)
    assert phi_num.profile_alphas(30, profiles=rec) == [2.0, 3.0, 5.0]


# --- the conventions Φ_num depends on (issue 31) ----------------------------------------------


@pytest.fixture(scope="module")
def thin_conventions():
    """fiberlab.phi_num.conventions of the shipped records, the raw-gap columns left out."""
    return phi_num.conventions(raw_gap=False)


def test_the_shipped_table_says_its_conventions_and_carries_the_others(thin_conventions):
    """Every row names its gap, window and resolution, and its fixed-window values (thin-fiber
    gap, extrapolated and 1000 beads alone) are what the shipped records give; the records
    give the shipped Φ_num itself to its six digits."""
    t = load_table()
    assert set(phi_num.CONVENTION_COLUMNS) <= set(t.columns)
    assert (t["gap_convention"] == phi_num.GAP_CONVENTION).all()
    assert (t["window"] == phi_num.WINDOW).all() and (t["resolution"] == phi_num.RESOLUTION).all()
    assert (t["fixed_window"] == "D/D0 0.1–0.4").all()
    m = t.merge(thin_conventions, on=["alpha", "kmax"], suffixes=("", "_again"))
    assert len(m) == len(t) == 18
    for c in ("phi", "phi_1000", "phi_fixed", "phi_fixed_stderr", "phi_fixed_1000"):
        np.testing.assert_allclose(m[c], m[f"{c}_again"], rtol=1e-5, err_msg=c)
    assert (m["n_seeds"] == m["n_seeds_again"]).all()
    assert (m["n_seeds_fixed"] == m["n_runs"]).all()  # every seed has the fixed window
    assert (m["fixed_window_confirmed"] == m["fixed_window_confirmed_again"]).all()
    # the fixed window at k_max 40 rises with α (the deep one does not): 0.52 … 1.13
    fixed = curve(40)["phi_fixed"].to_numpy()
    assert np.all(np.diff(fixed[1:]) > 0) and fixed[0] < fixed[-1] / 2


def test_raw_gap_p_self_rebuilds_the_recorded_stacks(monkeypatch):
    """With σ_c set to 0 the rebuilt stack's P_self is the record's (so the rebuild is the
    recorded stack); with σ_c = 2^(1/6) it is smaller at every compressed step; another
    stack than the record's is refused."""
    p = phi_num.load_profiles()
    run = p[(p["alpha"] == 3.0) & (p["kmax"] == 40) & (p["seed"] == 1)].sort_values("step")
    raw = phi_num.raw_gap_p_self(run)
    thin = run["P_self"].to_numpy(float)
    squeezed = thin > 0
    assert squeezed.sum() >= 15 and np.all(raw[squeezed] < thin[squeezed])
    assert phi_num.SIGMA_C == pytest.approx(2 ** (1 / 6), rel=1e-15)
    from fiberlab.sim.forces import CONTACT_DIAMETER

    assert phi_num.SIGMA_C == pytest.approx(CONTACT_DIAMETER, rel=1e-12)
    monkeypatch.setattr(phi_num, "SIGMA_C", 0.0)
    same = phi_num.raw_gap_p_self(run)
    monkeypatch.undo()
    np.testing.assert_allclose(same[squeezed], thin[squeezed], rtol=1e-9)
    with pytest.raises(ValueError, match="seed 1: the rebuilt stack"):
        phi_num.raw_gap_p_self(run, system=dict(phi_num.PRODUCTION, zeta_rms=1.5))


def test_the_shipped_raw_gap_columns_are_what_the_records_give():
    """One row (α = 3, k_max 40: four stacks rebuilt) of the raw-gap columns, recomputed."""
    p = phi_num.load_profiles()
    sub = p[(p["alpha"] == 3.0) & (p["kmax"] == 40)]
    got = phi_num.conventions(sub).iloc[0]
    row = load_table().set_index(["alpha", "kmax"]).loc[(3.0, 40)]
    for c in ("phi_raw_gap", "phi_raw_gap_fixed", "phi_raw_gap_1000", "phi_raw_gap_fixed_1000",
              "phi_raw_gap_fixed_stderr"):  # fmt: skip
        assert got[c] == pytest.approx(row[c], rel=1e-5), c
    # the raw wall gap multiplies Φ: 2.7 (deep) and 2.1 (fixed) against 0.61 and 0.57
    assert got["phi_raw_gap"] > 3 * row["phi"] and got["phi_raw_gap_fixed"] > 3 * row["phi_fixed"]


def test_conventions_markdown_has_a_row_per_alpha_and_kmax(thin_conventions):
    conv = thin_conventions
    text = phi_num.conventions_markdown(conv).splitlines()
    assert len(text) == 2 + len(conv)
    assert text[0].startswith("| k_max | α | deep, thin-fiber, ∞ | 0.1–0.4, thin-fiber, ∞")
    (at3,) = [ln for ln in text if ln.startswith("| 40 | 3 |")]
    assert "(2 of 4 seeds)" in at3 and "| — |" in at3  # raw-gap columns not computed here


def test_the_convention_functions_refuse_bad_arguments_in_one_line():
    p = phi_num.load_profiles()
    with pytest.raises(ValueError, match="run lacks the column"):
        phi_num.raw_gap_p_self(p.drop(columns="P_self"))
    with pytest.raises(ValueError, match="more than one"):
        phi_num.raw_gap_p_self(p[p["kmax"] == 40].head(40))
    with pytest.raises(ValueError, match="run must be a DataFrame"):
        phi_num.raw_gap_p_self([1, 2])
    with pytest.raises(ValueError, match="profiles has no rows"):
        phi_num.conventions(p.iloc[:0])
    with pytest.raises(ValueError, match="table lacks the column"):
        phi_num.with_conventions(pd.DataFrame({"alpha": [2.0]}), conv=pd.DataFrame())
    with pytest.raises(ValueError, match="conv lacks the column"):
        phi_num.conventions_markdown(pd.DataFrame({"alpha": [2.0]}))
