"""The report's content, built once from results and rendered twice (HTML and PDF)."""

from __future__ import annotations

import io
from dataclasses import dataclass, field

import matplotlib as mpl

from .figures import (
    SAMPLE_STYLE,
    phi_alpha_spec,
    phi_num_conventions,
    phi_num_reference,
    phi_ratio,
    sample_figure_specs,
)
from .format import format_err, format_pct, format_pm, format_value

__all__ = [
    "Report",
    "SampleSection",
    "build_report",
    "format_pm",
    "alpha_verdict",
    "KEY_COLUMNS",
    "TABLE1_COLUMNS",
]


TABLE1_COLUMNS = [
    "sample",
    "material",
    "μ (µg/cm)",
    "κ (J·m)",
    "κ source",
    "μ0 (N)",
    "ρ (1/mm)",
    "α",
    "α verdict",
    "√⟨ζ0²⟩ (µm)",
    "Φ_exp",
    "status",
]

#: The first screen: every sample's headline values (the contents table).
KEY_COLUMNS = ["sample", "status", "α (verdict)", "κ (J·m)", "μ0 (N)", "Φ_exp"]

#: How the parts of Φ_exp's error budget are named in the report.
BUDGET_PART_NAMES = {"fit": "fit", "kappa": "κ", "fiber_count": "N", "spectrum": "spectrum",
                     "replicates": "logs (their fits and scatter)"}

#: Relaxation law parameters as the report writes them: (symbol, unit).
RELAXATION_PARAMS = {"tau": ("τ", "s"), "a": ("a", ""), "p_inf": ("p∞", ""), "beta": ("β", "")}


def _table1_mu(mu):
    """μ of Table 1: a weighed μ with its spread over fibers, a given one with its error."""
    if mu is None:
        return None, None
    return mu.kg_per_m, mu.sd_kg_per_m if mu.sd_kg_per_m is not None else mu.stderr_kg_per_m


def alpha_verdict(shapes) -> str:
    """α's verdict in words: "ok", "ok; warning: …" or "withheld: <reasons>"."""
    if shapes is None:
        return "–"
    fit = shapes.fit
    if shapes.alpha is None:
        return f"withheld: {shapes.withheld}" if shapes.withheld else "withheld"
    warnings = tuple(getattr(fit, "warnings", ()) or ())
    return "ok" + ("".join(f"; warning: {w}" for w in warnings))


def _alpha_text(sh) -> str:
    return "–" if sh is None else ("withheld" if sh.alpha is None else format_pm(*sh.alpha))


def table1_row(res):
    """One row of the paper's Table 1, from the sample's stage results."""
    k, st, sh, c = res.kappa, res.stretching, res.shapes, res.compression
    phi = c.phi_exp if c is not None else None
    return [
        res.name,
        res.material or "–",
        format_pm(*_table1_mu(res.linear_density), scale=1e7),
        format_pm(k.kappa_J_m, k.kappa_stderr_J_m) if k else "–",
        k.source if k else "–",
        format_pm(*st.mu0) if st else "–",
        format_pm(c.geometry.rho_per_m, scale=1e-3) if c else "–",
        _alpha_text(sh),
        alpha_verdict(sh),
        format_pm(sh.zeta_rms_m, scale=1e6) if sh else "–",
        format_pm(*phi) if phi else "–",
        res.status,
    ]


def key_row(res):
    """The contents table's row of a sample: α with its verdict, κ, μ0, Φ_exp (± its whole
    error), and the status (the renderers add its link and colour)."""
    k, st, sh, c = res.kappa, res.stretching, res.shapes, res.compression
    phi = c.phi_exp if c is not None else None
    if sh is None:
        alpha = "–"
    elif sh.alpha is None:
        alpha = "withheld"
    else:
        alpha = f"{format_pm(*sh.alpha)} ({alpha_verdict(sh).split(';')[0]})"
    return [
        res.name,
        res.status,
        alpha,
        format_pm(k.kappa_J_m, k.kappa_stderr_J_m) if k else "–",
        format_pm(*st.mu0) if st else "–",
        format_pm(*phi) if phi else "–",
    ]


def _png(fig) -> bytes:
    # the figures are bare matplotlib Figures (no pyplot): nothing to close
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


