"""Measure Φ_num(α) with fiberlab.sim: the scale test, the production runs, the shipped table.

    python pipelines/phi_num.py --out sim-phi-num --jobs 2 [--stage scale|production|table|all]
                                [--large] [--seeds N] [--ship] [--docs docs/simulations.md]

Every Φ_num is fitted in the window the mean-field criterion chooses
(``fiberlab.sim.analysis.PhiWindow``: the widest range of steps where one Φ fits to
rms ln P ≤ 0.1) on the run extrapolated to infinite bead resolution with its half-size copy
(``fiberlab.sim.analysis.extrapolate_resolution``), and quoted with its k_max, k_min,
⟨ζ0²⟩^½, N_b, 𝒩, seeds and a verdict (docs/simulations.md, "Φ_num(α)").

Stages (all resumable: a rerun reads back the runs already finished in OUT):

* ``scale``: each α at k_max = 40, seed 0, as (N_b, ζ) = (500, 1.5 σ) and its exact 2× copy
  (1000, 3 σ): same random amplitudes, every length halved.  In the continuum both have the
  same Φ; the bead chain does not scale.  ``--large`` adds (2000, 6 σ) copies at
  LARGE_ALPHAS, which check the extrapolation.  Writes ``scale.csv`` and ``scale.png``.
* ``production``: 20 × 1000 beads, ζ = 3 σ, α ∈ ALPHAS × k_max ∈ KMAX × seeds, each with its
  500-bead copy.  Writes ``phi_num.csv`` (one row per α and k_max), ``phi_num.md`` (the doc's
  tables), ``runs.csv`` (one row per run), ``extrapolation_check.csv``, ``profiles.png`` and
  ``phi_alpha.png``.
* ``table``: the same tables from the runs already finished, running none.
* ``profiles``: the per-step record of the finished production runs (local Φ along each
  compression, ``profiles.csv``), which ``fiberlab.phi_num.local_phi`` averages; with
  ``--ship`` merged into ``fiberlab/data/phi_num_profiles.csv`` (rows of the same α, k_max
  and seed replaced), so that the record outlives the run folders.  It also refits each
  (α, k_max) from these runs and prints it beside the shipped table's row.

``--ship`` copies ``phi_num.csv`` to ``fiberlab/data/phi_num.csv`` (the table the report and
``fiberlab design`` use); ``--docs`` writes the tables into the marked blocks of a markdown file.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import fiberlab.phi_num as _settings  # noqa: E402
from fiberlab.sim.sweep import run_sweep, sweep_toml  # noqa: E402

ALPHAS = [2.0, 2.5, 3.0, 3.5, 4.0, 5.0]
KMAX = [40, 30, 20]
# the settings the shipped table is measured with live in the package (fiberlab.phi_num),
# where `fiberlab design --close-loop` uses them too
PRODUCTION = _settings.PRODUCTION
SCALE_SMALL = _settings.HALF_COPY
SCALE_LARGE = dict(n_fibers=20, n_beads=2000, zeta_rms=6.0, kmin=1, kappa=2000.0)
PROTOCOL = _settings.PROTOCOL
ANALYSIS = _settings.ANALYSIS
#: The scale test's tolerance: a stack and its 2× copy agree within it (in local Φ) where the
#: bead chain does not matter; a fit window reaching below that gap is flagged "bead-limited".
SCALE_TOLERANCE = 0.05
SEEDS = [0, 1, 2, 3]
SCALE_KMAX = 40  # the scale test's k_max (the highest of KMAX: the steepest shapes)
SHIPPED = Path(__file__).resolve().parents[1] / "fiberlab" / "data" / "phi_num.csv"
SHIPPED_PROFILES = SHIPPED.with_name("phi_num_profiles.csv")
#: the per-step columns kept of every production run (fiberlab.phi_num.load_profiles)
PROFILE_COLUMNS = ["alpha", "kmax", "seed", "step", "D_over_D0", "d", "zeta_rms", "P2d",
                   "P_ref", "P_self", "status", "phi_local", "phi_local_inf"]


def _sweep(path: Path, name: str, system: dict, seeds, analysis=ANALYSIS, protocol=None) -> Path:
    text = sweep_toml(name, dict(kind="pld", **system), seeds,
                      protocol=PROTOCOL if protocol is None else protocol,
                      fire=_settings.FIRE, analysis=analysis)  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _run(out: Path, name: str, system: dict, seeds, jobs, protocol=None) -> pd.DataFrame:
    p = _sweep(out / "sweeps" / f"{name}.toml", name, system, seeds, protocol=protocol)
    s = run_sweep(p, out_dir=out / "runs" / name, jobs=jobs, progress=sys.stderr.isatty())
    bad = s[s["status"] != "converged"]
    for _, r in bad.iterrows():
        print(f"task {r['task']} of {name}: {r['status']} {r.get('error', '')}", file=sys.stderr)
    return s


def _tables(out: Path, name: str, kmax=40, seed=0) -> dict:
    """α → compare table of the finished seed-``seed`` runs at ``kmax`` in ``out/runs/name``."""
    return {
        a: pd.read_csv(task / "compare.csv")
        for (a, k, s), (task, _) in _runs_by_key(out, name).items()
        if k == kmax and s == seed
    }


def _pair(small: dict, big: dict, sizes: str) -> pd.DataFrame:
    """Local Φ of a stack and of its 2× copy at the same steps (same protocol: same D/D0)."""
    rows = []
    for a in sorted(set(small) & set(big)):
        ts, tb = small[a], big[a]
        m = ts[["step", "D_over_D0", "d", "phi_local", "status"]].merge(
            tb[["step", "d", "phi_local", "status"]], on="step", suffixes=("_small", "_big")
        )
        m = m[(m["status_small"] == "converged") & (m["status_big"] == "converged")]
        m = m.drop(columns=["status_small", "status_big"]).dropna()
        m.insert(0, "sizes", sizes)
        m.insert(0, "alpha", a)
        m["ratio"] = m["phi_local_big"] / m["phi_local_small"]
        rows.append(m)
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


LARGE_ALPHAS = [2.0, 5.0]  # where the 2000-bead copy checks the extrapolation


def large_name(alpha) -> str:
    """Sweep of the double-size copy (SCALE_LARGE) at ``alpha`` (k_max 40, seed 0)."""
    return "scale2000" if alpha == 2.0 else f"scale2000_alpha{alpha:g}"


def scale_test(out: Path, jobs=None, large=False, run=True) -> pd.DataFrame:
    """Each α at k_max 40, seed 0: (500, 1.5 σ) against its 2× copy (1000, 3 σ), and with
    ``large`` (1000, 3 σ) against (2000, 6 σ) at LARGE_ALPHAS; ``scale.csv``, ``scale.png``.
    ``run=False`` compares the runs already finished, running none."""
    if run:
        _run(out, "scale500", dict(SCALE_SMALL, alpha=ALPHAS, kmax=SCALE_KMAX), [0], jobs)
        _run(out, f"kmax{SCALE_KMAX}", dict(PRODUCTION, alpha=ALPHAS, kmax=SCALE_KMAX), [0], jobs)
        if large:
            for a in LARGE_ALPHAS:
                _run(out, large_name(a), dict(SCALE_LARGE, alpha=[a], kmax=SCALE_KMAX), [0], jobs)
    big = _tables(out, f"kmax{SCALE_KMAX}", kmax=SCALE_KMAX)
    parts = [_pair(_tables(out, "scale500", kmax=SCALE_KMAX), big, "500/1000")]
    huge = {}
    for a in LARGE_ALPHAS:
        huge.update(_tables(out, large_name(a), kmax=SCALE_KMAX))
    if huge:
        parts.append(_pair(big, huge, "1000/2000"))
    table = pd.concat(parts, ignore_index=True)
    if table.empty:
        raise SystemExit(f"no finished pair of scale-test runs in {out}/runs")
    table.to_csv(out / "scale.csv", index=False, float_format="%.6g")
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for i, ((sizes, a), g) in enumerate(table.groupby(["sizes", "alpha"])):
        n_small, n_big = sizes.split("/")
        c = f"C{i}"
        axes[0].semilogx(g["D_over_D0"], g["phi_local_small"], "x--", ms=4, color=c, lw=0.8)
        axes[0].semilogx(g["D_over_D0"], g["phi_local_big"], "o-", ms=3, color=c, lw=0.8,
                         label=f"α = {a:g}: {n_small} (×) vs {n_big} (o) beads")  # fmt: skip
        axes[1].semilogx(g["D_over_D0"], g["ratio"] - 1, "o-", ms=3, color=c,
                         label=f"α = {a:g}, {sizes}")  # fmt: skip
    for ax in axes:
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    axes[0].set(xlabel="D/D0", ylabel="local Φ = (P_sim − P_ref)/P_self")
    axes[0].legend(fontsize=6)
    axes[1].axhspan(-SCALE_TOLERANCE, SCALE_TOLERANCE, color="0.88", lw=0)
    axes[1].set(xlabel="D/D0", ylabel="local Φ: 2× copy / stack − 1")
    axes[1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "scale.png", dpi=120)
    plt.close(fig)
    return table


def extrapolation_check(out: Path) -> pd.DataFrame:
    """At LARGE_ALPHAS: the 2000-bead copy's local Φ against the one the (500, 1000) pair
    predicts for it under the 1/size law, (3 Φ_1000 − Φ_500)/2, per step."""
    small = _tables(out, "scale500", kmax=SCALE_KMAX)
    big = _tables(out, f"kmax{SCALE_KMAX}", kmax=SCALE_KMAX)
    rows = []
    for a in LARGE_ALPHAS:
        huge = _tables(out, large_name(a), kmax=SCALE_KMAX).get(a)
        if huge is None or a not in small or a not in big:
            continue
        m = _pair(small, big, "500/1000")
        m = m[m["alpha"] == a][["step", "D_over_D0", "phi_local_small", "phi_local_big"]]
        h = _pair(big, {a: huge}, "1000/2000")[["step", "phi_local_big"]]
        m = m.merge(h.rename(columns={"phi_local_big": "phi_local_2000"}), on="step")
        m = m.rename(columns={"phi_local_small": "phi_local_500",
                              "phi_local_big": "phi_local_1000"})  # fmt: skip
        m.insert(0, "alpha", a)
        m["predicted_2000"] = (3 * m["phi_local_1000"] - m["phi_local_500"]) / 2
        m["deviation"] = m["predicted_2000"] / m["phi_local_2000"] - 1
        m["phi_local_inf"] = 2 * m["phi_local_1000"] - m["phi_local_500"]
        rows.append(m)
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def _runs_by_key(out: Path, name: str) -> dict:
    import json

    found = {}
    for task in sorted((out / "runs" / name / "tasks").glob("*")):
        if (task / "final.npz").exists() and (task / "compare.csv").exists():
            sysm = json.loads((task / "meta.json").read_text())["system"]
            found[(float(sysm["alpha"]), int(sysm["kmax"]), int(sysm["seed"]))] = (task, sysm)
    return found


def collect(out: Path, kmaxes) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every finished production run at ``kmaxes``: Φ fitted by the window criterion on the
    run extrapolated with its half-size copy (``phi``…,
    :func:`fiberlab.sim.analysis.extrapolate_resolution`), and on the
    1000-bead run alone (``phi_1000``…).

    Returns (one row per run, the runs' compare tables stacked, with ``phi_local_inf``).
    Reads the run folders, not the sweeps' summaries, so that it also tabulates a production
    that is still running.
    """
    from fiberlab.sim.analysis import PhiWindow, extrapolate_resolution, fit_phi_window

    window = PhiWindow(**ANALYSIS)
    rows, tables = [], []
    for kmax in kmaxes:
        copies = _runs_by_key(out, copy_name(kmax))
        for key, (task, system) in _runs_by_key(out, f"kmax{kmax}").items():
            t = pd.read_csv(task / "compare.csv")
            row = {k: system[k] for k in ("alpha", "kmax", "seed", "n_fibers", "n_beads",
                                          "zeta_rms", "kmin", "kappa")}  # fmt: skip
            row.update(task=f"kmax{kmax}/{task.name}", zeta_rms_realised=t["zeta_rms"].iloc[0],
                       converged=bool((t["status"] == "converged").all()),
                       criterion=window.describe())  # fmt: skip
            fits = {"1000": t}
            if key in copies:
                ext = extrapolate_resolution(t, pd.read_csv(copies[key][0] / "compare.csv"))
                fits[""] = ext
                t = t.merge(ext[["step", "phi_local_inf"]], on="step", how="left")
            else:
                row["withheld"] = f"no half-size copy ({copy_name(kmax)}) of this run yet"
            for tag, table in fits.items():
                sfx = f"_{tag}" if tag else ""
                try:
                    fit = fit_phi_window(table, window)
                except ValueError as exc:
                    row[f"withheld{sfx}"] = str(exc)
                    continue
                row.update({
                    f"phi{sfx}": fit.phi, f"rms_log{sfx}": fit.rms_log,
                    f"n_points{sfx}": fit.n_points, f"D_over_D0_lo{sfx}": fit.window[0],
                    f"D_over_D0_hi{sfx}": fit.window[1], f"d_lo{sfx}": fit.d_range[0],
                })  # fmt: skip
            rows.append(row)
            for k in ("alpha", "kmax", "seed"):
                t[k] = system[k]
            tables.append(t)
    runs = pd.DataFrame(rows)
    return runs, (pd.concat(tables, ignore_index=True) if tables else None)


