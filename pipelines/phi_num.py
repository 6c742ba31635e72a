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
  same Φ; the bead chain does not scale.  ``--large`` adds the (2000, 6 σ) copies at every α
  (CHECK_SWEEP), which check the extrapolation.  Writes
  ``scale.csv`` and ``scale.png``.
* ``production``: 20 × 1000 beads, ζ = 3 σ, α ∈ ALPHAS × k_max ∈ KMAX × seeds, each with its
  500-bead copy.  Writes the runs' records (``profiles.csv``: every step of every run, the
  local Φ extrapolated to infinite bead resolution; ``checks.csv``: every step of the
  2000-bead copies), and what is built from them alone: ``phi_num.csv`` (one row per α and
  k_max), ``phi_num.md`` (the doc's tables), ``runs.csv`` (one row per run),
  ``extrapolation_check.csv``, ``profiles.png`` and ``phi_alpha.png``.
* ``table``: the same from the runs already finished, running none.
* ``tolerance``: α = 5 rerun with a stress-relative force tolerance beside the absolute one.
* ``deepen``: the runs at DEEP_ALPHAS (α = 5), whose protocol continues the same steps three
  further (DEEP_PROTOCOL, to D/D0 = 0.0155), seeded with the finished 16-step runs of the same
  systems in the ``--from`` folders (``fiberlab.sim.protocol.extend_run``): only the new steps
  run.  Every stage runs the α of DEEP_ALPHAS with DEEP_PROTOCOL, in sweeps named with the
  suffix ``_deep``.

The records are what outlives the run folders: ``--ship`` merges them into
``fiberlab/data/phi_num_profiles.csv`` and ``phi_num_checks.csv`` (a run recorded again
replaces its rows) and tabulates ``fiberlab/data/phi_num.csv`` (the table the report and
``fiberlab design`` use) from the whole merged record, so that seeds run in different
sessions add up.  ``--docs`` writes the shipped tables into the marked blocks of a markdown
file.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import fiberlab.phi_num as _settings  # noqa: E402
from fiberlab.outputs import atomic_write_file  # noqa: E402
from fiberlab.sim.sweep import run_sweep, sweep_toml  # noqa: E402

ALPHAS = [2.0, 2.5, 3.0, 3.5, 4.0, 5.0]
KMAX = [40, 30, 20]
# the settings the shipped table is measured with live in the package (fiberlab.phi_num),
# where `fiberlab design --close-loop` uses them too
PRODUCTION = _settings.PRODUCTION
SCALE_SMALL = _settings.HALF_COPY
SCALE_LARGE = _settings.DOUBLE_COPY
PROTOCOL = _settings.PROTOCOL
DEEP_PROTOCOL = _settings.DEEP_PROTOCOL
DEEP_ALPHAS = _settings.DEEP_ALPHAS
#: the sweeps of the α in DEEP_ALPHAS are those of the others' names with this suffix (a
#: sweep has one protocol)
DEEP_SUFFIX = "_deep"
ANALYSIS = _settings.ANALYSIS
#: The scale test's tolerance: the double-size copy confirms a step within it (in local Φ)
SCALE_TOLERANCE = _settings.CHECK_TOLERANCE
SEEDS = [0, 1, 2, 3]
SCALE_KMAX = _settings.CHECK_KMAX
SHIPPED = Path(__file__).resolve().parents[1] / "fiberlab" / "data" / "phi_num.csv"
SHIPPED_PROFILES = SHIPPED.with_name("phi_num_profiles.csv")
SHIPPED_CHECKS = SHIPPED.with_name("phi_num_checks.csv")
#: the per-step columns kept of every production run (fiberlab.phi_num.load_profiles)
PROFILE_COLUMNS = ["alpha", "kmax", "seed", "step", "D_over_D0", "d", "zeta_rms", "P2d",
                   "P_ref", "P_self", "status", "phi_local", "phi_local_inf"]
PROFILE_KEY = ["alpha", "kmax", "seed"]
#: the per-step columns kept of every double-size copy (fiberlab/data/phi_num_checks.csv):
#: its design ⟨ζ0²⟩^½, its stress-relative tolerance (0: the absolute one alone), and the
#: residual force and work it took, beside the stresses
CHECK_COLUMNS = ["alpha", "kmax", "seed", "n_beads", "zeta_rms_design", "f_tol_rel", "step",
                 "D_over_D0", "d", "zeta_rms", "P2d", "P_ref", "P_self", "status", "phi_local",
                 "f_max", "Lx", "iterations"]
CHECK_KEY = ["alpha", "kmax", "seed", "n_beads", "f_tol_rel"]
#: the stress-relative force tolerance of the double-size copies and the tolerance stage:
#: every step relaxed to max bead force ≤ F_TOL_REL · P σ
F_TOL_REL = _settings.F_TOL_REL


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


def protocol_for(alpha) -> dict:
    """:func:`fiberlab.phi_num.protocol_for` of this module's PROTOCOL, DEEP_PROTOCOL and
    DEEP_ALPHAS."""
    return _settings.protocol_for(alpha, protocol=PROTOCOL, deep=DEEP_PROTOCOL,
                                  deep_alphas=DEEP_ALPHAS)  # fmt: skip


def _groups(alphas) -> list:
    """[(sweep-name suffix, α, protocol)] of ``alphas``: those of PROTOCOL, then those of
    DEEP_PROTOCOL (empty groups left out)."""
    deep_alphas = {float(a) for a in DEEP_ALPHAS}
    plain = [a for a in alphas if float(a) not in deep_alphas]
    deep = [a for a in alphas if float(a) in deep_alphas]
    return [g for g in (("", plain, PROTOCOL), (DEEP_SUFFIX, deep, DEEP_PROTOCOL)) if g[1]]


def _run_alphas(out: Path, name: str, system: dict, alphas, seeds, jobs, **protocol) -> list:
    """:func:`_run` of ``system`` at each α of ``alphas`` with its protocol
    (:func:`protocol_for`, updated by ``protocol``): one sweep per protocol, ``name`` and
    ``name`` + DEEP_SUFFIX."""
    return [_run(out, name + sfx, dict(system, alpha=group), seeds, jobs,
                 protocol=dict(proto, **protocol))
            for sfx, group, proto in _groups(alphas)]  # fmt: skip


def _follows(protocol: dict, alpha: float) -> bool:
    """Whether a run's ``protocol`` (its meta.json's) has the steps of :func:`protocol_for`
    ``alpha``."""
    want = protocol_for(alpha)
    return (protocol.get("n_steps") == want["n_steps"]
            and math.isclose(protocol.get("D_end_ratio", math.nan), want["D_end_ratio"],
                             rel_tol=1e-12))  # fmt: skip


_REPORTED: set = set()


def _other_steps(task: Path, protocol: dict, alpha: float):
    """Say once per folder that a run is left out of the record for its steps."""
    if task in _REPORTED:
        return
    _REPORTED.add(task)
    want = protocol_for(alpha)
    print(f"{task}: not recorded: its {protocol.get('n_steps')} steps to D/D0 = "
          f"{protocol.get('D_end_ratio', math.nan):.3g} are not those of the table's runs at "
          f"α = {alpha:g} ({want['n_steps']} to {want['D_end_ratio']:.3g}; "
          "--stage deepen continues such a run)", file=sys.stderr)  # fmt: skip


def _tables(out: Path, name: str, kmax=40, seed=0) -> dict:
    """α → compare table of the finished seed-``seed`` runs at ``kmax`` in ``out/runs/name``."""
    return {
        a: pd.read_csv(task / "compare.csv")
        for (a, k, s), (task, _) in _runs_by_key(out, name).items()
        if k == kmax and s == seed
    }


#: the double-size copies that check the extrapolation: SCALE_LARGE at every α, k_max 40,
#: seed 0, with the production runs' absolute force tolerance (the law checked is that of
#: the runs shipped); where the tolerance stage reran one with the stress-relative tolerance,
#: that better-relaxed copy is the one compared (:func:`fiberlab.phi_num.extrapolation_check`)
CHECK_SWEEP = "scale2000"


def scale_test(out: Path, jobs=None, large=False, run=True) -> pd.DataFrame:
    """Each α at k_max 40, seed 0: (500, 1.5 σ) against its 2× copy (1000, 3 σ), and with
    ``large`` (1000, 3 σ) against (2000, 6 σ) (CHECK_SWEEP); ``scale.csv``, ``scale.png``.
    ``run=False`` compares the runs already finished, running none."""
    if run:
        _run_alphas(out, "scale500", dict(SCALE_SMALL, kmax=SCALE_KMAX), ALPHAS, [0], jobs)
        _run_alphas(out, f"kmax{SCALE_KMAX}", dict(PRODUCTION, kmax=SCALE_KMAX), ALPHAS, [0],
                    jobs)  # fmt: skip
        if large:
            _run_alphas(out, CHECK_SWEEP, dict(SCALE_LARGE, kmax=SCALE_KMAX), ALPHAS, [0],
                        jobs)  # fmt: skip
    table = scale_table(profile_record(out, [SCALE_KMAX]), check_record(out))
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


def _copy_kw() -> dict:
    return dict(kmax=SCALE_KMAX, n_beads=SCALE_LARGE["n_beads"], f_tol_rel=F_TOL_REL)


def _checks(checks: pd.DataFrame | None) -> pd.DataFrame:
    return pd.DataFrame(columns=CHECK_COLUMNS) if checks is None else checks


def scale_table(record: pd.DataFrame, checks: pd.DataFrame | None = None) -> pd.DataFrame:
    """The scale test of ``record`` and ``checks`` (None: no double-size copy), as
    :func:`fiberlab.phi_num.scale_test` with this script's sizes."""
    return _settings.scale_test(record, _checks(checks), **_copy_kw())


def extrapolation_check(record: pd.DataFrame, checks: pd.DataFrame | None) -> pd.DataFrame:
    """:func:`fiberlab.phi_num.extrapolation_check` of ``record`` and ``checks`` (None: no
    double-size copy) with this script's sizes."""
    return _settings.extrapolation_check(record, _checks(checks), **_copy_kw())


def _finished(folder: Path, pattern: str, compared=True):
    """(task folder, its meta.json) of each finished run in the task folders ``pattern``
    under ``folder``, sorted (``compared``: only those with a compare.csv as well)."""
    for task in sorted(folder.glob(pattern)):
        if (task / "final.npz").is_file() and (task / "meta.json").is_file() and (
                not compared or (task / "compare.csv").is_file()):  # fmt: skip
            yield task, json.loads((task / "meta.json").read_text())


def _runs_by_key(out: Path, name: str) -> dict:
    """(α, k_max, seed) → (task folder, system) of the finished runs of sweep ``name`` (and
    ``name`` + DEEP_SUFFIX) that follow their α's protocol (:func:`protocol_for`)."""
    found = {}
    for sweep in (name, name + DEEP_SUFFIX):
        for task, meta in _finished(out / "runs" / sweep, "tasks/*"):
            sysm = meta["system"]
            if not _follows(meta["protocol"], float(sysm["alpha"])):
                _other_steps(task, meta["protocol"], float(sysm["alpha"]))
                continue
            found[(float(sysm["alpha"]), int(sysm["kmax"]), int(sysm["seed"]))] = (task, sysm)
    return found


def profile_record(out: Path, kmaxes=None) -> pd.DataFrame:
    """Every finished production run in ``out`` at ``kmaxes`` (default KMAX), one row per
    step (PROFILE_COLUMNS), with ``phi_local_inf`` (the local Φ extrapolated to infinite bead
    resolution, :func:`fiberlab.sim.analysis.extrapolate_resolution`) where its half-size
    copy converged too.  Reads the run folders, not the sweeps' summaries, so that it also
    records a production that is still running."""
    from fiberlab.sim.analysis import extrapolate_resolution

    tables = []
    for kmax in KMAX if kmaxes is None else kmaxes:
        copies = _runs_by_key(out, copy_name(kmax))
        for key, (task, system) in _runs_by_key(out, f"kmax{kmax}").items():
            t = pd.read_csv(task / "compare.csv")
            t["phi_local_inf"] = np.nan
            if key in copies:
                ext = extrapolate_resolution(t, pd.read_csv(copies[key][0] / "compare.csv"))
                t = t.drop(columns="phi_local_inf").merge(ext[["step", "phi_local_inf"]],
                                                          on="step", how="left")  # fmt: skip
            for k in PROFILE_KEY:
                t[k] = system[k]
            tables.append(t[PROFILE_COLUMNS])
    if not tables:
        return pd.DataFrame(columns=PROFILE_COLUMNS)
    return pd.concat(tables, ignore_index=True).sort_values(
        ["kmax", "alpha", "seed", "step"]).reset_index(drop=True)


def check_record(out: Path) -> pd.DataFrame:
    """Every finished double-size copy (SCALE_LARGE's bead count) in any sweep of ``out``,
    one row per step (CHECK_COLUMNS; ``f_tol_rel`` 0: the absolute tolerance alone).  Found
    by what the runs are, not by their sweep's name: the tolerance stage's 2000-bead run is
    one of them."""
    tables, seen = [], set()
    for task, meta in _finished(out / "runs", "*/tasks/*"):
        system = meta["system"]
        if int(system["n_beads"]) != SCALE_LARGE["n_beads"]:
            continue
        proto = meta["protocol"]
        if not _follows(proto, float(system["alpha"])):
            _other_steps(task, proto, float(system["alpha"]))
            continue  # other steps: not a copy of a production run
        rel = float(proto.get("f_tol_rel") or 0.0)
        key = (float(system["alpha"]), int(system["kmax"]), int(system["seed"]), rel)
        if key in seen:
            print(f"{task}: a second run of α = {key[0]:g}, k_max {key[1]}, seed {key[2]}, "
                  f"f_tol_rel {rel:g}; the first one found is kept", file=sys.stderr)
            continue
        seen.add(key)
        t = pd.read_csv(task / "compare.csv")
        t = t.assign(alpha=key[0], kmax=key[1], seed=key[2], n_beads=int(system["n_beads"]),
                     zeta_rms_design=float(system["zeta_rms"]), f_tol_rel=rel)  # fmt: skip
        tables.append(t[CHECK_COLUMNS])
    if not tables:
        return pd.DataFrame(columns=CHECK_COLUMNS)
    return pd.concat(tables, ignore_index=True).sort_values(CHECK_KEY + ["step"]).reset_index(
        drop=True)


def confirmed_steps(check: pd.DataFrame | None) -> dict:
    """:func:`fiberlab.phi_num.confirmed_steps` of ``check`` (None: no check) at
    SCALE_TOLERANCE."""
    return {} if check is None else _settings.confirmed_steps(check, tolerance=SCALE_TOLERANCE)


#: the production window criterion, beside the mean-field one, where the α has a check
CONFIRMED = f"only steps the 2000-bead copy confirms within {SCALE_TOLERANCE:.0%}"


def _no_confirmed_window(window, table: pd.DataFrame, allowed) -> str:
    """Why a run has no window among its confirmed steps, naming the stretches of them."""
    r = table["D_over_D0"].to_numpy(float)
    usable = (table["status"] == "converged").to_numpy() | ~np.asarray(allowed, bool)
    order = [i for i in np.argsort(-r) if usable[i]]
    runs, cur = [], []
    for i in order:
        if allowed[i]:
            cur.append(r[i])
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    where = ", ".join(f"{c[0]:.3g}–{c[-1]:.3g}" if len(c) > 1 else f"{c[0]:.3g}" for c in runs)
    return (f"no mean-field window ({window.describe()}) among the steps the 2000-bead copy "
            f"confirms within {SCALE_TOLERANCE:.0%} (D/D0 {where or 'none'})")


def runs_from_record(record: pd.DataFrame, check: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per recorded run: Φ fitted by the window criterion on the run extrapolated to
    infinite bead resolution (``phi``…) and on the 1000-bead run alone (``phi_1000``…).
    Where ``check`` (:func:`extrapolation_check`) holds the run's α, the extrapolated fit's
    window holds only the steps it confirms (:func:`confirmed_steps`): Φ_num is fitted
    where mean field applies and the bead resolution is shown not to matter.  The table is
    built from the records alone, so that the shipped records re-tabulate without the run
    folders."""
    from fiberlab.sim.analysis import PhiWindow, fit_phi_window

    window = PhiWindow(**ANALYSIS)
    confirmed = confirmed_steps(check)
    rows = []
    for (a, k, s), t in record.groupby(PROFILE_KEY):
        t = t.sort_values("step")
        steps = confirmed.get(float(a))
        row = {"alpha": float(a), "kmax": int(k), "seed": int(s)}
        row.update({c: PRODUCTION[c] for c in ("n_fibers", "n_beads", "zeta_rms", "kmin",
                                               "kappa")})  # fmt: skip
        row.update(zeta_rms_realised=float(t["zeta_rms"].iloc[0]),
                   converged=bool((t["status"] == "converged").all()),
                   criterion=window.describe() + ("" if steps is None else f"; {CONFIRMED}"))
        fits = {"1000": (t, None)}
        has = np.isfinite(t["phi_local_inf"]).to_numpy()
        if has.any():
            # the steps without an extrapolated Φ stay, unconverged, so that a refuted one
            # still bars the windows across it
            ext = t.assign(P2d=t["P_ref"] + t["phi_local_inf"] * t["P_self"],
                           status=np.where(has, t["status"], "no extrapolation"))  # fmt: skip
            fits[""] = (ext, None if steps is None else ext["step"].isin(steps).to_numpy())
        else:
            row["withheld"] = (f"no half-size copy ({copy_name(k)}) of this run, or it "
                               "converged at no step")  # fmt: skip
        for tag, (table, allowed) in fits.items():
            sfx = f"_{tag}" if tag else ""
            try:
                fit = fit_phi_window(table, window, allowed=allowed)
            except ValueError as exc:
                row[f"withheld{sfx}"] = str(exc)
                if allowed is not None:
                    try:  # is it the restriction that leaves no window?
                        fit_phi_window(table, window)
                        row[f"withheld{sfx}"] = _no_confirmed_window(window, table, allowed)
                    except ValueError as none:  # no window even with every step allowed
                        row[f"withheld{sfx}"] = str(none)
                continue
            row.update({
                f"phi{sfx}": fit.phi, f"rms_log{sfx}": fit.rms_log,
                f"n_points{sfx}": fit.n_points, f"D_over_D0_lo{sfx}": fit.window[0],
                f"D_over_D0_hi{sfx}": fit.window[1], f"d_lo{sfx}": fit.d_range[0],
            })  # fmt: skip
        rows.append(row)
    return pd.DataFrame(rows)


def _merged(windows) -> list:
    """The union of (lo, hi) windows as disjoint spans, lowest first."""
    out = []
    for lo, hi in sorted(windows):
        if out and lo <= out[-1][1] * (1 + 1e-9):
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


def verdict(alpha, kmax, windows, check: pd.DataFrame | None, n_seeds=0, n_runs=0,
            why="their half-size copies are missing") -> str:
    """The verdict of an extrapolated Φ_num fitted in the D/D0 ``windows`` ((lo, hi) of each
    seed): "ok" when the 2000-bead copy at that α (``check``, :func:`extrapolation_check`,
    run at k_max SCALE_KMAX) confirms the extrapolation within SCALE_TOLERANCE at every
    step of every window; it also says when only ``n_seeds`` of the row's ``n_runs`` have a
    value, and ``why`` the others have none."""
    note = (f"; {n_seeds} of {n_runs} seeds have a value (the others: {why})"
            if 0 < n_seeds < n_runs else "")  # fmt: skip
    check = check if check is not None else pd.DataFrame()
    checked = sorted(set(check["alpha"])) if len(check) else []
    c = check[check["alpha"] == alpha] if len(check) else check
    if len(c):
        r = c["D_over_D0"].to_numpy(float)
        # 1e-5: a window read back from the table's 6 digits still holds its edge steps
        inside = np.zeros(len(c), bool)
        for lo, hi in windows:
            inside |= (r >= lo * (1 - 1e-5)) & (r <= hi * (1 + 1e-5))
        c = c[inside]
    if not len(c):
        where = ", ".join(f"{x:g}" for x in checked)
        why = (f"the 2000-bead check of the extrapolation ran at α = {where}, not here"
               if checked else "unchecked: no 2000-bead copy in the checks")  # fmt: skip
        return "extrapolated (2 Φ_1000 − Φ_500); " + why + note
    dev = float(np.max(np.abs(c["deviation"])))
    where = ", ".join(f"{lo:.3g}–{hi:.3g}" for lo, hi in _merged(windows))
    text = (f"ok: extrapolated; the 2000-bead copy confirms it within {dev:.1%} over "
            f"D/D0 {where}" if dev <= SCALE_TOLERANCE else
            f"extrapolated, but the 2000-bead copy differs by {dev:.1%} in the window")  # fmt: skip
    return text + (f" (checked at k_max {SCALE_KMAX})" if kmax != SCALE_KMAX else "") + note


def tabulate(runs: pd.DataFrame, check: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per (α, k_max): Φ_num (extrapolated to infinite bead resolution) as mean ±
    s.e. over the seeds, the 1000-bead value beside it, and the verdict (:func:`verdict`;
    it also says when some seeds could not be extrapolated)."""
    rows = []
    for (a, k), g in runs.groupby(["alpha", "kmax"]):
        n_runs = len(g)
        done = g[g["phi"].notna()] if "phi" in g else g.iloc[:0]
        have = len(done) > 0
        n = len(done)
        phi = done["phi"] if have else None
        if not have:
            why = g["withheld"].dropna() if "withheld" in g else pd.Series([], dtype=str)
            text = "withheld: " + (why.iloc[0] if len(why) else "no mean-field window")
        else:
            others = (g.loc[g["phi"].isna(), "withheld"].dropna() if "withheld" in g
                      else pd.Series([], dtype=str))  # fmt: skip
            windows = list(zip(done["D_over_D0_lo"], done["D_over_D0_hi"], strict=True))
            text = verdict(a, k, windows, check, n, n_runs,
                           **({"why": "; ".join(dict.fromkeys(others))} if len(others) else {}))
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
            "criterion": first["criterion"], "verdict": text,
        })  # fmt: skip
    return pd.DataFrame(rows).sort_values(["kmax", "alpha"]).reset_index(drop=True)


