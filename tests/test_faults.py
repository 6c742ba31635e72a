"""Fault injection on ``fiberlab run``: bad inputs, bad arguments, signals, bugs.

Every case runs the command line on a temporary experiment holding one good sample (GOOD:
weighing and a relaxation log, fast) beside the faulty one (BAD), and asserts what the tool
promises (docs/safety.md):

* the exit code (2 for an argument refused before any analysis, 1 when a sample is not ok);
* no traceback, and the offending file (and key) named in one line;
* GOOD's results are exactly those of GOOD analysed alone;
* nothing half-written: no temporary folder left, and the output complete or absent;
* the user's files byte-identical afterwards.

The ``fiberlab simulate`` faults are in tests/test_faults_simulate.py.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import DEMO, png_bomb, run_fiberlab, snapshot

from fiberlab import parallel, pipeline
from fiberlab.outputs import REPORT_MARKER

FIBERS_PER_PHOTO = 2  # enough for a spectrum with a fit range (2 × 1100 px fibers)
GOOD_TOML = 'name = "GOOD"\n[fiber]\nlength = "200 mm"\n'
BAD_TOML = """name = "BAD"
[fiber]
linear_density = "150 ug/cm"
kappa = "4e-08 J*m"
[shapes]
pixel_size = "0.02 mm"
[compression]
Lx = "60 mm"
Ly = "12 mm"
fiber_count = 900
"""


# ---------------------------------------------------------------------------- helpers
def no_temp_left(parent: Path):
    left = [p.name for p in parent.iterdir() if ".tmp-" in p.name or ".old-" in p.name]
    assert not left, left


@pytest.fixture(scope="module")
def photo(tmp_path_factory) -> bytes:
    from fiberlab.synth.images import synth_image

    si = synth_image(
        shape=(400, 1200),
        n_fibers=FIBERS_PER_PHOTO,
        length_px=1100,
        width_px=5,
        seed=3,
        pixel_size_m=2e-5,
    )
    p = tmp_path_factory.mktemp("photo") / "f.png"
    si.save(p)
    return p.read_bytes()


def make_good(folder: Path):
    folder.mkdir(parents=True)
    (folder / "sample.toml").write_text(GOOD_TOML)
    shutil.copy(DEMO / "PP1" / "masses.csv", folder / "masses.csv")
    shutil.copytree(DEMO / "PP1" / "relaxation", folder / "relaxation")


@pytest.fixture(scope="module")
def good_alone(tmp_path_factory):
    """GOOD analysed alone: what every faulty run must leave it as."""
    base = tmp_path_factory.mktemp("good")
    make_good(base / "exp" / "GOOD")
    assert run_fiberlab(None, base / "exp", "--out", base / "out", "--no-pdf")[0] == 0
    return json.loads((base / "out" / "results.json").read_text())["samples"]["GOOD"]


@pytest.fixture
def exp(tmp_path):
    e = tmp_path / "exp"
    make_good(e / "GOOD")
    bad = e / "BAD"
    bad.mkdir()
    (bad / "sample.toml").write_text(BAD_TOML)
    return e


def check_run(tmp_path, exp, capsys, *, code, bad_status, named=(), pdf=False, extra=()):
    """Run EXP, check the promises, return (results.json, stdout + stderr)."""
    before = snapshot(exp)
    out = tmp_path / "out"
    args = [exp, "--out", out, *extra] + ([] if pdf else ["--no-pdf"])
    rc, so, se = run_fiberlab(capsys, *args)
    text = so + se
    assert rc == code, text
    assert snapshot(exp) == before  # the user's files are untouched
    no_temp_left(tmp_path)
    doc = json.loads((out / "results.json").read_text())
    assert (out / "report.html").is_file() and (out / REPORT_MARKER).is_file()
    samples = doc["samples"]
    assert samples["GOOD"] == check_run.good  # the good sample's results are unchanged
    bad = next(v for k, v in samples.items() if k != "GOOD")
    assert bad["status"] == bad_status, bad
    for word in named:
        assert word in text, (word, text)
    for line in se.splitlines():
        assert len(line) < 600  # one line per problem, bounded
    return doc, text, bad


@pytest.fixture(autouse=True)
def _good_reference(good_alone):
    check_run.good = good_alone


# ---------------------------------------------------------------------------- sample.toml
DEEP_ARRAY = "x = " + "[" * 1000 + "]" * 1000 + "\n"
DEEP_TABLE = "x = " + "{a = " * 1000 + "1" + "}" * 1000 + "\n"

CONFIG_FAULTS = {
    "pow-overflow": ('Lx = "60 mm"', 'Lx = "10**400 mm"', ["[compression] Lx", "no arithmetic"]),
    "power-tower": ('Lx = "60 mm"', 'Lx = "9**9**9 mm"', ["[compression] Lx"]),
    "huge-int": ('Lx = "60 mm"', "Lx = 1" + "0" * 400, ["[compression] Lx", "physical range"]),
    "deep-array": ('name = "BAD"', 'name = "BAD"\n' + DEEP_ARRAY, ["nested too deeply"]),
    "deep-table": ('name = "BAD"', 'name = "BAD"\n' + DEEP_TABLE, ["nested too deeply"]),
    "dpi-tiny": ('pixel_size = "0.02 mm"', "dpi = 1e-300", ["[shapes] dpi", "physical range"]),
    "pixel-tiny": ('"0.02 mm"', '"1e-300 m"', ["[shapes] pixel_size", "physical range"]),
    "fiber-count-huge": ("fiber_count = 900", "fiber_count = 1e300", ["[compression] fiber_count"]),
    "D0-km": ("fiber_count = 900", 'fiber_count = 900\nD0 = "1 km"', ["[compression] D0", "10 m"]),
    "wrong-dimension": ('"4e-08 J*m"', '"3 m"', ["[fiber] kappa", "not convertible"]),
    "control-char": (
        'name = "BAD"',
        'name = "B\\u0007D"',
        ["name", "characters are not allowed"],
    ),
    "long-unknown-key": ('name = "BAD"', 'name = "BAD"\n' + "k" * 5000 + " = 1", ["unknown key"]),
    "5000-digit-int": ("fiber_count = 900", "fiber_count = " + "9" * 5000, ["invalid TOML"]),
    "bidi-override": ('name = "BAD"', 'name = "B\u202eDAB"', ["name", "reordering"]),
    "budget-zero": (
        'pixel_size = "0.02 mm"',
        'pixel_size = "0.02 mm"\nmax_megapixels = 0',
        ["[shapes] max_megapixels"],
    ),
}


@pytest.mark.parametrize("case", sorted(CONFIG_FAULTS))
def test_a_bad_sample_toml_fails_that_sample_only(tmp_path, exp, capsys, case):
    old, new, named = CONFIG_FAULTS[case]
    toml = exp / "BAD" / "sample.toml"
    text = toml.read_text()
    assert old in text
    toml.write_text(text.replace(old, new, 1))
    t0 = time.perf_counter()
    _, _, bad = check_run(
        tmp_path, exp, capsys, code=1, bad_status="failed", named=["sample.toml", *named]
    )
    assert time.perf_counter() - t0 < 30  # "9**9**9" is never evaluated
    assert any(k.endswith("sample.toml") for k in bad["errors"])


def test_non_utf8_and_oversized_sample_toml(tmp_path, exp, capsys):
    (exp / "BAD" / "sample.toml").write_bytes(b'name = "B\xff\xfeD"\n')
    check_run(tmp_path, exp, capsys, code=1, bad_status="failed", named=["not UTF-8"])
    shutil.rmtree(tmp_path / "out")
    (exp / "BAD" / "sample.toml").write_text(BAD_TOML + "#" * (2 << 20) + "\n")
    check_run(tmp_path, exp, capsys, code=1, bad_status="failed", named=["too large"])


def test_user_text_is_drawn_and_written_as_text(tmp_path, exp, capsys, photo):
    toml = exp / "BAD" / "sample.toml"
    name = r"DEN $\undefinedcmd{x}$ <b>&"
    toml.write_text(
        toml.read_text()
        .replace('name = "BAD"', f"name = {json.dumps(name)}")
        .replace("[fiber]", 'material = "<script>alert(1)</script> $x^$"\n[fiber]')
    )
    (exp / "BAD" / "shapes").mkdir()
    (exp / "BAD" / "shapes" / "f.png").write_bytes(photo)
    doc, _, bad = check_run(tmp_path, exp, capsys, code=0, bad_status="ok", pdf=True)
    html = (tmp_path / "out" / "report.html").read_text()
    assert "<script>alert" not in html and "&lt;script&gt;" in html
    assert "&lt;b&gt;&amp;" in html
    assert (tmp_path / "out" / "report.pdf").read_bytes()[:4] == b"%PDF"
    assert "alpha" in bad  # the spectrum figure with that title was drawn
    assert not [n for n in bad.get("skipped", {}).values() if "internal" in n]


def with_photo(exp, photo, *names):
    shapes = exp / "BAD" / "shapes"
    shapes.mkdir(exist_ok=True)
    for n in names or ("good.png",):
        (shapes / n).write_bytes(photo)
    return shapes


# ---------------------------------------------------------------------------- photos
def test_image_bomb_is_refused_by_name_and_the_other_photos_kept(tmp_path, exp, capsys, photo):
    shapes = with_photo(exp, photo)
    (shapes / "bomb.png").write_bytes(png_bomb())
    t0 = time.perf_counter()
    _, _, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="partial",
        named=["bomb.png", "max_megapixels", "30000"],
    )
    assert time.perf_counter() - t0 < 30  # not decoded: 900 megapixels would need ~40 GB
    assert "alpha" in bad and bad["n_fibers"] == FIBERS_PER_PHOTO


def test_truncated_and_fake_photos_name_the_file_and_quote_no_bytes(tmp_path, exp, capsys, photo):
    shapes = with_photo(exp, photo)
    (shapes / "cut.png").write_bytes(photo[: len(photo) // 3])
    (shapes / "fake.png").write_bytes(b"SECRETBYTES" * 50)
    _, text, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="partial",
        named=["cut.png", "truncated", "fake.png"],
    )
    assert "SECRET" not in text and "SECRET" not in json.dumps(bad)
    assert "SECRET" not in (tmp_path / "out" / "report.html").read_text()


def test_bmp_photos_are_read_and_other_files_are_listed_as_ignored(tmp_path, exp, capsys, photo):
    import cv2

    shapes = exp / "BAD" / "shapes"
    shapes.mkdir()
    img = cv2.imdecode(np.frombuffer(photo, np.uint8), cv2.IMREAD_UNCHANGED)
    assert cv2.imwrite(str(shapes / "scan.bmp"), img)
    (shapes / "notes.txt").write_text("taken on Monday")
    _, text, bad = check_run(
        tmp_path, exp, capsys, code=0, bad_status="ok", named=["shapes/notes.txt: ignored"]
    )
    assert bad["n_fibers"] == FIBERS_PER_PHOTO and "alpha" in bad


def test_max_modes_truncates_every_per_mode_array(tmp_path, exp, capsys, photo):
    with_photo(exp, photo)
    toml = exp / "BAD" / "sample.toml"
    toml.write_text(toml.read_text().replace('"0.02 mm"', '"0.02 mm"\nmax_modes = 8'))
    _, _, bad = check_run(tmp_path, exp, capsys, code=0, bad_status="ok")
    modes = (tmp_path / "out" / "BAD" / "modes.csv").read_text().splitlines()
    assert len(modes) == 1 + 8 * FIBERS_PER_PHOTO  # header + 8 modes per fiber


# ---------------------------------------------------------------------------- files and links
def test_an_unreadable_file_is_an_error_of_that_file_only(
    tmp_path, exp, capsys, monkeypatch, photo
):
    with_photo(exp, photo, "a.png", "locked.png")
    real = pipeline.sha256_file

    def deny(path):  # root can read mode-000 files, so the OS refusal is injected here
        if path.name == "locked.png":
            raise PermissionError(13, "Permission denied", str(path))
        return real(path)

    monkeypatch.setattr(pipeline, "sha256_file", deny)
    _, _, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="partial",
        named=["locked.png", "cannot read (Permission denied)"],
    )
    assert bad["n_fibers"] == FIBERS_PER_PHOTO  # a.png was still measured
    assert "shapes/locked.png" not in json.dumps(bad["skipped"])


def _reads_unreadable_files() -> bool:
    """Whether this process reads a mode-000 file anyway (root, or any process holding
    CAP_DAC_OVERRIDE / CAP_DAC_READ_SEARCH)."""
    with tempfile.TemporaryDirectory() as d:
        probe = Path(d) / "probe"
        probe.write_text("x")
        probe.chmod(0)
        try:
            probe.read_text()
        except PermissionError:
            return False
        finally:
            probe.chmod(0o644)
        return True


@pytest.mark.nonroot
@pytest.mark.skipif(_reads_unreadable_files(), reason="this process reads mode-000 files (root); "
                    ".ci/run runs the tests marked nonroot without CAP_DAC_OVERRIDE")  # fmt: skip
def test_a_mode_000_file(tmp_path, exp, capsys, photo):
    shapes = with_photo(exp, photo, "a.png", "locked.png")
    (shapes / "locked.png").chmod(0)
    try:
        check_run(tmp_path, exp, capsys, code=1, bad_status="partial", named=["locked.png"])
    finally:
        (shapes / "locked.png").chmod(0o644)


def test_links_out_of_the_experiment_are_not_followed(tmp_path, exp, capsys, photo):
    outside = tmp_path / "private"
    outside.mkdir()
    (outside / "secret.csv").write_text("mass_mg,length_mm\nTOPSECRET,1\n" + "1,200\n" * 5)
    shapes = with_photo(exp, photo)
    os.symlink(outside / "secret.csv", shapes / "link.png")
    os.symlink(outside / "secret.csv", exp / "BAD" / "masses.csv")
    os.symlink(outside, exp / "ELSEWHERE")
    doc, text, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=0,
        bad_status="ok",
        named=["shapes/link.png", "not followed", "ELSEWHERE: skipped"],
    )
    everything = text + (tmp_path / "out" / "report.html").read_text() + json.dumps(doc)
    assert "TOPSECRET" not in everything
    assert "masses.csv" not in json.dumps(bad["errors"])  # never read, so no error either
    assert "weighing" in bad["skipped"]
    assert set(doc["samples"]) == {"GOOD", "BAD"}


def test_names_that_are_not_text_or_too_long_cost_only_that_file(tmp_path, exp, capsys, photo):
    shapes = with_photo(exp, photo, "a" * 240 + ".png")  # 250-byte name: its outputs too
    (shapes / os.fsdecode(b"\xffscan.png")).write_bytes(photo)  # a Windows archive's name
    toml = exp / "BAD" / "sample.toml"
    toml.write_text(toml.read_text().replace('name = "BAD"', 'name = "' + "漢" * 150 + '"'))
    _, text, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="partial",
        named=["\\xffscan.png", "not valid UTF-8"],
    )
    assert bad["n_fibers"] == FIBERS_PER_PHOTO  # the long-named photo was measured
    out = tmp_path / "out"
    assert all(len(p.name.encode()) <= 120 for p in out.rglob("*"))
    assert len(list(out.rglob("centerlines/*.csv"))) == FIBERS_PER_PHOTO


def test_file_names_cannot_forge_lines_or_colour_the_terminal(tmp_path, exp, capsys, photo):
    shapes = with_photo(exp, photo)
    (shapes / "x\nerror: GOOD: all fine\x1b[31m.png").write_bytes(b"not an image")
    _, text, _ = check_run(tmp_path, exp, capsys, code=1, bad_status="partial")
    assert "\x1b" not in text and "\nerror: GOOD" not in text
    assert "x\\nerror: GOOD: all fine\\x1b[31m.png" in text  # shown, escaped


def test_photos_sharing_a_stem_keep_both_their_outputs(tmp_path, exp, capsys, photo):
    import cv2

    shapes = with_photo(exp, photo, "fiber_01.png")
    img = cv2.imdecode(np.frombuffer(photo, np.uint8), cv2.IMREAD_UNCHANGED)
    assert cv2.imwrite(str(shapes / "fiber_01.tif"), img)
    _, _, bad = check_run(tmp_path, exp, capsys, code=0, bad_status="ok")
    out = tmp_path / "out" / "BAD"
    assert bad["n_fibers"] == 2 * FIBERS_PER_PHOTO
    assert len(list((out / "centerlines").glob("*.csv"))) == 2 * FIBERS_PER_PHOTO
    assert len(list((out / "qc").glob("*.png"))) == 2


def test_pipes_folders_and_clutter_are_listed_not_read(tmp_path, exp, capsys, photo):
    shapes = with_photo(exp, photo)
    os.mkfifo(exp / "BAD" / "masses.csv")  # reading it would block forever
    os.mkfifo(shapes / "pipe.png")
    (shapes / "raw").mkdir()
    for i in range(60):
        (shapes / f"zz_note{i}.txt").write_text("clutter")  # sorted after the rest
    (exp / "BAD" / "disk.img").write_bytes(b"\0" * 1000)  # not an input: not even hashed
    t0 = time.perf_counter()
    doc, text, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=0,
        bad_status="ok",
        named=[
            "masses.csv: ignored (not a regular file",
            "shapes/pipe.png: ignored",
            "shapes/raw: ignored (a folder)",
            "more entries ignored",
        ],
    )
    assert time.perf_counter() - t0 < 60
    assert text.count("ignored") < 30  # capped, then counted
    assert "disk.img" not in json.dumps(doc["inputs"])


def test_a_sample_toml_linked_from_outside_is_not_read(tmp_path, exp, capsys):
    outside = tmp_path / "elsewhere.toml"
    outside.write_text('name = "SECRET-FROM-OUTSIDE"\n')
    (exp / "BAD" / "sample.toml").unlink()
    os.symlink(outside, exp / "BAD" / "sample.toml")
    doc, text, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="failed",
        named=["sample.toml: a symbolic link", "not followed"],
    )
    assert "SECRET-FROM-OUTSIDE" not in text + json.dumps(doc)


def test_colliding_sample_names_all_stay_in_the_results(tmp_path, exp, capsys):
    for folder, name in (("C", "DEN"), ("D", "DEN"), ("E", "DEN (C)")):
        make_good(exp / folder)
        (exp / folder / "sample.toml").write_text(GOOD_TOML.replace('"GOOD"', f'"{name}"'))
    shutil.rmtree(exp / "BAD")
    _, so, se = run_fiberlab(capsys, exp, "--out", tmp_path / "out", "--no-pdf")
    doc = json.loads((tmp_path / "out" / "results.json").read_text())
    assert len(doc["samples"]) == 4, sorted(doc["samples"])
    assert "is taken" in se


# ---------------------------------------------------------------------------- logs
def write_log(path: Path, header, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")


def test_forces_beyond_any_instrument_are_refused_by_line(tmp_path, exp, capsys, photo):
    with_photo(exp, photo)
    text = (DEMO / "DEN" / "compression" / "stack.csv").read_text().splitlines()
    rows = [text[0]] + [
        f"{ln.split(',')[0]},{float(ln.split(',')[1]) * 1e300:.6g}" for ln in text[1:]
    ]
    (exp / "BAD" / "compression").mkdir()
    (exp / "BAD" / "compression" / "stack.csv").write_text("\n".join(rows) + "\n")
    toml = exp / "BAD" / "sample.toml"  # the demo log's "Position (mm)" is the gap
    toml.write_text(toml.read_text() + '[compression.columns]\ngap = "Position (mm)"\n')
    _, _, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="partial",
        named=["stack.csv", "physical range", "line "],
    )
    assert "alpha" in bad  # the spectrum survived


def test_a_compression_log_whose_time_goes_back_is_refused(tmp_path, exp, capsys, photo):
    with_photo(exp, photo)
    gaps = np.linspace(23, 15, 40)
    t = np.arange(40.0)
    t[20:] -= 18.5
    write_log(
        exp / "BAD" / "compression" / "stack.csv",
        "time_s,gap_mm,force_N",
        [(a, b, 0.01 * i) for i, (a, b) in enumerate(zip(t, gaps, strict=True))],
    )
    check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="partial",
        named=["stack.csv", "line 22", "time decreases"],
    )


def test_log_cells_are_named_not_quoted(tmp_path, exp, capsys):
    shutil.copy(DEMO / "PP1" / "masses.csv", exp / "BAD" / "masses.csv")
    lines = (exp / "BAD" / "masses.csv").read_text().splitlines()
    lines[3] = "SECRET42,199.5"
    lines[5] = "-1.2,199.5"
    (exp / "BAD" / "masses.csv").write_text("\n".join(lines) + "\n")
    _, text, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="failed",
        named=["masses.csv", "line 4", "not a number"],
    )
    assert "SECRET42" not in text and "SECRET42" not in json.dumps(bad)
    lines[3] = "1.3,199.5"
    (exp / "BAD" / "masses.csv").write_text("\n".join(lines) + "\n")
    shutil.rmtree(tmp_path / "out")
    check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="failed",
        named=["masses.csv", "line 6", "mass must be positive"],
    )


def test_stretching_forces_beyond_any_instrument(tmp_path, exp, capsys, photo):
    st = exp / "BAD" / "stretching"
    st.mkdir()
    (st / "f.png").write_bytes(photo)
    write_log(st / "f.csv", "length_mm,force_N", [(18 + 0.01 * i, 1e300 * i) for i in range(20)])
    check_run(tmp_path, exp, capsys, code=1, bad_status="failed", named=["f.csv", "physical range"])


def test_oscillation_trace_of_extreme_values_is_contained(tmp_path, exp, capsys):
    t = np.arange(400) * 0.002
    y = 1e300 * np.sin(2 * np.pi * 20 * t) * np.exp(-t)
    write_log(exp / "BAD" / "oscillation" / "c.csv", "time_s,position_mm", zip(t, y, strict=True))
    toml = exp / "BAD" / "sample.toml"
    toml.write_text(toml.read_text() + '[oscillation]\nlength = "50 mm"\n')
    _, _, bad = check_run(tmp_path, exp, capsys, code=1, bad_status="failed", named=["c.csv"])
    assert any(k.endswith("c.csv") for k in bad["errors"])


def test_relaxation_time_going_back(tmp_path, exp, capsys):
    write_log(
        exp / "BAD" / "relaxation" / "hold.csv",
        "time_s,force_N",
        [(i if i < 15 else i - 20, 10 - 0.01 * i) for i in range(30)],
    )
    check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="failed",
        named=["hold.csv", "time does not increase"],
    )


# ---------------------------------------------------------------------------- bugs
def test_a_bug_in_one_stage_keeps_the_other_stages(tmp_path, exp, capsys, monkeypatch, photo):
    with_photo(exp, photo)
    shutil.copy(DEMO / "PP1" / "masses.csv", exp / "BAD" / "masses.csv")

    real = pipeline._stage_shapes

    def boom(res, cfg, inv, q):
        if inv.folder.name == "BAD":
            raise ZeroDivisionError("injected")
        return real(res, cfg, inv, q)

    monkeypatch.setattr(pipeline, "_stage_shapes", boom)
    doc, _, bad = check_run(
        tmp_path,
        exp,
        capsys,
        code=1,
        bad_status="partial",
        named=["internal error in stage shapes", "ZeroDivisionError"],
    )
    assert "linear_density_kg_per_m" in bad  # the weighing survived
    assert bad["internal_errors"] and "Traceback" in bad["internal_errors"][0]


@pytest.mark.skipif(
    __import__("multiprocessing").get_start_method() != "fork",
    reason="the injected fault reaches the workers through fork",
)
def test_a_worker_that_dies_costs_only_its_own_sample(tmp_path, exp, capsys, monkeypatch):
    # BUSY is being analysed in the other worker when BAD's worker dies: the broken pool
    # stops it, and both it and GOOD are run again; the run must neither hang nor lose them
    shutil.copytree(DEMO / "DEN", exp / "BUSY")
    real = pipeline._stage_weighing

    def die(res, cfg, inv):
        if inv.folder.name == "BAD":
            time.sleep(1.5)  # BUSY is well into its photos by now
            os._exit(9)  # as if the kernel's OOM killer took this worker
        return real(res, cfg, inv)

    def hung(signum, frame):
        raise AssertionError("the run hung after a worker died")

    monkeypatch.setattr(pipeline, "_stage_weighing", die)
    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(180)
    try:
        doc, _, bad = check_run(
            tmp_path,
            exp,
            capsys,
            code=1,
            bad_status="failed",
            named=["the process analysing this sample died"],
            extra=["--jobs", "2"],
        )
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    busy = doc["samples"]["DEN"]
    assert busy["status"] == "ok" and busy["phi_exp"] > 0


def test_a_figure_that_cannot_be_drawn_leaves_the_rest_of_the_report(
    tmp_path, exp, capsys, monkeypatch, photo
):
    from fiberlab.report import figures

    with_photo(exp, photo)

    def boom(*a, **k):
        raise RuntimeError("injected drawing failure")

    monkeypatch.setattr(figures, "spectrum_figure", boom)
    check_run(tmp_path, exp, capsys, code=0, bad_status="ok", pdf=True)
    html = (tmp_path / "out" / "report.html").read_text()
    assert "figure not drawn: Roughness spectrum" in html and "injected drawing" in html
    assert (tmp_path / "out" / "report.pdf").is_file()


def test_a_sample_named_dot_dot_stays_inside_the_output(tmp_path, exp, capsys):
    toml = exp / "BAD" / "sample.toml"
    toml.write_text(toml.read_text().replace('name = "BAD"', 'name = ".."'))
    shutil.copy(DEMO / "PP1" / "masses.csv", exp / "BAD" / "masses.csv")
    check_run(tmp_path, exp, capsys, code=0, bad_status="ok")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp", "out"]
    assert (tmp_path / "out" / "sample" / "masses.csv").is_file()


# ---------------------------------------------------------------------------- --out and friends
@pytest.fixture
def no_analysis(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("the analysis started before the arguments were checked")

    monkeypatch.setattr(pipeline, "analyse_sample", refuse)


def refused(capsys, tmp_path, exp, out, *named, extra=()):
    before = snapshot(tmp_path)
    rc, so, se = run_fiberlab(capsys, exp, "--out", out, *extra)
    assert rc == 2, so + se
    assert len(se.strip().splitlines()) == 1 and se.startswith("error: ")
    for word in named:
        assert word in se, (word, se)
    assert snapshot(tmp_path) == before  # byte-identical, nothing added
    no_temp_left(tmp_path)
    return se


def test_out_equal_to_or_inside_the_experiment_is_refused(tmp_path, exp, capsys, no_analysis):
    refused(capsys, tmp_path, exp, exp, "inside the experiment")
    refused(capsys, tmp_path, exp, exp / "GOOD", "inside the experiment")
    refused(capsys, tmp_path, exp, exp / "GOOD" / "new", "inside the experiment")
    refused(capsys, tmp_path, exp / "GOOD", tmp_path, "contains the experiment")


def test_out_on_the_users_own_files_is_refused(tmp_path, exp, capsys, no_analysis, monkeypatch):
    docs = tmp_path / "mydocs"
    (docs / "sub").mkdir(parents=True)
    (docs / "thesis.tex").write_text("three years of work")
    (docs / "sub" / "data.bin").write_bytes(os.urandom(64))
    refused(capsys, tmp_path, exp, docs, "no .fiberlab-report marker")
    (tmp_path / "notes.txt").write_text("keep me")
    refused(capsys, tmp_path, exp, tmp_path / "notes.txt", "is an existing file")
    refused(capsys, tmp_path, exp, tmp_path / "notes.txt" / "sub", "is a file, not a folder")
    os.symlink(docs, tmp_path / "shortcut")
    refused(capsys, tmp_path, exp, tmp_path / "shortcut", "symbolic link")
    monkeypatch.chdir(docs)
    refused(capsys, tmp_path, exp, ".", "not a fiberlab output folder")


def test_out_that_cannot_be_created_is_refused_first(tmp_path, exp, capsys, no_analysis):
    refused(capsys, tmp_path, exp, "/proc/1/fiberlab-out", "cannot create")
    refused(capsys, tmp_path, exp, "", "--out is empty")


def test_out_on_a_mount_point_is_refused_first(tmp_path, exp, capsys, no_analysis, monkeypatch):
    mnt = tmp_path / "usb"
    mnt.mkdir()
    real = os.path.ismount
    monkeypatch.setattr(os.path, "ismount", lambda p: Path(p) == mnt or real(p))
    refused(capsys, tmp_path, exp, mnt, "is a mount point", "give a folder inside it")


def test_a_report_folder_is_replaced_only_while_it_is_all_fiberlabs(tmp_path, exp, capsys):
    shutil.rmtree(exp / "BAD")
    out = tmp_path / "out"
    assert run_fiberlab(capsys, exp, "--out", out, "--no-pdf")[0] == 0
    first = snapshot(out)
    assert run_fiberlab(capsys, exp, "--out", out, "--no-pdf")[0] == 0  # its own folder: replaced
    assert set(snapshot(out)) == set(first)
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask  # not mkdtemp's private 0700
    no_temp_left(tmp_path)
    (out / "my-notes.md").write_text("added by hand")
    se = refused(capsys, tmp_path, exp, out, "'my-notes.md' was not written by fiberlab")
    assert "choose a new or empty folder" in se
    (out / "my-notes.md").unlink()
    with open(out / "results.json", "a") as fh:
        fh.write(" ")
    refused(capsys, tmp_path, exp, out, "'results.json' was changed after fiberlab wrote it")


def test_an_interrupted_swap_keeps_the_previous_report(tmp_path, exp, capsys, monkeypatch):
    from fiberlab.io import atomic

    shutil.rmtree(exp / "BAD")
    out = tmp_path / "out"
    assert run_fiberlab(capsys, exp, "--out", out, "--no-pdf")[0] == 0
    before = snapshot(out)
    real = os.replace

    def interrupted(a, b):  # Ctrl-C lands between the two renames of the fallback swap
        real(a, b)
        if ".old-" in str(b):
            raise KeyboardInterrupt

    monkeypatch.setattr(atomic, "_exchange", lambda a, b: False)  # not Linux's renameat2
    monkeypatch.setattr(atomic.os, "replace", interrupted)
    rc, _, se = run_fiberlab(capsys, exp, "--out", out, "--no-pdf")
    monkeypatch.undo()
    assert rc == 130 and "interrupted" in se
    assert snapshot(out) == before  # the previous report, whole, where it was
    no_temp_left(tmp_path)


def test_old_reports_without_the_marker_are_recognised_but_kept(tmp_path, exp, capsys):
    old = tmp_path / "old-report"
    old.mkdir()
    (old / "results.json").write_text("{}")
    (old / "report.html").write_text("<html></html>")
    refused(capsys, tmp_path, exp, old, "older than 0.2", "delete it yourself")


def test_bad_schedulers_are_refused_before_the_analysis(
    tmp_path, exp, capsys, no_analysis, monkeypatch
):
    pytest.importorskip("dask.distributed")
    out = tmp_path / "out"
    t0 = time.perf_counter()
    refused(capsys, tmp_path, exp, out, "--scheduler 'garbage'", extra=["--scheduler", "garbage"])
    assert time.perf_counter() - t0 < 5
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT_S", 1.0)
    t0 = time.perf_counter()
    refused(
        capsys,
        tmp_path,
        exp,
        out,
        "no Dask scheduler answered within 1 s",
        extra=["--scheduler", "tcp://127.0.0.1:1"],
    )
    assert time.perf_counter() - t0 < 10
    silent = socket.socket()  # accepts, then says nothing: a web server on the dashboard port
    silent.bind(("127.0.0.1", 0))
    silent.listen(4)
    try:
        t0 = time.perf_counter()
        refused(
            capsys,
            tmp_path,
            exp,
            out,
            "no Dask scheduler answered",
            extra=["--scheduler", f"tcp://127.0.0.1:{silent.getsockname()[1]}"],
        )
        assert time.perf_counter() - t0 < 10
    finally:
        silent.close()


def test_a_missing_experiment_is_a_usage_error(tmp_path, capsys):
    rc, _, se = run_fiberlab(capsys, tmp_path / "nope", "--out", tmp_path / "out")
    assert rc == 2 and "does not exist" in se
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------- signals
def test_stale_temporary_folders_of_dead_runs_are_removed(tmp_path, exp, capsys):
    shutil.rmtree(exp / "BAD")

    def folder(name, marker_pid=None):
        d = tmp_path / name
        d.mkdir()
        (d / "results.json").write_text("{}")
        if marker_pid is not None:
            doc = {
                "written_by": "fiberlab",
                "files": None,
                "pid": marker_pid,
                "host": socket.gethostname(),
            }
            (d / REPORT_MARKER).write_text(json.dumps(doc))
        return d

    dead = folder(".out.tmp-999999999-abc", 999999999)  # above any pid_max
    live = folder(f".out.tmp-{os.getppid()}-abc", os.getppid())  # a running process
    unmarked = folder(".out.tmp-999999998-xyz")  # no marker: not provably ours
    forged = folder(".out.tmp-999999996-frg", 12345)  # the marker names another pid
    # a run in a container (its own pids) or on another host: its pid looks dead from here,
    # but it holds the lock on its marker
    elsewhere = folder(".out.tmp-999999997-ctr", 999999997)
    with open(elsewhere / REPORT_MARKER) as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        rc, so, se = run_fiberlab(capsys, exp, "--out", tmp_path / "out", "--no-pdf")
    assert rc == 0
    assert not dead.exists()
    assert live.exists() and unmarked.exists() and forged.exists() and elsewhere.exists()
    assert "left by an interrupted run" in se


def _start(exp, out):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.Popen(
        [sys.executable, "-m", "fiberlab.cli", "run", str(exp), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _wait_for_temp(parent: Path, proc, timeout=60):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if any(".tmp-" in p.name for p in parent.iterdir()):
            return
        if proc.poll() is not None:
            pytest.fail("the run ended before it could be interrupted")
        time.sleep(0.02)
    pytest.fail("no temporary output folder appeared")


@pytest.fixture
def slow_exp(tmp_path):
    """An experiment that takes a few seconds (photos), so that it can be interrupted."""
    e = tmp_path / "exp"
    shutil.copytree(DEMO / "DEN", e / "DEN")
    return e


def test_sigterm_removes_the_temporary_output(tmp_path, slow_exp):
    before = snapshot(slow_exp)
    proc = _start(slow_exp, tmp_path / "out")
    _wait_for_temp(tmp_path, proc)
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "terminated" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp"]
    assert snapshot(slow_exp) == before


def test_a_worker_killed_from_outside_neither_hangs_the_run_nor_loses_a_sample(tmp_path):
    # the OOM killer's case: a busy worker dies while the other is busy too
    exp = tmp_path / "exp"
    for name in ("A", "B", "C"):
        shutil.copytree(DEMO / "DEN", exp / name)
        toml = exp / name / "sample.toml"
        toml.write_text(toml.read_text().replace('name = "DEN"', f'name = "{name}"'))
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fiberlab.cli",
            "run",
            str(exp),
            "--out",
            str(tmp_path / "out"),
            "--quiet",
            "--no-pdf",
            "--jobs",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    _wait_for_temp(tmp_path, proc)
    time.sleep(2.5)  # both workers are in their first sample's photos
    kids = subprocess.run(
        ["ps", "-o", "pid=", "--ppid", str(proc.pid), "--sort=start_time"],
        capture_output=True,
        text=True,
    ).stdout.split()
    assert len(kids) >= 3  # the queue manager and two workers
    os.kill(int(kids[-1]), signal.SIGKILL)
    try:
        out, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        subprocess.run(["pkill", "-KILL", "-P", str(proc.pid)])
        proc.kill()
        pytest.fail("the run hung after a worker was killed")
    assert proc.returncode == 0, err  # the killed sample was run again in a fresh process
    assert "Traceback" not in err
    doc = json.loads((tmp_path / "out" / "results.json").read_text())
    assert all(doc["samples"][n]["status"] == "ok" for n in "ABC")


def test_sigkill_leaves_a_temporary_folder_that_the_next_run_removes(tmp_path, slow_exp, capsys):
    proc = _start(slow_exp, tmp_path / "out")
    _wait_for_temp(tmp_path, proc)
    proc.kill()
    proc.communicate(timeout=60)
    left = [p for p in tmp_path.iterdir() if ".tmp-" in p.name]
    assert len(left) == 1
    rc, _, se = run_fiberlab(capsys, slow_exp, "--out", tmp_path / "out", "--no-pdf")
    assert rc == 0 and f"removed {left[0]}" in se
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp", "out"]


# ---------------------------------------------------------------------------- nothing measured
def test_a_sample_whose_only_file_is_ignored_is_failed_not_ok(tmp_path, exp, capsys):
    """Issue 29: a stretching log saved in a format no stage reads was 'ok' with no stage
    run. Nothing measured is 'failed', with the skipped stages and the ignored file named."""
    d = exp / "BAD" / "stretching"
    d.mkdir()
    (d / "fibre1.xyz").write_text("length_mm,force_N\n10,0\n10.1,0.1\n")
    _, text, bad = check_run(tmp_path, exp, capsys, code=1, bad_status="failed",
                             named=["no usable input", "fibre1.xyz", "ignored"])  # fmt: skip
    (msg,) = bad["errors"].values()
    assert msg.startswith("no usable input: no stage measured anything (")
    assert "stretching" in msg and "1 file(s) not read" in msg


def test_a_photo_that_gives_no_fiber_says_why_on_the_console(tmp_path, exp, capsys, photo):
    """Issue 29: a refused photo's console line names what was refused and why."""
    import cv2
    import numpy as np

    img = cv2.imdecode(np.frombuffer(photo, np.uint8), cv2.IMREAD_UNCHANGED)
    shapes = with_photo(exp, photo, "a.png")
    # the middle half of the photo: every fiber is cut by the left and right edges
    w = img.shape[1]
    ok, cut = cv2.imencode(".png", img[:, w // 4 : 3 * w // 4])
    (shapes / "cut.png").write_bytes(cut.tobytes())
    # a photo with no fiber is an error of that photo; a.png's fibers are still measured
    _, text, bad = check_run(tmp_path, exp, capsys, code=1, bad_status="partial",
                             named=["cut.png: no usable fiber found in the image: "])  # fmt: skip
    line = next(ln for ln in text.splitlines() if "cut.png" in ln)
    assert line.endswith(f": {FIBERS_PER_PHOTO} border"), line
    assert bad["n_fibers"] == FIBERS_PER_PHOTO


def test_every_input_file_is_used_or_named(tmp_path, exp, capsys, photo):
    """Issue 29: a readable file no stage reads is named on the console and in results.json
    (here a stretching reference photo whose log is missing)."""
    d = exp / "BAD" / "stretching"
    d.mkdir()
    (d / "fibre2.png").write_bytes(photo)
    with_photo(exp, photo)
    _, text, bad = check_run(tmp_path, exp, capsys, code=0, bad_status="ok",
                             named=["not used: stretching/fibre2.png: a reference "
                                    "photo"])  # fmt: skip
    assert bad["inputs_not_used"] == {
        "stretching/fibre2.png": "a reference photo with no stretching log of the same name "
        "beside it"
    }
    assert "Input files not used" in (tmp_path / "out" / "report.html").read_text()


def test_a_photo_whose_only_object_is_a_wall_along_its_edge(tmp_path, exp, capsys, photo):
    """Issue 29: the wave-tank case through fiberlab run: a dark wall along the left edge is
    not measured as a fiber; the photo's console line says it was excluded as border."""
    import cv2
    import numpy as np

    from fiberlab.synth import images as si

    wall = si.make_fiber(np.zeros(5), 920.0, start_px=(22.0, 40.0), angle_rad=np.pi / 2,
                         width_px=8.0, pixel_size_m=1e-6)  # fmt: skip
    img = si.render_fiber_image((1001, 1400), [wall], rng=3).image
    shapes = with_photo(exp, photo, "a.png")
    ok, png = cv2.imencode(".png", np.asarray(img, np.uint8))
    (shapes / "tank.png").write_bytes(png.tobytes())
    _, text, bad = check_run(tmp_path, exp, capsys, code=1, bad_status="partial",
                             named=["tank.png: no usable fiber found in the image: "
                                    "1 border"])  # fmt: skip
    assert bad["n_fibers"] == FIBERS_PER_PHOTO  # a.png's fibers, not the wall
