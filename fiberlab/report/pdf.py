"""The same content as the HTML report, as a multi-page PDF (matplotlib, no extra tools).

The document is laid out in two passes: first every block (text, table, picture) is measured
and given its page, then it is drawn; so the contents on the first page can name the page on
which each sample starts.  QC overlays are drawn from the same small pictures the HTML
embeds (:func:`fiberlab.report.html.thumbnail`).  Tables get their column widths from their
text and wrap long cells, so no cell runs into the next.
"""

from __future__ import annotations

import io
import textwrap
from dataclasses import dataclass, field

import matplotlib as mpl
import matplotlib.image as mpimg
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from matplotlib.table import Table

from ..text import clean
from .html import thumbnail
from .model import TABLE1_COLUMNS

__all__ = ["render_pdf"]

A4 = (8.27, 11.69)
_TOP, _BOTTOM, _LEFT, _WIDTH = 0.95, 0.05, 0.07, 0.86
_PT = 1 / (A4[1] * 72)  # one point as a fraction of the page height
_STATUS_COLOUR = {"ok": "#2e7d32", "partial": "#b26a00", "failed": "#b00020"}


@dataclass
class _Block:
    height: float  # fraction of the page height, gap below included
    draw: object  # draw(fig, y_top) -> None
    new_page: bool = False
    key: str | None = None  # where a section starts (for the contents)


@dataclass
class _Doc:
    blocks: list = field(default_factory=list)

    def add(self, block):
        self.blocks.append(block)

    # --- text ----------------------------------------------------------------------------
    def text(self, s, size=9, weight="normal", color="black", *, key=None, new_page=False):
        """Wrapped text; a paragraph longer than a page is cut into page-sized blocks."""
        width = max(20, int(_WIDTH * A4[0] * 72 / (0.64 * size)))  # 0.64 em: hex digits
        lines = []
        for para in clean(s).split("\n"):
            lines += textwrap.wrap(para, width, break_long_words=True) or [""]
        per_page = max(1, int((_TOP - _BOTTOM) / (1.35 * size * _PT)) - 1)
        for i in range(0, len(lines), per_page):
            chunk = "\n".join(lines[i : i + per_page])
            n = len(lines[i : i + per_page])
            h = 1.35 * size * _PT * n

            def draw(fig, y, chunk=chunk):
                fig.text(
                    _LEFT,
                    y,
                    chunk,
                    fontsize=size,
                    weight=weight,
                    color=color,
                    va="top",
                    family="DejaVu Sans",
                    linespacing=1.2,
                )

            self.add(_Block(h + 4 * _PT, draw, new_page and i == 0, key if i == 0 else None))

    # --- tables --------------------------------------------------------------------------
    def table(self, header, rows, size=7.0, max_rows=40):
        """A table whose column widths follow its text; cells wrap instead of overflowing."""
        n = max([len(header), *(len(r) for r in rows)])
        header = [clean(c) for c in header] + [""] * (n - len(header))
        rows = [[clean(c) for c in r] + [""] * (n - len(r)) for r in rows] or [["–"] * n]
        widths = _column_chars(header, rows, _WIDTH * A4[0] * 72 / (0.6 * size))
        for i in range(0, len(rows), max_rows):
            self._table_block(header, rows[i : i + max_rows], widths, size)

    def _table_block(self, header, rows, widths, size):
        cells = [
            [textwrap.wrap(c, max(1, int(w))) or [""] for c, w in zip(r, widths, strict=True)]
            for r in [header, *rows]
        ]
        line = 1.25 * size * _PT
        heights = [line * max(len(c) for c in r) + 0.6 * size * _PT for r in cells]
        total = sum(heights)
        fracs = [w / sum(widths) for w in widths]

        def draw(fig, y):
            ax = fig.add_axes([_LEFT - 0.02, y - total, _WIDTH + 0.04, total])
            ax.axis("off")
            tb = Table(ax, bbox=[0, 0, 1, 1])
            tb.auto_set_font_size(False)
            for r, (row, h) in enumerate(zip(cells, heights, strict=True)):
                for c, (text, f) in enumerate(zip(row, fracs, strict=True)):
                    cell = tb.add_cell(
                        r, c, width=f, height=h / total, text="\n".join(text), loc="left"
                    )
                    cell.get_text().set_fontsize(size)
                    cell.get_text().set_linespacing(1.05)
                    cell.PAD = min(0.1, 0.005 / f)  # the same small indent in every column
                    if r == 0:
                        cell.set_facecolor("#f2f2f2")
            ax.add_table(tb)

        self.add(_Block(total + 8 * _PT, draw))

    # --- pictures ------------------------------------------------------------------------
    def image(self, img, caption, width=0.62):
        """A picture (array) ``width`` of the page wide, centred, with its caption below."""
        aspect = img.shape[0] / img.shape[1] * A4[0] / A4[1]
        h = width * aspect

        def draw(fig, y):
            ax = fig.add_axes([(1 - width) / 2, y - h, width, h])
            ax.imshow(img, interpolation="antialiased")
            ax.axis("off")

        self.add(_Block(h + 3 * _PT, draw))
        self.text(caption, size=7.5, color="0.3")


def _column_chars(header, rows, capacity):
    """Column widths (characters) that fill ``capacity``: each column's longest line, the
    widest cut down first (water-filling) when they do not fit; headers may wrap."""
    natural = []
    for c in range(len(header)):
        longest = max((len(r[c]) for r in rows if c < len(r)), default=1)
        word = max((len(w) for w in header[c].split()), default=1)
        natural.append(max(4, longest, min(len(header[c]), max(word, 12))))
    if sum(natural) <= capacity:
        return [n * capacity / sum(natural) for n in natural]
    lo, hi = 4.0, float(max(natural))
    for _ in range(40):  # the cap t with sum(min(n, t)) = capacity
        t = (lo + hi) / 2
        lo, hi = (t, hi) if sum(min(n, t) for n in natural) < capacity else (lo, t)
    return [min(n, lo) for n in natural]


