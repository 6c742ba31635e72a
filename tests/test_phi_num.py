"""fiberlab.phi_num: the shipped Φ_num(α) table and its interpolation."""

import numpy as np
import pandas as pd
import pytest

from fiberlab import phi_num
from fiberlab.phi_num import curve, load_table


def _table():
    return pd.DataFrame(
        {
            "alpha": [2.0, 3.0, 4.0, 5.0, 2.0, 3.0],
            "kmax": [40, 40, 40, 40, 20, 20],
            "phi": [0.8, 1.0, np.nan, 1.2, 1.1, 1.3],
            "phi_stderr": [0.02, 0.04, np.nan, 0.05, 0.03, 0.03],
        }
    )


def test_interpolates_linearly_with_its_error():
    e = phi_num.phi_num(2.5, kmax=40, table=_table())
    assert e.value == pytest.approx(0.9) and e.stderr == pytest.approx(0.03)
    assert phi_num.phi_num(3.0, kmax=20, table=_table()).value == pytest.approx(1.3)


@pytest.mark.parametrize(
    "alpha, kmax, match",
    [
        (1.5, 40, "outside the α range"),
        (4.5, 40, "withheld at α = 4"),
        (3.5, 40, "withheld at α = 4"),
        (3.0, 30, "no Φ_num measured at k_max = 30"),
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
    t = _table().assign(verdict=["ok", "bead-limited: x", "ok", "ok", "ok", "ok"])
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