@dataclass
class SampleSection:
    name: str
    facts: list  # (label, text)
    figures: list  # (caption, png bytes for the HTML, FigureSpec that draws it on a PDF page)
    overlays: dict  # image name → png bytes
    skipped: dict
    errors: dict
    warnings: list
    notes: list
    exclusions: list
    tables: list = field(default_factory=list)  # (caption, header, rows)
    status: str = ""  # ok / partial / failed
    not_used: dict = field(default_factory=dict)  # input file → why no stage read it


@dataclass
class Report:
    title: str
    provenance: list  # (label, text)
    table1: list
    summary_figure: tuple | None  # (caption, png bytes, FigureSpec), as a sample's figures
    samples: list = field(default_factory=list)
    experiment_notes: list = field(default_factory=list)
    key_rows: list = field(default_factory=list)  # KEY_COLUMNS, one row per sample
    summary_text: list = field(default_factory=list)  # how to read the Φ vs α figure


def _facts(res):
    """(label, text) of every value a sample's section shows, from its stage results."""
    f = []
    if res.shapes is not None:
        f += _shapes_facts(res)
    if res.oscillation is not None:
        f0 = ", ".join(format_pm(r.f0_Hz, r.f0_stderr_Hz) for r in res.oscillation.recordings)
        f.append(("f0 per recording (Hz)", f0))
    if res.kappa is not None:
        k = res.kappa
        f.append(("κ (J·m)", f"{format_pm(k.kappa_J_m, k.kappa_stderr_J_m)} from {k.source}"))
    if res.stretching is not None:
        f.append(("μ0 (N)", format_pm(*res.stretching.mu0)))
    if res.weighing is not None:
        w = res.weighing
        f.append(
            (
                "μ from weighing (µg/cm)",
                f"{format_pm(w.linear_density_kg_per_m, w.linear_density_stderr_kg_per_m, 1e7)}"
                f" (error of the mean; sd over {w.n_weighed} fibers "
                f"{format_err(w.linear_density_sd_kg_per_m, 1e7)})",
            )
        )
        if w.fiber_count is not None:
            f.append(("N from stack mass", format_pm(w.fiber_count, w.fiber_count_stderr)))
    if res.compression is not None:
        check = res.relaxation.check if res.relaxation is not None else None
        alpha = res.shapes.alpha if res.shapes is not None else None
        f += _compression_facts(res.compression, check, alpha)
    if res.relaxation is not None:
        f += [_relaxation_fact(r) for r in res.relaxation.fits]
    return f


def _relaxation_fact(r):
    """One relaxation log: its best law with each parameter in its unit."""
    ps = []
    for name, (v, e) in r.params[r.best].items():
        symbol, unit = RELAXATION_PARAMS.get(name, (name, ""))
        ps.append(f"{symbol} = {format_pm(v, e)}" + (f" {unit}" if unit else ""))
    return (
        f"relaxation {r.name}",
        f"{r.best} ({', '.join(ps)}); relaxed {format_pct(r.relaxed_at_20s)} at 20 s, "
        f"{format_pct(r.relaxed_at_end)} at {format_value(r.duration_s)} s",
    )


def _shapes_facts(res):
    sh = res.shapes
    fit = sh.fit
    subtracted = " (noise floor subtracted)" if res.settings.get("shapes", {}).get(
        "subtract_floor"
    ) else ""
    alpha = format_pm(*sh.alpha) if sh.alpha is not None else "withheld"
    return [
        ("α (bootstrap error)", alpha),
        ("α verdict", alpha_verdict(sh)),
        (
            "fit quality",
            f"rms of ln residuals {format_value(fit.rms_log_residual)}, "
            f"χ²/dof {format_value(fit.chi2_reduced)}",
        ),
        (
            "fit range q (1/mm)",
            f"{format_value(fit.q_min_per_m, 1e-3)} – {format_value(fit.q_max_per_m, 1e-3)}"
            + subtracted,
        ),
        ("fibers measured", str(sh.n_fibers)),
        ("√⟨ζ0²⟩ (µm)", format_pm(sh.zeta_rms_m, scale=1e6)),
        ("largest |ζ0'|", format_value(sh.max_slope)),
        ("α intrinsic (tangent angle over arc length)", sh.intrinsic_summary()),
        ("small-slope model", sh.small_slope_flag or "within its range (bending energy "
         f"{_energy_text(sh)} of the small-slope one)"),
    ]


def _energy_text(sh) -> str:
    chk = sh.slope_check
    return "–" if chk is None else f"{format_value(chk.energy_ratio)}×"


