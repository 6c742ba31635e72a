"""The report builder and its renderers, in process: one demo sample analysed, the report
built and rendered to HTML and PDF, and its structure checked (contents, status first,
overlays embedded once and small, links to the full-size overlays, no float reprs); and the
number format (format_pm) by exact cases and properties."""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
import sys
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import cv2
import matplotlib as mpl
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fiberlab.outputs import qc_file_names, write_experiment
from fiberlab.pipeline import analyse_sample
from fiberlab.report import render_html, render_pdf
from fiberlab.report.figures import phi_alpha_figure
from fiberlab.report.format import MAX_VALUE_DIGITS, format_pm
from fiberlab.report.html import THUMB_MAX_PX
from fiberlab.report.model import build_report

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "sample_images"
DATA_URI = re.compile(r"data:image/(png|jpeg);base64,([A-Za-z0-9+/=]+)")


@pytest.fixture(scope="module")
def den(tmp_path_factory):
    """DEN copied, with one unreadable photo added (an error: status partial), analysed."""
    folder = tmp_path_factory.mktemp("exp") / "DEN"
    shutil.copytree(DEMO / "DEN", folder)
    (folder / "shapes" / "zz_broken.png").write_bytes(b"\x89PNG\r\n\x1a\n not a picture")
    res = analyse_sample(folder, "fast")
    assert res.status == "partial" and any("zz_broken" in k for k in res.errors)
    return res


@pytest.fixture(scope="module")
def report(den):
    rep = build_report([den], title="fiberlab report: test", provenance=[("a", "b")])
    # a warning of our own, to check where warnings go (DEN itself has none)
    rep.samples[0].warnings = [*rep.samples[0].warnings, "a test warning"]
    return rep


@pytest.fixture(scope="module")
def html(report):
    return render_html(report)


def _text(html: str) -> str:
    """The HTML without its embedded pictures."""
    return DATA_URI.sub("DATA", html)


def test_contents_links_resolve_and_name_each_sample_with_its_status(report, html):
    text = _text(html)
    ids = set(re.findall(r"""\sid=['"]([^'"]+)['"]""", text))
    targets = re.findall(r"""href=['"]#([^'"]+)['"]""", text)
    assert {"summary", "provenance"} <= set(targets)
    assert targets and set(targets) <= ids
    toc = text[text.index("<nav") : text.index("</nav>")]
    assert text.index("<nav") < text.index("id='summary'")  # the contents come first
    for s in report.samples:
        assert f">{s.name}</a> <span class='status status-{s.status}'>" in toc
    assert "(1 error, 1 warning)" in toc


def test_each_sample_starts_with_its_status_errors_and_warnings(report, html):
    text = _text(html)
    section = text[text.index("<section id='sample-1'>") :]
    section = section[: section.index("</section>")]
    status = section.index("status: <span class='status status-partial'>")
    errors = section.index("<h3 class='err'>Errors</h3>")
    warnings = section.index("<h3 class='warn'>Warnings</h3>")
    first_value = min(section.index(t) for t in ("<table", '<div class="fig"', "<img"))
    assert status < errors < warnings < first_value
    assert "zz_broken.png" in section[errors:warnings]
    assert "a test warning" in section[warnings:first_value]


def test_overlays_are_embedded_once_each_and_downscaled(report, html):
    overlays = report.samples[0].overlays
    assert len(overlays) == 4  # the broken photo has none
    thumbs = html[html.index("<div class='thumbs'>") :]
    thumbs = thumbs[: thumbs.index("</div>")]
    pics = DATA_URI.findall(thumbs)
    assert len(pics) == len(overlays)
    for _mime, b64 in pics:
        img = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_COLOR)
        assert max(img.shape[:2]) <= THUMB_MAX_PX
    for png in overlays.values():  # no full-size overlay anywhere in the file
        assert base64.b64encode(png).decode()[100:400] not in html
    n_figures = len(report.samples[0].figures) + (report.summary_figure is not None)
    assert len(DATA_URI.findall(html)) == n_figures + len(overlays)  # each picture once


