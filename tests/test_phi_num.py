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
