"""SWEEP.toml parsing and sweeps in local processes."""

import importlib.util
import sys

import pandas as pd
import pytest

from fiberlab.errors import ConfigError, UsageError
from fiberlab.outputs import SWEEP_MARKER
from fiberlab.sim.sweep import load_sweep, run_sweep, task_id_value

SWEEP = """
[sweep]
name = "tiny"
seeds = [0, 1]

[system]
kind = "smd"
n_fibers = 3
n_beads = 120
n_waves = 2
amplitude = [0.5, 1.0]
kappa = 1000.0

[protocol]
D_end_ratio = 0.5
n_steps = 3

[fire]
max_iter = 50000
"""


def _write(tmp_path, text):
    p = tmp_path / "SWEEP.toml"
    p.write_text(text)
    return p


def test_expands_lists_and_seeds(tmp_path):
    cfg = load_sweep(_write(tmp_path, SWEEP))
    ids = [t["id"] for t in cfg["tasks"]]
    assert ids == [
        "smd_amplitude0.5_s0",
        "smd_amplitude0.5_s1",
        "smd_amplitude1_s0",
        "smd_amplitude1_s1",
    ]
    assert cfg["protocol"].n_steps == 3 and cfg["protocol"].fire.max_iter == 50000
    assert cfg["out_dir"] == tmp_path / "tiny-runs"


@pytest.mark.parametrize(
    "old, new, match",
    [
        ("n_steps = 3", "n_steps = 3\nnsteps = 4", "unknown key 'nsteps' in \\[protocol\\]"),
        ("[fire]", "[fires]", "unknown table"),
        ('kind = "smd"', 'kind = "smd"\nalpha = 2.0', "unknown key 'alpha' in \\[system\\]"),
        ('kind = "smd"', 'kind = "blob"', "kind must be one of"),
        ("seeds = [0, 1]", 'seeds = ["a"]', "seeds"),
        ("n_steps = 3", "n_steps = 0", "n_steps"),
        ("n_steps = 3", "n_steps = 3\nf_tol_rel = 0", "f_tol_rel"),
        ("max_iter = 50000", "max_iter = 50000\ncolour = 1", "unknown key 'colour' in \\[fire\\]"),
    ],
)
def test_bad_keys_raise_config_error(tmp_path, old, new, match):
    p = _write(tmp_path, SWEEP.replace(old, new))
    with pytest.raises(ConfigError, match=match) as exc:
        load_sweep(p)
    assert exc.value.path == p


def test_task_ids_are_unique_and_keep_the_old_form():
    # :g when it reads back exactly (the ids of every sweep written so far), else repr
    assert [task_id_value(v) for v in (2.0, 0.5, 3.5, 1e-05, 1000.0, 7)] == [
        "2", "0.5", "3.5", "1e-05", "1000", "7",
    ]  # fmt: skip
    assert task_id_value(2.0000001) == "2.0000001"
    assert task_id_value(0.1234567) == "0.1234567"
    for a, b in ((2.0, 2.0000001), (1 / 3, 0.333333), (1e-7, 1.0000001e-7)):
        assert task_id_value(a) != task_id_value(b)


def test_close_values_are_distinct_tasks(tmp_path):
    cfg = load_sweep(_write(tmp_path, SWEEP.replace("amplitude = [0.5, 1.0]",
                                                    "amplitude = [1.0, 1.0000001]")))  # fmt: skip
    ids = [t["id"] for t in cfg["tasks"]]
    assert ids[:2] == ["smd_amplitude1_s0", "smd_amplitude1_s1"]
    assert ids[2:] == ["smd_amplitude1.0000001_s0", "smd_amplitude1.0000001_s1"]


def test_sweep_runs_and_rerun_skips(tmp_path):
    p = _write(tmp_path, SWEEP)
    out = tmp_path / "out"
    s1 = run_sweep(p, out_dir=out, jobs=2, progress=False)
    assert len(s1) == 4 and (s1["status"] == "converged").all()
    assert (out / "summary.csv").exists() and (out / "summary.png").stat().st_size > 1000
    assert (out / SWEEP_MARKER).is_file()
    assert not [p for p in out.rglob("*.tmp")]  # atomic writes leave no temporary files
    assert not s1["skipped"].any()
    s2 = run_sweep(p, out_dir=out, jobs=1, progress=False)
    assert s2["skipped"].all()
    pd.testing.assert_series_equal(s1["iterations"], s2["iterations"])
    per_task = pd.read_csv(out / "tasks" / "smd_amplitude1_s0" / "compare.csv")
    assert {"P2d", "P_theory", "ratio"} <= set(per_task.columns)