def _budget_facts(c):
    """Φ_exp (the one reported value, ± its whole error) and its error's parts, labelled
    as the diagnostics they are."""
    parts = dict(c.budget.parts)
    names = [BUDGET_PART_NAMES.get(k, k) for k in parts]
    phi = format_pm(*c.phi_exp)
    if len(parts) > 1:
        how = f"the whole error: {' ⊕ '.join(names)}, first-order propagation"
    else:
        how = "its error: the fit's alone"
    out = [("Φ_exp", f"{phi} ({how})")]
    if c.model_flag:
        out.append(("Φ_exp flagged", c.model_flag))
    if len(parts) > 1:
        each = ", ".join(
            f"{BUDGET_PART_NAMES.get(k, k)} ± {format_err(e)}" for k, e in parts.items()
        )
        out.append(
            (
                "Φ_exp error, by part (diagnostic)",
                f"{each}; added in quadrature: ± {format_err(c.phi_exp.stderr)}",
            )
        )
    if len(c.replicates) > 1:
        out.append(("Φ_exp of each log (diagnostic, each with its own error)",
                    "; ".join(_replicate_text(r) for r in c.replicates)))  # fmt: skip
    return out


def _replicate_text(r) -> str:
    if r.fit.withheld is not None:
        return f"{r.label}: withheld ({r.fit.withheld})"
    if r.budget is None:
        return f"{r.label}: no Φ_exp"
    return f"{r.label}: {format_pm(r.budget.phi_exp, r.budget.stderr)}"


def _ratio_fact(c, alpha):
    """Φ_exp / Φ_num at the sample's α (the Φ vs α figure's reading, as a number)."""
    if alpha is None:
        return ("Φ_exp / Φ_num(α)", "– (α withheld)")
    ref, kmax, why = phi_num_reference(alpha.value)
    if ref is None:
        return ("Φ_exp / Φ_num(α)", f"– ({why})")
    r = phi_ratio(tuple(c.phi_exp), tuple(ref))
    return (
        "Φ_exp / Φ_num(α)",
        f"{format_pm(*r)} (Φ_num({format_value(alpha.value)}) = {format_pm(*ref)} at k_max "
        f"{kmax}, fiberlab's 2D simulations: see the Φ vs α figure)",
    )


def _compression_facts(c, check=None, alpha=None):
    fit, g, f = c.fit, c.geometry, []
    theory = c.budget is not None
    if theory:
        f += _budget_facts(c)
        f.append(_ratio_fact(c, alpha))
    f += [
        (
            "D0 (mm)",
            f"{format_pm(fit.D0_m, fit.D0_stderr_m, 1e3)} "
            f"({'fitted' if fit.D0_detected else 'given'})",
        ),
        ("d0 (mm)", format_value(fit.d0_m, 1e3, digits=4)),
        (
            "N, fibers per plane, ρ (1/mm)",
            f"{format_value(g.fiber_count, digits=4)}, {format_value(g.planes_count, digits=4)}, "
            f"{format_value(g.rho_per_m, 1e-3, digits=4)}",
        ),
    ]
    lo, hi = c.rows_used
    f.append(("log rows fitted", f"lines {lo}–{hi} ({c.n_cycles} loading ramp(s) in the log)"))
    if theory:
        f.append(
            (
                "P_self UV cutoff",
                f"k_max q = {format_value(fit.k_max_per_m, 1e-3, digits=4)} 1/mm "
                f"({fit.n_modes} modes)",
            )
        )
    for cy in c.cycles:
        phi = format_pm(cy.phi_exp, cy.phi_exp_fit_stderr)
        D0 = format_value(cy.D0_m, 1e3, digits=4) if cy.D0_m is not None else "–"
        f.append(
            (
                f"cycle {cy.cycle} (diagnostic)",
                f"Φ refitted on this ramp alone {phi} (fit error only), D0 {D0} mm, "
                f"hysteresis {format_pct(cy.hysteresis)} (lines {cy.lines[0]}–{cy.lines[1]})"
                + (f"; {cy.error}" if cy.error else ""),
            )
        )
    if check is not None:
        f.append(
            (
                "compression run",
                f"{format_value(check.duration_s)} s, strain rate "
                f"{format_value(check.strain_rate_per_s)}/s, relaxation over it "
                f"{format_pct(check.predicted_relaxation)}",
            )
        )
    ref = fit.aic if theory else min((p.aic for p in fit.peers if p.withheld is None),
                                     default=float("nan"))  # fmt: skip
    vs = "ours" if theory else "the best"
    for p in fit.peers:
        if p.withheld is not None:
            f.append((f"{p.name} law", f"withheld: {p.withheld}"))
            continue
        d_aic = p.aic - ref
        sign = "+" if d_aic >= 0 else "−"
        warn = f" (warning: {p.warning})" if getattr(p, "warning", "") else ""
        f.append(
            (
                f"{p.name} law",
                f"A = {format_pm(p.params['A_Pa'], p.stderr.get('A_Pa'))} Pa, "
                f"n = {format_pm(p.params['n'], p.stderr.get('n'))}, "
                f"ΔAIC vs {vs} = {sign}{format_value(abs(d_aic))}{warn}",
            )
        )
    return f