def _png_array(png):
    return mpimg.imread(io.BytesIO(png), format="png")


def _overlay_array(png):
    th = thumbnail(png)
    if th is None:
        return None
    import cv2
    import numpy as np

    bgr = cv2.imdecode(np.frombuffer(th[1], np.uint8), cv2.IMREAD_COLOR)
    return None if bgr is None else bgr[:, :, ::-1]


def _counts(s) -> str:
    parts = [
        f"{n} {word}{'s' if n != 1 else ''}"
        for n, word in ((len(s.errors), "error"), (len(s.warnings), "warning"))
        if n
    ]
    return f" ({', '.join(parts)})" if parts else ""


def _layout(rep):
    doc = _Doc()
    pages = {}  # key → page number (1-based), filled by the pagination

    doc.text(rep.title, size=16, weight="bold")
    entries = [("summary", "Parameters of all samples (cf. paper Table 1)")]
    entries += [
        (f"sample-{i}", f"Sample {s.name}: {s.status or 'unknown'}{_counts(s)}")
        for i, s in enumerate(rep.samples)
    ]
    entries.append(("provenance", "Provenance"))
    doc.text("Contents", size=11, weight="bold")
    toc_h = 1.35 * 8 * _PT * len(entries)

    def draw_toc(fig, y):
        for j, (key, label) in enumerate(entries):
            yy = y - j * 1.35 * 8 * _PT
            fig.text(_LEFT + 0.02, yy, clean(label), fontsize=8, va="top")
            fig.text(_LEFT + _WIDTH, yy, f"page {pages.get(key, '?')}", fontsize=8,
                     va="top", ha="right")  # fmt: skip

    doc.add(_Block(toc_h + 6 * _PT, draw_toc))
    doc.text("Parameters (cf. paper Table 1)", size=11, weight="bold", key="summary")
    doc.table(TABLE1_COLUMNS, rep.table1, size=5.5)
    if rep.summary_figure:
        doc.image(_png_array(rep.summary_figure[1]), rep.summary_figure[0], width=0.55)
    for n in rep.experiment_notes:
        doc.text(n, size=8, color="0.3")
    for i, s in enumerate(rep.samples):
        doc.text(f"Sample {s.name}", size=13, weight="bold", key=f"sample-{i}", new_page=True)
        doc.text(
            f"status: {s.status or 'unknown'}{_counts(s)}",
            size=9,
            weight="bold",
            color=_STATUS_COLOUR.get(s.status, "0.3"),
        )
        for k, v in s.errors.items():
            doc.text(f"error — {k}: {v}", size=8, color="#b00020")
        for w in s.warnings:
            doc.text(f"warning — {w}", size=8, color="#8a5300")
        for k, v in s.skipped.items():
            doc.text(f"not run — {k}: {v}", size=8, color="0.3")
        if s.facts:
            doc.table(["quantity", "value"], s.facts, size=7)
        for cap, header, rows in s.tables:
            doc.text(cap, size=9, weight="bold")
            doc.table(header, rows, size=7)
        for n in s.notes:
            doc.text(f"note — {n}", size=8, color="0.3")
        for cap, png in s.figures:
            doc.image(_png_array(png), cap)
        for name, png in s.overlays.items():
            img = _overlay_array(png)
            if img is None:
                doc.text(f"Detected centerlines: {name} (picture not readable)", size=7.5)
            else:
                doc.image(img, f"Detected centerlines: {name}", width=0.8)
        for e in s.exclusions:
            doc.text(f"excluded — {e['image']}: {e['reason']}", size=7.5, color="0.3")
    doc.text("Provenance", size=11, weight="bold", key="provenance", new_page=True)
    for label, value in rep.provenance:
        doc.text(f"{label}: {value}", size=7)
    return doc, pages


def _paginate(blocks):
    """The page (0-based) of each block and the number of pages."""
    page, y, out = 0, _TOP, []
    for b in blocks:
        if (b.new_page and y < _TOP) or (y - b.height < _BOTTOM and y < _TOP):
            page, y = page + 1, _TOP
        out.append((page, y))
        y -= b.height
    return out, page + 1


def render_pdf(rep) -> bytes:
    """The report as PDF bytes."""
    buf = io.BytesIO()
    # user text (names, file names, messages) is drawn as it is, never parsed as mathtext
    with mpl.rc_context({"text.parse_math": False}):
        doc, pages = _layout(rep)
        where, n_pages = _paginate(doc.blocks)
        for b, (page, _) in zip(doc.blocks, where, strict=True):
            if b.key is not None:
                pages[b.key] = page + 1
        with PdfPages(buf) as pdf:
            fig, current = None, -1
            for b, (page, y) in zip(doc.blocks, where, strict=True):
                if page != current:
                    if fig is not None:
                        pdf.savefig(fig)
                    fig, current = _page(rep.title, page, n_pages), page
                b.draw(fig, y)
            if fig is not None:
                pdf.savefig(fig)
    return buf.getvalue()


def _page(title, page, n_pages):
    fig = Figure(figsize=A4)
    fig.text(
        0.5,
        _BOTTOM / 2,
        f"{clean(title)} — page {page + 1} of {n_pages}",
        fontsize=7,
        color="0.45",
        ha="center",
        va="center",
    )
    return fig