def copy_name(kmax) -> str:
    """Sweep of the half-size copies (SCALE_SMALL) of the production runs at ``kmax``."""
    return "scale500" if kmax == SCALE_KMAX else f"scale500_kmax{kmax}"


def production(out: Path, jobs=None, seeds=SEEDS, run=True) -> pd.DataFrame:
    """Every α × k_max × seed, each with its half-size copy (``run=False``: only tabulate
    the runs already finished); returns the per-(α, k_max) table of the runs in ``out``
    (``phi_num.csv``), and writes their records (``profiles.csv``, ``checks.csv``)."""
    if run:
        for kmax in KMAX:
            _run_alphas(out, f"kmax{kmax}", dict(PRODUCTION, kmax=kmax), ALPHAS, seeds, jobs)
            _run_alphas(out, copy_name(kmax), dict(SCALE_SMALL, kmax=kmax), ALPHAS, seeds, jobs)
    record, checks = profile_record(out), check_record(out)
    if record.empty:
        raise SystemExit(f"no finished production run in {out}/runs")
    _write_csv(record, out / "profiles.csv", RECORD_FORMAT)
    _write_csv(checks, out / "checks.csv", RECORD_FORMAT)
    check = extrapolation_check(record, checks)
    runs = runs_from_record(record, check)
    runs.to_csv(out / "runs.csv", index=False, float_format="%.6g")
    if len(check):
        check.to_csv(out / "extrapolation_check.csv", index=False, float_format="%.6g")
    table = tabulate(runs, check)
    # the conventions the paper does not fix, and the values in the others (issue 31)
    table = _settings.with_conventions(table, record, checks, system=PRODUCTION,
                                       analysis=ANALYSIS)  # fmt: skip
    _write_csv(table, out / "phi_num.csv", TABLE_FORMAT)
    parts = docs_parts(table, record, checks)
    (out / "phi_num.md").write_text("\n\n".join(parts.values()) + "\n", encoding="utf-8")
    _figures(out, table, record)
    return table


