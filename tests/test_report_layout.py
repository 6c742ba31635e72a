"""What the report shows and how it is laid out, on the demo's three samples (conftest's
session run): the first screen holds every sample's headline values, one Φ_exp per sample
everywhere, α's verdict in the tables, the Φ vs α figure that reads without the docs, stable
sample colours, no raw caret, τ with its unit, numbers by the rounding rule, vector figures
in a PDF whose pages are not half empty, tables that read in an 800 px window."""

from __future__ import annotations

import hashlib
import re
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from fiberlab.report import pdf as pdf_module
from fiberlab.report import render_html, render_pdf
from fiberlab.report.figures import (
    SAMPLE_COLOURS,
    SAMPLE_MARKERS,
    FigureSpec,
    compression_figure,
    phi_alpha_figure,
    phi_num_reference,
    phi_ratio,
    sample_style,
)
from fiberlab.report.format import format_err, format_pct, format_pm, format_value
from fiberlab.report.model import (
    KEY_COLUMNS,
    TABLE1_COLUMNS,
    _relaxation_fact,
    alpha_verdict,
    build_report,
)

DATA_URI = re.compile(r"data:image/(png|jpeg);base64,([A-Za-z0-9+/=]+)")
PM = r"(?:\(?-?\d[\d.]*(?: ± \d[\d.e+-]*)?\)?(?:e[-+]\d+)?)"


@pytest.fixture(scope="module")
def demo(demo_standard):
    return demo_standard.results


@pytest.fixture(scope="module")
def report(demo):
    return build_report(demo, title="fiberlab report: demo", provenance=[("a", "b")])


@pytest.fixture(scope="module")
def html(report):
    return render_html(report)


@pytest.fixture(scope="module")
def pdf(report):
    return render_pdf(report)


def _text(html: str) -> str:
    """The HTML's visible text, tags and pictures out, one line per cell or item."""
    t = DATA_URI.sub("DATA", html)
    t = re.sub(r"<style>.*?</style>", "", t, flags=re.S)
    t = re.sub(r"</(tr|li|p|h\d)>|<br>", "\n", t)
    t = re.sub(r"</t[dh]>", " | ", t)
    t = re.sub(r"<[^>]+>", "", t)
    import html as h

    return h.unescape(t)


def _phi(res):
    return format_pm(*res.compression.phi_exp)


# --- the first screen --------------------------------------------------------------------


def test_the_contents_show_every_samples_headline_values_first(demo, html):
    nav = html[html.index("<nav") : html.index("</nav>")]
    assert html.index("<nav") < html.index("<h2")  # before any section
    header = re.findall(r"<th>([^<]*)</th>", nav)
    assert header == [c for c in KEY_COLUMNS if c != "status"]
    rows = re.findall(r"<tr>(.*?)</tr>", nav)[1:]
    assert len(rows) == len(demo)
    for res, row in zip(demo, rows, strict=True):
        cells = [_text(c).strip() for c in re.findall(r"<td[^>]*>(.*?)</td>", row)]
        assert cells[0].startswith(f"{res.name} {res.status}")
        assert cells[1] == f"{format_pm(*res.shapes.alpha)} ({res.shapes.fit.verdict})"
        assert cells[2] == format_pm(res.kappa.kappa_J_m, res.kappa.kappa_stderr_J_m)
        mu0 = format_pm(*res.stretching.mu0) if res.stretching is not None else "–"
        assert cells[3] == mu0
        assert cells[4] == _phi(res)