def _tables(res):
    out = []
    if "masses" in res.tables:
        t = res.tables["masses"]
        rows = [
            [
                i + 1,
                format_value(m, 1e6, digits=4),
                format_value(L, 1e3, digits=4),
                format_value(mu, 1e7, digits=4),
            ]
            for i, (m, L, mu) in enumerate(
                zip(t["mass_kg"], t["length_m"], t["linear_density_kg_per_m"], strict=True)
            )
        ]
        out.append(
            ("Single-fiber weighing", ["fiber", "mass (mg)", "length (mm)", "μ (µg/cm)"], rows)
        )
    return out


def _why(exc) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return type(exc).__name__ + (f": {text[:100]}" if text else "")


def _phi_rows(results):
    """The samples the Φ vs α figure draws (α and Φ_exp both results), as its rows."""
    return [
        {
            "name": r.name,
            "alpha": r.shapes.alpha.value,
            "alpha_stderr": r.shapes.alpha.stderr,
            "phi_exp": r.compression.phi_exp.value,
            "phi_exp_stderr": r.compression.phi_exp.stderr,
            "n_modes": r.compression.fit.n_modes,
        }
        for r in results
        if r.shapes is not None
        and r.shapes.alpha is not None
        and r.compression is not None
        and r.compression.phi_exp is not None
    ]


def _left_out(results, drawn):
    """'NAME (why)' for each sample the Φ vs α figure does not draw."""
    out = []
    for r in results:
        if r.name in drawn:
            continue
        if r.shapes is None:
            why = "no shapes"
        elif r.shapes.alpha is None:
            why = "α withheld"
        elif r.compression is None:
            why = "no compression"
        else:
            why = "no Φ_exp"
        out.append(f"{r.name} ({why})")
    return out


def _span(values, fmt=str) -> str:
    lo, hi = min(values), max(values)
    return fmt(lo) if lo == hi else f"{fmt(lo)}–{fmt(hi)}"


