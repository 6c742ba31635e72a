"""Figures after the paper, as pure functions of stage results (no recomputation here).

Nothing here touches matplotlib's global state: no backend is chosen and no rcParams are
changed at import (that would break a notebook's own figures).  Each function builds a
:class:`matplotlib.figure.Figure` (no pyplot, no display needed) inside a style context, so
the report is drawn the same headless, from the CLI or in a notebook.
"""

from __future__ import annotations

import functools
import math
import textwrap

import matplotlib as mpl
import numpy as np
from matplotlib import ticker
from matplotlib.figure import Figure

from ..text import plain
from .format import format_pm

__all__ = [
    "spectrum_figure",
    "compression_figure",
    "relaxation_figure",
    "phi_alpha_figure",
    "sample_figures",
    "SHIPPED",
]

#: The report's style, applied inside each plotting function only.
STYLE = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 7}
#: ... and for every figure of a sample section (the stages' own plots included).
SAMPLE_STYLE = {**STYLE, "axes.grid": True, "grid.alpha": 0.3}
_TICK_SIZE = 8
_DPI = 110

#: ``simulated=`` value of :func:`phi_alpha_figure` meaning "the table fiberlab ships"
#: (:mod:`fiberlab.phi_num`, written by ``python pipelines/phi_num.py --ship``).
SHIPPED = "shipped"


def _simulated_curves(simulated):
    """(k_max, α, Φ, s.e., trusted) per k_max of a Φ_num table, and its settings line;
    ``trusted`` is False where the table's verdict is not "ok" (e.g. bead-limited)."""
    import pandas as pd

    from .. import phi_num

    t = phi_num.load_table() if isinstance(simulated, str) else pd.DataFrame(simulated)
    gone = t[t["phi"].isna()].sort_values(["kmax", "alpha"])
    t = t[t["phi"].notna()]
    if "verdict" not in t:
        t = t.assign(verdict="ok")
    curves = [
        (int(k), g["alpha"].to_numpy(float), g["phi"].to_numpy(float),
         g["phi_stderr"].fillna(0).to_numpy(float), g["verdict"].str.startswith("ok").to_numpy())
        for k, g in t.sort_values("alpha").groupby("kmax")
    ]  # fmt: skip
    if t.empty:
        return curves, ""
    r = t.iloc[0]
    unchecked = (~t["verdict"].str.startswith("ok")).any()
    flagged = "; open: flagged (see the table)" if unchecked else ""
    if len(gone):
        flagged += "; withheld: " + ", ".join(f"α {a:g} (k_max {int(k)})"
                                              for a, k in zip(gone["alpha"], gone["kmax"],
                                                              strict=True))  # fmt: skip
    label = (
        f"Φ_num, fiberlab simulation ({int(r['n_fibers'])} × {int(r['n_beads'])} beads, "
        f"⟨ζ0²⟩^½ {r['zeta_rms_design']:g} σ; mean ± s.e. over {int(t['n_seeds'].min())}–"
        f"{int(t['n_seeds'].max())} seeds, mean-field window{flagged}; docs/simulations.md)"
    )
    # it sits under the axes, as wide as the figure: lines of at most _LABEL_CHARS
    return curves, textwrap.fill(label, _LABEL_CHARS, break_on_hyphens=False)


#: characters per line of the Φ_num settings label (5.5 pt under a 4.6 in wide figure)
_LABEL_CHARS = 95


