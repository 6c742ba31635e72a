"""Oscillation and stretching CSV readers: round trips and one clear error per bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fiberlab.errors import InputError
from fiberlab.io.logs import (
    MIN_ROWS,
    read_oscillation_csv,
    read_stretching_csv,
    write_oscillation_csv,
    write_stretching_csv,
)


def _write(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


def _osc_rows(n=20):
    return [(i * 0.001, np.sin(i)) for i in range(n)]


def _stretch_rows(n=20):
    return [(30 + 0.1 * i, 1e-6 * (i + 1)) for i in range(n)]


def test_oscillation_round_trip(tmp_path):
    t = np.arange(50) / 200.0
    y = 1e-3 * np.cos(2 * np.pi * 5 * t)
    p = tmp_path / "trace.csv"
    write_oscillation_csv(p, t, y)
    log = read_oscillation_csv(p)
    np.testing.assert_allclose(log.time_s, t, rtol=1e-9)
    np.testing.assert_allclose(log.position_m, y, rtol=1e-8, atol=1e-15)
    assert log.path == p


def test_oscillation_reader_units_comments_and_bom(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text(
        "\ufeff# exported by the tracker\nTime_s, position_mm\n\n"
        + "\n".join(f"{i * 0.01},{i}" for i in range(12))
        + "\n"
    )
    log = read_oscillation_csv(p)
    assert log.position_m[3] == pytest.approx(3e-3)
    assert log.time_s.size == 12


@pytest.mark.parametrize("extension", [False, True])
def test_stretching_round_trip(tmp_path, extension):
    L = 0.03 + np.linspace(0, 1e-3, 15)
    f = np.geomspace(1e-7, 1e-2, 15)
    p = tmp_path / "fiber1.csv"
    write_stretching_csv(p, L, f, extension=extension)
    log = read_stretching_csv(p)
    assert log.is_extension == extension
    np.testing.assert_allclose(log.force_N, f, rtol=1e-8)
    np.testing.assert_allclose(log.length_m(first_length_m=0.03), L, rtol=1e-10)
    if extension:
        with pytest.raises(ValueError, match="first row"):
            log.length_m()


def test_stretching_columns_in_either_order(tmp_path):
    p = _write(tmp_path / "s.csv", "force_N,length_mm", [(f, L) for L, f in _stretch_rows()])
    log = read_stretching_csv(p)
    assert log.length_m()[0] == pytest.approx(0.030)
    assert log.force_N[0] == pytest.approx(1e-6)


@pytest.mark.parametrize(
    "header, why",
    [
        ("time,position", r"column 'time' \(time\): no unit .*\[oscillation\.columns\] time = "),
        ("time_s", "no position or signal column"),
        ("1.0,2.0", "no header row"),
    ],
)
def test_oscillation_wrong_header(tmp_path, header, why):
    p = _write(tmp_path / "osc.csv", header, _osc_rows())
    with pytest.raises(InputError, match=rf"osc\.csv.*{why}"):
        read_oscillation_csv(p)


@pytest.mark.parametrize(
    "header, scale", [("time_s,position_m", 1.0), ("time_s,position_mm,extra", 1e-3)]
)
def test_oscillation_units_and_extra_columns(tmp_path, header, scale):
    rows = _osc_rows()
    log = read_oscillation_csv(_write(tmp_path / "osc.csv", header, rows))
    np.testing.assert_allclose(log.position_m, [y * scale for _, y in rows], rtol=1e-12)
    assert log.signal_role == "position" and log.is_length


@pytest.mark.parametrize("header", ["force_N", "x,y"])
def test_stretching_wrong_header(tmp_path, header):
    p = _write(tmp_path / "str.csv", header, _stretch_rows())
    with pytest.raises(InputError, match=r"str\.csv.*no length or displacement column"):
        read_stretching_csv(p)


@pytest.mark.parametrize(
    "header, l_scale, f_scale", [("length_m,force_N", 1.0, 1.0), ("length_mm,force_mN", 1e-3, 1e-3)]
)
def test_stretching_units_from_the_header(tmp_path, header, l_scale, f_scale):
    rows = [(L * 1e-3 if l_scale == 1.0 else L, f) for L, f in _stretch_rows()]
    log = read_stretching_csv(_write(tmp_path / "str.csv", header, rows))
    np.testing.assert_allclose(log.length_m(), [L * l_scale for L, _ in rows], rtol=1e-12)
    np.testing.assert_allclose(log.force_N, [f * f_scale for _, f in rows], rtol=1e-12)


def test_stretching_without_units_asks_for_them(tmp_path):
    p = _write(tmp_path / "str.csv", "length,force", _stretch_rows())
    with pytest.raises(InputError, match=r"no unit .*\[stretching\.columns\] length = "):
        read_stretching_csv(p)
    log = read_stretching_csv(p, columns={"length": ("length", "mm"), "force": ("force", "N")})
    assert log.length_m()[0] == pytest.approx(0.030)


@pytest.mark.parametrize(
    "cell, why",
    [("abc", "not a number"), ("", "not a number"), ("nan", "not finite"), ("inf", "not finite")],
)
def test_non_numeric_cells(tmp_path, cell, why):
    rows = _osc_rows()
    rows[5] = (rows[5][0], cell)
    p = _write(tmp_path / "osc.csv", "time_s,position_mm", rows)
    with pytest.raises(InputError, match=rf"osc\.csv: line 7, column 'position_mm': .*{why}"):
        read_oscillation_csv(p)
    srows = _stretch_rows()
    srows[2] = (cell, srows[2][1])
    p = _write(tmp_path / "str.csv", "length_mm,force_N", srows)
    with pytest.raises(InputError, match=rf"str\.csv: line 4, column 'length_mm': .*{why}"):
        read_stretching_csv(p)


def test_ragged_row(tmp_path):
    p = tmp_path / "osc.csv"
    p.write_text("time_s,position_mm\n" + "\n".join(f"{i},{i}" for i in range(12)) + "\n3,4,5\n")
    with pytest.raises(InputError, match="line 14: expected 2 cells, found 3"):
        read_oscillation_csv(p)


def test_too_few_rows(tmp_path):
    p = _write(tmp_path / "osc.csv", "time_s,position_mm", _osc_rows(MIN_ROWS - 1))
    with pytest.raises(InputError, match=rf"osc\.csv: only {MIN_ROWS - 1} data rows"):
        read_oscillation_csv(p)
    p = _write(tmp_path / "str.csv", "length_mm,force_N", _stretch_rows(3))
    with pytest.raises(InputError, match=r"str\.csv: only 3 data rows"):
        read_stretching_csv(p)
    # exactly the minimum is accepted
    read_oscillation_csv(_write(tmp_path / "ok.csv", "time_s,position_mm", _osc_rows(MIN_ROWS)))


def test_non_monotonic_length(tmp_path):
    rows = _stretch_rows()
    rows[8] = (rows[6][0], rows[8][1])  # the stage went back
    p = _write(tmp_path / "str.csv", "length_mm,force_N", rows)
    with pytest.raises(InputError, match=r"str\.csv: line 10, column 'length_mm': decreases"):
        read_stretching_csv(p)
    # holding the stage still (equal lengths) is monotonic
    rows = _stretch_rows()
    rows[8] = (rows[7][0], rows[8][1])
    read_stretching_csv(_write(tmp_path / "hold.csv", "length_mm,force_N", rows))


def test_non_increasing_time(tmp_path):
    rows = _osc_rows()
    rows[4] = rows[3]
    p = _write(tmp_path / "osc.csv", "time_s,position_mm", rows)
    with pytest.raises(
        InputError, match=r"osc\.csv: line 6, column 'time_s': time does not increase"
    ):
        read_oscillation_csv(p)


def test_missing_empty_and_binary_files(tmp_path):
    with pytest.raises(InputError, match=r"nope\.csv: file not found"):
        read_oscillation_csv(tmp_path / "nope.csv")
    (tmp_path / "empty.csv").write_text("\n# nothing\n")
    with pytest.raises(InputError, match=r"empty\.csv: file is empty"):
        read_stretching_csv(tmp_path / "empty.csv")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00\x81\x90" * 50)
    with pytest.raises(InputError, match=r"bin\.csv: cannot read"):
        read_oscillation_csv(tmp_path / "bin.csv")


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    steps=st.lists(st.floats(1e-6, 1e3), min_size=MIN_ROWS, max_size=40),
    values=st.data(),
)
def test_round_trip_property(tmp_path, steps, values):
    n = len(steps)
    # positions within ROLE_LIMITS (|position| <= 10 m)
    y = np.array(values.draw(st.lists(st.floats(-1e4, 1e4), min_size=n, max_size=n)))
    t = np.cumsum(steps)
    p = tmp_path / "prop.csv"
    write_oscillation_csv(p, t, y * 1e-3)
    log = read_oscillation_csv(p)
    np.testing.assert_allclose(log.time_s, t, rtol=1e-8)
    np.testing.assert_allclose(log.position_m, y * 1e-3, rtol=1e-8, atol=1e-14)
    L = 0.03 + np.cumsum(np.abs(y)) * 1e-9  # non-decreasing
    write_stretching_csv(p, L, np.abs(y))
    slog = read_stretching_csv(p)
    np.testing.assert_allclose(slog.length_m(), L, rtol=1e-11)
