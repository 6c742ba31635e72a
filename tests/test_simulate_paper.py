"""pipelines/simulate_paper.py end to end on tiny stacks: every figure and table is written."""

import importlib.util
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def _load():
    spec = importlib.util.spec_from_file_location("simulate_paper",
                                                  ROOT / "pipelines" / "simulate_paper.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


TINY = dict(
    kappa=200.0,
    ref=[dict(n_fibers=2, n_beads=64, n_waves=2, d0=2.0)],
    smd=dict(n_fibers=4, n_beads=100, n_waves=5, amplitude=0.5, wavelength_spread=0.2,
             seeds=[0, 1]),
    pld=dict(n_fibers=3, n_beads=64, zeta_rms=0.8, kmin=1, kmax=4, seeds=[0, 1]),
    protocol=dict(D_end_ratio=0.2, n_steps=5),
    ref_protocol=dict(D_end_ratio=0.2, n_steps=5),
    analysis=dict(phi_range=[0.2, 1.0]),  # 5 steps: too few for the window criterion
)


def test_simulate_paper_writes_every_figure_and_table(tmp_path):
    sp = _load()
    ref_smd, pld, phi = sp.run(tmp_path, TINY, jobs=1, progress=False)
    for name in ("fig12_ref_smd.png", "fig13_spectra.png", "fig14_pld.png", "fig15_phi.png",
                 "ref_smd.csv", "smd_average.csv", "pld.csv", "phi.csv"):
        assert (tmp_path / name).stat().st_size > 0, name
    avg = pd.read_csv(tmp_path / "smd_average.csv")
    assert set(avg.columns) >= {"r", "P_mean", "P_theory", "ratio", "n_seeds"}
    assert sorted(phi.index) == sp.ALPHAS and (phi["n"] == 2).all()
    assert (phi["phi_mean"] > 0).all()
    # a rerun finds every task finished and reproduces the tables
    again, _, phi2 = sp.run(tmp_path, TINY, jobs=1, progress=False)
    pd.testing.assert_frame_equal(phi, phi2)
    pd.testing.assert_frame_equal(ref_smd.reset_index(drop=True), again.reset_index(drop=True))


def test_simulate_paper_parts_and_seeds_options(tmp_path):
    sp = _load()
    ref_smd, pld, phi = sp.run(tmp_path, TINY, jobs=1, progress=False, parts=("ref-smd",))
    assert pld is None and phi is None and not (tmp_path / "phi.csv").exists()
    assert (tmp_path / "fig12_ref_smd.png").exists()


def test_simulate_paper_rejects_bad_settings_before_running(tmp_path):
    import copy

    import pytest

    sp = _load()
    bad = copy.deepcopy(TINY)
    bad["pld"]["zeta_rms"] = 5.0  # slopes far beyond the small-slope limit
    with pytest.raises(SystemExit, match="settings rejected before running"):
        sp.run(tmp_path / "out", bad, jobs=1, progress=False)
    assert not (tmp_path / "out").exists()
