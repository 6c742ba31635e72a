"""The report's content, built once from results and rendered twice (HTML and PDF)."""

from __future__ import annotations

import io
from dataclasses import dataclass, field

from .figures import phi_alpha_figure, sample_figures
from .format import format_pct, format_pm

__all__ = ["Report", "SampleSection", "build_report", "format_pm"]


TABLE1_COLUMNS = [
    "sample",
    "material",
    "μ (µg/cm)",
    "κ (J·m)",
    "κ source",
    "μ0 (N)",
    "ρ (1/mm)",
    "α",
    "⟨ζ0²⟩^½ (µm)",
    "Φ_exp",
    "status",
]


def _table1_mu(mu):
    """μ of Table 1: a weighed μ with its spread over fibers, a given one with its error."""
    if mu is None:
        return None, None
    return mu.kg_per_m, mu.sd_kg_per_m if mu.sd_kg_per_m is not None else mu.stderr_kg_per_m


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
        ("withheld" if sh.alpha is None else format_pm(*sh.alpha)) if sh else "–",
        format_pm(sh.zeta_rms_m, scale=1e6) if sh else "–",
        format_pm(*phi) if phi else "–",
        res.status,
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
    figures: list  # (caption, png bytes, matplotlib figure for the PDF)
    overlays: dict  # image name → png bytes
    skipped: dict
    errors: dict
    warnings: list
    notes: list
    exclusions: list
    tables: list = field(default_factory=list)  # (caption, header, rows)
    status: str = ""  # ok / partial / failed


@dataclass
class Report:
    title: str
    provenance: list  # (label, text)
    table1: list
    summary_figure: tuple | None
    samples: list = field(default_factory=list)
    experiment_notes: list = field(default_factory=list)


def _facts(res):
    """(label, text) of every value a sample's section shows, from its stage results."""
    f = []
    if res.shapes is not None:
        f += _shapes_facts(res)
    if res.oscillation is not None:
        f0 = ", ".join(f"{r.f0_Hz:.5g}" for r in res.oscillation.recordings)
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
                f"{w.linear_density_sd_kg_per_m * 1e7:.2g})",
            )
        )
        if w.fiber_count is not None:
            f.append(("N from stack mass", format_pm(w.fiber_count, w.fiber_count_stderr)))
    if res.compression is not None:
        check = res.relaxation.check if res.relaxation is not None else None
        f += _compression_facts(res.compression, check)
    if res.relaxation is not None:
        for r in res.relaxation.fits:
            ps = ", ".join(
                f"{name} = {format_pm(v, e)}" for name, (v, e) in r.params[r.best].items()
            )
            f.append(
                (
                    f"relaxation {r.name}",
                    f"{r.best} ({ps}); relaxed {format_pct(r.relaxed_at_20s)} at 20 s, "
                    f"{format_pct(r.relaxed_at_end)} at {r.duration_s:.3g} s",
                )
            )
    return f


def _shapes_facts(res):
    sh = res.shapes
    fit = sh.fit
    subtracted = " (noise floor subtracted)" if res.settings.get("shapes", {}).get(
        "subtract_floor"
    ) else ""
    alpha = format_pm(*sh.alpha) if sh.alpha is not None else f"withheld: {sh.withheld}"
    return [
        ("α (bootstrap error)", alpha),
        (
            "fit quality",
            f"rms of ln residuals {fit.rms_log_residual:.3g}, χ²/dof {fit.chi2_reduced:.3g}",
        ),
        (
            "fit range q (1/mm)",
            f"{fit.q_min_per_m * 1e-3:.3g} – {fit.q_max_per_m * 1e-3:.3g}" + subtracted,
        ),
        ("fibers measured", str(sh.n_fibers)),
        ("⟨ζ0²⟩^½ (µm)", format_pm(sh.zeta_rms_m, scale=1e6)),
        ("largest |ζ0'|", f"{sh.max_slope:.3g}"),
    ]


