"""The ``fiberlab design`` page: target, feasible ranges, identifiability, the EOS of the designs.

Same style as the ``fiberlab run`` report (one self-contained HTML file, figures embedded as
PNG data URIs); figures are drawn on bare :class:`matplotlib.figure.Figure` objects, so the
caller's backend is left alone.
"""

from __future__ import annotations

import html
import math

import numpy as np

from .figures import _axes, _finish, _log_ticks, _styled
from .html import _CSS, _data_uri, _table
from .model import _png

__all__ = [
    "eos_figure",
    "corner_figure",
    "closed_loop_figure",
    "render_design_html",
    "what_if_figure",
    "UNITS",
]

#: How each variable is shown: (label, unit text, factor from SI).
UNITS = {
    "alpha": ("α", "", 1.0),
    "zeta_rms_m": ("⟨ζ0²⟩^½", "µm", 1e6),
    "length_m": ("L", "mm", 1e3),
    "kmin": ("k_min", "", 1.0),
    "kmax": ("k_max", "", 1.0),
    "kappa_J_m": ("κ", "N·m²", 1.0),
    "fiber_count": ("N", "", 1.0),
    "D0_m": ("D0", "mm", 1e3),
    "Ly_m": ("L_y", "mm", 1e3),
}


def _shown(name, v):
    label, unit, f = UNITS[name]
    return f"{v * f:.4g}" + (f" {unit}" if unit else "")


def _feasible_params(problem, result, n=24):
    """Up to ``n`` feasible designs (all variables), spread over the feasible samples."""
    ok = result.samples[result.samples["feasible"]]
    if ok.empty:
        return []
    pick = ok.iloc[np.unique(np.linspace(0, len(ok) - 1, min(n, len(ok))).astype(int))]
    names = [v.name for v in problem.free]
    return [problem.params([row[k] for k in names]) for _, row in pick.iterrows()]


@_styled
def eos_figure(problem, result, *, simulated=None, ax=None):
    """Target points (± tolerance) and features, the best design's P(D0/D), the envelope of
    the feasible designs, and a simulated stack's stress when ``simulated`` = (x, P_Pa)."""
    from ..design import design_pressure

    fig, ax = _axes((5.2, 3.8), ax)
    t = problem.target
    xs = np.geomspace(1.02, max(4.0, float(t.x.max()) * 1.1 if t.x.size else 4.0), 80)
    feas = _feasible_params(problem, result)
    if feas:
        curves = np.array([design_pressure(xs, p, phi=problem.phi,
                                           quality=problem.quality) for p in feas])  # fmt: skip
        ax.fill_between(xs, curves.min(axis=0), curves.max(axis=0), color="C0", alpha=0.2,
                        lw=0, label=f"feasible designs ({len(feas)} shown)")  # fmt: skip
    best = result.best
    P = design_pressure(xs, best, phi=problem.phi, quality=problem.quality)
    ax.plot(xs, P, "-", color="C0", lw=1.5, label="best design")
    if t.x.size:
        err = np.vstack([t.P_Pa * (1 - 1 / (1 + t.tolerance)), t.P_Pa * t.tolerance])
        ax.errorbar(t.x, t.P_Pa, yerr=err, fmt="o", ms=3, color="k", capsize=2,
                    label=f"target (± {t.tolerance:.0%})")  # fmt: skip
    for f in t.features:
        if f.kind == "compression":
            ax.plot([f.value], [f.at], "D", color="C3", ms=5)
            ax.errorbar([f.value], [f.at], xerr=[[f.value * (1 - 1 / (1 + f.tolerance))],
                                                 [f.value * f.tolerance]], color="C3")  # fmt: skip
        elif f.kind == "pressure":
            ax.errorbar([f.at], [f.value], yerr=[[f.value * (1 - 1 / (1 + f.tolerance))],
                                                 [f.value * f.tolerance]], fmt="D", color="C3",
                        ms=5)  # fmt: skip
        else:
            ax.annotate(f"K({f.at:g}) = {f.value:.3g} Pa", (f.at, float(np.interp(f.at, xs, P))),
                        fontsize=6, color="C3")  # fmt: skip
    if simulated is not None:
        ax.plot(simulated[0], simulated[1], "s", ms=4, mfc="white", color="C2",
                label="simulated stack (no fit)")  # fmt: skip
    ax.set(xscale="log", yscale="log", xlabel="D0/D", ylabel="P (Pa)",
           title="Target and designs")  # fmt: skip
    ok = P > 0
    if ok.any():
        ax.set_ylim(bottom=float(P[ok].min()) * 0.5)
    _finish(ax)
    return fig


