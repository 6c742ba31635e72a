"""End-to-end tests of the command line on temporary experiment folders."""

import json
import shutil
import subprocess
import sys
from types import SimpleNamespace

import pytest
from helpers import DEMO, snapshot

from fiberlab.cli import _sample_line, main
from fiberlab.outputs import REPORT_MARKER, atomic_dir


def run_cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "fiberlab.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def test_version_and_help():
    r = run_cli("--version")
    assert r.returncode == 0 and r.stdout.startswith("fiberlab ")
    r = run_cli("--help")
    assert r.returncode == 0 and "run" in r.stdout and "simulate" in r.stdout


def test_usage_errors_exit_2(tmp_path):
    r = run_cli("run", tmp_path / "missing")
    assert r.returncode == 2
    assert "missing" in r.stderr and "does not exist" in r.stderr
    assert "Traceback" not in r.stderr
    empty = tmp_path / "empty"
    empty.mkdir()
    r = run_cli("run", empty)
    assert r.returncode == 2 and "no sample folders" in r.stderr
    assert run_cli("run", DEMO, "--jobs", "0").returncode == 2


def test_atomic_dir_keeps_the_old_output_on_failure(tmp_path):
    target = tmp_path / "out"
    with atomic_dir(target) as tmp:  # only a folder fiberlab wrote may be replaced
        (tmp / "report.html").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_dir(target) as tmp:
            (tmp / "report.html").write_text("half")
            raise RuntimeError("boom")
    assert (target / "report.html").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left
    with atomic_dir(target) as tmp:
        (tmp / "report.html").write_text("new")
    assert (target / "report.html").read_text() == "new"


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The README's main command on a copy of the demo plus three broken samples."""
    exp = tmp_path_factory.mktemp("exp") / "experiment"
    shutil.copytree(DEMO, exp)
    # 1. a sample.toml with a typo'd key
    bad = exp / "typo"
    shutil.copytree(DEMO / "DEN", bad)
    text = (bad / "sample.toml").read_text().replace("[compression]", "[compresion]")
    (bad / "sample.toml").write_text(text)
    # 2. a truncated photo and a log with wrong columns inside an otherwise good sample
    broken = exp / "broken"
    shutil.copytree(DEMO / "DEN", broken)
    photo = sorted((broken / "shapes").iterdir())[0]
    photo.write_bytes(photo.read_bytes()[: photo.stat().st_size // 3])
    (broken / "compression" / "stack.csv").write_text("time_s,speed\n" + "1,2\n" * 20)
    (broken / "masses.csv").write_text("mass_mg,length_mm\n1.4,200\n-1.3,200\n")
    # 3. a folder without sample.toml
    (exp / "notes").mkdir()
    out = exp.parent / "out"
    r = run_cli("run", exp, "--out", out, "--quality", "fast", "--jobs", "2")
    return r, out, json.loads((out / "results.json").read_text())


def test_demo_run_reports_good_samples_and_names_bad_files(demo_run):
    r, out, res = demo_run
    assert r.returncode == 1, r.stderr  # some samples failed, the rest is reported
    assert "Traceback" not in r.stderr
    samples = res["samples"]
    for name in ("PP1", "SW1", "DEN (DEN)"):
        s = samples[name]
        assert s["errors"] == {}, s["errors"]
        assert s["phi_exp"] > 0 and s["alpha"] > 1
        for key in (
            "alpha_stderr",
            "zeta_rms_m",
            "n_fibers",
            "kappa_J_m",
            "kappa_source",
            "rho_per_m",
            "fiber_count",
            "d0_m",
            "D0_m",
            "phi_exp_stderr",
            "skipped",
        ):
            assert key in s
    assert samples["PP1"]["kappa_source"] == "stretching" and "mu0_N" in samples["PP1"]
    assert samples["SW1"]["kappa_source"] == "oscillation" and len(samples["SW1"]["f0_Hz"]) == 3
    assert samples["DEN (DEN)"]["kappa_source"] == "config"
    # Φ_exp's error carries the spectrum's own uncertainty (a bootstrap over the fibers)
    for name in ("PP1", "SW1", "DEN (DEN)"):
        parts = samples[name]["phi_exp_stderr_parts"]
        assert parts["spectrum"] > 0 and samples[name]["phi_exp_stderr"] >= parts["spectrum"]
    assert "oscillation" in samples["PP1"]["skipped"]
    # the broken ones
    typo = samples["typo"]
    assert any("compresion" in m for m in typo["errors"].values())
    assert "DEN (broken)" in samples and "DEN (DEN)" in samples  # same name in two folders
    broken = samples["DEN (broken)"]
    assert any(k.endswith(".jpg") or k.endswith(".png") for k in broken["errors"])
    assert any("stack.csv" in k for k in broken["errors"])
    assert any(k.endswith("masses.csv") and "line 3" in v for k, v in broken["errors"].items())
    assert "alpha" in broken  # the other photos still gave a spectrum
    assert "notes: skipped (no sample.toml)" in res["notes"]


def test_demo_console_lines_give_each_value_with_its_error(demo_run):
    r, _, res = demo_run
    lines = {line.split(":")[0]: line for line in r.stdout.splitlines() if ": " in line}
    for name in ("PP1", "SW1"):  # κ measured (stretching, oscillation): shown with its error
        line, s = lines[name], res["samples"][name]
        assert line.startswith(f"{name}: ok  Φ_exp = "), line
        for symbol in ("Φ_exp", "α", "κ"):
            assert f"{symbol} = " in line and "±" in line.split(f"{symbol} = ")[1].split("  ")[0]
        assert s["alpha_verdict"] == "ok" and "(ok)" not in line
    assert "κ = " not in lines["DEN (DEN)"]  # copied from sample.toml: not a measurement


def _sample(values, name="S1", status="ok"):
    return SimpleNamespace(name=name, status=status, values=values)


def test_sample_line_rounds_each_value_to_its_error():
    line = _sample_line(_sample({
        "phi_exp": 3.95712, "phi_exp_stderr": 1.2345,
        "alpha": 3.2147, "alpha_stderr": 0.0412, "alpha_verdict": "ok",
        "kappa_J_m": 7.5123e-9, "kappa_stderr_J_m": 6.2e-10, "kappa_source": "stretching",
    }))  # fmt: skip
    assert line == "S1: ok  Φ_exp = 4.0 ± 1.2  α = 3.215 ± 0.041  κ = (7.51 ± 0.62)e-09 J·m"


def test_sample_line_says_alpha_verdict_and_missing_errors():
    withheld = _sample_line(_sample({"alpha": None, "alpha_verdict": "withheld",
                                     "alpha_withheld": "the fit spans a factor 2"}))  # fmt: skip
    assert withheld == "S1: ok  α withheld"
    doubtful = _sample_line(_sample({"alpha": 2.5, "alpha_stderr": 0.3,
                                     "alpha_verdict": "doubtful"}))  # fmt: skip
    assert doubtful == "S1: ok  α = 2.50 ± 0.30 (doubtful)"
    bare = _sample_line(_sample({"phi_exp": 3.95712, "phi_exp_stderr": None,
                                 "kappa_J_m": 4e-8, "kappa_source": "config"}))  # fmt: skip
    assert bare == "S1: ok  Φ_exp = 3.96"  # no error known: 3 significant digits; no κ


def test_synth_demo_needs_a_folder_and_refuses_one_of_the_users_files(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["synth-demo"])  # no silent default: ./sample_images is never overwritten
    assert stop.value.code == 2 and "OUT" in capsys.readouterr().err
    mine = tmp_path / "mine"
    (mine / "PP1").mkdir(parents=True)
    (mine / "PP1" / "sample.toml").write_text('name = "my own"\n')
    (mine / "notes.txt").write_text("my notes\n")
    before = snapshot(mine, dirs=True)
    assert main(["synth-demo", str(mine)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and str(mine) in err and "did not write" in err
    assert err.startswith(f"error: OUT {mine} ")  # the positional OUT, not an --out option
    assert snapshot(mine, dirs=True) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]  # nothing left beside it
    assert main(["synth-demo", ""]) == 2
    assert capsys.readouterr().err == "error: OUT is empty; give a folder\n"


def test_synth_demo_writes_a_folder_whole_and_replaces_only_its_own(tmp_path, capsys):
    demo = tmp_path / "demo"
    assert main(["synth-demo", str(demo), "--seed", "7"]) == 0
    assert str(demo) in capsys.readouterr().out
    marker = json.loads((demo / REPORT_MARKER).read_text())
    for name in ("PP1", "SW1", "DEN"):
        assert (demo / name / "sample.toml").is_file() and (demo / name / "truth.json").is_file()
        assert f"{name}/sample.toml" in marker["files"]
    assert "`fiberlab synth-demo demo --seed 7`" in (demo / "README.md").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]  # no temporary folder left
    first = snapshot(demo)
    assert main(["synth-demo", str(demo), "--seed", "7"]) == 0  # its own folder: replaced
    second = snapshot(demo)
    assert {k: v for k, v in second.items() if k != REPORT_MARKER} == {
        k: v for k, v in first.items() if k != REPORT_MARKER
    }
    (demo / "DEN" / "my_notes.txt").write_text("added by the user\n")
    assert main(["synth-demo", str(demo)]) == 2  # no longer fiberlab's alone
    assert "my_notes.txt" in capsys.readouterr().err
    assert (demo / "DEN" / "my_notes.txt").read_text() == "added by the user\n"


def test_demo_outputs_are_complete_and_self_contained(demo_run):
    _, out, res = demo_run
    html = (out / "report.html").read_text()
    assert "<img" in html and 'src="http' not in html and "<script src" not in html
    assert (out / "report.pdf").read_bytes()[:4] == b"%PDF"
    spec = (out / "PP1" / "spectrum.csv").read_text().splitlines()[0]
    assert spec == "q_per_m,z_m2,z_stderr_m2,n_fibers" or spec.startswith(
        "q_per_m,z_m2,z_stderr_m2,n_fibers,"
    )
    assert (out / "PP1" / "modes.csv").read_text().startswith("image,fiber,k,q_per_m,amplitude_m")
    assert (
        (out / "SW1" / "compression.csv")
        .read_text()
        .startswith("gap_m,D0_over_D,P_Pa,P_ref_Pa,P_self_Pa,P_tot_Pa")
    )
    cl = sorted((out / "PP1" / "centerlines").glob("*.csv"))
    assert cl and cl[0].read_text().startswith("x_px,y_px")
    assert (out / "SW1" / "oscillation.csv").exists()
    assert (out / "PP1" / "stretching.csv").exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".out.tmp")]