def _compression_facts(c, check=None):
    fit, g, f = c.fit, c.geometry, []
    theory = c.budget is not None
    if theory:
        others = [k for k in c.budget.parts if k != "fit"]
        f.append(
            (
                "Φ_exp",
                format_pm(*c.phi_exp)
                + (
                    f" (error: fit ⊕ {' ⊕ '.join(others)}, first-order propagation)"
                    if others
                    else " (fit error)"
                ),
            )
        )
    f += [
        (
            "D0 (mm)",
            f"{format_pm(fit.D0_m, fit.D0_stderr_m, 1e3)} "
            f"({'fitted' if fit.D0_detected else 'given'})",
        ),
        ("d0 (mm)", f"{fit.d0_m * 1e3:.4g}"),
        (
            "N, fibers per plane, ρ (1/mm)",
            f"{g.fiber_count:.4g}, {g.planes_count:.4g}, {g.rho_per_m * 1e-3:.4g}",
        ),
    ]
    lo, hi = c.rows_used
    f.append(("log rows fitted", f"lines {lo}–{hi} ({c.n_cycles} loading ramp(s) in the log)"))
    if theory:
        f.append(
            (
                "P_self UV cutoff",
                f"k_max q = {fit.k_max_per_m * 1e-3:.4g} 1/mm ({fit.n_modes} modes)",
            )
        )
    for cy in c.cycles:
        phi = format_pm(cy.phi_exp, cy.phi_exp_fit_stderr)
        D0 = f"{cy.D0_m * 1e3:.4g}" if cy.D0_m is not None else "–"
        f.append(
            (
                f"cycle {cy.cycle}",
                f"Φ_exp {phi} (fit error), D0 {D0} mm, hysteresis "
                f"{format_pct(cy.hysteresis)} (lines {cy.lines[0]}–{cy.lines[1]})"
                + (f"; {cy.error}" if cy.error else ""),
            )
        )
    if check is not None:
        f.append(
            (
                "compression run",
                f"{check.duration_s:.3g} s, strain rate {check.strain_rate_per_s:.3g}/s, "
                f"relaxation over it {100 * check.predicted_relaxation:.1f} %",
            )
        )
    ref = fit.aic if theory else min(p.aic for p in fit.peers)
    vs = "ours" if theory else "the best"
    for p in fit.peers:
        f.append(
            (
                f"{p.name} law",
                f"A = {format_pm(p.params['A_Pa'])} Pa, n = {p.params['n']:.3g}, "
                f"ΔAIC vs {vs} = {p.aic - ref:+.1f}",
            )
        )
    return f


def _tables(res):
    out = []
    if "masses" in res.tables:
        t = res.tables["masses"]
        rows = [
            [i + 1, f"{m * 1e6:.4g}", f"{L * 1e3:.4g}", f"{mu * 1e7:.4g}"]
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


def build_report(results, *, title, provenance, experiment_notes=()):
    """Assemble the report content (figures rendered to PNG once, kept for the PDF)."""
    rows = [
        r
        for r in results
        if r.shapes is not None
        and r.shapes.alpha is not None
        and r.compression is not None
        and r.compression.phi_exp is not None
    ]
    summary = None
    notes = list(experiment_notes)
    if rows:
        try:
            fig = phi_alpha_figure(
                [
                    {
                        "name": r.name,
                        "alpha": r.shapes.alpha.value,
                        "alpha_stderr": r.shapes.alpha.stderr,
                        "phi_exp": r.compression.phi_exp.value,
                        "phi_exp_stderr": r.compression.phi_exp.stderr,
                    }
                    for r in rows
                ]
            )
            summary = ("Φ_exp vs α across samples (cf. paper Fig. 15)", _png(fig))
        except Exception as exc:  # the tables and the samples' sections still go out
            notes.append(f"the Φ_exp vs α figure could not be drawn ({_why(exc)})")
    rep = Report(
        title=title,
        provenance=provenance,
        table1=[],
        summary_figure=summary,
        experiment_notes=notes,
    )
    for res in results:
        try:
            rep.table1.append(table1_row(res))
            facts, tables = _facts(res), _tables(res)
        except Exception as exc:  # a bug in one sample's section must not cost the report
            blank = ["–"] * (len(TABLE1_COLUMNS) - 3)
            rep.table1.append([res.name, res.material or "–", *blank, res.status])
            facts = [("report", f"this sample's values could not be shown ({_why(exc)})")]
            tables = []
        failures = []
        figs = sample_figures(res, failures=failures, render=_png)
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
            )
        )
    return rep
