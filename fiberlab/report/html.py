"""One self-contained HTML file (figures embedded as data URIs, no external resources)."""

from __future__ import annotations

import base64
import html

from .model import TABLE1_COLUMNS

__all__ = ["render_html"]

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:2px solid #ddd;padding-bottom:.2em;
margin-top:2em}h3{margin-bottom:.3em}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f2f2f2}.fig{display:inline-block;margin:.4em;vertical-align:top;max-width:48%}
.fig img{max-width:100%}.fig p{font-size:.85em;color:#555;margin:.2em 0}
.warn{color:#8a5300}.err{color:#b00020}.skip{color:#555}
.thumbs a{display:inline-block;margin:.3em;text-align:center;font-size:.8em}
.thumbs img{height:120px;border:1px solid #ccc}
code{background:#f5f5f5;padding:0 .2em}
"""


def _img(png: bytes, alt: str, style="") -> str:
    b64 = base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{b64}" {style}>'


def _table(header, rows):
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def _list(items, cls):
    if not items:
        return ""
    return (
        f'<ul class="{cls}">' + "".join(f"<li>{html.escape(str(i))}</li>" for i in items) + "</ul>"
    )


def render_html(rep) -> str:
    """The report as one HTML document (str)."""
    p = [
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>{html.escape(rep.title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(rep.title)}</h1>",
        "<h2>Parameters (cf. paper Table 1)</h2>",
        _table(TABLE1_COLUMNS, rep.table1),
    ]
    if rep.summary_figure:
        cap, png = rep.summary_figure
        p.append(f'<div class="fig">{_img(png, cap)}<p>{html.escape(cap)}</p></div>')
    p.append(_list(rep.experiment_notes, "skip"))
    for s in rep.samples:
        p.append(f"<h2 id='{html.escape(s.name)}'>Sample {html.escape(s.name)}</h2>")
        if s.errors:
            p.append(
                "<h3 class='err'>Errors</h3>"
                + _list([f"{k}: {v}" for k, v in s.errors.items()], "err")
            )
        if s.facts:
            p.append(_table(["quantity", "value"], s.facts))
        for cap, header, rows in s.tables:
            p.append(f"<h3>{html.escape(cap)}</h3>" + _table(header, rows))
        if s.skipped:
            p.append(
                "<h3>Stages not run</h3>"
                + _list([f"{k}: {v}" for k, v in s.skipped.items()], "skip")
            )
        if s.warnings:
            p.append("<h3 class='warn'>Warnings</h3>" + _list(s.warnings, "warn"))
        if s.notes:
            p.append("<h3>Notes</h3>" + _list(s.notes, "skip"))
        for cap, png in s.figures:
            p.append(f'<div class="fig">{_img(png, cap)}<p>{html.escape(cap)}</p></div>')
        if s.overlays:
            p.append("<h3>Detected centerlines (QC; click for full size)</h3><div class='thumbs'>")
            for name, png in s.overlays.items():
                b64 = base64.b64encode(png).decode("ascii")
                p.append(
                    f"<a href='data:image/png;base64,{b64}' target='_blank'>"
                    f"{_img(png, name)}<br>{html.escape(name)}</a>"
                )
            p.append("</div>")
        if s.exclusions:
            p.append(
                "<h3>Excluded objects</h3>"
                + _list([f"{e['image']}: {e['reason']}" for e in s.exclusions], "skip")
            )
    p.append("<h2>Provenance</h2>")
    p.append(_table(["item", "value"], rep.provenance))
    p.append("</body></html>")
    return "\n".join(x for x in p if x)