@_styled
def corner_figure(problem, result):
    """Pairs of free variables over every evaluated design: feasible ones coloured by their
    worst misfit, the others grey; the best design starred.  Ridges show combinations the
    target does not pin."""
    from matplotlib.figure import Figure

    free = problem.free
    n = len(free)
    fig = Figure(figsize=(1.9 * n + 1, 1.9 * n + 0.6))
    axes = fig.subplots(n, n, squeeze=False)
    s = result.samples
    ok = s["feasible"].to_numpy()

    def coord(v):
        label, unit, f = UNITS[v.name]
        return s[v.name].to_numpy(float) * f, (v.spec.log and not v.spec.integer), (
            f"{label} ({unit})" if unit else label)

    for i, vi in enumerate(free):
        yi, logi, labi = coord(vi)
        for j, vj in enumerate(free):
            ax = axes[i, j]
            xj, logj, labj = coord(vj)
            if j > i:
                ax.set_visible(False)
                continue
            if i == j:
                if ok.any():
                    data = np.log10(xj[ok]) if logj else xj[ok]
                    ax.hist(data, bins=20, color="C0")
                ax.set_yticks([])
                ax.set_xlabel(("log₁₀ " if logj else "") + labj, fontsize=7)
            else:
                ax.scatter(xj[~ok], yi[~ok], s=2, color="0.8", lw=0)
                if ok.any():
                    ax.scatter(xj[ok], yi[ok], s=5, c=s["misfit"][ok], cmap="viridis", vmin=0,
                               vmax=1, lw=0)  # fmt: skip
                bx = result.best[vj.name] * UNITS[vj.name][2]
                by = result.best[vi.name] * UNITS[vi.name][2]
                ax.plot([bx], [by], "*", color="C3", ms=8)
                if logj:
                    ax.set_xscale("log")
                    _log_ticks(ax.xaxis, max_labels=3)
                if logi:
                    ax.set_yscale("log")
                    _log_ticks(ax.yaxis, max_labels=3)
                if j == 0:
                    ax.set_ylabel(labi, fontsize=7)
                if i == n - 1:
                    ax.set_xlabel(labj, fontsize=7)
            ax.tick_params(labelsize=6)
    fig.suptitle("Feasible designs (coloured by worst misfit, ≤ 1 tolerance); ★ best",
                 fontsize=8)  # fmt: skip
    fig.tight_layout()
    return fig


def _combination(d):
    parts = []
    for name, e in d["exponents"].items():
        label = UNITS[name][0]
        parts.append(label if abs(e - 1) < 1e-3 else f"{label}^{e:.3g}")
    return " · ".join(parts)


