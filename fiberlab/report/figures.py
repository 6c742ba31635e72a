"""Figures after the paper, as pure functions of stage results (no recomputation here).

Nothing here touches matplotlib's global state: no backend is chosen and no rcParams are
changed at import (that would break a notebook's own figures).  Each function builds a
:class:`matplotlib.figure.Figure` (no pyplot, no display needed) inside a style context, so
the report is drawn the same headless, from the CLI or in a notebook.
"""

from __future__ import annotations

import functools
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass

import matplotlib as mpl
import numpy as np
from matplotlib import ticker
from matplotlib.figure import Figure

from ..text import plain
from .format import format_pm, format_value

__all__ = [
    "spectrum_figure",
    "compression_figure",
    "relaxation_figure",
    "phi_alpha_figure",
    "phi_alpha_spec",
    "sample_figures",
    "sample_figure_specs",
    "sample_style",
    "phi_num_conventions",
    "phi_num_reference",
    "phi_ratio",
    "FigureSpec",
    "plot_reference_shape",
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

#: What a Φ_num of a table is, where the table does not say it in a column of its own
#: (``gap_convention``, ``resolution``; the shipped one has both, fiberlab.phi_num): the gap
#: convention and bead resolution of its runs (docs/simulations.md, "Φ_num's conventions").
GAP_CONVENTION = "thin-fiber gap: the wall gap less one bead diameter σ_c per fiber layer"
RESOLUTION = "resolution not stated"

#: The colours a sample may get (matplotlib's tab10 without its grey, which is Φ_num's) and
#: its marker shapes: :func:`sample_style` picks one of each from the sample's name alone.
SAMPLE_COLOURS = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#bcbd22", "#17becf",
)  # fmt: skip
SAMPLE_MARKERS = ("o", "D", "^", "v", "P", "X", "p")