def _styled(fn):
    """Run a plotting function inside the report's rc context (nothing global changes)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with mpl.rc_context(STYLE):
            return fn(*args, **kwargs)

    return wrapper


def _figure(size):
    return Figure(figsize=size, dpi=_DPI, layout="constrained")


def _axes(size, ax=None):
    """(figure, axes): the caller's axes (a notebook's subplot), else a new figure."""
    if ax is not None:
        return ax.figure, ax
    fig = _figure(size)
    return fig, fig.add_subplot()


def _plain_number(x, _pos=None) -> str:
    """A tick label: plain decimals between 0.001 and 10⁴, else the shortest 'g' form."""
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e4:
        return f"{x:.4g}"
    return f"{x:.0e}".replace("e-0", "e-").replace("e+0", "e")


def _log_ticks(axis, max_labels=6):
    """Labels on a log axis that never run into each other.

    Over two decades or more: matplotlib's own (one label per decade, as 10ⁿ).  Over less,
    matplotlib would also label the minor ticks (2×10⁰, 3×10⁰, …), which collide on a short
    axis: instead the densest of 1-2-5, 1-2-3-5 and 1-1.5-2-3-4-5-7 per decade that puts at
    most ``max_labels`` labels in view, in plain numbers, and the minor ticks unlabelled.
    """
    lo, hi = sorted(axis.get_view_interval())
    if not (lo > 0 and math.isfinite(hi) and hi > lo) or math.log10(hi / lo) >= 2:
        return
    chosen = (1.0,)
    for subs in ((1.0, 2.0, 5.0), (1.0, 2.0, 3.0, 5.0), (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 7.0)):
        decades = range(math.floor(math.log10(lo)) - 1, math.ceil(math.log10(hi)) + 1)
        n = sum(lo <= s * 10.0**d <= hi for d in decades for s in subs)
        if n > max_labels:
            break
        chosen = subs
    axis.set_major_locator(ticker.LogLocator(base=10, subs=chosen))
    axis.set_major_formatter(ticker.FuncFormatter(_plain_number))
    axis.set_minor_formatter(ticker.NullFormatter())


def _finish(ax, legend=True):
    """Grid, tick label size and readable log ticks, set on the axes themselves (so they hold
    when the figure is saved outside the style context)."""
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=_TICK_SIZE)
    if legend:
        ax.legend(fontsize=STYLE["legend.fontsize"])
    for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
        if scale == "log":
            _log_ticks(axis)


@_styled
def spectrum_figure(spectrum, fit, *, title="", ax=None):
    """⟨ζ²_q⟩ vs q on log–log axes with the power-law fit and the noise floor (paper Fig. 5).

    Drawn on ``ax`` when given (e.g. a notebook's subplot), else on a new figure; the
    figure is returned.

    Parameters
    ----------
    spectrum : DataFrame
        ``q_per_m, z_m2, z_stderr_m2, n_fibers`` (+ ``floor_m2``, ``in_fit`` when present).
    fit : dict
        ``alpha``, ``amplitude`` (z = A q^−α, SI) and ``q_range``; ``alpha`` None (with the
        reason in ``withheld``) when α was withheld: the spectrum is drawn without a law.
    ax : matplotlib.axes.Axes, optional
    """
    fig, ax = _axes((5.2, 3.8), ax)
    q = spectrum["q_per_m"].to_numpy() * 1e-3  # 1/mm for display
    z = spectrum["z_m2"].to_numpy() * 1e6  # mm²
    err = np.nan_to_num(spectrum["z_stderr_m2"].to_numpy() * 1e6)
    in_fit = spectrum["in_fit"].to_numpy(bool) if "in_fit" in spectrum else np.ones_like(q, bool)
    ax.errorbar(
        q[~in_fit],
        z[~in_fit],
        yerr=err[~in_fit],
        fmt="o",
        ms=3,
        color="0.6",
        label="not fitted",
        lw=0.8,
    )
    ax.errorbar(
        q[in_fit],
        z[in_fit],
        yerr=err[in_fit],
        fmt="o",
        ms=3,
        color="C0",
        label="⟨ζ²₀,q⟩ (fitted range)",
        lw=0.8,
    )
    lo, hi = fit["q_range"]
    if fit.get("alpha") is not None:
        qq = np.geomspace(lo, hi, 50)
        ax.plot(
            qq * 1e-3,
            fit["amplitude"] * qq ** (-fit["alpha"]) * 1e6,
            "C3-",
            label=f"q^−α, α = {fit['alpha']:.2f}",
        )
    else:
        title = f"{title} (α withheld)" if title else "α withheld"
    if "z_fit_m2" in spectrum:
        zf = spectrum["z_fit_m2"].to_numpy() * 1e6
        ok = zf > 0
        ax.plot(q[ok], zf[ok], "s", ms=3, mfc="none", color="C0", label="floor subtracted")
    if "floor_m2" in spectrum:
        ax.plot(q, spectrum["floor_m2"].to_numpy() * 1e6, "k:", lw=1, label="noise floor")
    ax.set(xscale="log", yscale="log", xlabel="q (1/mm)", ylabel="⟨ζ²₀,q⟩ (mm²)", title=title)
    _finish(ax)
    return fig


@_styled
def compression_figure(fit, *, title="", ax=None):
    """P vs D0/D (log–log): data, ρP_ref, ρP_self, ρΦP_self, P_tot and peer laws (Figs. 10–11).

    Drawn on ``ax`` when given (e.g. a notebook's subplot), else on a new figure; the
    figure is returned.
    """
    t = fit.table
    x = t["D0_over_D"].to_numpy()
    fig, ax = _axes((5.2, 3.8), ax)
    m = t["P_Pa"].to_numpy() > 0
    ax.plot(x[m], t["P_Pa"].to_numpy()[m], "o", ms=2.5, color="0.35", label="data")
    c = x > 1
    phi = fit.phi_exp
    theory = np.isfinite(phi)
    if theory:
        ax.plot(x[c], t["P_ref_Pa"][c], ":", color="C2", label="ρ P_ref")
        ax.plot(x[c], t["P_self_Pa"][c], "-.", color="C1", label="ρ P_self")
        ax.plot(
            x[c],
            phi * t["P_self_Pa"][c],
            "--",
            color="C1",
            label=f"ρ Φ P_self, Φ = {format_pm(phi, fit.phi_exp_stderr)} (fit error)",
        )
        ax.plot(x[c], t["P_tot_Pa"][c], "-", color="C3", lw=1.5, label="P_tot")
    ref = fit.aic if theory else min(p.aic for p in fit.peers)
    for p, style in zip(fit.peers, ("C4--", "C5:"), strict=False):
        ax.plot(x[c], p.P_Pa[c], style, lw=1, label=f"{p.name} (ΔAIC {p.aic - ref:+.0f})")
    if not theory:
        title = f"{title} (no P_self: see the report)" if title else "no P_self"
    pos = t["P_Pa"].to_numpy()[m]
    if pos.size:
        ax.set_ylim(max(pos.min() * 0.3, float(np.min(fit.noise_Pa))), pos.max() * 3)
    ax.set(xscale="log", yscale="log", xlabel="D0/D", ylabel="P (Pa)", title=title)
    _finish(ax)
    return fig


@_styled
def relaxation_figure(fits, *, title="", ax=None):
    """P(t)/P(t0) vs time on a log time axis with both fitted laws (paper's relaxation figure).

    Drawn on ``ax`` when given (e.g. a notebook's subplot), else on a new figure; the
    figure is returned.
    """
    fig, ax = _axes((5.2, 3.6), ax)
    for i, f in enumerate(fits):
        m = f.time_s > 0
        ax.plot(
            f.time_s[m], f.normalised[m], "o", ms=2, color=f"C{i}", alpha=0.6, label=plain(f.name)
        )
        tt = np.geomspace(f.time_s[m].min(), f.time_s.max(), 200)
        for law, style in (("logarithmic", ":"), ("stretched exponential", "-")):
            best = " (best AIC)" if law == f.best else ""
            ax.plot(tt, f.model(tt, law), style, color=f"C{i}", lw=1, label=f"{law}{best}")
    ax.axvspan(0.1, 20.0, color="orange", alpha=0.12, label="first 20 s")
    ax.set(xscale="log", xlabel="t (s)", ylabel="P(t)/P(t0)", title=title)
    _finish(ax)
    return fig


@_styled
def phi_alpha_figure(rows, *, simulated=SHIPPED, ax=None):
    """Φ_exp vs α across samples (paper Fig. 15); rows of dicts with alpha(±), phi_exp(±).
    Drawn on ``ax`` when given (e.g. a notebook's subplot), else on a new figure; the
    figure is returned.

    ``simulated`` is a Φ_num table (columns alpha, kmax, phi, phi_stderr, n_seeds, n_fibers,
    n_beads, zeta_rms_design), by default the one fiberlab ships (:mod:`fiberlab.phi_num`);
    each k_max is drawn as a band, mean ± s.e. joined linearly between the simulated α,
    beside the samples; a value whose verdict is not "ok" (e.g. bead-limited) is an open
    marker.  None: no band.
    """
    fig, ax = _axes((4.6, 3.4), ax)
    ends = []
    if simulated is not None:
        curves, label = _simulated_curves(simulated)
        shades = ("0.35", "0.55", "0.7") * len(curves)
        for (kmax, a, phi, se, ok), shade in zip(sorted(curves, key=lambda c: -c[0]), shades,
                                                 strict=False):  # fmt: skip
            ax.fill_between(a, phi - se, phi + se, color=shade, alpha=0.35, lw=0)
            ax.plot(a, phi, "-", color=shade, lw=1)
            ax.plot(a[ok], phi[ok], "s", color=shade, ms=3)
            ax.plot(a[~ok], phi[~ok], "s", mfc="white", mec=shade, ms=3.5)
            ends.append((kmax, a[-1], phi[-1]))
        if curves:
            # under the x label, outside the plot area: a legend entry would crowd the
            # samples' legend, and inside the axes the text covered the samples' markers
            ax.annotate(label, (0, 0), xycoords=("axes fraction", ax.xaxis.label),
                        xytext=(0, -3), textcoords="offset points", ha="left", va="top",
                        fontsize=5.5, color="0.3")  # fmt: skip
    for r in rows:
        ax.errorbar(
            r["alpha"],
            r["phi_exp"],
            xerr=r.get("alpha_stderr"),
            yerr=r.get("phi_exp_stderr"),
            fmt="o",
            capsize=3,
            label=plain(r["name"]),
        )
    ax.set(xlabel="α", ylabel="Φ", yscale="log", title="Φ_exp vs roughness exponent")
    _label_ends(ax, ends)
    _finish(ax, legend=bool(rows))
    return fig


def _label_ends(ax, ends, min_gap=0.045):
    """"k_max …" beside each curve's last point, pushed apart vertically where two ends are
    closer than ``min_gap`` of the (log) y range: at α = 4 the k_max 30 and 40 ends lie 5 %
    apart, and their labels ran into each other."""
    if not ends:
        return
    lo, hi = np.log10(ax.get_ylim())
    gap = min_gap * (hi - lo)
    ends = sorted(ends, key=lambda e: e[2])
    y = np.log10([e[2] for e in ends])
    for i in range(1, len(y)):
        y[i] = max(y[i], y[i - 1] + gap)
    for (kmax, a_end, _phi), y_label in zip(ends, y, strict=True):
        ax.annotate(f"k_max {kmax}", (a_end, 10**y_label), xytext=(3, 0),
                    textcoords="offset points", va="center", fontsize=6, color="0.3")  # fmt: skip


def _sample_figure_makers(res):
    """(caption, function returning a Figure) of one sample, in report order."""
    from ..stretching import plot_reference_shape

    label = plain(res.name)
    out = []
    if res.shapes is not None:
        out.append(
            (
                "Roughness spectrum with power-law fit (cf. paper Fig. 5)",
                lambda: res.shapes.plot(title=f"{label}: shape spectrum"),
            )
        )
    traces = res.oscillation.traces if res.oscillation is not None else {}
    for name in traces:
        out.append(
            (
                f"Oscillation {name}: trace, fit and spectral density (cf. Fig. 6)",
                lambda name=name: res.oscillation.plot(name, title=f"{label}: {plain(name)}"),
            )
        )
    if res.stretching is not None:
        st = res.stretching
        out.append(
            (
                "Stretching curves with fits (cf. Fig. 8)",
                lambda: st.plot(title=f"{label}: stretching"),
            )
        )
        for fit, (x_m, zeta_m) in zip(st.fits, st.shapes, strict=True):
            out.append(
                (
                    f"Reference shape of {fit.name}: measured centerline (chord frame) and "
                    "the resolved-mode reconstruction used in the fit",
                    lambda fit=fit, x_m=x_m, zeta_m=zeta_m: plot_reference_shape(
                        fit.shape,
                        x_m=x_m,
                        zeta_m=zeta_m,
                        title=f"{label}: {plain(fit.name)} reference shape",
                    ),
                )
            )
    if res.compression is not None:
        out.append(
            (
                "Compression: data and laws (cf. Figs. 10–11)",
                lambda: res.compression.plot(title=f"{label}: compression"),
            )
        )
    if res.relaxation is not None:
        out.append(
            (
                "Stress relaxation at fixed deformation with the two fitted laws",
                lambda: res.relaxation.plot(title=f"{label}: stress relaxation"),
            )
        )
    return out


def sample_figures(res, *, failures=None, render=None):
    """(caption, Figure) pairs of one sample, in report order.

    Names and file names (the user's text) are drawn as they are, never as mathtext.  A figure
    that cannot be drawn is left out; ``failures`` (a list), when given, receives
    ``(caption, exception)`` for each, so the report can say so.  ``render(fig)``, when
    given, is applied to each figure inside that protection (e.g. PNG bytes).
    """
    out = []
    for caption, make in _sample_figure_makers(res):
        try:
            # the stages' own plots (oscillation, stretching) get the report's style too,
            # and ``render`` saves inside it, so what is drawn lazily at saving time has it
            with mpl.rc_context(SAMPLE_STYLE):
                fig = make()
                out.append((caption, fig if render is None else render(fig)))
        except Exception as exc:  # one figure must not cost the report
            if failures is None:
                raise
            failures.append((caption, exc))
    return out