def render_design_html(problem, result, *, title="fiberlab design", provenance="",
                       loop=None, loop_figure=None) -> str:
    """The design page (self-contained HTML)."""
    esc = html.escape
    figs = [("Target and the designs that meet it", _png(eos_figure(problem, result)))]
    if len(problem.free) > 1:
        figs.append(("Feasible set, pairs of free variables", _png(corner_figure(problem, result))))
    if loop_figure is not None:
        figs.append(("Closed loop: the simulated stack of the best design", loop_figure))
    status = (
        ("status-ok", "feasible") if result.feasible else ("status-failed", "no feasible design")
    )
    rows = []
    for v in problem.variables.values():
        name = UNITS[v.name][0]
        if v.free:
            lo, hi = result.ranges[v.name]
            rng = "—" if math.isnan(lo) else f"{_shown(v.name, lo)} – {_shown(v.name, hi)}"
            bounds = f"{_shown(v.name, v.bounds[0])} – {_shown(v.name, v.bounds[1])}"
            rows.append([name, "free", bounds, _shown(v.name, result.best[v.name]), rng])
        else:
            rows.append([name, "fixed", "", _shown(v.name, v.value), ""])
    deg = [
        [_combination(d), f"{d['sensitivity']:.2g}"] for d in result.degenerate
    ] or [["none: every log-combination of the free scale variables changes the EOS", ""]]
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{esc(title)}</h1>",
        f"<p><span class='status {status[0]}'>{status[1]}</span> "
        f"best worst-item misfit {result.best_misfit:.3g} tolerance units; "
        f"{int(result.samples['feasible'].sum())} feasible of {len(result.samples)} designs "
        f"evaluated; {result.evaluations} EOS evaluations in {result.seconds:.1f} s.</p>",
        f"<p>{esc(provenance)}</p>" if provenance else "",
        f"<p>Φ: {esc(result.phi_source)}; "
        + (f"the window Φ_num at the best design's α, for reference, is "
           f"{esc(str(result.phi))}. " if problem.phi.local
           else f"at the best design Φ = {esc(str(result.phi))}. ")
        + "Φ's own error is not inside the tolerance: the designs' stresses scale with it.</p>",
        "<h2>Variables</h2>",
        _table(["variable", "", "bounds", "best design", "range over the feasible designs"], rows),
        "<h2>What the target does not pin</h2>",
        "<p>Combinations Π xᵢ^eᵢ of the free scale variables along which the misfit changes by "
        "less than the given sensitivity (tolerance units per e-fold) at the best design:</p>",
        _table(["combination (free to change)", "sensitivity"], deg),
        "<p>Long axes of the whole feasible set (a trade-off the target cannot resolve): the "
        "change of each coordinate per step along the axis, and the axis' length as a "
        "fraction of the bounds' diagonal.</p>",
        _table(["direction", "extent"], [
            [", ".join(f"{k} {v:+.3g}" for k, v in t["direction"].items()), f"{t['extent']:.0%}"]
            for t in result.tradeoffs
        ] or [["the feasible set is compact (no axis longer than 10 % of the bounds)", ""]]),
    ]
    if loop is not None:
        parts += ["<h2>Closed loop</h2>", f"<p>{esc(loop)}</p>"]
    parts.append("<h2>Figures</h2>")
    for cap, png in figs:
        parts.append(f"<div class='fig'><img src='{_data_uri('image/png', png)}' "
                     f"alt='{esc(cap)}'><p>{esc(cap)}</p></div>")  # fmt: skip
    parts.append("</body></html>")
    return "\n".join(p for p in parts if p)



@_styled
def what_if_figure(result):
    """A sample's measured stress, its fitted EOS and the changed one (band: 16–84 % of the
    propagated errors of the ratio), and their ratio below."""
    from matplotlib.figure import Figure

    t = result.table
    fig = Figure(figsize=(5.2, 5.2))
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    x = t["D0_over_D"]
    m = t["P_Pa"].notna() & (t["P_Pa"] > 0)
    top.plot(x[m], t["P_Pa"][m], ".", ms=2, color="0.5", label="measured")
    top.plot(x, t["P_base_Pa"], "-", color="C0", label=f"{result.sample} (fitted EOS)")
    change = ", ".join(f"{k} = {v:.4g}" for k, v in result.changes.items()) or "no change"
    top.fill_between(x, t["P_new_lo_Pa"], t["P_new_hi_Pa"], color="C3", alpha=0.25, lw=0)
    top.plot(x, t["P_new_Pa"], "-", color="C3", label=change)
    top.set(xscale="log", yscale="log", ylabel="P (Pa)", title=f"What if: {result.sample}")
    pos = t["P_base_Pa"] > 0
    if pos.any():
        top.set_ylim(bottom=float(t["P_base_Pa"][pos].quantile(0.05)) * 0.3)
    _finish(top)
    bottom.fill_between(x, t["ratio_lo"], t["ratio_hi"], color="C3", alpha=0.25, lw=0)
    bottom.plot(x, t["ratio"], "-", color="C3")
    bottom.axhline(1.0, color="0.5", lw=0.8)
    bottom.set(xscale="log", xlabel="D0/D", ylabel="P_new / P")
    _finish(bottom, legend=False)
    fig.tight_layout()
    return fig


