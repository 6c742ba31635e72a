"""The report's content, built once from results and rendered twice (HTML and PDF)."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field

import matplotlib.pyplot as plt

from .figures import phi_alpha_figure, sample_figures

__all__ = ["Report", "SampleSection", "build_report", "format_pm"]


def format_pm(value, err=None, scale=1.0, digits=3):
    """'3.21 ± 0.04' with the value scaled; '–' for missing values."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    v = value * scale
    if err is None or not math.isfinite(err) or err <= 0:
        return f"{v:.{digits}g}"
    return f"{v:.{digits}g} ± {err * scale:.2g}"


TABLE1_COLUMNS = ["sample", "material", "μ (µg/cm)", "κ (J·m)", "κ source", "μ0 (N)",
                  "ρ (1/mm)", "α", "⟨ζ0²⟩^½ (µm)", "Φ_exp", "status"]


def table1_row(res):
    v = res.values
    mu = res.settings.get("fiber", {}).get("linear_density")
    return [res.name, res.material or "–", format_pm(mu, scale=1e7),
            format_pm(v.get("kappa_J_m"), v.get("kappa_stderr_J_m")),
            v.get("kappa_source", "–"), format_pm(v.get("mu0_N"), v.get("mu0_stderr_N")),
            format_pm(v.get("rho_per_m"), scale=1e-3),
            format_pm(v.get("alpha"), v.get("alpha_stderr")),
            format_pm(v.get("zeta_rms_m"), scale=1e6),
            format_pm(v.get("phi_exp"), v.get("phi_exp_stderr")),
            "errors" if res.failed else "ok"]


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
        f += [("α (bootstrap error)", format_pm(v["alpha"], v.get("alpha_stderr"))),
              ("fit range q (1/mm)", f"{lo * 1e-3:.3g} – {hi * 1e-3:.3g}"),
              ("fibers measured", str(v["n_fibers"])),
              ("⟨ζ0²⟩^½ (µm)", format_pm(v["zeta_rms_m"], scale=1e6)),
              ("largest |ζ0'|", f"{v['max_slope']:.3g}")]
    if "f0_Hz" in v:
        f.append(("f0 per recording (Hz)", ", ".join(f"{x:.5g}" for x in v["f0_Hz"])))
    if "kappa_J_m" in v:
        f.append(("κ (J·m)", f"{format_pm(v['kappa_J_m'], v.get('kappa_stderr_J_m'))} "
                             f"from {v['kappa_source']}"))
    if "mu0_N" in v:
        f.append(("μ0 (N)", format_pm(v["mu0_N"], v.get("mu0_stderr_N"))))
    if "phi_exp" in v:
        f += [("Φ_exp", format_pm(v["phi_exp"], v.get("phi_exp_stderr"))),
              ("D0 (mm)", f"{v['D0_m'] * 1e3:.4g} ({'fitted' if v['D0_detected'] else 'given'})"),
              ("d0 (mm)", f"{v['d0_m'] * 1e3:.4g}"),
              ("N, fibers per plane, ρ (1/mm)", f"{v['fiber_count']:.4g}, {v['planes_count']:.4g}, "
                                  f"{v['rho_per_m'] * 1e-3:.4g}"),
              ("P_self UV cutoff", f"k_max q = {v['p_self_k_max_per_m'] * 1e-3:.4g} 1/mm "
                                   f"({v['p_self_n_modes']} modes)")]
        for name, p in v.get("peer_laws", {}).items():
            f.append((f"{name} law", f"A = {format_pm(p['params']['A_Pa'])} Pa, "
                                      f"n = {p['params']['n']:.3g}, "
                                      f"ΔAIC vs ours = {p['aic'] - v['compression_aic']:+.1f}"))
    return f


def build_report(results, *, title, provenance, experiment_notes=()):
    """Assemble the report content (figures rendered to PNG once, kept for the PDF)."""
    rows = [r for r in results if "phi_exp" in r.values and "alpha" in r.values]
    summary = None
    if rows:
        fig = phi_alpha_figure([{"name": r.name, **r.values} for r in rows])
        summary = ("Φ_exp vs α across samples (cf. paper Fig. 15)", _png(fig))
    rep = Report(title=title, provenance=provenance, table1=[table1_row(r) for r in results],
                 summary_figure=summary, experiment_notes=list(experiment_notes))
    for res in results:
        figs = [(cap, _png(fig)) for cap, fig in sample_figures(res)]
        rep.samples.append(SampleSection(
            name=res.name, facts=_facts(res), figures=figs,
            overlays=res.figures.get("overlays", {}), skipped=res.skipped, errors=res.errors,
            warnings=res.warnings, notes=[n for n in res.notes if "Traceback" not in n],
            exclusions=res.figures.get("exclusions", [])))
    return rep