def summary_text(rows, left_out=()) -> list:
    """How to read the Φ vs α figure, in paragraphs: what it draws, Φ_num's conventions and
    what a sample far from the band means, with the samples' own Φ_exp / Φ_num."""
    conv = phi_num_conventions()
    ks = conv["kmax"]
    kspan = _span(ks)
    paras = [
        "Points: each sample's Φ_exp, the one free factor of P = ρ (P_ref + Φ_exp P_self) "
        "fitted to its compression log, with P_self computed from its own measured spectrum "
        "and κ; error bars: Φ_exp's whole error and α's bootstrap error. "
        f"Grey: Φ_num, the same factor fitted to fiberlab's own 2D bead-spring simulations "
        f"({conv['settings']}; extrapolated to infinite bead resolution), one line per "
        f"highest mode kept (k_max {kspan}), the band their range. Φ_num depends on "
        f"conventions the paper does not fix, and the paper gives no Φ values to compare "
        f"with: here the {conv['gap']}, and Φ fitted in the mean-field window "
        f"({conv['window']}); other conventions give other values (docs/simulations.md)."
    ]
    if conv["few_seeds"]:
        where = "; ".join(
            f"α {a:g} at k_max {k}: {s} of {n} seeds" for a, k, s, n in conv["few_seeds"]
        )
        paras.append(
            f"Ringed Φ_num values, joined by faint lines ({where}), come from fewer seeds "
            "than were run (the others have no mean-field window): the dip there is not "
            "resolved, and a sample's Φ_exp / Φ_num that uses one says so."
        )
    ratios = []
    for r in rows:
        ref, kmax, _why = phi_num_reference(r["alpha"])
        if ref is not None:
            ratio = phi_ratio((r["phi_exp"], r["phi_exp_stderr"]), tuple(ref))
            ratios.append(f"{r['name']} {format_pm(*ratio)}")
    here = f" (Φ_exp / Φ_num at k_max {max(ks)}: {', '.join(ratios)})" if ratios else ""
    modes = [r["n_modes"] for r in rows if r.get("n_modes")]
    kept = (
        f" A sample's P_self keeps all its resolved modes (here {_span(modes)}), more than "
        f"the simulations' {kspan}, and Φ_num changes with k_max (the band)."
        if modes and ks and max(modes) > max(ks)
        else ""
    )
    paras.append(
        "How to read it: a sample on the band compresses as the simulated 2D stacks of its α "
        f"do. A sample far above it{here} is stiffer than mean-field theory with the "
        "simulations' factor predicts for that α. That can mean the real stack has what the "
        "2D simulations leave out (fibers crossing in three dimensions, friction between "
        "them), or that what P_self is computed from is off (κ, the spectrum's amplitude, "
        "N): Φ_exp multiplies P_self, so it takes up any error in them. Φ_exp alone does "
        "not say which. A sample far below the band is softer than the simulations (which "
        f"can mean, e.g., fibers that slide past each other, which the simulations forbid).{kept}"
    )
    if left_out:
        paras.append("Not drawn: " + ", ".join(left_out) + ".")
    return paras


def _summary(results, notes):
    """(figure, text) of the Φ vs α summary; (None, []) when no sample has both values."""
    rows = _phi_rows(results)
    if not rows:
        return None, []
    caption = ("Φ_exp vs α across samples, beside fiberlab's simulated Φ_num (the paper's "
               "Φ vs α axes; the paper gives no Φ values to compare with)")
    try:
        spec = phi_alpha_spec(
            [{k: v for k, v in r.items() if k != "n_modes"} for r in rows], caption=caption
        )
        with mpl.rc_context(SAMPLE_STYLE):  # ticks are made while saving: in the style
            figure = (caption, _png(spec.figure()), spec)
    except Exception as exc:  # the tables and the samples' sections still go out
        notes.append(f"the Φ_exp vs α figure could not be drawn ({_why(exc)})")
        return None, []
    try:
        text = summary_text(rows, _left_out(results, {r["name"] for r in rows}))
    except Exception as exc:
        text = [f"(how to read this figure could not be written: {_why(exc)})"]
    return figure, text


def build_report(results, *, title, provenance, experiment_notes=()):
    """Assemble the report content: every figure drawn once to PNG (for the HTML) and kept
    as its recipe (:class:`~fiberlab.report.figures.FigureSpec`), which the PDF draws again
    as vectors."""
    notes = list(experiment_notes)
    summary, text = _summary(results, notes)
    rep = Report(
        title=title,
        provenance=provenance,
        table1=[],
        summary_figure=summary,
        experiment_notes=notes,
        summary_text=text,
    )
    for res in results:
        try:
            row, key, facts, tables = table1_row(res), key_row(res), _facts(res), _tables(res)
        except Exception as exc:  # a bug in one sample's section must not cost the report
            blank = ["–"] * (len(TABLE1_COLUMNS) - 3)
            row = [res.name, res.material or "–", *blank, res.status]
            key = [res.name, res.status] + ["–"] * (len(KEY_COLUMNS) - 2)
            facts = [("report", f"this sample's values could not be shown ({_why(exc)})")]
            tables = []
        rep.table1.append(row)
        rep.key_rows.append(key)
        failures = []
        figs = [
            (spec.caption, png, spec)
            for spec, png in sample_figure_specs(res, failures=failures, render=_png)
        ]
        drawing = [f"figure not drawn: {cap} ({_why(exc)})" for cap, exc in failures]
        rep.samples.append(
            SampleSection(
                name=res.name,
                facts=facts,
                figures=figs,
                overlays=res.overlays,
                skipped=res.skipped,
                errors=res.errors,
                warnings=res.warnings,
                notes=list(res.notes) + drawing,
                exclusions=res.exclusions,
                tables=tables,
                status=res.status,
                not_used=res.not_used,
            )
        )
    return rep
