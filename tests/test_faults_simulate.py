"""`fiberlab simulate` refuses bad sweeps and arguments in one line, fast, writing nothing.

Every case runs the real command line in-process (``fiberlab.cli.main``) and checks: exit
status 2, no traceback, the key (or the problem) named in a one-line message, the output
folder neither created nor changed, and that the refusal is quick (validation only: no task
is built, nothing is allocated for it).
"""

import time

import pytest
from helpers import snapshot

import fiberlab.sim.sweep  # noqa: F401 - import (numba, pandas) outside the timed calls
from fiberlab.cli import main
from fiberlab.sim.sweep import load_sweep

BASE = """
[sweep]
seeds = [0]

[system]
kind = "ref"
n_fibers = 2
n_beads = 64
n_waves = 2
d0 = 2.0
kappa = 200.0

[protocol]
D_end_ratio = 0.5
n_steps = 3
"""


def _refused(tmp_path, capsys, text, *, extra=(), out=None, limit_s=1.0):
    """Write the sweep, run the CLI, check a clean refusal; return the one-line message."""
    path = tmp_path / "SWEEP.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "out" if out is None else out
    before = snapshot(tmp_path, dirs=True)
    capsys.readouterr()
    t0 = time.perf_counter()
    rc = main(["simulate", str(path), "--out", str(out), "--quiet", *extra])
    elapsed = time.perf_counter() - t0
    captured = capsys.readouterr()
    assert rc == 2, captured
    assert "Traceback" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), captured.err
    assert len(lines[0]) < 600  # bounded: never the whole offending value
    assert snapshot(tmp_path, dirs=True) == before  # nothing written, nothing changed
    assert elapsed < limit_s, f"refusal took {elapsed:.2f} s"
    return lines[0]


@pytest.mark.parametrize(
    "old, new, needle",
    [
        ("n_fibers = 2", "n_fibers = -3", "n_fibers"),
        ("n_beads = 64", "n_beads = 500.5", "n_beads"),
        ("D_end_ratio = 0.5", "D_end_ratio = -1", "D_end_ratio"),
        ("n_beads = 64", "n_beads = 1_000_000_000", "n_beads"),
        ("n_fibers = 2", "n_fibers = 1_000_000_000", "n_fibers"),
        ("n_steps = 3", "n_steps = 1_000_000_000", "n_steps"),
        ("n_fibers = 2", "n_fibers = true", "n_fibers"),
        ("n_waves = 2", "n_waves = 2.0", "n_waves"),
        ("kappa = 200.0", "kappa = -5.0", "kappa"),
        ("kappa = 200.0", "kappa = nan", "kappa"),
        ("d0 = 2.0", 'd0 = "2 sigma"', "d0"),
        ("d0 = 2.0", "d0 = [2.0, 2]", "d0 lists the value 2 twice"),
        ("d0 = 2.0", "d0 = [[2.0]]", "d0"),
        ("n_steps = 3", "n_steps = [3, 4]", "single value"),
        ("n_steps = 3", "n_steps = 3\nsave_snapshots = 1", "save_snapshots"),
        ("n_waves = 2", "n_waves = 16", "n_waves"),  # 4 beads per wavelength
        ("n_waves = 2\n", "", "n_waves is missing"),
        ("d0 = 2.0", "d0 = 9.0", "slope"),  # built during validation: too steep
        ("D_end_ratio = 0.5", "D_end_ratio = -0.5", "D_end_ratio"),  # walls closer than fibers
        ("seeds = [0]", "seeds = [-1]", "seeds"),
        ("seeds = [0]", 'seeds = [0]\nname = "../elsewhere"', "name"),
        ("[protocol]", "[fire]\nf_dec = 1.5\nmax_iter = 0\n[protocol]", "f_dec"),
        ("[protocol]", "[fire]\nskin = 50.0\n[protocol]", "skin"),
        ("[protocol]", "[analysis]\nphi_range = [0.4, 0.1]\n[protocol]", "phi_range"),
    ],
)
def test_bad_values_are_refused_before_anything_runs(tmp_path, capsys, old, new, needle):
    assert old in BASE
    msg = _refused(tmp_path, capsys, BASE.replace(old, new, 1))
    assert needle in msg and "SWEEP.toml" in msg


def test_pld_key_ranges(tmp_path, capsys):
    pld = BASE.replace('kind = "ref"', 'kind = "pld"').replace("n_waves = 2\nd0 = 2.0\n", "")
    for extra, needle in (
        ("alpha = 1.0\nzeta_rms = 0.5\n", "alpha"),
        ("alpha = 2.0\nzeta_rms = 0.0\n", "zeta_rms"),
        ("alpha = 2.0\nzeta_rms = 0.5\nkmin = 4\nkmax = 4\n", "kmin < kmax"),
        ("alpha = 2.0\nzeta_rms = 0.5\nkmax = 40\n", "kmax"),  # 64 beads: kmax <= 14
    ):
        msg = _refused(tmp_path, capsys, pld.replace("kappa", extra + "kappa"))
        assert needle in msg, msg