def test_dask_scheduler_without_dask_is_a_clear_error(tmp_path, monkeypatch):
    # a None entry in sys.modules makes the import fail exactly as if dask were absent
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    p = _write(tmp_path, SWEEP)
    with pytest.raises(UsageError, match="needs dask.distributed"):
        run_sweep(p, out_dir=tmp_path / "o", scheduler="tcp://127.0.0.1:8786", progress=False)
    assert not (tmp_path / "o").exists()  # refused before anything was written


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="needs dask")
def test_dask_local_cluster_matches_local_processes(tmp_path):
    p = _write(tmp_path, SWEEP.replace("seeds = [0, 1]", "seeds = [0]"))
    s_dask = run_sweep(p, out_dir=tmp_path / "dask", scheduler="local", progress=False)
    s_proc = run_sweep(p, out_dir=tmp_path / "proc", jobs=1, progress=False)
    assert (s_dask["status"] == "converged").all()
    assert s_dask["task"].tolist() == s_proc["task"].tolist()
    pd.testing.assert_series_equal(s_dask["iterations"], s_proc["iterations"])
    assert (tmp_path / "dask" / "tasks" / "smd_amplitude1_s0" / "final.npz").exists()


def test_folder_written_before_the_marker_is_resumed(tmp_path):
    p = _write(tmp_path, SWEEP.replace("seeds = [0, 1]", "seeds = [0]"))
    out = tmp_path / "out"
    run_sweep(p, out_dir=out, jobs=1, progress=False)
    (out / SWEEP_MARKER).unlink()  # as an older fiberlab left it
    s2 = run_sweep(p, out_dir=out, jobs=1, progress=False)
    assert s2["skipped"].all() and (out / SWEEP_MARKER).is_file()
    # with a file of the user's in it, it is no longer recognisably fiberlab's
    (out / SWEEP_MARKER).unlink()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="did not write"):
        run_sweep(p, out_dir=out, jobs=1, progress=False)
    assert (out / "notes.txt").read_text() == "mine"


def test_a_failing_task_is_an_error_row_not_a_lost_sweep(tmp_path, monkeypatch):
    import fiberlab.sim.protocol as protocol

    def boom(*a, **k):
        raise MemoryError("simulated")

    monkeypatch.setattr(protocol, "run_compression", boom)
    p = _write(tmp_path, SWEEP.replace("seeds = [0, 1]", "seeds = [0]"))
    s = run_sweep(p, out_dir=tmp_path / "out", jobs=1, progress=False)
    assert (s["status"] == "error").all()
    assert s["error"].str.contains("MemoryError").all()
    assert (tmp_path / "out" / "summary.csv").exists()


def test_long_sweep_gives_one_note_and_is_not_refused(tmp_path, capsys):
    from fiberlab.sim.sweep import _time_note

    text = SWEEP.replace("n_fibers = 3", "n_fibers = 50").replace("n_beads = 120", "n_beads = 2000")
    text = text.replace("n_waves = 2", "n_waves = 20").replace("n_steps = 3", "n_steps = 300")
    p = _write(tmp_path, text)
    cfg = load_sweep(p)
    assert len(cfg["tasks"]) == 4 and cfg["task_bytes"] > 300 * 2**20
    _time_note(cfg, 2, p)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "estimated" in err and "max_iter" in err
    _time_note(load_sweep(_write(tmp_path, SWEEP)), 2, p)  # a small sweep: silent
    assert capsys.readouterr().err == ""


