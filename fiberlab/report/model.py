"""The report's content, built once from results and rendered twice (HTML and PDF)."""

from __future__ import annotations

import io
from dataclasses import dataclass, field

import matplotlib.pyplot as plt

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


def table1_row(res):
    v = res.values
    mu = res.settings.get("fiber", {}).get("linear_density")
    mu_err = res.settings.get("fiber", {}).get("linear_density_stderr")
    if mu is None and "linear_density_kg_per_m" in v:
        mu, mu_err = v["linear_density_kg_per_m"], v["linear_density_sd_kg_per_m"]
    return [
        res.name,
        res.material or "–",
        format_pm(mu, mu_err, scale=1e7),
        format_pm(v.get("kappa_J_m"), v.get("kappa_stderr_J_m")),
        v.get("kappa_source", "–"),
        format_pm(v.get("mu0_N"), v.get("mu0_stderr_N")),
        format_pm(v.get("rho_per_m"), scale=1e-3),
        format_pm(v.get("alpha"), v.get("alpha_stderr"))
        if v.get("alpha_verdict", "ok") == "ok"
        else "withheld",
        format_pm(v.get("zeta_rms_m"), scale=1e6),
        format_pm(v.get("phi_exp"), v.get("phi_exp_stderr")),
        res.status,
    ]


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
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
    v = res.values
    f = []
    if "alpha" in v:
        lo, hi = v["alpha_fit_range_per_m"]
        sub = res.settings.get("shapes", {}).get("subtract_floor")
        subtracted = " (noise floor subtracted)" if sub else ""
        alpha = (
            format_pm(v["alpha"], v.get("alpha_stderr"))
            if v["alpha"] is not None
            else f"withheld: {v.get('alpha_withheld', '')}"
        )
        f += [
            ("α (bootstrap error)", alpha),
            (
                "fit quality",
                f"rms of ln residuals {v.get('alpha_rms_log_residual', float('nan')):.3g}, "
                f"χ²/dof {v.get('alpha_chi2_reduced', float('nan')):.3g}",
            ),
            ("fit range q (1/mm)", f"{lo * 1e-3:.3g} – {hi * 1e-3:.3g}" + subtracted),
            ("fibers measured", str(v["n_fibers"])),
            ("⟨ζ0²⟩^½ (µm)", format_pm(v["zeta_rms_m"], scale=1e6)),
            ("largest |ζ0'|", f"{v['max_slope']:.3g}"),
        ]
    if "f0_Hz" in v:
        f.append(("f0 per recording (Hz)", ", ".join(f"{x:.5g}" for x in v["f0_Hz"])))
    if "kappa_J_m" in v:
        f.append(
            (
                "κ (J·m)",
                f"{format_pm(v['kappa_J_m'], v.get('kappa_stderr_J_m'))} from {v['kappa_source']}",
            )
        )
    if "mu0_N" in v:
        f.append(("μ0 (N)", format_pm(v["mu0_N"], v.get("mu0_stderr_N"))))
    if "linear_density_kg_per_m" in v:
        f.append(
            (
                "μ from weighing (µg/cm)",
                f"{v['linear_density_kg_per_m'] * 1e7:.4g} (sd over {v['n_weighed']} fibers "
                f"{v['linear_density_sd_kg_per_m'] * 1e7:.2g}, error of the mean "
                f"{v['linear_density_stderr_kg_per_m'] * 1e7:.2g})",
            )
        )
    if "fiber_count_from_mass" in v:
        f.append(
            ("N from stack mass", format_pm(v["fiber_count_from_mass"], v["fiber_count_stderr"]))
        )
    if "D0_m" in v:
        theory = v.get("phi_exp") is not None
        if theory:
            parts = v.get("phi_exp_stderr_parts", {})
            f.append(
                (
                    "Φ_exp",
                    format_pm(v["phi_exp"], v.get("phi_exp_stderr"))
                    + (
                        " (error: fit ⊕ "
                        + " ⊕ ".join(k for k in parts if k != "fit")
                        + ", first-order propagation)"
                        if len(parts) > 1
                        else " (fit error)"
                    ),
                )
            )
        f += [
            ("D0 (mm)", f"{v['D0_m'] * 1e3:.4g} ({'fitted' if v['D0_detected'] else 'given'})"),
            ("d0 (mm)", f"{v['d0_m'] * 1e3:.4g}"),
            (
                "N, fibers per plane, ρ (1/mm)",
                f"{v['fiber_count']:.4g}, {v['planes_count']:.4g}, {v['rho_per_m'] * 1e-3:.4g}",
            ),
        ]
        if "compression_rows_used" in v:
            lo, hi = v["compression_rows_used"]
            n = v.get("compression_cycles_in_log", 1)
            f.append(("log rows fitted", f"lines {lo}–{hi} ({n} loading ramp(s) in the log)"))
        if theory:
            f.append(
                (
                    "P_self UV cutoff",
                    f"k_max q = {v['p_self_k_max_per_m'] * 1e-3:.4g} 1/mm "
                    f"({v['p_self_n_modes']} modes)",
                )
            )
        for c in v.get("compression_cycles", []):
            phi = format_pm(c.get("phi_exp"), c.get("phi_exp_fit_stderr"))
            f.append(
                (
                    f"cycle {c['cycle']}",
                    f"Φ_exp {phi} (fit error), D0 {c.get('D0_m', float('nan')) * 1e3:.4g} mm, "
                    f"hysteresis {format_pct(c['hysteresis'])} "
                    f"(lines {c['lines'][0]}–{c['lines'][1]})"
                    + (f"; {c['error']}" if "error" in c else ""),
                )
            )
        if "compression_duration_s" in v:
            f.append(
                (
                    "compression run",
                    f"{v['compression_duration_s']:.3g} s, strain rate "
                    f"{v['compression_strain_rate_per_s']:.3g}/s, relaxation over it "
                    f"{100 * v['relaxation_over_compression']:.1f} %",
                )
            )
        best = min(
            [p["aic"] for p in v.get("peer_laws", {}).values()]
            + ([v["compression_aic"]] if theory else [])
        )
        for name, p in v.get("peer_laws", {}).items():
            vs = "ours" if theory else "the best"
            ref = v["compression_aic"] if theory else best
            f.append(
                (
                    f"{name} law",
                    f"A = {format_pm(p['params']['A_Pa'])} Pa, "
                    f"n = {p['params']['n']:.3g}, "
                    f"ΔAIC vs {vs} = {p['aic'] - ref:+.1f}",
                )
            )
    for name, r in v.get("relaxation", {}).items():
        ps = ", ".join(
            f"{k} = {format_pm(val, r['params_stderr'].get(k))}" for k, val in r["params"].items()
        )
        f.append(
            (
                f"relaxation {name}",
                f"{r['law']} ({ps}); relaxed "
                f"{format_pct(r['relaxed_at_20s'])} at 20 s, "
                f"{format_pct(r['relaxed_at_end'])} at {r['duration_s']:.3g} s",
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
                zip(t["mass_kg"], t["length_m"], t["linear_density_kg_m"], strict=True)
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
        if r.values.get("phi_exp") is not None and r.values.get("alpha") is not None
    ]
    summary = None
    notes = list(experiment_notes)
    if rows:
        try:
            fig = phi_alpha_figure([{"name": r.name, **r.values} for r in rows])
            summary = ("Φ_exp vs α across samples (cf. paper Fig. 15)", _png(fig))
        except Exception as exc:  # the tables and the samples' sections still go out
            plt.close("all")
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
            facts = _facts(res)
        except Exception as exc:  # a bug in one sample's section must not cost the report
            blank = ["–"] * (len(TABLE1_COLUMNS) - 3)
            rep.table1.append([res.name, res.material or "–", *blank, res.status])
            facts = [("report", f"this sample's values could not be shown ({_why(exc)})")]
        failures = []
        figs = sample_figures(res, failures=failures, render=_png)
        drawing = [f"figure not drawn: {cap} ({_why(exc)})" for cap, exc in failures]
        rep.samples.append(
            SampleSection(
                name=res.name,
                facts=facts,
                figures=figs,
                overlays=res.figures.get("overlays", {}),
                skipped=res.skipped,
                errors=res.errors,
                warnings=res.warnings,
                notes=list(res.notes) + drawing,
                exclusions=res.figures.get("exclusions", []),
                status=res.status,
            )
        )
    return rep