def test_size_is_bounded(report, html):
    full = sum(len(p) for p in report.samples[0].overlays.values())
    small = sum(len(base64.b64decode(b)) for m, b in DATA_URI.findall(html) if m == "jpeg")
    assert small < full / 10  # measured: 1/22 (106 183 of 2 353 552 bytes)
    assert len(html.encode()) < 600_000  # measured: 372 459 bytes (the Φ vs α figure 77 kB)


def test_written_report_links_each_overlay_to_its_full_size_file(den, report, tmp_path):
    out = write_experiment(
        [den], out_dir=tmp_path / "out", title="t", command="test", settings={}, pdf=False
    )
    html = (out / "report.html").read_text(encoding="utf-8")
    text = _text(html)
    thumbs = text[text.index("<div class='thumbs'>") :]
    hrefs = re.findall(r"<a href='([^']+)'", thumbs[: thumbs.index("</div>")])
    overlays = report.samples[0].overlays
    names = qc_file_names(overlays)
    assert sorted(hrefs) == sorted(f"DEN/qc/{f}" for f in names.values())
    for image, file in names.items():
        assert (out / "DEN" / "qc" / file).read_bytes() == overlays[image]
    assert not _float_reprs(text), [  # the provenance's settings included
        text[text.index(n) - 200 : text.index(n) + 20] for n in _float_reprs(text)
    ]


def _float_reprs(text: str) -> list[str]:
    """Decimal numbers with 8 or more digits after the point (0.30000000000000004)."""
    return re.findall(r"\d\.\d{8,}(?:e[-+]?\d+)?", text)


def test_no_float_repr_anywhere(html):
    assert _float_reprs("μ = 1.4999999999999999e-05")  # the check sees one
    assert not _float_reprs("a chunk needs 544108404 bytes, sha256 2f30d9e1")
    assert not _float_reprs(_text(html))


def test_pdf_renders_with_contents_and_small_overlays(report):
    pdf = render_pdf(report)
    assert pdf[:4] == b"%PDF"
    pages = len(re.findall(rb"/Type\s*/Page\b", pdf))
    assert 2 <= pages <= 12  # measured: 3
    assert len(pdf) < 1_000_000  # measured: 237 689 bytes (vector figures)