@_styled
def closed_loop_figure(problem, loop):
    """The simulated stack of a design (extrapolated, each seed and their mean) beside the
    target and the design's EOS, the mean-field window shaded; below, P_sim over the target
    (or over the design's EOS where no target point is near) with the tolerance band."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.2, 5.4))
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    m, r = loop.mean, loop.runs
    t = problem.target
    for seed, g in r.groupby("seed"):
        top.plot(g["x"], g["P_sim_Pa"], ".", ms=3, color="C2", alpha=0.5,
                 label="simulated, each seed" if seed == r["seed"].min() else None)  # fmt: skip
    if len(m):
        top.plot(m["x"], m["P_big_Pa"], "x", ms=4, color="0.5",
                 label=f"{loop.settings.n_beads} beads alone (mean)")  # fmt: skip
        top.plot(m["x"], m["P_sim_Pa"], "s", ms=4, mfc="white", color="C2",
                 label="simulated, mean (extrapolated, no fit)")  # fmt: skip
        xs = np.geomspace(max(1.0 + 1e-6, float(m["x"].min())), float(m["x"].max()), 100)
        from ..design import design_pressure

        what = "local Φ" if problem.phi.local else f"Φ = {loop.phi.value:.3g}"
        top.plot(xs, design_pressure(xs, loop.params, phi=problem.phi, quality=problem.quality),
                 "-", color="C0", label=f"design's EOS ({what})")  # fmt: skip
    if t.x.size:
        err = np.vstack([t.P_Pa * (1 - 1 / (1 + t.tolerance)), t.P_Pa * t.tolerance])
        top.errorbar(t.x, t.P_Pa, yerr=err, fmt="o", ms=3, color="k", capsize=2,
                     label=f"target (± {t.tolerance:.0%})")  # fmt: skip
    for ax in (top, bottom):
        if loop.x_window is not None:
            ax.axvspan(*loop.x_window, color="C1", alpha=0.12, lw=0)
    top.set(xscale="log", yscale="log", ylabel="P (Pa)", title="Closed loop")
    pos = m["P_sim_Pa"] > 0 if len(m) else []
    if len(m) and pos.any():
        top.set_ylim(bottom=float(m["P_sim_Pa"][pos].min()) * 0.3)
    _finish(top)
    if len(m):
        ref = "P_target_Pa" if np.isfinite(loop.dev_target) else "P_design_Pa"
        label = "target" if ref == "P_target_Pa" else "design's EOS"
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = m["P_sim_Pa"] / m[ref]
            lo, hi = np.exp(-m["spread_log"].fillna(0)), np.exp(m["spread_log"].fillna(0))
        bottom.fill_between(m["x"], ratio * lo, ratio * hi, color="C2", alpha=0.2, lw=0)
        bottom.plot(m["x"], ratio, "s-", ms=3, mfc="white", color="C2")
        bottom.axhspan(1 / (1 + loop.tolerance), 1 + loop.tolerance, color="0.8", alpha=0.5, lw=0)
        bottom.axhline(1.0, color="0.5", lw=0.8)
        bottom.set(ylabel=f"P_sim / {label}")
    bottom.set(xscale="log", xlabel="D0/D (design's D0)")
    _finish(bottom, legend=False)
    fig.tight_layout()
    return fig