def tabulate(runs: pd.DataFrame, check: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per (α, k_max): Φ_num (extrapolated to infinite bead resolution) as mean ±
    s.e. over the seeds, the 1000-bead value beside it, and the verdict.

    "ok" when every seed was extrapolated and, at that α, the 2000-bead copy confirms the
    extrapolation within SCALE_TOLERANCE over the seed-0 window (``check``, from
    :func:`extrapolation_check`); else the verdict says what is missing.
    """
    rows = []
    check = check if check is not None else pd.DataFrame()
    checked = sorted(set(check["alpha"])) if len(check) else []
    for (a, k), g in runs.groupby(["alpha", "kmax"]):
        n_runs = len(g)
        done = g[g["phi"].notna()] if "phi" in g else g.iloc[:0]
        have = len(done) > 0
        n = len(done)
        phi = done["phi"] if have else None
        if not have:
            why = g["withheld"].dropna() if "withheld" in g else pd.Series([], dtype=str)
            verdict = "withheld: " + (why.iloc[0] if len(why) else "no mean-field window")
        else:
            lo, hi = done["D_over_D0_lo"].min(), done["D_over_D0_hi"].max()
            c = check[(check["alpha"] == a)] if len(check) else check
            c = c[(c["D_over_D0"] >= lo * (1 - 1e-9)) & (c["D_over_D0"] <= hi * (1 + 1e-9))] \
                if len(c) else c
            if len(c):
                dev = float(np.max(np.abs(c["deviation"])))
                verdict = (
                    f"ok: extrapolated; the 2000-bead copy confirms it within {dev:.1%} over "
                    f"D/D0 {lo:.3g}–{hi:.3g}" if dev <= SCALE_TOLERANCE else
                    f"extrapolated, but the 2000-bead copy differs by {dev:.1%} in the window"
                )  # fmt: skip
                if k != SCALE_KMAX:
                    verdict += f" (checked at k_max {SCALE_KMAX})"
            else:
                where = ", ".join(f"{x:g}" for x in checked) or "no α"
                verdict = ("extrapolated (2 Φ_1000 − Φ_500); the 2000-bead check of the "
                           f"extrapolation ran at α = {where}, not here")  # fmt: skip
        if have and n < n_runs:
            verdict += f"; {n} of {n_runs} seeds extrapolated (the others' copies are missing)"
        first = g.iloc[0]
        p1000 = g["phi_1000"] if "phi_1000" in g else pd.Series([np.nan])
        m = len(p1000)
        rows.append({
            "alpha": a, "kmax": k,
            "phi": float(phi.mean()) if have else np.nan,
            "phi_stderr": float(phi.std(ddof=1) / math.sqrt(n)) if have and n > 1 else np.nan,
            "phi_std": float(phi.std(ddof=1)) if have and n > 1 else np.nan,
            "n_seeds": n, "n_runs": n_runs,
            "rms_log_max": float(done["rms_log"].max()) if have else np.nan,
            "D_over_D0_lo_min": float(done["D_over_D0_lo"].min()) if have else np.nan,
            "D_over_D0_hi_max": float(done["D_over_D0_hi"].max()) if have else np.nan,
            "d_lo_min": float(done["d_lo"].min()) if have else np.nan,
            "phi_1000": float(p1000.mean()),
            "phi_1000_stderr": float(p1000.std(ddof=1) / math.sqrt(m)) if m > 1 else np.nan,
            "zeta_rms": float(g["zeta_rms_realised"].mean()),
            "zeta_rms_design": first["zeta_rms"], "n_fibers": first["n_fibers"],
            "n_beads": first["n_beads"], "kmin": first["kmin"], "kappa": first["kappa"],
            "criterion": first["criterion"], "verdict": verdict,
        })  # fmt: skip
    return pd.DataFrame(rows).sort_values(["kmax", "alpha"]).reset_index(drop=True)


def copy_name(kmax) -> str:
    """Sweep of the half-size copies (SCALE_SMALL) of the production runs at ``kmax``."""
    return "scale500" if kmax == SCALE_KMAX else f"scale500_kmax{kmax}"


def production(out: Path, jobs=None, seeds=SEEDS, run=True) -> pd.DataFrame:
    """Every α × k_max × seed, each with its half-size copy (``run=False``: only tabulate
    the runs already finished); returns the per-(α, k_max) table (``phi_num.csv``)."""
    if run:
        for kmax in KMAX:
            _run(out, f"kmax{kmax}", dict(PRODUCTION, alpha=ALPHAS, kmax=kmax), seeds, jobs)
            _run(out, copy_name(kmax), dict(SCALE_SMALL, alpha=ALPHAS, kmax=kmax), seeds, jobs)
    runs, profiles = collect(out, KMAX)
    if runs.empty:
        raise SystemExit(f"no finished production run in {out}/runs")
    runs.to_csv(out / "runs.csv", index=False, float_format="%.6g")
    check = extrapolation_check(out)
    if len(check):
        check.to_csv(out / "extrapolation_check.csv", index=False, float_format="%.6g")
    table = tabulate(runs, check)
    table.to_csv(out / "phi_num.csv", index=False, float_format="%.6g")
    scale = out / "scale.csv"
    parts = markdown_parts(table, pd.read_csv(scale) if scale.exists() else None, check)
    (out / "phi_num.md").write_text("\n\n".join(parts.values()) + "\n", encoding="utf-8")
    _figures(out, table, profiles)
    return table


def profile_record(out: Path, collected=None) -> pd.DataFrame:
    """The finished production runs in ``out``, one row per step (PROFILE_COLUMNS);
    ``collected``: what :func:`collect` already returned for them."""
    _, profiles = collect(out, KMAX) if collected is None else collected
    if profiles is None:
        raise SystemExit(f"no finished production run in {out}/runs")
    if "phi_local_inf" not in profiles:
        profiles["phi_local_inf"] = np.nan
    return profiles[PROFILE_COLUMNS].sort_values(["kmax", "alpha", "seed", "step"])


def merge_profiles(old: pd.DataFrame | None, new: pd.DataFrame) -> pd.DataFrame:
    """``old`` with every (α, k_max, seed) that ``new`` has replaced by ``new``'s rows."""
    if old is None or old.empty:
        merged = new
    else:
        key = ["alpha", "kmax", "seed"]
        have = new[key].drop_duplicates().assign(_new=True)
        kept = old.merge(have, on=key, how="left")
        merged = pd.concat([kept[kept["_new"].isna()].drop(columns="_new"), new],
                           ignore_index=True)  # fmt: skip
    return merged.sort_values(["kmax", "alpha", "seed", "step"]).reset_index(drop=True)


def profiles_stage(out: Path, ship=False, docs: Path | None = None) -> pd.DataFrame:
    """Write ``profiles.csv`` (and ship it merged; ``docs``: the LOCAL_PHI_TABLE of the
    shipped record); return the window refit of these runs beside the shipped table
    (``phi_shipped``) — the same runs must give the same Φ."""
    collected = collect(out, KMAX)
    record = profile_record(out, collected)
    # every digit: the window criterion can flip between two equally wide windows on a
    # rounding (α = 3, seed 1 at 8 digits), and the record must refit to the table
    record.to_csv(out / "profiles.csv", index=False, float_format="%.17g")
    merged = record
    if ship:
        old = pd.read_csv(SHIPPED_PROFILES) if SHIPPED_PROFILES.exists() else None
        merged = merge_profiles(old, record)
        merged.to_csv(SHIPPED_PROFILES, index=False, float_format="%.17g")
        print(f"shipped {SHIPPED_PROFILES}")
        merged = pd.read_csv(SHIPPED_PROFILES)  # what the package reads, rounding included
    if docs:
        write_docs(docs, {"LOCAL_PHI_TABLE": local_markdown(merged)})
        print(f"local-Φ table written into {docs}")
    refit = tabulate(collected[0])[["alpha", "kmax", "phi", "phi_stderr", "n_seeds"]]
    shipped = pd.read_csv(SHIPPED)[["alpha", "kmax", "phi", "n_seeds"]]
    return refit.merge(shipped, on=["alpha", "kmax"], how="left", suffixes=("", "_shipped"))


#: gaps d/⟨ζ0²⟩^½ at which the docs tabulate the local Φ
LOCAL_GRID = [2.0, 1.0, 0.7, 0.5, 0.3, 0.2, 0.15, 0.1]


def local_markdown(record: pd.DataFrame) -> str:
    """The seed-mean local Φ (± the seeds' spread) at LOCAL_GRID, one row per (k_max, α)
    of ``record`` (what ``fiberlab.phi_num.local_phi`` gives; empty cells lie outside the
    gaps every seed reached)."""
    from fiberlab.phi_num import local_phi, profile_alphas

    head = ["k_max", "α", "seeds"] + [f"d/⟨ζ0²⟩^½ = {g:g}" if i == 0 else f"{g:g}"
                                      for i, g in enumerate(LOCAL_GRID)]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    pairs = [(int(k), a) for k in sorted(record["kmax"].unique())
             for a in profile_alphas(int(k), profiles=record)]  # fmt: skip
    for k, a in pairs:
        lp = local_phi(float(a), LOCAL_GRID, kmax=k, profiles=record)
        cells = [f"{v:.2f} ± {e:.2f}" if ok else "" for v, e, ok in
                 zip(lp.phi, lp.std, lp.inside, strict=True)]  # fmt: skip
        lines.append(f"| {k} | {a:g} | {lp.n_seeds} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown(table: pd.DataFrame, scale: pd.DataFrame | None = None, check=None) -> str:
    """The tables of docs/simulations.md ("Φ_num(α)") as one text (``phi_num.md``)."""
    return "\n".join(markdown_parts(table, scale, check).values())


def markdown_parts(table: pd.DataFrame, scale=None, check=None) -> dict:
    """{"PHI_TABLE": …, "SCALE_TABLE": …, "CHECK_TABLE": …}: Φ_num per α and k_max, the scale
    test's local-Φ ratio per step, and the check of the extrapolation."""
    parts = {}
    lines = []
    for kmax, g in table.groupby("kmax", sort=False):
        lines += [f"\nk_max = {kmax}:\n",
                  "| α | Φ_num ± s.e. | seeds | rms ln P (max) | window D/D0 | 1000 beads alone "
                  "| verdict |", "|---|---|---|---|---|---|---|"]  # fmt: skip
        for r in g.itertuples():
            p1 = f"{r.phi_1000:.2f}" if np.isfinite(r.phi_1000) else "—"
            if not np.isfinite(r.phi):
                lines.append(f"| {r.alpha:g} | — | 0 of {r.n_runs} | | | {p1} | {r.verdict} |")
                continue
            se = f"{r.phi_stderr:.2f}" if np.isfinite(r.phi_stderr) else "—"
            lines.append(
                f"| {r.alpha:g} | {r.phi:.2f} ± {se} | {r.n_seeds} | {r.rms_log_max:.3f} | "
                f"{r.D_over_D0_lo_min:.3g}–{r.D_over_D0_hi_max:.3g} | {p1} | {r.verdict} |"
            )
    parts["PHI_TABLE"] = "\n".join(lines).strip()
    lines = []
    if scale is not None and not scale.empty:
        for sizes, g in scale.groupby("sizes"):
            steps = sorted(g["D_over_D0"].unique(), reverse=True)
            lines += [f"\nScale test {sizes} beads: local Φ of the 2× copy / local Φ − 1 (%), "
                      "by step (D/D0):\n",
                      "| α | " + " | ".join(f"{x:.3g}" for x in steps) + " |",
                      "|---" * (len(steps) + 1) + "|"]  # fmt: skip
            for a, ga in g.groupby("alpha"):
                by = dict(zip(ga["D_over_D0"], ga["ratio"], strict=True))
                cells = [f"{100 * (by[x] - 1):+.0f}" if x in by else "" for x in steps]
                lines.append(f"| {a:g} | " + " | ".join(cells) + " |")
    parts["SCALE_TABLE"] = "\n".join(lines).strip()
    lines = []
    if check is not None and len(check):
        for a, g in check.groupby("alpha"):
            lines += [f"\nExtrapolation check at α = {a:g} (k_max {SCALE_KMAX}, seed 0):\n",
                      "| D/D0 | Φ 500 | Φ 1000 | Φ 2000 | predicted 2000 | deviation | Φ_∞ |",
                      "|---|---|---|---|---|---|---|"]  # fmt: skip
            for r in g.itertuples():
                lines.append(
                    f"| {r.D_over_D0:.3g} | {r.phi_local_500:.3f} | {r.phi_local_1000:.3f} | "
                    f"{r.phi_local_2000:.3f} | {r.predicted_2000:.3f} | "
                    f"{100 * r.deviation:+.1f} % | {r.phi_local_inf:.3f} |"
                )
    parts["CHECK_TABLE"] = "\n".join(lines).strip()
    return parts


def write_docs(path: Path, parts: dict):
    """Replace each ``<!-- NAME -->`` … ``<!-- /NAME -->`` block of ``path`` (or a lone
    ``<!-- NAME -->`` marker) with the measured table ``parts[NAME]``."""
    import re

    text = path.read_text(encoding="utf-8")
    for name, body in parts.items():
        block = f"<!-- {name} -->\n{body}\n<!-- /{name} -->"
        pat = re.compile(rf"<!-- {name} -->(?:.*?<!-- /{name} -->)?", re.S)
        text, n = pat.subn(lambda _m, b=block: b, text, count=1)
        if n == 0:
            print(f"{path}: no <!-- {name} --> marker", file=sys.stderr)
    path.write_text(text, encoding="utf-8")


def _figures(out, table, profiles):
    fig, ax = plt.subplots(figsize=(4.8, 3.6))
    for kmax, g in table.groupby("kmax"):
        ax.errorbar(g["alpha"], g["phi"], yerr=g["phi_stderr"].fillna(0), fmt="o-", ms=4,
                    capsize=3, label=f"k_max = {kmax}")  # fmt: skip
    ax.set(xlabel="α", ylabel="Φ_num (mean ± s.e. over seeds)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "phi_alpha.png", dpi=130)
    plt.close(fig)
    if profiles is None:
        return
    kmaxes = sorted(profiles["kmax"].unique())
    fig, axes = plt.subplots(1, len(kmaxes), figsize=(4.2 * len(kmaxes), 3.6), squeeze=False,
                             sharey=True)  # fmt: skip
    for ax, kmax in zip(axes[0], kmaxes, strict=True):
        p = profiles[(profiles["kmax"] == kmax) & (profiles["status"] == "converged")]
        for i, (a, g) in enumerate(p.groupby("alpha")):
            for _, gs in g.groupby("seed"):
                ax.semilogx(gs["D_over_D0"], gs["phi_local"], "-", lw=0.7, color=f"C{i}",
                            label=f"α = {a:g}" if gs["seed"].iloc[0] == g["seed"].min() else None)
        ax.set(xlabel="D/D0", title=f"k_max = {kmax}: local Φ, every seed")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    axes[0, 0].set_ylabel("(P_sim − P_ref)/P_self")
    axes[0, 0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "profiles.png", dpi=120)
    plt.close(fig)


#: The tolerance check: α = 5 (k_max 40, seed 0), where the 2000-bead copy contradicts the
#: extrapolation, rerun at 500, 1000 and 2000 beads with a stress-relative force tolerance.
TOLERANCE_ALPHA = 5.0
F_TOL_REL = 0.002
TOLERANCE_SIZES = {500: SCALE_SMALL, 1000: PRODUCTION, 2000: SCALE_LARGE}


def tolerance_name(n_beads) -> str:
    return f"ftol_rel_{n_beads}"


def tolerance_check(out: Path, jobs=None, run=True, sizes=(500, 1000, 2000)) -> pd.DataFrame:
    """α = TOLERANCE_ALPHA at each size with ``f_tol_rel`` = F_TOL_REL against the same runs
    with the absolute tolerance alone: the local Φ of both per step (``tolerance.csv``).
    ``run=False`` compares the runs already finished."""
    protocol = dict(PROTOCOL, f_tol_rel=F_TOL_REL)
    def old_name(n):  # the absolute-tolerance run of that size
        if n == PRODUCTION["n_beads"]:
            return f"kmax{SCALE_KMAX}"
        return "scale500" if n == SCALE_SMALL["n_beads"] else large_name(TOLERANCE_ALPHA)

    rows = []
    for n in sizes:
        name = tolerance_name(n)
        if run:
            _run(out, name, dict(TOLERANCE_SIZES[n], alpha=[TOLERANCE_ALPHA], kmax=SCALE_KMAX),
                 [0], jobs, protocol=protocol)  # fmt: skip
        new = _tables(out, name, kmax=SCALE_KMAX).get(TOLERANCE_ALPHA)
        old = _tables(out, old_name(n), kmax=SCALE_KMAX).get(TOLERANCE_ALPHA)
        if new is None or old is None:
            continue
        m = old[["step", "D_over_D0", "phi_local", "f_max", "P2d", "Lx", "iterations"]].merge(
            new[["step", "phi_local", "f_max", "P2d", "Lx", "iterations"]], on="step",
            suffixes=("_abs", "_rel"))  # fmt: skip
        m.insert(0, "n_beads", n)
        for k in ("abs", "rel"):
            m[f"f_over_load_{k}"] = m[f"f_max_{k}"] / (m[f"P2d_{k}"] * m[f"Lx_{k}"] / n)
        m["phi_ratio"] = m["phi_local_rel"] / m["phi_local_abs"]
        rows.append(m)
    t = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()
    t.to_csv(out / "tolerance.csv", index=False)
    return t


def tolerance_markdown(t: pd.DataFrame) -> str:
    """The tolerance check as a markdown table: per step and size, the largest bead force
    over the load per bead with the absolute tolerance alone and with f_tol_rel, and the
    local Φ of the relative run over the absolute one."""
    t = t[t["step"] > 0]
    sizes = sorted(t["n_beads"].unique())
    head = ["D/D0"] + [f"{n} beads: f_max/(Pσ) abs → rel, Φ_rel/Φ_abs" for n in sizes]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, g in t.groupby("step"):
        cells = [f"{g['D_over_D0'].iloc[0]:.3g}"]
        for n in sizes:
            r = g[g["n_beads"] == n]
            cells.append("" if r.empty else f"{r['f_over_load_abs'].iloc[0]:.2g} → "
                         f"{r['f_over_load_rel'].iloc[0]:.2g}, {r['phi_ratio'].iloc[0]:.4f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="sim-phi-num", type=Path)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--stage", choices=["scale", "production", "table", "all", "tolerance",
                             "profiles"],
                    default="all", help="table: compare and tabulate the finished runs, running "
                    "none; tolerance: the stress-relative f_tol check at α = 5")  # fmt: skip
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000],
                    help="tolerance stage: which bead counts to run")
    ap.add_argument("--no-run", action="store_true",
                    help="tolerance stage: compare the runs already finished, running none")
    ap.add_argument("--seeds", type=int, default=len(SEEDS), help="first N seeds (default 4)")
    ap.add_argument("--large", action="store_true",
                    help="scale stage: also α = 2 at 2000 beads, ζ = 6 σ (about 20 min)")
    ap.add_argument("--ship", action="store_true",
                    help="copy phi_num.csv into fiberlab/data (and merge the runs' per-step "
                    "record into phi_num_profiles.csv)")  # fmt: skip
    ap.add_argument("--docs", type=Path, help="write the tables into this markdown file's "
                    "<!-- PHI_TABLE --> etc. blocks (docs/simulations.md)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.stage == "tolerance":
        t = tolerance_check(args.out, args.jobs, sizes=args.sizes, run=not args.no_run)
        print(t.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
        if args.docs and not t.empty:
            write_docs(args.docs, {"TOLERANCE_TABLE": tolerance_markdown(t)})
            print(f"tolerance table written into {args.docs}")
        return
    if args.stage == "profiles":
        t = profiles_stage(args.out, ship=args.ship, docs=args.docs)
        print(t.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        return
    if args.stage in ("scale", "table", "all"):
        t = scale_test(args.out, args.jobs, large=args.large, run=args.stage != "table")
        print(t.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    if args.stage in ("production", "table", "all"):
        table = production(args.out, args.jobs, SEEDS[: args.seeds], run=args.stage != "table")
        print(table.drop(columns="criterion").to_string(index=False,
                                                        float_format=lambda x: f"{x:.3g}"))
        if args.ship:
            SHIPPED.parent.mkdir(exist_ok=True)
            shutil.copyfile(args.out / "phi_num.csv", SHIPPED)
            print(f"shipped {SHIPPED}")
            profiles_stage(args.out, ship=True)
        if args.docs:
            scale = args.out / "scale.csv"
            check = args.out / "extrapolation_check.csv"
            parts = markdown_parts(table, pd.read_csv(scale) if scale.exists() else None,
                                   pd.read_csv(check) if check.exists() else None)  # fmt: skip
            if SHIPPED_PROFILES.exists():
                parts["LOCAL_PHI_TABLE"] = local_markdown(pd.read_csv(SHIPPED_PROFILES))
            write_docs(args.docs, parts)
            print(f"tables written into {args.docs}")
    print(f"figures and CSV in {args.out}")


if __name__ == "__main__":
    from fiberlab.errors import FiberlabError

    try:
        main()
    except FiberlabError as exc:  # e.g. a sweep folder of other runs: one line, no traceback
        sys.exit(f"error: {exc}")