def _tick_label_overlaps(fig) -> list[str]:
    """Pairs of tick labels, on any axis of ``fig``, whose drawn boxes intersect."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    bad = []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            labels = [
                t.label1
                for t in axis.get_major_ticks() + axis.get_minor_ticks()
                if t.label1.get_visible() and t.label1.get_text()
            ]
            lo, hi = sorted(axis.get_view_interval())
            boxes = [
                (lab.get_text(), lab.get_window_extent(renderer))
                for lab in labels
                if lo <= (lab.get_position()[0 if axis is ax.xaxis else 1]) <= hi
            ]
            for i, (ta, a) in enumerate(boxes):
                for tb, b in boxes[i + 1 :]:
                    if a.overlaps(b):
                        bad.append(f"{ax.get_title()!r}: {ta!r} and {tb!r}")
    return bad


def test_tick_labels_do_not_overlap(den, tmp_path):
    """Every figure of DEN and of SW1 (oscillation traces with their spectral insets, the
    relaxation figure), and Φ vs α."""
    from fiberlab.report.figures import sample_figures

    sw1 = analyse_sample(shutil.copytree(DEMO / "SW1", tmp_path / "SW1"), "fast")
    figs = [fig for res in (den, sw1) for _cap, fig in sample_figures(res)]
    figs.append(
        phi_alpha_figure(
            [
                {"name": "a", "alpha": 2.5, "phi_exp": 15.0, "phi_exp_stderr": 4.0},
                {"name": "b", "alpha": 3.5, "phi_exp": 4.0, "alpha_stderr": 0.1},
            ]
        )
    )
    assert len(figs) == 2 + 6 + 1
    for fig in figs:
        assert not _tick_label_overlaps(fig)


@pytest.mark.parametrize("lo, hi", [(1.0, 1.3), (0.9, 5.0), (1.0, 9.0), (1e-3, 2.0)])
def test_log_ticks_on_a_short_axis_do_not_overlap(lo, hi):
    from matplotlib.figure import Figure

    from fiberlab.report.figures import _log_ticks

    def fig(readable):
        f = Figure(figsize=(3, 2))
        ax = f.add_subplot()
        ax.plot([lo, hi], [1, 2])
        ax.set_xscale("log")
        if readable:
            _log_ticks(ax.xaxis)
        return f

    if (lo, hi) == (1.0, 1.3):  # matplotlib's own labels collide here: the check sees it
        assert _tick_label_overlaps(fig(False))
    assert not _tick_label_overlaps(fig(True))


def test_plotting_keeps_global_matplotlib_state(report):
    before = dict(mpl.rcParams)
    fig = phi_alpha_figure([{"name": "x", "alpha": 3.0, "phi_exp": 5.0}])
    fig.savefig(os.devnull, format="png")
    assert dict(mpl.rcParams) == before


def test_report_modules_import_without_touching_matplotlib_and_draw_headless(tmp_path):
    code = (
        "import matplotlib as mpl\n"
        "before = dict(mpl.rcParams)\n"
        "import fiberlab.report.figures, fiberlab.report.html, fiberlab.report.pdf\n"
        "assert dict(mpl.rcParams) == before\n"
        "from fiberlab.report.figures import phi_alpha_figure\n"
        "from fiberlab.report.model import Report\n"
        "from fiberlab.report import render_pdf\n"
        "phi_alpha_figure([{'name': 'x', 'alpha': 3.0, 'phi_exp': 5.0}]).savefig('f.png')\n"
        "assert render_pdf(Report('t', [], [], None))[:4] == b'%PDF'\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "DISPLAY")}
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr


def test_simulated_phi_band_is_the_shipped_table():
    """The Φ vs α figure draws fiberlab/data/phi_num.csv, whose k_max 40 rows are the table
    of docs/simulations.md ("Φ_num(α): the shipped table"), to the printed digits (— where
    one seed gives no standard error)."""
    import math

    from fiberlab.phi_num import curve
    from fiberlab.report.figures import _simulated_curves

    doc = (ROOT / "docs" / "simulations.md").read_text(encoding="utf-8")
    part = doc[doc.index("### Φ_num(α): the shipped table") :]
    part = part[part.index("k_max = 40:") :]
    part = part[: part.index("\n\n", part.index("|---"))]
    rows = re.findall(r"^\| ([\d.]+) \| ([\d.]+) ± ([\d.]+|—) \|", part, re.M)
    c = curve(40)
    assert len(rows) == len(c) > 0
    for (a, phi, se), r in zip(rows, c.itertuples(), strict=True):
        assert float(a) == r.alpha
        assert float(phi) == pytest.approx(r.phi, abs=0.006)
        if se == "—":
            assert math.isnan(r.phi_stderr)
        else:
            assert float(se) == pytest.approx(r.phi_stderr, abs=0.006)
    curves, label = _simulated_curves("shipped")
    assert 40 in [c.kmax for c in curves] and "beads" in label


def _legend_texts(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_phi_band_marks_flagged_values_and_takes_a_table():
    t = pd.DataFrame({"alpha": [2.0, 3.0, 4.0], "kmax": 40, "phi": [0.9, 1.0, 1.1],
                      "phi_stderr": 0.05, "n_seeds": 4, "n_fibers": 20, "n_beads": 1000,
                      "zeta_rms_design": 3.0,
                      "verdict": ["ok", "bead-limited: x", "ok"]})  # fmt: skip
    fig = phi_alpha_figure([{"name": "x", "alpha": 3.0, "phi_exp": 5.0}], simulated=t)
    ax = fig.axes[0]
    hollow = [ln for ln in ax.get_lines() if ln.get_markerfacecolor() == "white"]
    assert len(hollow) == 1 and list(hollow[0].get_xdata()) == [3.0]
    assert any("verdict not ok" in text for text in _legend_texts(ax))
    assert len(phi_alpha_figure([], simulated=None).axes[0].collections) == 0
    # a withheld row is not drawn, and the legend says so
    w = pd.concat([t, t.iloc[:1].assign(alpha=5.0, phi=np.nan, verdict="withheld: x")])
    ax = phi_alpha_figure([], simulated=w).axes[0]
    assert all(5.0 not in ln.get_xdata() for ln in ax.get_lines())
    assert any("withheld: α 5 (k_max 40)" in text for text in _legend_texts(ax))


def test_phi_legend_sits_beside_the_plot_inside_the_figure():
    """The Φ_num settings label once sat in the axes' top left corner, over the samples'
    markers, and then under the x label in 5.5 pt; now everything is in one legend to the
    right of the plot, whole inside the figure."""
    fig = phi_alpha_figure([{"name": "PP1", "alpha": 2.1, "phi_exp": 2.0}])
    fig.draw_without_rendering()
    ax = fig.axes[0]
    box, plot = ax.get_legend().get_window_extent(), ax.get_window_extent()
    assert box.x0 > plot.x1  # beside the plot area, not on it
    assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 + 1
    assert box.y0 >= fig.bbox.y0 - 1 and box.y1 <= fig.bbox.y1 + 1
    assert not ax.texts  # no free labels left over


def test_each_kmax_line_has_its_own_legend_entry_in_its_style():
    """The k_max labels once sat outside the axes beside the line ends, not in line with
    their lines: each line now has a legend entry drawn in its own style."""
    t = pd.DataFrame({"alpha": [2.0, 4.0] * 3, "kmax": [40, 40, 30, 30, 20, 20],
                      "phi": [2.5, 0.95, 1.1, 0.96, 0.6, 1.3], "phi_stderr": 0.02,
                      "n_seeds": 4, "n_fibers": 20, "n_beads": 1000, "zeta_rms_design": 3.0,
                      "verdict": "ok"})  # fmt: skip
    ax = phi_alpha_figure([], simulated=t).axes[0]
    leg = ax.get_legend()
    styles = {}
    for handle, text in zip(leg.legend_handles, leg.get_texts(), strict=True):
        if text.get_text().startswith("k_max"):
            styles[int(text.get_text().split()[1])] = handle.get_linestyle()
    assert sorted(styles) == [20, 30, 40] and len(set(styles.values())) == 3
    for kmax, style in styles.items():
        y = t[t["kmax"] == kmax]["phi"].to_list()
        drawn = [ln for ln in ax.get_lines() if list(ln.get_ydata()) == y]
        assert any(ln.get_linestyle() == style for ln in drawn), kmax



def _unresolved_table(fixed):
    """Three α at k_max 40, the middle one from 2 of its 4 seeds (a dip), with the fixed-
    window values ``fixed``."""
    return pd.DataFrame({"alpha": [2.5, 3.0, 3.5], "kmax": 40, "phi": [1.1, 0.6, 0.9],
                         "phi_stderr": 0.02, "n_seeds": [4, 2, 4], "n_runs": 4,
                         "n_fibers": 20, "n_beads": 1000, "zeta_rms_design": 3.0,
                         "verdict": "ok", "phi_fixed": fixed,
                         "gap_convention": "thin-fiber gap per layer d = wall gap/𝒩 − σ_c",
                         "criterion": "widest window with rms ln P ≤ 0.1, ≥ 4 steps",
                         "resolution": "extrapolated to infinite bead resolution"})  # fmt: skip


def test_an_unresolved_phi_num_is_drawn_as_such_with_its_reason():
    """The α = 3 dip of the shipped table (2 of 4 seeds) was joined to its neighbours like
    any measured value: the lines to an unresolved point are now faint, the legend says
    which seeds have a window and, where the fixed window shows no dip, says that too; a
    sample whose Φ_exp / Φ_num is interpolated from it says so."""
    from fiberlab.report.figures import _SIM_FAINT, _SIM_LINE

    t = _unresolved_table([0.49, 0.57, 0.72])
    fig = phi_alpha_figure([{"name": "x", "alpha": 2.8, "phi_exp": 5.0, "phi_exp_stderr": 1.0},
                            {"name": "y", "alpha": 4.0, "phi_exp": 3.0}], simulated=t)
    ax = fig.axes[0]
    joined = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    faint = [ln for ln in joined if ln.get_color() == _SIM_FAINT]
    assert len(faint) == 1 and list(faint[0].get_xdata()) == [2.5, 3.0, 3.5]
    assert not [ln for ln in joined if ln.get_color() == _SIM_LINE]  # no resolved segment
    texts = _legend_texts(ax)
    (why,) = [x for x in texts if x.startswith("ringed")]
    assert "α 3: 2 of 4 at k_max 40" in why and "no dip at α 3" in why
    assert any("drawn: thin-fiber gap, deep mean-field window" in x and "∞ beads" in x
               for x in texts)  # fmt: skip
    (x_entry,) = [x for x in texts if x.startswith("x:")]
    assert "Φ_num uses the unresolved α 3" in x_entry
    (y_entry,) = [x for x in texts if x.startswith("y:")]
    assert "unresolved" not in y_entry  # outside the range: no ratio
    # a fixed window that dips too: no such claim
    ax = phi_alpha_figure([], simulated=_unresolved_table([0.49, 0.40, 0.72])).axes[0]
    (why,) = [x for x in _legend_texts(ax) if x.startswith("ringed")]
    assert "no dip" not in why
    # every seed with a value: one dark line, nothing faint
    ax = phi_alpha_figure([], simulated=_unresolved_table([0.49, 0.57, 0.72]).assign(
        n_seeds=4)).axes[0]
    joined = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    assert [ln.get_color() for ln in joined] == [_SIM_LINE]
    assert not [x for x in _legend_texts(ax) if x.startswith("ringed")]

# --- format_pm --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "value, err, text",
    [
        (3.2147, 0.0412, "3.215 ± 0.041"),
        (1234.5, 56, "1235 ± 56"),  # half up
        (1234.5, 560, "1230 ± 560"),
        (1.23456, 0.0996, "1.23 ± 0.10"),  # the error rounds up a place
        (5.91, 0.3, "5.91 ± 0.30"),
        (2, 0.002, "2.0000 ± 0.0020"),
        (-0.0004, 12, "0 ± 12"),  # never "-0"
        (0.0042, 0.0003, "0.00420 ± 0.00030"),
        (1.5e-5, 3e-7, "(1.500 ± 0.030)e-05"),
        (1.4999999999999999e-05, 3e-7, "(1.500 ± 0.030)e-05"),
        (4e-8, 4e-9, "(4.00 ± 0.40)e-08"),
        (123456, 789, "(1.2346 ± 0.0079)e+05"),
        (-2.5e7, 3.1e6, "(-2.50 ± 0.31)e+07"),
        (3.0, 1.2e-12, "3.00000 ± 1.2e-12"),  # error below the 6th digit
        (10000.0, 0.5, "10000.0 ± 0.50"),
        (1e-4, 1e-9, "1.00000e-04 ± 1.0e-09"),
        (3.21, None, "3.21"),
        (3.21, float("nan"), "3.21"),
        (3.21, 0.0, "3.21"),
        (None, 0.1, "–"),
        (float("inf"), 0.1, "–"),
    ],
)
def test_format_pm_known_cases(value, err, text):
    assert format_pm(value, err) == text


def test_format_pm_scales_value_and_error():
    assert format_pm(2.5e-3, 1.2e-4, scale=1e3) == "2.50 ± 0.12"
    assert format_pm(1.4999999999999999e-05, scale=1e7) == "150"


_FIXED = re.compile(r"^(-?\d+(?:\.(\d+))?) ± (\d+(?:\.(\d+))?)$")
_SCI = re.compile(r"^\((-?\d+(?:\.(\d+))?) ± (\d+(?:\.(\d+))?)\)e([-+]\d{2,3})$")

values = st.floats(min_value=-1e30, max_value=1e30, allow_nan=False).filter(
    lambda x: x == 0 or abs(x) > 1e-30
)
errors = st.floats(min_value=1e-30, max_value=1e30)


@settings(max_examples=400, deadline=None)
@given(values, errors)
def test_format_pm_rounds_to_the_errors_last_digit(v, e):
    s = format_pm(v, e)
    # where the error's 2nd significant digit is (one place up when rounding carries)
    de = Decimal(repr(e))
    q = de.adjusted() - 1
    if de.scaleb(-q).quantize(Decimal(1), ROUND_HALF_UP) >= 100:
        q += 1
    if v != 0 and Decimal(repr(v)).adjusted() - q + 1 > MAX_VALUE_DIGITS:
        # an error below the value's 6th digit: the value with 6 digits, the error alone
        head, _, err = s.partition(" ± ")
        assert e < abs(v) * 10.0 ** (2 - MAX_VALUE_DIGITS)
        assert len(re.sub(r"e[-+]\d+$", "", head).replace(".", "").lstrip("-0")) in (
            MAX_VALUE_DIGITS,
            MAX_VALUE_DIGITS + 1,  # 9.999996 → 10.00000
        )
        assert float(head) == pytest.approx(v, rel=10.0 ** (1 - MAX_VALUE_DIGITS))
        assert float(err) == pytest.approx(e, rel=0.05)
        return
    m = _FIXED.match(s) or _SCI.match(s)
    assert m is not None, s
    val, vdec, err, edec = m.group(1), m.group(2), m.group(3), m.group(4)
    power = 10.0 ** int(m.group(5)) if m.re is _SCI else 1.0
    assert len(vdec or "") == len(edec or "")  # the same last decimal place
    if edec:  # two significant digits of the error (a trailing zero counts: 0.10)
        assert len(err.replace(".", "").lstrip("0")) == 2
        quantum = 10.0 ** -len(edec) * power
    else:  # an integer error: 56, or 560 with the value to the tens
        assert len(err) >= 2 and err[0] != "0"
        quantum = 10.0 ** (len(err) - 2) * power
    assert float(err) * power == pytest.approx(e, rel=0.05, abs=quantum / 2)
    assert abs(float(val) * power - v) <= quantum / 2 * (1 + 1e-9) + abs(v) * 1e-12
    top = max(abs(v), e)
    if m.re is _SCI:
        assert top >= 9.9e4 or top < 1.001e-3
        assert 1 <= max(abs(float(val)), float(err)) < 10.0 + 1e-9
    else:
        assert 9.9e-4 <= top < 1e5


@given(st.floats(allow_nan=True, allow_infinity=True), st.none() | st.floats())
def test_format_pm_never_writes_a_float_repr(v, e):
    s = format_pm(v, e)
    for number in re.findall(r"[\d.]+", re.sub(r"e[-+]\d+", "", s)):
        # at most 6 significant digits, 7 where rounding carried (9.999996 → 10.00000)
        assert len(number.replace(".", "").lstrip("0")) <= MAX_VALUE_DIGITS + 1, s


def test_format_pm_rounds_half_up_on_the_shortest_decimal():
    # 2.675 is 2.67499999999999982236431605997495353221893310546875 in binary: the report
    # rounds the number one reads, 2.675, half up
    assert format_pm(2.675, 0.14) == "2.68 ± 0.14"
    assert format_pm(0.125, 0.31) == "0.13 ± 0.31"
    assert format_pm(-0.125, 0.31) == "-0.13 ± 0.31"