def test_the_contents_table_fits_an_800_px_window(report, html):
    """Measured in headless chromium at --window-size=800: the demo's contents table is
    663 px wide in the 732 px the contents box leaves it.  Here its width is estimated from
    its text, 8.2 px per character (its 14.4 px font; 660 px for the demo) plus 14 px of
    padding per cell, against those 732 px."""
    nav = html[html.index("<nav") : html.index("</nav>")]
    rows = [re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", r) for r in re.findall(r"<tr>(.*?)</tr>", nav)]
    widest = [max(len(_text(r[i]).strip()) for r in rows) for i in range(len(rows[0]))]
    assert sum(8.2 * n + 14 for n in widest) < 732, widest


def test_wide_tables_scroll_with_their_first_column_held(html):
    css = html[html.index("<style>") : html.index("</style>")]
    assert ".wide{overflow-x:auto" in css
    assert "position:sticky;left:0" in css
    # Table 1 is turned: a quantity per row, a sample per column
    part = html[html.index("id='summary'") :]
    table = part[: part.index("</table>")]
    first = re.findall(r"<tr><td[^>]*>([^<]*)</td>", table)
    assert first == TABLE1_COLUMNS[1:]


# --- one Φ_exp per sample, α's verdict -------------------------------------------------------


def _phi_mentions(text: str) -> list[str]:
    """Every "Φ_exp <number> ± <error>" (a value with an error right after the name)."""
    return re.findall(r"Φ_exp[ :=|(]{1,4}(" + PM + ")", text)


def test_every_phi_exp_the_report_writes_is_the_one_value_with_its_whole_error(demo, html):
    text = _text(html)
    for i, res in enumerate(demo):
        section = text[text.index(f"Sample {res.name}\n") :]
        if i + 1 < len(demo):
            section = section[: section.index(f"Sample {demo[i + 1].name}\n")]
        found = [m for m in _phi_mentions(section) if "±" in m]
        assert found and set(found) == {_phi(res)}, found
        # the fit error appears only as a labelled part of the budget
        fit = format_err(res.compression.budget.parts["fit"])
        for line in section.splitlines():
            if f"± {fit}" in line:
                assert "diagnostic" in line or "fit error only" in line, line


def test_the_figures_legends_write_the_same_phi_exp(demo, report):
    for res, section in zip(demo, report.samples, strict=True):
        (spec,) = [f[2] for f in section.figures if f[0].startswith("Compression")]
        fig = spec.figure()
        texts = [t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()]
        phis = [m for t in texts for m in _phi_mentions(t)]
        assert phis == [_phi(res)]
    leg = report.summary_figure[2].figure().axes[0].get_legend()
    texts = [t.get_text() for t in leg.get_texts()]
    for res in demo:
        (entry,) = [t for t in texts if t.startswith(f"{res.name}:")]
        assert entry.startswith(f"{res.name}: {_phi(res)}")


def test_a_bare_compression_figure_labels_its_fit_error_as_a_part(demo):
    c = demo[0].compression
    fig = compression_figure(c.fit)
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    (phi,) = [t for t in texts if "Φ P_self" in t]
    assert "fit error only" in phi and "part of Φ_exp's error" in phi


def test_alpha_verdict_is_in_both_tables(demo, report):
    col = TABLE1_COLUMNS.index("α verdict")
    for res, row, section in zip(demo, report.table1, report.samples, strict=True):
        assert row[col] == "ok" == res.shapes.fit.verdict
        assert dict(section.facts)["α verdict"] == "ok"
    withheld = SimpleNamespace(alpha=None, withheld="it uses 3 spectrum bins (needs ≥ 5)",
                               fit=SimpleNamespace(warnings=()))  # fmt: skip
    assert alpha_verdict(withheld) == "withheld: it uses 3 spectrum bins (needs ≥ 5)"
    bends = SimpleNamespace(alpha=(3.0, 0.1), withheld=None,
                            fit=SimpleNamespace(warnings=("the spectrum bends",)))  # fmt: skip
    assert alpha_verdict(bends) == "ok; warning: the spectrum bends"


# --- the Φ vs α figure -----------------------------------------------------------------------


def test_phi_alpha_figure_is_legible_and_says_what_phi_num_is(report):
    cap, png, spec = report.summary_figure
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape[1] >= 800 and img.shape[0] >= 450  # was 506 × 374 px
    ax = spec.figure().axes[0]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    joined = " ".join(texts)
    for words in ("2D bead-spring", "thin-fiber gap", "mean-field window", "k_max 40",
                  "range over k_max 20–40", "drawn: thin-fiber gap, deep mean-field window",
                  "∞ beads", "The paper gives no Φ_num"):  # fmt: skip
        assert words in joined, words
    # the band: drawn, opaque enough to see, and spanning every k_max's mean ± s.e. at α = 3
    from fiberlab.phi_num import load_table

    t = load_table()
    at3 = t[(t["alpha"] == 3.0) & t["phi"].notna()]
    lo = (at3["phi"] - at3["phi_stderr"].fillna(0)).min()
    hi = (at3["phi"] + at3["phi_stderr"].fillna(0)).max()
    (band,) = ax.collections[:1]
    assert band.get_alpha() >= 0.5
    path = band.get_paths()[0].vertices
    drawn = path[np.isclose(path[:, 0], 3.0, atol=0.02)][:, 1]
    assert drawn.min() == pytest.approx(lo, rel=0.05) and drawn.max() == pytest.approx(hi, rel=0.05)
    # where fewer seeds than run have a value (α = 3 at k_max 40: 2 of 4 when written), the
    # legend says it is unresolved, and which
    few = t[(t["n_seeds"] > 0) & (t["n_seeds"] < t["n_runs"]) & t["phi"].notna()]
    unresolved = [x for x in texts if x.startswith("ringed") and "unresolved" in x]
    assert len(unresolved) == (1 if len(few) else 0)
    for r in few.itertuples():
        assert f"{r.n_seeds} of {r.n_runs} at" in unresolved[0]
        assert f"α {r.alpha:g}" in unresolved[0]
    # and why: the shipped fixed window (every seed) has no dip at α = 3 (0.49, 0.57, 0.72)
    if len(few):
        assert "fixed window D/D0 0.1–0.4" in unresolved[0] and "no dip at α 3" in unresolved[0]


def test_the_caption_says_how_to_read_a_sample_far_from_the_band(demo, report):
    text = " ".join(report.summary_text)
    assert "stiffer" in text and "softer" in text and "does not say which" in text
    assert "thin-fiber gap" in text and "mean-field window" in text
    assert "paper gives no Φ values" in text
    for res in demo:
        ref, kmax, _ = phi_num_reference(res.shapes.alpha.value)
        ratio = phi_ratio(tuple(res.compression.phi_exp), tuple(ref))
        assert f"{res.name} {format_pm(*ratio)}" in text
        assert ratio.value > 3  # the demo sits 4–13× above the band (when written)


def test_sample_colours_follow_the_name_alone():
    def colours(names):
        rows = [{"name": n, "alpha": 2.0 + i / 2, "phi_exp": 3.0} for i, n in enumerate(names)]
        ax = phi_alpha_figure(rows, simulated=None).axes[0]
        return {n: c.lines[0].get_color() for n, c in zip(names, ax.containers, strict=True)}

    one, two = colours(["DEN", "PP1", "SW1"]), colours(["ZZ9", "SW1", "AAA", "DEN"])
    assert one["DEN"] == two["DEN"] == sample_style("DEN")[0]
    assert one["SW1"] == two["SW1"] == sample_style("SW1")[0]
    for name in ("DEN", "PP1", "SW1", "ZZ9", "näme \udcff"):
        h = int.from_bytes(
            hashlib.blake2b(name.encode("utf-8", "surrogatepass"), digest_size=8).digest(), "big"
        )
        n = len(SAMPLE_COLOURS)
        m = len(SAMPLE_MARKERS)
        assert sample_style(name) == (SAMPLE_COLOURS[h % n], SAMPLE_MARKERS[(h // n) % m])
    assert "#7f7f7f" not in SAMPLE_COLOURS  # the grey is Φ_num's


# --- text in figures and tables --------------------------------------------------------------


def _all_texts(fig) -> list[str]:
    fig.draw(FigureCanvasAgg(fig).get_renderer())
    return [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))]


def test_no_raw_caret_in_any_figure_or_table(demo, report, html):
    figs = [spec.figure() for s in report.samples for _c, _p, spec in s.figures]
    figs.append(report.summary_figure[2].figure())
    for fig in figs:
        for text in _all_texts(fig):
            outside_math = re.sub(r"\$[^$]*\$", "", text.replace(r"\$", ""))
            assert "^" not in outside_math, text
    assert "^" not in _text(html)
    spectrum = figs[0].axes[0].get_legend().get_texts()[0].get_text()
    assert r"$\propto q^{-\alpha}$" in spectrum


def test_relaxation_tau_has_its_unit():
    fit = SimpleNamespace(
        name="hold.csv", best="stretched exponential", relaxed_at_20s=0.089,
        relaxed_at_end=0.499, duration_s=36012.0,
        params={"stretched exponential": {"p_inf": (0.45, 0.0016), "tau": (3011.2, 55.0),
                                          "beta": (0.35, 0.0008)}},
    )  # fmt: skip
    label, text = _relaxation_fact(fit)
    assert "τ = 3011 ± 55 s" in text and "β = 0.35000 ± 0.00080" in text
    assert "p∞ = 0.4500 ± 0.0016" in text and "at 36000 s" in text


def test_numbers_in_the_sections_follow_the_rounding_rule(html):
    text = _text(html)
    body = text[: text.index("Provenance\n", text.index("Sample SW1"))]
    # a lone number in 10⁻³–10⁵ is written plainly, never as 3.6e+04
    for m in re.findall(r"(?<![\d.])(\d\.?\d*)e([-+]\d+)", body):
        value = float(f"{m[0]}e{m[1]}")
        assert not (1e-3 <= value < 1e5), m
    # a value with an error: the same last decimal place on both sides
    for v, e in re.findall(r"(?<![\d.e(])(-?\d+\.\d+) ± (\d+\.\d+)(?![\de])", body):
        assert len(v.split(".")[1]) == len(e.split(".")[1]), (v, e)


@pytest.mark.parametrize(
    "value, text",
    [(36012.0, "36000"), (2.25e-8, "2.25e-08"), (123456.0, "1.23e+05"), (0.1049, "0.105"),
     (99.96, "100"), (0.0, "0"), (None, "–")],
)  # fmt: skip
def test_format_value_rounds_half_up_and_writes_plain_decimals_in_range(value, text):
    assert format_value(value) == text


def test_format_err_and_pct():
    assert format_err(0.012488) == "0.012" and format_err(4.3e-9) == "4.3e-09"
    assert format_err(0.0996) == "0.10" and format_err(float("nan")) == "–"
    assert format_pct(0.0445) == "4.5 %" and format_pct(0.5, 0.01234) == "50.0 ± 1.2 %"


# --- the PDF -----------------------------------------------------------------------------


def test_pdf_figures_are_vectors_and_only_the_overlays_are_pictures(report, pdf):
    n_overlays = sum(len(s.overlays) for s in report.samples)
    assert len(re.findall(rb"/Subtype\s*/Image", pdf)) == n_overlays
    assert len(pdf) < 1_500_000  # measured: 767 962 bytes (before: 2 697 485, bitmaps)


def test_pdf_pages_are_not_half_empty(report):
    fill = pdf_module.page_fill(report)
    assert all(f >= 0.6 for f in fill[:-1]), [round(f, 2) for f in fill]
    assert len(fill) <= 12  # measured: 9 pages (before: 16)


def _block(h, **kw):
    return pdf_module._Block(h, lambda fig, y, scale=1.0: None, **kw)


def test_pagination_keeps_headings_with_their_text_and_shrinks_figures_to_fit():
    usable = pdf_module._TOP - pdf_module._BOTTOM
    where, n = pdf_module._paginate(
        [_block(0.8 * usable), _block(0.05, keep_with_next=True), _block(0.2)]
    )
    assert n == 2 and where[1][0] == where[2][0] == 1  # the heading went with its text
    where, n = pdf_module._paginate(
        [_block(0.7 * usable), _block(0.36 * usable, pictures=0.33 * usable, min_scale=0.7)]
    )
    assert n == 1 and 0.7 <= where[1][2] < 1  # the figure shrank instead of moving on
    where, n = pdf_module._paginate([_block(0.75 * usable), _block(0.01, min_room=0.3)])
    assert n == 2  # a sample does not start in the last quarter of a page


def test_a_figure_that_cannot_be_drawn_as_vectors_falls_back_to_its_picture(report):
    cap, png, spec = report.samples[0].figures[0]
    calls = []

    def draw(container):  # draws once (the layout), then fails on the page
        calls.append(container)
        if len(calls) > 1:
            raise RuntimeError("injected")
        spec.draw(container)

    broken = FigureSpec(cap, spec.size_in, draw)
    rep = build_report([], title="t", provenance=[])
    rep.samples = [report.samples[0]]
    rep.samples[0] = type(rep.samples[0])(**{**vars(report.samples[0]),
                                              "figures": [(cap, png, broken)]})  # fmt: skip
    out = render_pdf(rep)
    n_overlays = len(rep.samples[0].overlays)
    assert len(re.findall(rb"/Subtype\s*/Image", out)) == n_overlays + 1


def test_pdf_text_is_never_mathtext(demo):
    res = demo[0]
    rep = build_report([res], title="t $\\frac{a}{b}$", provenance=[("x", "$y^2$")])
    assert render_pdf(rep)[:4] == b"%PDF"


def test_a_sample_outside_the_simulated_alpha_range_gets_no_ratio():
    t = pd.DataFrame({"alpha": [2.0, 3.0], "kmax": 40, "phi": [1.0, 1.1], "phi_stderr": 0.01,
                      "n_seeds": 4, "n_runs": 4, "n_fibers": 20, "n_beads": 1000,
                      "zeta_rms_design": 3.0, "verdict": "ok"})  # fmt: skip
    fig = phi_alpha_figure(
        [{"name": "x", "alpha": 9.0, "phi_exp": 5.0}, {"name": "y", "alpha": 2.5, "phi_exp": 5.25}],
        simulated=t,
    )
    texts = [x.get_text() for x in fig.axes[0].get_legend().get_texts()]
    assert "x: 5" in texts  # outside the simulated α: drawn, with no ratio
    ratio = format_pm(*phi_ratio((5.25, float("nan")), (1.05, 0.01)))  # Φ_num's error alone
    assert f"y: 5.25  (× {ratio})" in texts and ratio == "5.000 ± 0.048"