def test_a_task_too_large_for_this_machine_is_refused_in_no_time(tmp_path, capsys):
    text = BASE.replace("n_fibers = 2", "n_fibers = 100000").replace(
        "n_beads = 64", "n_beads = 1000000"
    )
    msg = _refused(tmp_path, capsys, text, limit_s=0.5)
    assert "n_fibers × n_beads" in msg and "memory" in msg


def test_too_many_tasks(tmp_path, capsys):
    text = BASE.replace('kind = "ref"', 'kind = "smd"').replace("d0 = 2.0", "amplitude = 0.5")
    text = text.replace("seeds = [0]", f"seeds = {list(range(10_000))}")
    text = text.replace("kappa = 200.0", f"kappa = {[100.0 + i for i in range(20)]}")
    assert "tasks" in _refused(tmp_path, capsys, text)


def test_unreadable_files(tmp_path, capsys):
    assert "not UTF-8 text" in _refused(tmp_path, capsys, BASE.encode() + b"# caf\xe9\n")
    deep = BASE + "[analysis]\nx = " + "[" * 1000 + "]" * 1000 + "\n"
    assert "nested too deeply" in _refused(tmp_path, capsys, deep)
    tables = BASE + "[analysis]\nx = " + "{a = " * 1000 + "1" + "}" * 1000 + "\n"
    assert "nested too deeply" in _refused(tmp_path, capsys, tables)
    assert "at most" in _refused(tmp_path, capsys, BASE + "#" * (1 << 20))
    assert "invalid TOML" in _refused(tmp_path, capsys, BASE + "n_steps = = 3\n")
    huge = BASE.replace("n_beads = 64", "n_beads = " + "9" * 5000)
    assert "invalid TOML" in _refused(tmp_path, capsys, huge)
    msg = _refused(
        tmp_path, capsys, BASE.replace("[protocol]", "[protocol]\n" + "k" * 5000 + " = 1")
    )
    assert "unknown key" in msg


def test_out_folder_of_user_files_is_left_byte_identical(tmp_path, capsys):
    mine = tmp_path / "mine"
    (mine / "sub").mkdir(parents=True)
    files = {mine / "thesis.tex": b"\\section{Results}\n", mine / "sub" / "data.bin": bytes(256)}
    for p, b in files.items():
        p.write_bytes(b)
    msg = _refused(tmp_path, capsys, BASE, out=mine)
    assert "--out" in msg and "did not write" in msg
    assert {p: p.read_bytes() for p in files} == files
    assert sorted(p.name for p in mine.rglob("*")) == ["data.bin", "sub", "thesis.tex"]


def test_out_below_a_file(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    msg = _refused(tmp_path, capsys, BASE, out=tmp_path / "afile" / "out")
    assert "is a file" in msg


def test_garbage_scheduler_is_refused_at_once(tmp_path, capsys):
    msg = _refused(tmp_path, capsys, BASE, extra=["--scheduler", "garbage"], limit_s=0.5)
    assert "--scheduler" in msg


def test_unreachable_scheduler_is_refused_within_its_timeout(tmp_path, capsys):
    pytest.importorskip("distributed")
    msg = _refused(tmp_path, capsys, BASE, extra=["--scheduler", "tcp://127.0.0.1:1"], limit_s=6.5)
    assert "tcp://127.0.0.1:1" in msg and "no Dask scheduler" in msg


def test_close_values_are_not_duplicates(tmp_path):
    path = tmp_path / "SWEEP.toml"
    path.write_text(BASE.replace("d0 = 2.0", "d0 = [2.0, 2.0000001]"))
    ids = [t["id"] for t in load_sweep(path)["tasks"]]
    assert ids == ["ref_d02", "ref_d02.0000001"]
    assert list(tmp_path.iterdir()) == [path]  # validation writes nothing


def test_exit_status_1_names_the_tasks_that_did_not_converge(tmp_path, capsys):
    path = tmp_path / "SWEEP.toml"
    text = BASE.replace("d0 = 2.0", "d0 = [2.0, 3.0]").replace(
        "[protocol]", "[fire]\nmax_iter = 5\n[protocol]"
    )
    path.write_text(text)
    rc = main(["simulate", str(path), "--out", str(tmp_path / "out"), "--jobs", "1", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1 and "partial: ref_d02" in err and "partial: ref_d03" in err
    assert "Traceback" not in err
    assert (tmp_path / "out" / "summary.csv").exists()
