"""The same content as the HTML report, as a multi-page PDF (matplotlib, no extra tools)."""

from __future__ import annotations

import io
import textwrap

import matplotlib.image as mpimg
import matplotlib.pyplot as plt
from matplotlib.backends.backend_pdf import PdfPages

from ..text import clean
from .model import TABLE1_COLUMNS

__all__ = ["render_pdf"]

A4 = (8.27, 11.69)


class _Page:
    """A4 page filled top to bottom with text blocks, tables and images."""

    def __init__(self, pdf):
        self.pdf = pdf
        self.fig = None
        self.y = 0.0

    def _new(self):
        self.flush()
        self.fig = plt.figure(figsize=A4)
        self.y = 0.95

    def flush(self):
        if self.fig is not None:
            self.pdf.savefig(self.fig)
            plt.close(self.fig)
            self.fig = None

    def need(self, h):
        if self.fig is None or self.y - h < 0.04:
            self._new()

    def text(self, s, size=9, weight="normal", color="black", width=110):
        lines = []
        for para in clean(s).split("\n"):
            lines += textwrap.wrap(para, width) or [""]
        h = 0.016 * len(lines) * size / 9
        self.need(h)
        self.fig.text(
            0.07,
            self.y,
            "\n".join(lines),
            fontsize=size,
            weight=weight,
            color=color,
            va="top",
            family="DejaVu Sans",
        )
        self.y -= h + 0.008

    def table(self, header, rows, col_widths=None, size=6.5):
        h = 0.0165 * (len(rows) + 1)
        self.need(h)
        ax = self.fig.add_axes([0.05, self.y - h, 0.9, h])
        ax.axis("off")
        tb = ax.table(
            cellText=[[clean(c) for c in r] for r in rows] or [["–"] * len(header)],
            colLabels=header,
            loc="upper center",
            cellLoc="left",
            colWidths=col_widths,
        )
        tb.auto_set_font_size(False)
        tb.set_fontsize(size)
        tb.scale(1, 1.2)
        self.y -= h + 0.015

    def image(self, png, caption, width=0.62):
        img = mpimg.imread(io.BytesIO(png), format="png")
        aspect = img.shape[0] / img.shape[1] * A4[0] / A4[1]
        h = width * aspect
        self.need(h + 0.03)
        ax = self.fig.add_axes([(1 - width) / 2, self.y - h, width, h])
        ax.imshow(img)
        ax.axis("off")
        self.y -= h + 0.005
        self.text(caption, size=7.5, color="0.3")


def render_pdf(rep) -> bytes:
    """The report as PDF bytes."""
    buf = io.BytesIO()
    # user text (names, file names, messages) is drawn as it is, never parsed as mathtext
    with plt.rc_context({"text.parse_math": False}), PdfPages(buf) as pdf:
        pg = _Page(pdf)
        pg.text(rep.title, size=16, weight="bold")
        pg.text("Parameters (cf. paper Table 1)", size=11, weight="bold")
        pg.table(TABLE1_COLUMNS, rep.table1, size=5.5)
        if rep.summary_figure:
            pg.image(rep.summary_figure[1], rep.summary_figure[0], width=0.5)
        for n in rep.experiment_notes:
            pg.text(n, size=8, color="0.3")
        for s in rep.samples:
            pg.flush()
            pg.text(f"Sample {s.name}", size=13, weight="bold")
            for k, v in s.errors.items():
                pg.text(f"error — {k}: {v}", size=8, color="#b00020")
            if s.facts:
                pg.table(["quantity", "value"], s.facts, col_widths=[0.3, 0.7], size=7)
            for cap, header, rows in s.tables:
                pg.text(cap, size=9, weight="bold")
                pg.table(header, rows, size=7)
            for k, v in s.skipped.items():
                pg.text(f"not run — {k}: {v}", size=8, color="0.3")
            for w in s.warnings:
                pg.text(f"warning — {w}", size=8, color="#8a5300")
            for n in s.notes:
                pg.text(f"note — {n}", size=8, color="0.3")
            for cap, png in s.figures:
                pg.image(png, cap)
            for name, png in s.overlays.items():
                pg.image(png, f"Detected centerlines: {name}", width=0.8)
            for e in s.exclusions:
                pg.text(f"excluded — {e['image']}: {e['reason']}", size=7.5, color="0.3")
        pg.flush()
        pg.text("Provenance", size=11, weight="bold")
        for label, value in rep.provenance:
            pg.text(f"{label}: {value}", size=7)
        pg.flush()
    return buf.getvalue()