def test_summary_figure_leaves_the_backend_alone(tmp_path, monkeypatch):
    # a notebook's backend must survive a sweep: no matplotlib.use, no pyplot
    import sys

    import matplotlib

    from fiberlab.sim.sweep import _summary_figure

    def refuse(*args, **kwargs):
        raise AssertionError("the sweep switched the matplotlib backend")

    monkeypatch.setattr(matplotlib, "use", refuse)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)  # importing it fails
    summary = pd.DataFrame(
        {"task": ["a", "b"], "status": ["converged"] * 2, "alpha": [2.0, 3.0], "phi": [0.5, 0.7]}
    )
    _summary_figure(summary, tmp_path / "summary.png")
    assert (tmp_path / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


PLD_SWEEP = """
[sweep]
name = "pld"
seeds = [0]

[system]
kind = "pld"
n_fibers = 4
n_beads = 128
alpha = 3.0
zeta_rms = 1.0
kmax = 8
kappa = 1000.0

[protocol]
D_end_ratio = 0.1
n_steps = 8
save_snapshots = false

[fire]
max_iter = 100000
"""


@pytest.mark.parametrize(
    "analysis, match",
    [
        ("phi_range = [0.4, 0.1]", "phi_range must be two increasing"),
        ("phi_range = [0.1, 0.4]\nmin_gap = 1.0", "phi_range fixes the window; min_gap"),
        ("max_rms_log = 0", "max_rms_log must be a number in"),
        ("min_points = 2.5", "min_points must be an integer"),
        ("min_gap = -1", "min_gap must be a number in"),
        ("width = 3", "unknown key 'width' in \\[analysis\\]"),
    ],
)
def test_bad_analysis_keys(tmp_path, analysis, match):
    with pytest.raises(ConfigError, match=match):
        load_sweep(_write(tmp_path, PLD_SWEEP + "\n[analysis]\n" + analysis + "\n"))


def test_pld_task_records_its_window_and_draws_its_profile(tmp_path):
    from fiberlab.sim.analysis import PhiWindow

    p = _write(tmp_path, PLD_SWEEP + "\n[analysis]\nmax_rms_log = 0.3\nmin_gap = 0.2\n")
    assert load_sweep(p)["phi_window"] == PhiWindow(max_rms_log=0.3, min_gap=0.2)
    s = run_sweep(p, out_dir=tmp_path / "out", jobs=1, progress=False)
    row = s.iloc[0]
    assert row["phi_window"] == "widest window with rms ln P ≤ 0.3, d ≥ 0.2 σ, ≥ 4 steps"
    assert row["phi_rms_log"] <= 0.3 and row["phi_n_points"] >= 4 and row["phi_d_lo"] >= 0.2
    assert row["phi_D_over_D0_lo"] < row["phi_D_over_D0_hi"]
    task = tmp_path / "out" / "tasks" / row["task"]
    assert (task / "phi_profile.png").read_bytes()[:4] == b"\x89PNG"
    t = pd.read_csv(task / "compare.csv")
    conv = t[(t["status"] == "converged") & (t["P_self"] > 0)]
    assert conv["phi_local"].notna().all()
    # a criterion no run can meet: Φ withheld with the reason, the profile still drawn
    q = _write(tmp_path, PLD_SWEEP + "\n[analysis]\nmax_rms_log = 0.001\nmin_points = 9\n")
    w = run_sweep(q, out_dir=tmp_path / "out2", jobs=1, progress=False).iloc[0]
    assert pd.isna(w.get("phi")) and "no mean-field window" in w["phi_withheld"]
    assert (tmp_path / "out2" / "tasks" / w["task"] / "phi_profile.png").exists()


def test_a_sweep_of_another_system_leaves_the_folder_alone(tmp_path):
    """Running a different sweep into a folder whose task folders hold other runs is refused
    in one line, and the folder's summary.csv (and every task) stays as it was."""
    from fiberlab.errors import UsageError

    one = SWEEP.replace("amplitude = [0.5, 1.0]", "amplitude = 0.5").replace("[0, 1]", "[0]")
    out = tmp_path / "out"
    run_sweep(_write(tmp_path, one), out_dir=out, jobs=1, progress=False)
    before = (out / "summary.csv").read_bytes()
    tasks = sorted(p.name for p in (out / "tasks").iterdir())
    # same task ids, another system, and one task more: refused before anything runs
    other = one.replace("kappa = 1000.0", "kappa = 1200.0").replace("[0]", "[0, 1]")
    with pytest.raises(UsageError, match="holds runs of a different sweep") as exc:
        run_sweep(_write(tmp_path, other), out_dir=out, jobs=1, progress=False)
    assert "\n" not in str(exc.value) and "nothing was run" in str(exc.value)
    assert (out / "summary.csv").read_bytes() == before
    assert sorted(p.name for p in (out / "tasks").iterdir()) == tasks