def _finished_runs(sources, protocol) -> dict:
    """System (as JSON) → folder of every finished run of ``protocol`` (a
    :class:`~fiberlab.sim.protocol.Protocol`) in the pipeline folders ``sources``."""
    from fiberlab.sim.protocol import Protocol

    found = {}
    for src in sources:
        for task, meta in _finished(Path(src), "runs/*/tasks/*", compared=False):
            try:
                same = Protocol.from_dict(meta["protocol"]) == protocol
            except (KeyError, TypeError, ValueError):
                continue
            if same:
                found.setdefault(json.dumps(meta["system"], sort_keys=True), task)
    return found


def deepen(out: Path, sources, jobs=None, seeds=SEEDS, kmaxes=None) -> list:
    """The runs at DEEP_ALPHAS (production runs and their half-size copies at every k_max,
    and the double-size check) continued from the finished PROTOCOL runs of the same systems
    in the pipeline folders ``sources``, instead of run afresh: each is seeded with its
    finished run (:func:`fiberlab.sim.protocol.extend_run`: steps 0–16 are that run's own)
    and only its deeper steps run.  A run already in ``out`` is kept; one with no finished
    run in ``sources`` runs from the start.  ``kmaxes`` (default KMAX) limits the k_max (the
    check runs where it holds SCALE_KMAX).  Returns (sweep, task, source) of the seeded."""
    from fiberlab import __version__
    from fiberlab.errors import UsageError
    from fiberlab.outputs import SWEEP_MARKER, claim_folder
    from fiberlab.sim.protocol import extend_run
    from fiberlab.sim.sweep import load_sweep
    from fiberlab.sim.systems import make_stack

    for src in sources:  # a mistyped folder would silently mean hours of runs from scratch
        if not (Path(src) / "runs").is_dir():
            raise UsageError(f"--from {src}: no runs/ folder of this pipeline there; "
                             "nothing was run")  # fmt: skip
    kmaxes = KMAX if kmaxes is None else kmaxes
    plans = [(f"kmax{k}", dict(PRODUCTION, kmax=k), seeds) for k in kmaxes]
    plans += [(copy_name(k), dict(SCALE_SMALL, kmax=k), seeds) for k in kmaxes]
    if SCALE_KMAX in kmaxes:
        plans.append((CHECK_SWEEP, dict(SCALE_LARGE, kmax=SCALE_KMAX), [0]))
    seeded, index = [], None
    for name, system, run_seeds in plans:
        name += DEEP_SUFFIX
        path = _sweep(out / "sweeps" / f"{name}.toml", name,
                      dict(system, alpha=list(DEEP_ALPHAS)), run_seeds, protocol=DEEP_PROTOCOL)
        cfg = load_sweep(path, build_stacks=False)
        deep = cfg["protocol"]
        if index is None:
            shallow = dict(D_end_ratio=PROTOCOL["D_end_ratio"], n_steps=PROTOCOL["n_steps"])
            index = _finished_runs(sources, dataclasses.replace(deep, **shallow))
        runs = claim_folder(out / "runs" / name, marker=SWEEP_MARKER, version=__version__)
        for task in cfg["tasks"]:
            dst = runs / "tasks" / task["id"]
            if dst.exists():
                continue
            stack = make_stack(task["kind"], **task["params"], seed=task["seed"])
            src = index.get(json.dumps(stack.params, sort_keys=True))
            if src is None:
                print(f"{name}/{task['id']}: no finished {PROTOCOL['n_steps']}-step run of it "
                      "in --from; it runs from the start", file=sys.stderr)  # fmt: skip
                continue
            extend_run(src, dst, deep)
            seeded.append((name, task["id"], src))
            print(f"{name}/{task['id']}: continues {src}", file=sys.stderr)
        _run(out, name, dict(system, alpha=list(DEEP_ALPHAS)), run_seeds, jobs,
             protocol=DEEP_PROTOCOL)  # fmt: skip
    return seeded