#: |recovered − truth| allowed at --quality fast (what this CLI run uses): 1.5× the error
#: measured with `run_experiment("sample_images", quality="fast")`, which the comments give
#: (α absolute, κ and Φ_exp relative). The same check at --quality standard, with D0, μ0, f0
#: and the relaxation laws, is tests/test_golden.py::test_demo_recovers_its_truth.
FAST_TRUTH_TOLERANCE = {
    # PP1 κ: −2.31 % since the rod law (was +1.50 %); DEN α: −0.0442 since the smoothed fit range
    # (was +0.0142; its stated error is 0.12); the others pass at their earlier values
    "PP1": {"alpha": 0.073, "kappa_J_m": 0.035, "phi_exp": 0.06},  # -0.0485, -2.31 %, -3.97 %
    "SW1": {"alpha": 0.061, "kappa_J_m": 0.00011, "phi_exp": 0.031},  # -0.0405, +0.0073 %, -2.01 %
    "DEN (DEN)": {"alpha": 0.067, "kappa_J_m": 0.0, "phi_exp": 0.017},  # -0.0442, 0, -1.10 %
}


def test_demo_recovers_its_truth(demo_run):
    _, _, res = demo_run
    problems = []
    for key, tol in FAST_TRUTH_TOLERANCE.items():
        truth = json.loads((DEMO / key.split()[0] / "truth.json").read_text())
        s = res["samples"][key]
        errors = {
            "alpha": s["alpha"] - truth["alpha"],
            "kappa_J_m": s["kappa_J_m"] / truth["kappa_J_m"] - 1,
            "phi_exp": s["phi_exp"] / truth["phi_exp"] - 1,
        }
        problems += [
            f"{key} {q}: {e:+.3g} (±{tol[q]:g})" for q, e in errors.items() if not abs(e) <= tol[q]
        ]
    assert not problems, "; ".join(problems)