def sample_style(name) -> tuple[str, str]:
    """(colour, marker) of a sample, from a stable hash of its name (BLAKE2b of its UTF-8).

    A sample keeps its colour and marker in every report, whatever the other samples are
    and in whatever order they come; two names may share a colour (9 colours), rarely a
    colour and a marker (63 pairs), and the legend names each point.
    """
    digest = hashlib.blake2b(str(name).encode("utf-8", "surrogatepass"), digest_size=8)
    h = int.from_bytes(digest.digest(), "big")
    n = len(SAMPLE_COLOURS)
    return SAMPLE_COLOURS[h % n], SAMPLE_MARKERS[(h // n) % len(SAMPLE_MARKERS)]


@dataclass(frozen=True)
class SimulatedCurve:
    """Φ_num vs α at one k_max, as the Φ vs α figure draws it (rows with a value only)."""

    kmax: int
    alpha: np.ndarray
    phi: np.ndarray
    stderr: np.ndarray  # 0 where one seed gives none
    ok: np.ndarray  # the row's verdict starts with "ok"
    n_seeds: np.ndarray  # seeds with a value ...
    n_runs: np.ndarray  # ... of the seeds run


def _phi_table(simulated):
    import pandas as pd

    from .. import phi_num

    t = phi_num.load_table() if isinstance(simulated, str) else pd.DataFrame(simulated)
    if "verdict" not in t:
        t = t.assign(verdict="ok")
    return t


def _simulated_curves(simulated):
    """The curves (:class:`SimulatedCurve`, one per k_max, highest first) of a Φ_num table,
    and its settings in words (what the runs were)."""
    t = _phi_table(simulated)
    have = t[t["phi"].notna()]
    curves = []
    for k, g in have.sort_values("alpha").groupby("kmax"):
        n_seeds = g["n_seeds"].to_numpy(int) if "n_seeds" in g else np.zeros(len(g), int)
        n_runs = g["n_runs"].to_numpy(int) if "n_runs" in g else n_seeds
        curves.append(
            SimulatedCurve(
                kmax=int(k),
                alpha=g["alpha"].to_numpy(float),
                phi=g["phi"].to_numpy(float),
                stderr=g["phi_stderr"].fillna(0).to_numpy(float),
                ok=g["verdict"].astype(str).str.startswith("ok").to_numpy(),
                n_seeds=n_seeds,
                n_runs=n_runs,
            )
        )
    curves.sort(key=lambda c: -c.kmax)
    if have.empty:
        return curves, ""
    r = have.iloc[0]
    seeds = ""
    if "n_seeds" in have:
        lo, hi = int(have["n_seeds"].min()), int(have["n_seeds"].max())
        seeds = f"; mean ± s.e. over {lo if lo == hi else f'{lo}–{hi}'} seeds"
    size = (
        f"{int(r['n_fibers'])} fibers × {int(r['n_beads'])} beads, √⟨ζ0²⟩ "
        f"{r['zeta_rms_design']:g} σ"
        if {"n_fibers", "n_beads", "zeta_rms_design"} <= set(have.columns)
        else "bead-spring stacks"
    )
    return curves, f"{size}{seeds}"


def phi_num_conventions(simulated=SHIPPED) -> dict:
    """What a Φ_num of the table depends on, in words: ``gap`` (the gap convention),
    ``window`` (how its fit window was chosen), ``resolution`` (the bead resolution),
    ``settings`` (the runs), ``kmax`` (the k_max it has, highest first), ``withheld``
    (α, k_max without a value), ``few_seeds`` ((α, k_max, seeds with a value, seeds run)
    where fewer seeds than run have a value) and ``no_fixed_dip`` (the α of ``few_seeds``
    where the table's fixed-window value, ``phi_fixed`` from every seed, lies between its
    neighbours' at every k_max: the dip is the window criterion's)."""
    t = _phi_table(simulated)
    curves, settings = _simulated_curves(t)

    def one(column, default):
        if column not in t:
            return default
        values = [str(v) for v in t[column].dropna().unique()]
        return "; ".join(values) if values else default

    gone = t[t["phi"].isna()].sort_values(["kmax", "alpha"])
    few = [
        (float(a), c.kmax, int(s), int(n))
        for c in curves
        for a, s, n in zip(c.alpha, c.n_seeds, c.n_runs, strict=True)
        if 0 < s < n
    ]
    return {
        "gap": one("gap_convention", GAP_CONVENTION),
        "window": one("criterion", "mean-field window"),
        "resolution": one("resolution", RESOLUTION),
        "no_fixed_dip": _no_fixed_dip(t, few),
        "settings": settings,
        "kmax": [c.kmax for c in curves],
        "withheld": [(float(a), int(k)) for a, k in zip(gone["alpha"], gone["kmax"], strict=True)],
        "few_seeds": few,
    }


def _no_fixed_dip(t, few) -> list:
    """The α of ``few`` ((α, k_max, …)) where, at each of their k_max, ``phi_fixed`` lies
    between (or at) the values of the neighbouring α: no dip in the fixed window."""
    if "phi_fixed" not in t:
        return []
    out = []
    for a in dict.fromkeys(x[0] for x in few):
        flat = True
        for k in {x[1] for x in few if x[0] == a}:
            g = t[(t["kmax"] == k) & t["phi_fixed"].notna()].sort_values("alpha")
            al, v = g["alpha"].to_numpy(float), g["phi_fixed"].to_numpy(float)
            i = np.flatnonzero(al == a)
            if not i.size or i[0] == 0 or i[0] == al.size - 1:
                flat = False
                break
            j = i[0]
            flat &= min(v[j - 1], v[j + 1]) <= v[j] <= max(v[j - 1], v[j + 1])
        if flat:
            out.append(float(a))
    return out


def _unresolved_between(alpha, simulated) -> list:
    """The unresolved α (fewer seeds than run have a value) that :func:`phi_num_reference`'s
    value at ``alpha`` is interpolated from (at that k_max): at or beside ``alpha``."""
    t = _phi_table(simulated)
    have = t[t["phi"].notna()]
    if have.empty or not {"n_seeds", "n_runs"} <= set(have.columns):
        return []
    c = have[have["kmax"] == have["kmax"].max()].sort_values("alpha")
    a = c["alpha"].to_numpy(float)
    if not (a[0] <= alpha <= a[-1]):
        return []
    i = int(np.searchsorted(a, alpha))
    near = c.iloc[[i]] if a[min(i, a.size - 1)] == alpha else c.iloc[[max(i - 1, 0), i]]
    bad = near[(near["n_seeds"] > 0) & (near["n_seeds"] < near["n_runs"])]
    return [float(x) for x in bad["alpha"]]


def phi_num_reference(alpha, simulated=SHIPPED):
    """(Φ_num at ``alpha`` as an Estimate, its k_max, why not) from the table's highest
    k_max (40 in the shipped one, :func:`fiberlab.phi_num.phi_num`'s default): the value a
    sample's Φ_exp is compared with.  (None, k_max, reason) where the table has none there
    (outside its α range, or withheld)."""
    from .. import phi_num

    t = _phi_table(simulated)
    have = t[t["phi"].notna()]
    if have.empty:
        return None, None, "the Φ_num table has no value"
    kmax = int(have["kmax"].max())
    try:
        return phi_num.phi_num(float(alpha), kmax=kmax, table=t), kmax, ""
    except ValueError as exc:
        return None, kmax, str(exc)


def phi_ratio(phi_exp, phi_num_estimate):
    """Φ_exp / Φ_num as an Estimate, the two relative errors added in quadrature (an
    unknown error, NaN, counts as none; no error at all gives NaN).

    Parameters
    ----------
    phi_exp, phi_num_estimate : (value, stderr)

    Raises
    ------
    ValueError
        When a value is not finite or Φ_num is not positive.
    """
    from ..estimate import Estimate

    (pe, se), (pn, sn) = phi_exp, phi_num_estimate
    if not (math.isfinite(pe) and math.isfinite(pn) and pn > 0):
        raise ValueError(f"Φ_exp / Φ_num needs finite values and Φ_num > 0 (got {pe}, {pn})")
    r = pe / pn
    rel = math.hypot(
        se / pe if math.isfinite(se) and pe else 0.0,
        sn / pn if math.isfinite(sn) and pn else 0.0,
    )
    return Estimate(r, abs(r) * rel if rel > 0 else float("nan"))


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


def _finish(ax, legend=True, loc="best"):
    """Grid, tick label size and readable log ticks, set on the axes themselves (so they hold
    when the figure is saved outside the style context)."""
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=_TICK_SIZE)
    if legend:
        ax.legend(fontsize=STYLE["legend.fontsize"], loc=loc)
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
        ``alpha``, ``amplitude`` (z = A q⁻ᵅ, SI) and ``q_range``; ``alpha`` None (with the
        reason in ``withheld``) when α was withheld: the spectrum is drawn without a law;
        ``alpha_stderr``, when present, is written beside α.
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
            label=r"$\propto q^{-\alpha}$, $\alpha$ = "
            + format_pm(fit["alpha"], fit.get("alpha_stderr")),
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
def compression_figure(fit, *, title="", ax=None, phi_exp=None):
    """P vs D0/D (log–log): data, ρP_ref, ρP_self, ρΦP_self, P_tot and peer laws (Figs. 10–11).

    Drawn on ``ax`` when given (e.g. a notebook's subplot), else on a new figure; the
    figure is returned.  ``phi_exp`` (value, stderr), e.g. ``CompressionResult.phi_exp``:
    the reported Φ_exp with its whole error budget, written in the legend; without it the
    legend gives the fitted Φ with its fit error and says that this is only a part of
    Φ_exp's error.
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
        if phi_exp is not None:
            label = f"ρ Φ_exp P_self, Φ_exp = {format_pm(*phi_exp)}"
        else:
            label = (
                f"ρ Φ P_self, Φ = {format_pm(phi, fit.phi_exp_stderr)}\n"
                "(fit error only: a part of Φ_exp's error)"
            )
        ax.plot(x[c], phi * t["P_self_Pa"][c], "--", color="C1", label=label)
        ax.plot(x[c], t["P_tot_Pa"][c], "-", color="C3", lw=1.5, label="P_tot")
    shown = [p for p in fit.peers if p.withheld is None]  # a withheld law has no curve
    ref = fit.aic if theory else min((p.aic for p in shown), default=np.nan)
    for p, style in zip(shown, ("C4--", "C5:"), strict=False):
        d_aic = p.aic - ref
        sign = "+" if d_aic >= 0 else "−"
        ax.plot(x[c], p.P_Pa[c], style, lw=1,
                label=f"{p.name} (ΔAIC {sign}{format_value(abs(d_aic))})")  # fmt: skip
    if not theory:
        title = f"{title} (no P_self: see the report)" if title else "no P_self"
    pos = t["P_Pa"].to_numpy()[m]
    if pos.size:
        ax.set_ylim(max(pos.min() * 0.3, float(np.min(fit.noise_Pa))), pos.max() * 3)
    ax.set(xscale="log", yscale="log", xlabel="D0/D", ylabel="P (Pa)", title=title)
    # the stress rises to the right from first contact: the upper left stays free (where
    # "best" chose the lower right, the legend covered the laws on a small figure)
    _finish(ax, loc="upper left")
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


def _sample_rows(rows, simulated):
    """The samples of the Φ vs α figure with their Φ_exp / Φ_num (None where there is no
    Φ_num at their α)."""
    out = []
    for r in rows:
        ratio = None
        if simulated is not None:
            ref, _k, _why = phi_num_reference(r["alpha"], simulated)
            err = r.get("phi_exp_stderr")
            try:
                ratio = None if ref is None else phi_ratio(
                    (r["phi_exp"], float("nan") if err is None else err), ref
                )
            except ValueError:  # no finite Φ_exp: the point is drawn without a ratio
                ratio = None
        out.append({**r, "ratio": ratio})
    return out


def _band(curves, n=200):
    """(α grid, lower, upper): the envelope of every curve's mean ± s.e. where any has one."""
    lo_a = min(c.alpha.min() for c in curves)
    hi_a = max(c.alpha.max() for c in curves)
    grid = np.linspace(lo_a, hi_a, n)
    lows, highs = [], []
    for c in curves:
        inside = (grid >= c.alpha.min()) & (grid <= c.alpha.max())
        mid = np.interp(grid, c.alpha, c.phi)
        se = np.interp(grid, c.alpha, c.stderr)
        lows.append(np.where(inside, mid - se, np.inf))
        highs.append(np.where(inside, mid + se, -np.inf))
    return grid, np.min(lows, axis=0), np.max(highs, axis=0)


_KMAX_STYLES = ("-", "--", ":", "-.")
_PHI_LEGEND_PT = 8
#: Φ_num's colours: its lines, its band and the lines to an unresolved point (the samples
#: have the colours)
_SIM_LINE, _SIM_BAND, _SIM_FAINT = "0.2", "0.78", "0.6"


def _convention_lines(conv) -> str:
    """The convention Φ_num is drawn in, in three short lines for the legend."""
    gap = conv["gap"].split(":")[0].split(" per layer")[0]  # "thin-fiber gap"
    deep = "deep " if conv["window"].startswith(("deep", "widest")) else ""
    res = ("∞ beads (extrapolated)" if "infinite" in conv["resolution"]
           else conv["resolution"])  # fmt: skip
    return (f"drawn: {gap}, {deep}mean-field window,\n{res}. The paper gives no Φ_num\n"
            "values; other conventions: docs/simulations.md")


def _segments(c):
    """[(first, last, resolved)]: the curve cut into runs of points joined by one kind of
    segment, faint (not resolved) where a segment touches an unresolved point (fewer seeds
    than run have a value)."""
    bad = (c.n_seeds > 0) & (c.n_seeds < c.n_runs)
    out = []
    for i in range(c.alpha.size - 1):
        resolved = not (bad[i] or bad[i + 1])
        if out and out[-1][2] == resolved:
            out[-1] = (out[-1][0], i + 1, resolved)
        else:
            out.append((i, i + 1, resolved))
    return out


def _draw_simulated(ax, simulated):
    """Φ_num's band, lines and markers on ``ax``; returns the legend entries [(handle,
    label)], in order.  An unresolved point (fewer seeds than run have a mean-field
    window) is ringed and the lines to it are faint: it is drawn, not joined as a
    measured feature."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    curves, settings = _simulated_curves(simulated)
    if not curves:
        return []
    conv = phi_num_conventions(simulated)
    blank = Patch(visible=False)
    entries = [
        (blank, "Simulated: Φ_num (fiberlab, 2D bead-spring)"),
        (blank, _convention_lines(conv)),
    ]
    grid, lo, hi = _band(curves)
    ks = [c.kmax for c in curves]
    ax.fill_between(grid, lo, hi, color=_SIM_BAND, alpha=0.7, lw=0, zorder=1)
    span = f"k_max {min(ks)}–{max(ks)}" if len(ks) > 1 else f"k_max {ks[0]}"
    entries.append((Patch(color=_SIM_BAND, alpha=0.7), f"range over {span} (mean ± s.e.)"))
    hollow = few = False
    for c, style in zip(curves, _KMAX_STYLES * len(curves), strict=False):
        for i, j, resolved in _segments(c):
            ax.plot(c.alpha[i : j + 1], c.phi[i : j + 1], style, zorder=2,
                    **({"color": _SIM_LINE, "lw": 1.3} if resolved
                       else {"color": _SIM_FAINT, "lw": 0.9}))  # fmt: skip
        ax.plot(c.alpha[c.ok], c.phi[c.ok], "s", color=_SIM_LINE, ms=4, zorder=3)
        if (~c.ok).any():
            hollow = True
            ax.plot(c.alpha[~c.ok], c.phi[~c.ok], "s", mfc="white", mec=_SIM_LINE, ms=4.5,
                    zorder=3)  # fmt: skip
        thin = (c.n_seeds > 0) & (c.n_seeds < c.n_runs)
        if thin.any():
            few = True
            ax.plot(c.alpha[thin], c.phi[thin], "o", mfc="none", mec=_SIM_LINE, ms=9, mew=0.8,
                    zorder=3)  # fmt: skip
        handle = Line2D([], [], ls=style, color=_SIM_LINE, lw=1.3, marker="s", ms=4)
        entries.append((handle, f"k_max {c.kmax}"))
    if hollow:
        entries.append(
            (Line2D([], [], ls="none", marker="s", mfc="white", mec=_SIM_LINE, ms=4.5),
             "open: verdict not ok (see the table)")
        )  # fmt: skip
    if few:
        flat = conv["no_fixed_dip"]
        why = ("; with the fixed window D/D0 0.1–0.4\n(every seed) no dip at "
               f"α {', '.join(f'{a:g}' for a in flat)}" if flat else "")  # fmt: skip
        entries.append(
            (Line2D([], [], ls="-", color=_SIM_FAINT, lw=0.9, marker="o", mfc="none",
                    mec=_SIM_LINE, ms=9, mew=0.8),
             "ringed, faint lines: unresolved; a mean-field\nwindow in only "
             f"{_few_seeds_text(conv['few_seeds'])}\nseeds{why}")
        )  # fmt: skip
    if conv["withheld"]:
        gone = ", ".join(f"α {a:g} (k_max {k})" for a, k in conv["withheld"])
        entries.append((blank, f"withheld: {gone}"))
    entries.append((blank, settings.replace("; mean ± s.e. over", ",")))
    return entries


def _few_seeds_text(few):
    """'α 3: 2 of 4 at k_max 40, 3 of 4 at 30' from (α, k_max, seeds, runs): which seeds
    of an unresolved point have a value."""
    by_alpha = {}
    for a, k, s, n in few:
        by_alpha.setdefault(a, []).append((k, s, n))
    parts = []
    for a, items in by_alpha.items():
        first, *rest = items
        text = f"α {a:g}: {first[1]} of {first[2]} at k_max {first[0]}"
        text += "".join(f", {s} of {n} at {k}" for k, s, n in rest)
        parts.append(text)
    return "; ".join(parts)


def _phi_legend(ax, entries):
    """One legend beside the axes, its group headings in bold."""
    if not entries:
        return None
    handles, labels = zip(*entries, strict=True)
    leg = ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                    fontsize=_PHI_LEGEND_PT, frameon=False, handlelength=2.2,
                    borderaxespad=0.0)  # fmt: skip
    for text in leg.get_texts():
        if text.get_text().startswith(("Simulated:", "Measured:")):
            text.set_fontweight("bold")
    return leg


@_styled
def phi_alpha_figure(rows, *, simulated=SHIPPED, ax=None):
    """Φ_exp vs α across samples beside fiberlab's simulated Φ_num(α): the axes of the
    paper's Φ_num, Φ_exp vs α figure, whose source holds no values (its text says only that
    Φ_num is of order unit near α = 2), so Φ_num here is fiberlab's own measurement.

    Drawn on ``ax`` when given (e.g. a notebook's subplot; the legend goes to its right),
    else on a new figure; the figure is returned.

    Parameters
    ----------
    rows : list of dict
        One per sample: ``name``, ``alpha`` (± ``alpha_stderr``), ``phi_exp`` (±
        ``phi_exp_stderr``: the whole error budget).  Each sample keeps its colour and
        marker (:func:`sample_style`), and its legend entry gives Φ_exp and Φ_exp / Φ_num.
    simulated : "shipped", DataFrame or None
        A Φ_num table (columns alpha, kmax, phi, phi_stderr, n_seeds, n_runs, n_fibers,
        n_beads, zeta_rms_design, verdict), by default the one fiberlab ships
        (:mod:`fiberlab.phi_num`).  Drawn as the band its k_max span (mean ± s.e.), one line
        per k_max (each in the legend with its line style), square markers at the simulated
        α (open where the verdict is not "ok"; ringed, with faint lines to it, where fewer
        seeds than run have a value: unresolved).  The legend says the convention drawn (gap,
        window, resolution: the table's ``gap_convention``, ``criterion``, ``resolution``).
        None: no Φ_num.
    """
    rows = _sample_rows(rows, simulated)
    fig, ax = _axes(_phi_size(len(rows)), ax)
    entries = _draw_simulated(ax, simulated) if simulated is not None else []
    from matplotlib.patches import Patch

    if rows:
        per = " (× Φ_num at its α)" if simulated is not None else ""
        entries.append((Patch(visible=False), f"Measured: Φ_exp ± its whole error{per}"))
    for r in rows:
        colour, marker = sample_style(r["name"])
        bars = ax.errorbar(
            r["alpha"],
            r["phi_exp"],
            xerr=r.get("alpha_stderr"),
            yerr=r.get("phi_exp_stderr"),
            fmt=marker,
            color=colour,
            ms=6,
            capsize=3,
            zorder=4,
        )
        ratio = r["ratio"]
        times = f"  (× {format_pm(*ratio)})" if ratio is not None else ""
        shaky = _unresolved_between(r["alpha"], simulated) if ratio is not None else []
        if shaky:
            times += f"\n  Φ_num uses the unresolved α {', '.join(f'{a:g}' for a in shaky)}"
        phi = format_pm(r["phi_exp"], r.get("phi_exp_stderr"))
        entries.append((bars, f"{plain(r['name'])}: {phi}{times}"))
    if simulated is not None and rows:
        entries.append((Patch(visible=False), "above the band: a stack stiffer than\n"
                        "the 2D simulations of its α (caption)"))  # fmt: skip
    ax.set(
        xlabel=r"roughness exponent $\alpha$ (shape spectrum $\propto q^{-\alpha}$)",
        ylabel="mean-field factor Φ",
        yscale="log",
        title="Measured Φ_exp and simulated Φ_num vs α",
    )
    _phi_limits(ax, rows)
    _finish(ax, legend=False)
    _phi_legend(ax, entries)
    return fig


def _phi_limits(ax, rows):
    """y limits that hold every error bar and the band with a margin (log axis)."""
    ax.relim()
    ax.autoscale_view()
    lo, hi = ax.get_ylim()
    for r in rows:
        e = r.get("phi_exp_stderr") or 0.0
        e = e if math.isfinite(e) else 0.0
        hi = max(hi, r["phi_exp"] + e)
        if r["phi_exp"] - e > 0:
            lo = min(lo, r["phi_exp"] - e)
    ax.set_ylim(lo / 1.3, hi * 1.3)


def phi_alpha_spec(rows, *, simulated=SHIPPED, caption=""):
    """The Φ vs α figure as a :class:`FigureSpec` (its size grows with the legend)."""

    def draw(container):
        phi_alpha_figure(rows, simulated=simulated, ax=container.add_subplot())

    return FigureSpec(caption, _phi_size(len(rows)), draw, wide=True)


def _phi_size(n_samples):
    """(width, height) in inches of the Φ vs α figure: tall enough for its legend (about
    17 lines for Φ_num, 1.2 per sample)."""
    return (7.4, max(4.2, 0.75 + 0.135 * (17 + 1.2 * n_samples)))


@dataclass(frozen=True)
class FigureSpec:
    """A report figure as a recipe, so that it can be drawn twice: as a picture for the HTML
    (:meth:`figure`) and as vectors on a PDF page (``draw`` on a
    :class:`~matplotlib.figure.SubFigure` of the page).

    ``draw(container)`` draws the whole figure on ``container`` (a Figure or SubFigure of
    ``size_in`` inches) and returns nothing.
    """

    caption: str
    size_in: tuple
    draw: Callable
    #: drawn across the page in the PDF (several panels, or the headline figure); else a
    #: PDF page holds two side by side
    wide: bool = False
    #: (width, height) in inches of a wide figure on a PDF page, where not ``size_in``
    pdf_size_in: tuple | None = None

    def figure(self, size_in=None) -> Figure:
        """The figure on a new Figure (constrained layout), in the report's style."""
        fig = Figure(figsize=size_in or self.size_in, dpi=_DPI, layout="constrained")
        with mpl.rc_context(SAMPLE_STYLE):
            self.draw(fig)
        return fig


def _on_axes(plot, size):
    """A recipe drawing ``plot(ax=...)`` on one axes of the container."""
    return size, lambda c: plot(ax=c.add_subplot())


def _sample_figure_makers(res):
    """The :class:`FigureSpec` of each of one sample's figures, in report order."""

    label = plain(res.name)
    out = []
    if res.shapes is not None:
        sh = res.shapes
        law = {**sh.fit.law(), "alpha_stderr": sh.alpha.stderr if sh.alpha is not None else None}
        out.append(
            (
                "Roughness spectrum with power-law fit (cf. paper Fig. 5)",
                *_on_axes(
                    lambda ax: spectrum_figure(
                        sh.spectrum, law, title=f"{label}: shape spectrum", ax=ax
                    ),
                    (5.2, 3.8),
                ),
            )
        )
    traces = res.oscillation.traces if res.oscillation is not None else {}
    for name in traces:

        def draw(c, name=name):
            ax, spectrum_ax = c.subplots(1, 2, width_ratios=[3, 1])
            res.oscillation.plot(
                name, title=f"{label}: {plain(name)}", ax=ax, spectrum_ax=spectrum_ax
            )

        caption = f"Oscillation {name}: trace, fit and spectral density (cf. Fig. 6)"
        # on a PDF page a little flatter: three recordings then fill a page, not one each
        out.append(FigureSpec(caption, (6.4, 4.0), draw, wide=True, pdf_size_in=(6.4, 3.3)))
    if res.stretching is not None:
        st = res.stretching
        out.append(
            (
                "Stretching curves with fits (cf. Fig. 8)",
                *_on_axes(lambda ax: st.plot(title=f"{label}: stretching", ax=ax), (6.0, 4.2)),
            )
        )
        for fit, (x_m, zeta_m) in zip(st.fits, st.shapes, strict=True):
            out.append(
                (
                    f"Reference shape of {fit.name}: measured centerline (chord frame) and "
                    "the resolved-mode reconstruction used in the fit",
                    *_on_axes(
                        lambda ax, fit=fit, x_m=x_m, zeta_m=zeta_m: plot_reference_shape(
                            fit.shape,
                            x_m=x_m,
                            zeta_m=zeta_m,
                            title=f"{label}: {plain(fit.name)} reference shape",
                            ax=ax,
                        ),
                        (6.4, 2.6),
                    ),
                )
            )
    if res.compression is not None:
        c = res.compression
        out.append(
            (
                "Compression: data and laws (cf. Figs. 10–11)",
                *_on_axes(
                    lambda ax: compression_figure(
                        c.fit, title=f"{label}: compression", ax=ax, phi_exp=c.phi_exp
                    ),
                    (5.2, 3.8),
                ),
            )
        )
    if res.relaxation is not None:
        out.append(
            (
                "Stress relaxation at fixed deformation with the two fitted laws",
                *_on_axes(
                    lambda ax: res.relaxation.plot(title=f"{label}: stress relaxation", ax=ax),
                    (5.2, 3.6),
                ),
            )
        )
    return [o if isinstance(o, FigureSpec) else FigureSpec(*o) for o in out]


def sample_figure_specs(res, *, failures=None, render=None) -> list:
    """The figures of one sample as ``(FigureSpec, drawn)`` pairs, in report order.

    ``drawn`` is the figure drawn once on its own Figure, or ``render(figure)`` when
    ``render`` is given (e.g. PNG bytes); the spec can draw it again elsewhere (a PDF page).
    Names and file names (the user's text) are drawn as they are, never as mathtext.  A
    figure that cannot be drawn is left out, and ``failures`` (a list), when given, receives
    ``(caption, exception)`` for it (without it, the exception is raised).
    """
    out = []
    for spec in _sample_figure_makers(res):
        try:
            # the stages' own plots (oscillation, stretching) get the report's style too,
            # and ``render`` saves inside it, so what is drawn lazily at saving time has it
            with mpl.rc_context(SAMPLE_STYLE):
                fig = spec.figure()
                out.append((spec, fig if render is None else render(fig)))
        except Exception as exc:  # one figure must not cost the report
            if failures is None:
                raise
            failures.append((spec.caption, exc))
    return out


def sample_figures(res, *, failures=None, render=None):
    """(caption, Figure) pairs of one sample, in report order (:func:`sample_figure_specs`
    without the recipes): ``render(fig)`` in place of the Figure when given."""
    return [
        (spec.caption, drawn)
        for spec, drawn in sample_figure_specs(res, failures=failures, render=render)
    ]


def plot_reference_shape(shape, *, x_m=None, zeta_m=None, title=None, ax=None):
    """Reference shape of a stretched fiber: measured centerline and its mode reconstruction.

    Parameters
    ----------
    shape : ReferenceShape
        Amplitudes used by the fit (drawn as Σ a_k Φ_k on the chord).
    x_m, zeta_m : array_like, optional
        The measured centerline in the chord frame (m), drawn as points.
    title : str, optional
    ax : matplotlib.axes.Axes, optional
        Draw there (e.g. a notebook's subplot); default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if ax is None:
        ax = Figure(figsize=(6.4, 2.6), layout="constrained").add_subplot()
    fig = ax.figure
    if x_m is not None and zeta_m is not None:
        ax.plot(
            np.asarray(x_m) * 1e3,
            np.asarray(zeta_m) * 1e3,
            ".",
            ms=2,
            color="0.5",
            label="centerline",
        )
    xx = np.linspace(0.0, shape.chord_m, 1000)
    ax.plot(
        xx * 1e3,
        shape.profile(xx) * 1e3,
        "-",
        lw=1,
        color="C3",
        label=f"{shape.a_m.size} clamped modes",
    )
    ax.set_xlabel("x along the chord (mm)")
    ax.set_ylabel("ζ0 (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.set_title(title or f"L0 = {shape.contour_length_m * 1e3:.3g} mm", fontsize=9)
    return fig