#: every digit in the records: the window criterion can flip between two equally wide
#: windows on a rounding (α = 3, seed 1 at 8 digits), and the record must refit to the table
RECORD_FORMAT = "%.17g"
TABLE_FORMAT = "%.6g"


def _write_csv(frame: pd.DataFrame, path: Path, float_format: str):
    """Write ``frame`` to ``path`` atomically (:func:`fiberlab.outputs.atomic_write_file`)."""
    atomic_write_file(path, lambda tmp: frame.to_csv(tmp, index=False, float_format=float_format))


def _read_csv(path: Path) -> pd.DataFrame | None:
    return pd.read_csv(path) if path.exists() else None


def merge_records(old: pd.DataFrame | None, new: pd.DataFrame, key=None, order=None
                  ) -> pd.DataFrame:  # fmt: skip
    """``old`` with every run (``key``: default α, k_max, seed) that ``new`` has replaced by
    ``new``'s rows, sorted by ``order`` (default k_max, α, seed) and step."""
    key = PROFILE_KEY if key is None else key
    order = ["kmax", "alpha", "seed"] if order is None else order
    if old is None or old.empty:
        merged = new
    elif new.empty:
        merged = old
    else:
        have = new[key].drop_duplicates().assign(_new=True)
        kept = old.merge(have, on=key, how="left")
        merged = pd.concat([kept[kept["_new"].isna()].drop(columns="_new"), new],
                           ignore_index=True)  # fmt: skip
    return merged.sort_values(order + ["step"]).reset_index(drop=True)