def test_in_process_main_returns_exit_codes(tmp_path):
    assert main(["run", str(tmp_path / "nope")]) == 2


def test_processes_and_dask_give_the_same_results(tmp_path):
    pytest.importorskip("dask.distributed")
    from fiberlab.pipeline import run_experiment

    exp = tmp_path / "exp"
    for name in ("DEN", "SW1"):
        shutil.copytree(DEMO / name, exp / name)
    ticks = []
    serial, _ = run_experiment(exp, quality="fast", progress=lambda d, t, lab: ticks.append(d))
    assert ticks == list(range(1, 2 * 7 + 1))  # every stage of both samples
    pooled, _ = run_experiment(exp, quality="fast", jobs=2)
    dasked, _ = run_experiment(exp, quality="fast", jobs=2, scheduler="local")
    for a, b, c in zip(serial, pooled, dasked, strict=True):
        assert a.name == b.name == c.name
        for key in ("alpha", "kappa_J_m", "phi_exp"):
            assert a.values[key] == pytest.approx(b.values[key], rel=1e-12)
            assert a.values[key] == pytest.approx(c.values[key], rel=1e-12)


SIM_SWEEP = """
[sweep]
name = "cli"
seeds = [0]
jobs = 1

[system]
kind = "ref"
n_fibers = 3
n_beads = 120
n_waves = 2
d0 = 2.0
kappa = 1000.0

[protocol]
D_end_ratio = 0.6
n_steps = 2
save_snapshots = false
"""


def test_simulate_command_runs_a_sweep_and_reports_bad_keys(tmp_path):
    sweep = tmp_path / "SWEEP.toml"
    sweep.write_text(SIM_SWEEP)
    r = run_cli("simulate", sweep, "--out", tmp_path / "runs", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "runs" / "summary.csv").exists()
    sweep.write_text(SIM_SWEEP.replace("n_steps = 2", "nsteps = 2"))
    r = run_cli("simulate", sweep, "--out", tmp_path / "runs2", "--quiet")
    assert r.returncode == 2
    assert "nsteps" in r.stderr and "Traceback" not in r.stderr