def _round_trip(frame: pd.DataFrame, float_format: str) -> pd.DataFrame:
    """``frame`` as it reads back from a CSV written with ``float_format``."""
    import io

    buf = io.StringIO()
    frame.to_csv(buf, index=False, float_format=float_format)
    buf.seek(0)
    return pd.read_csv(buf)


def _extrapolated(record: pd.DataFrame) -> pd.Series:
    """Per run (PROFILE_KEY) of a record: how many steps have an extrapolated local Φ."""
    if record is None or record.empty:
        return pd.Series(dtype=int)
    return record.groupby(PROFILE_KEY)["phi_local_inf"].apply(lambda x: int(np.isfinite(x).sum()))


def ship(out: Path) -> pd.DataFrame:
    """Merge the records of the runs in ``out`` into the package's (a run recorded again
    replaces its rows) and re-tabulate the package's table from the merged records.

    Nothing shipped is lost: a run whose record has fewer extrapolated steps than the
    shipped one (its half-size copy unfinished) does not replace it, and a row of the
    shipped table is replaced only by one of at least as many runs (rows tabulated before
    the record existed, k_max 30 and 20 with seeds 0–1, stay until every one of their seeds
    is recorded again).  Kept rows have their verdicts judged again against the merged
    checks.  All three files are computed first and then written, each atomically.
    Returns the new table beside the one it replaces (``phi_was``, ``n_seeds_was``).
    """
    old_record, new = _read_csv(SHIPPED_PROFILES), profile_record(out)
    if old_record is not None and len(new):
        had, has = _extrapolated(old_record), _extrapolated(new)
        worse = [k for k in has.index if k in had.index and has[k] < had[k]]
        for k in worse:
            print(f"not shipped: α = {k[0]:g}, k_max {k[1]}, seed {k[2]} has {has[k]} "
                  f"extrapolated steps, the shipped record {had[k]} (is its half-size copy "
                  "finished?)", file=sys.stderr)  # fmt: skip
        if worse:
            keys = pd.MultiIndex.from_frame(new[PROFILE_KEY])
            new = new[~keys.isin(worse)]
    # what the package will read back, rounding included, is what gets tabulated
    record = _round_trip(merge_records(old_record, new), RECORD_FORMAT)
    checks = _round_trip(merge_records(_read_csv(SHIPPED_CHECKS), check_record(out), CHECK_KEY,
                                       order=CHECK_KEY), RECORD_FORMAT)  # fmt: skip
    if record.empty:
        raise SystemExit(f"nothing to ship: no finished production run in {out}/runs and "
                         "no shipped record")  # fmt: skip
    check = extrapolation_check(record, checks)
    table = tabulate(runs_from_record(record, check), check)
    table = _settings.with_conventions(table, record, checks, system=PRODUCTION,
                                       analysis=ANALYSIS)  # fmt: skip
    old = _read_csv(SHIPPED)
    if old is not None and len(old):
        o = old.set_index(["alpha", "kmax"])
        t = table.set_index(["alpha", "kmax"])
        fewer = [k for k in t.index if k in o.index and t.loc[k, "n_runs"] < o.loc[k, "n_runs"]]
        for k in fewer:
            print(f"kept the shipped row α = {k[0]:g}, k_max {k[1]}: it has "
                  f"{o.loc[k, 'n_runs']} runs, the record {t.loc[k, 'n_runs']} (record every "
                  "one of its seeds to replace it)", file=sys.stderr)  # fmt: skip
        kept = o[~o.index.isin(t.drop(index=fewer).index)].reset_index()
        for i, r in kept.iterrows():
            if np.isfinite(r["phi"]):
                kept.loc[i, "verdict"] = verdict(
                    r["alpha"], r["kmax"], [(r["D_over_D0_lo_min"], r["D_over_D0_hi_max"])],
                    check, int(r["n_seeds"]), int(r["n_runs"]))
        table = pd.concat([t.drop(index=fewer).reset_index(), kept], ignore_index=True)
        table = table.sort_values(["kmax", "alpha"]).reset_index(drop=True)
    _write_csv(record, SHIPPED_PROFILES, RECORD_FORMAT)
    _write_csv(checks, SHIPPED_CHECKS, RECORD_FORMAT)
    _write_csv(table, SHIPPED, TABLE_FORMAT)
    for p in (SHIPPED, SHIPPED_PROFILES, SHIPPED_CHECKS):
        print(f"shipped {p}")
    if len(check):
        print(check.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    was = old if old is not None else pd.DataFrame(columns=["alpha", "kmax", "phi", "n_seeds"])
    return table[["alpha", "kmax", "phi", "phi_stderr", "n_seeds", "verdict"]].merge(
        was[["alpha", "kmax", "phi", "n_seeds"]], on=["alpha", "kmax"], how="left",
        suffixes=("", "_was"))  # fmt: skip


def docs_parts(table: pd.DataFrame, record: pd.DataFrame, checks: pd.DataFrame | None) -> dict:
    """The marked blocks of docs/simulations.md from a table and the records it came from."""
    parts = markdown_parts(table, scale_table(record, checks), extrapolation_check(record, checks))
    parts["LOCAL_PHI_TABLE"] = local_markdown(record)
    return parts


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
            # the same protocol's steps, equal to rounding across α
            steps = sorted(g["D_over_D0"].round(6).unique(), reverse=True)
            lines += [f"\nScale test {sizes} beads: local Φ of the 2× copy / local Φ − 1 (%), "
                      "by step (D/D0):\n",
                      "| α | " + " | ".join(f"{x:.3g}" for x in steps) + " |",
                      "|---" * (len(steps) + 1) + "|"]  # fmt: skip
            for a, ga in g.groupby("alpha"):
                by = dict(zip(ga["D_over_D0"].round(6), ga["ratio"], strict=True))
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
TOLERANCE_SIZES = {500: SCALE_SMALL, 1000: PRODUCTION, 2000: SCALE_LARGE}


def tolerance_name(n_beads) -> str:
    return f"ftol_rel_{n_beads}"


def tolerance_check(out: Path, jobs=None, run=True, sizes=(500, 1000, 2000)) -> pd.DataFrame:
    """α = TOLERANCE_ALPHA at each size with ``f_tol_rel`` = F_TOL_REL against the same runs
    with the absolute tolerance alone: the local Φ of both per step (``tolerance.csv``).
    ``run=False`` compares the runs already finished."""
    def old_name(n):  # the absolute-tolerance run of that size
        if n == PRODUCTION["n_beads"]:
            return f"kmax{SCALE_KMAX}"
        return "scale500" if n == SCALE_SMALL["n_beads"] else CHECK_SWEEP

    rows = []
    for n in sizes:
        name = tolerance_name(n)
        if run:
            _run_alphas(out, name, dict(TOLERANCE_SIZES[n], kmax=SCALE_KMAX), [TOLERANCE_ALPHA],
                        [0], jobs, f_tol_rel=F_TOL_REL)  # fmt: skip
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
                                        "deepen"],
                    default="all", help="table: compare and tabulate the finished runs, running "
                    "none; tolerance: the stress-relative f_tol check at α = 5; deepen: the runs "
                    "at DEEP_ALPHAS continued from finished shallower runs (--from)")  # fmt: skip
    ap.add_argument("--from", dest="sources", type=Path, nargs="+", default=[],
                    help="deepen stage: pipeline folders (--out of earlier runs) holding "
                    "finished runs of the 16-step protocol to continue")  # fmt: skip
    ap.add_argument("--kmax", type=int, nargs="+", default=None,
                    help="deepen stage: only these k_max (default all)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000],
                    help="tolerance stage: which bead counts to run")
    ap.add_argument("--no-run", action="store_true",
                    help="tolerance stage: compare the runs already finished, running none")
    ap.add_argument("--seeds", type=int, default=len(SEEDS), help="first N seeds (default 4)")
    ap.add_argument("--large", action="store_true",
                    help="scale stage: also the 2000-bead, 6 σ copies of seed 0 at every α, "
                    "which check the extrapolation (hours)")  # fmt: skip
    ap.add_argument("--ship", action="store_true",
                    help="merge the runs' records into fiberlab/data and re-tabulate the "
                    "shipped table from the whole record")  # fmt: skip
    ap.add_argument("--docs", type=Path, help="write the shipped table and records into this "
                    "markdown file's <!-- PHI_TABLE --> etc. blocks (docs/simulations.md)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.stage == "tolerance":
        t = tolerance_check(args.out, args.jobs, sizes=args.sizes, run=not args.no_run)
        print(t.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
        if args.docs and not t.empty:
            write_docs(args.docs, {"TOLERANCE_TABLE": tolerance_markdown(t)})
            print(f"tolerance table written into {args.docs}")
    if args.stage == "deepen":
        seeded = deepen(args.out, args.sources, args.jobs, SEEDS[: args.seeds], args.kmax)
        print(f"{len(seeded)} runs continued from finished ones")
    kmaxes = set(profile_record(args.out)["kmax"])  # what the folder holds finished
    have = bool(kmaxes)
    if args.stage in ("scale", "all") or (args.stage == "table" and SCALE_KMAX in kmaxes):
        t = scale_test(args.out, args.jobs, large=args.large, run=args.stage != "table")
        print(t.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    if args.stage in ("production", "all") or (args.stage == "table" and have):
        table = production(args.out, args.jobs, SEEDS[: args.seeds], run=args.stage != "table")
        print(table.drop(columns="criterion").to_string(index=False,
                                                        float_format=lambda x: f"{x:.3g}"))
    elif args.stage == "table":
        print(f"no finished production run in {args.out}/runs: nothing to tabulate there")
    if args.ship:
        t = ship(args.out)
        print(t.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    if args.docs:
        write_docs(args.docs, docs_parts(pd.read_csv(SHIPPED), pd.read_csv(SHIPPED_PROFILES),
                                         _read_csv(SHIPPED_CHECKS)))  # fmt: skip
        print(f"the shipped tables written into {args.docs}")
    print(f"figures and CSV in {args.out}")


if __name__ == "__main__":
    from fiberlab.errors import FiberlabError

    try:
        main()
    except FiberlabError as exc:  # e.g. a sweep folder of other runs: one line, no traceback
        sys.exit(f"error: {exc}")
