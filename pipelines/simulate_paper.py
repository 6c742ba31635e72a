"""Regenerate the paper's numerical-simulation figures (Figs. 12–15) with fiberlab.sim.

    python pipelines/simulate_paper.py [--out DIR] [--jobs N] [--paper]
                                       [--parts ref-smd pld] [--seeds N]

Φ_num(α) as fiberlab ships it (bead-artefact scale test, k_max 20/30/40, the window
criterion) is measured by ``pipelines/phi_num.py``; this script draws the paper's figures.

The default settings are small (78 s on 2 cores, measured); ``--paper`` uses paper-size
stacks (κ = 2000 ε σ, PLD 20 fibers × 500 beads, 5 realisations per α: 14 min on 2 cores for
``--parts pld``; SMD 32 × 1000 beads, 8 seeds, not timed — use a Dask cluster through
``fiberlab simulate`` for larger sweeps).  Everything is resumable: a rerun skips the runs
already finished in DIR.

Outputs in DIR (default ``sim-paper/``):
  fig12_ref_smd.png   normalised stress vs D0/D, ref (two parameter sets) and SMD, with
                      P_ref and the SMD integral (no fit);
  fig13_spectra.png   realised PLD spectra for α = 2, 3.5, 5 and typical shapes;
  fig14_pld.png       P L⁴/(κ⟨ζ0²⟩^½) vs ⟨ζ0²⟩^½/d for each α, with P_ref, P_self, P_tot;
  fig15_phi.png       Φ_num vs α (mean ± standard error over realisations);
  ref_smd.csv, pld.csv, phi.csv   the numbers behind the figures;
  smd_average.csv     seed-averaged SMD stress vs d/A and its ratio to the integral;
  runs/…              per-run CSV and npz (see docs/simulations.md).
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from fiberlab.errors import FiberlabError  # noqa: E402
from fiberlab.sim.analysis import smd_seed_average  # noqa: E402
from fiberlab.sim.sweep import run_sweep  # noqa: E402
from fiberlab.sim.systems import make_stack, realised_spectrum  # noqa: E402

SMALL = dict(
    kappa=2000.0,
    ref=[
        dict(n_fibers=4, n_beads=200, n_waves=4, d0=2.0),
        dict(n_fibers=4, n_beads=200, n_waves=2, d0=3.0),
    ],
    # the paper's SMD runs have a wavelength spread δλ² = 0.01 (relative sd 0.1): with whole
    # waves per box that needs ~10 waves, so that neighbours mostly differ by one wave
    smd=dict(n_fibers=16, n_beads=500, n_waves=10, amplitude=1.0, wavelength_spread=0.1,
             seeds=[0, 1, 2, 3]),
    pld=dict(n_fibers=8, n_beads=256, zeta_rms=1.5, kmin=1, kmax=16, seeds=[0, 1, 2]),
    protocol=dict(D_end_ratio=0.1, n_steps=12),
    # deep enough for the window criterion (Φ_num is fitted where one Φ holds)
    pld_protocol=dict(D_end_ratio=0.03, n_steps=16),
    ref_protocol=dict(D_end_ratio=-0.03, n_steps=12),
)
PAPER = dict(
    kappa=2000.0,
    ref=[
        dict(n_fibers=20, n_beads=500, n_waves=5, d0=2.0),
        dict(n_fibers=20, n_beads=500, n_waves=4, d0=4.0),
    ],
    smd=dict(n_fibers=32, n_beads=1000, n_waves=20, amplitude=1.0, wavelength_spread=0.1,
             seeds=list(range(8))),
    # ⟨ζ0²⟩^½ = 1.5 σ: at 3 σ the α = 2 shapes reach slopes 0.55–0.62, beyond the 0.35 the
    # small-slope model (and the stack builder) accepts
    pld=dict(n_fibers=20, n_beads=500, zeta_rms=1.5, kmin=1, kmax=40, seeds=[0, 1, 2, 3, 4]),
    protocol=dict(D_end_ratio=0.05, n_steps=30),
    pld_protocol=dict(D_end_ratio=0.03, n_steps=16),
    ref_protocol=dict(D_end_ratio=-0.02, n_steps=30),
)
ALPHAS = [2.0, 3.5, 5.0]


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def _write_sweep(path: Path, name, system: dict, protocol: dict, seeds=(0,), max_iter=300_000,
                 analysis=None):
    lines = ["[sweep]", f'name = "{name}"', f"seeds = {_toml_value(list(seeds))}", "",
             "[system]"]  # fmt: skip
    lines += [f"{k} = {_toml_value(v)}" for k, v in system.items()]
    lines += ["", "[protocol]"] + [f"{k} = {_toml_value(v)}" for k, v in protocol.items()]
    lines += ["", "[fire]", f"max_iter = {max_iter}", ""]
    if analysis:
        lines += ["[analysis]"] + [f"{k} = {_toml_value(v)}" for k, v in analysis.items()] + [""]
    path.write_text("\n".join(lines))
    return path


def _task_table(summary, i):
    """The task's comparison table, or None (and a message) when the task or its analysis
    failed; the other tasks still make their figures."""
    err = summary.loc[i, "error"] if "error" in summary.columns else None
    path = None
    if summary.loc[i, "status"] != "error" and isinstance(summary.loc[i, "folder"], str):
        path = Path(summary.loc[i, "folder"]) / "compare.csv"
    if path is None or not path.exists():
        print(f"task {summary.loc[i, 'task']} failed: {err}", file=sys.stderr)
        return None
    return pd.read_csv(path)


def run(out: Path, settings: dict, jobs=None, progress=True, parts=("ref-smd", "pld")):
    """Run the parts of the study in ``parts``; returns (ref_smd, pld table, phi) or None's."""
    _check_settings(settings, parts)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweeps").mkdir(exist_ok=True)
    ref_smd = _run_ref_smd(out, settings, jobs, progress) if "ref-smd" in parts else None
    pld_t, phi = _run_pld(out, settings, jobs, progress) if "pld" in parts else (None, None)
    return ref_smd, pld_t, phi


def _check_settings(settings, parts):
    """Build every stack first, so that bad settings stop the run before any work is done."""
    kappa = settings["kappa"]
    systems = []
    if "ref-smd" in parts:
        systems += [("ref", dict(r)) for r in settings["ref"]]
        smd = {k: v for k, v in settings["smd"].items() if k != "seeds"}
        systems += [("smd", dict(smd, seed=s)) for s in settings["smd"]["seeds"]]
    if "pld" in parts:
        pld = {k: v for k, v in settings["pld"].items() if k != "seeds"}
        systems += [("pld", dict(pld, alpha=a, seed=s)) for a in ALPHAS
                    for s in settings["pld"]["seeds"]]  # fmt: skip
    bad = []
    for kind, params in systems:
        try:
            make_stack(kind, kappa=kappa, **params)
        except FiberlabError as exc:
            bad.append(f"{kind} {params}: {exc}")
    if bad:
        raise SystemExit("settings rejected before running:\n  " + "\n  ".join(bad))


def _run_ref_smd(out, settings, jobs, progress):
    kappa = settings["kappa"]
    sweeps = out / "sweeps"
    # --- ref and SMD (Fig. 12)
    ref_tables = []
    for i, r in enumerate(settings["ref"]):
        p = _write_sweep(sweeps / f"ref{i}.toml", f"ref{i}", dict(kind="ref", kappa=kappa, **r),
                         settings["ref_protocol"])  # fmt: skip
        s = run_sweep(p, out_dir=out / "runs" / f"ref{i}", jobs=jobs, progress=progress)
        t = _task_table(s, 0)
        if t is None:
            raise SystemExit(f"the ref{i} run failed (message above)")
        t["set"] = f"ref κ={kappa:g} λ={r['n_beads'] / r['n_waves']:g} d0={r['d0']:g}"
        t["norm"] = t["P2d"] * (r["n_beads"] / r["n_waves"]) ** 4 / (192 * kappa * r["d0"])
        ref_tables.append(t)
    smd = dict(settings["smd"])
    seeds = smd.pop("seeds")
    p = _write_sweep(sweeps / "smd.toml", "smd", dict(kind="smd", kappa=kappa, **smd),
                     settings["protocol"], seeds)  # fmt: skip
    s = run_sweep(p, out_dir=out / "runs" / "smd", jobs=jobs, progress=progress)
    lam = smd["n_beads"] / smd["n_waves"]
    smd_tables = []
    for i in range(len(s)):
        t = _task_table(s, i)
        if t is None:
            continue
        t["set"] = f"smd seed {s.loc[i, 'seed']}"
        t["norm"] = t["P2d"] * lam**4 / (192 * kappa * smd["amplitude"])
        ref_tables.append(t)
        smd_tables.append(t)
    if not smd_tables:
        raise SystemExit("every SMD task failed (messages above)")
    ref_smd = pd.concat(ref_tables, ignore_index=True)
    ref_smd.to_csv(out / "ref_smd.csv", index=False)
    avg = smd_seed_average(smd_tables, amplitude=smd["amplitude"], kappa=kappa, wavelength=lam)
    avg.to_csv(out / "smd_average.csv", index=False)
    _fig12(ref_smd, avg, out / "fig12_ref_smd.png", kappa, smd, lam)
    return ref_smd


def _run_pld(out, settings, jobs, progress):
    kappa = settings["kappa"]
    sweeps = out / "sweeps"
    # --- PLD (Figs. 13–15)
    pld = dict(settings["pld"])
    seeds = pld.pop("seeds")
    p = _write_sweep(sweeps / "pld.toml", "pld",
                     dict(kind="pld", kappa=kappa, alpha=ALPHAS, **pld),
                     settings.get("pld_protocol", settings["protocol"]), seeds,
                     analysis=settings.get("analysis"))  # fmt: skip
    s = run_sweep(p, out_dir=out / "runs" / "pld", jobs=jobs, progress=progress)
    if "phi" not in s:
        s["phi"] = np.nan
    for _, r in s[s["phi"].isna()].iterrows():
        print(f"task {r['task']}: Φ_num withheld ({r.get('phi_withheld', r.get('error'))})",
              file=sys.stderr)
    tables = []
    for i in range(len(s)):
        t = _task_table(s, i)
        if t is None:
            continue
        t["alpha"] = s.loc[i, "alpha"]
        t["seed"] = s.loc[i, "seed"]
        t["phi"] = s.loc[i, "phi"]
        tables.append(t)
    if not tables:
        raise SystemExit("every PLD task failed (messages above)")
    pld_t = pd.concat(tables, ignore_index=True)
    pld_t.to_csv(out / "pld.csv", index=False)
    g = s.groupby("alpha")["phi"]
    phi = pd.DataFrame({"phi_mean": g.mean(), "phi_std": g.std(ddof=1), "n": g.count()})
    phi["phi_sem"] = phi["phi_std"] / np.sqrt(phi["n"])
    phi.reset_index().to_csv(out / "phi.csv", index=False)
    _fig13(pld, kappa, seeds[0], out / "fig13_spectra.png")
    _fig14(pld_t, pld, kappa, out / "fig14_pld.png")
    _fig15(phi, out / "fig15_phi.png")
    return pld_t, phi


def _fig12(t, avg, path, kappa, smd, lam):
    from fiberlab.theory import p_smd_normalised

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    ref = t[t["set"].str.startswith("ref")]
    for name, g in ref.groupby("set", sort=False):
        a1.plot(1 - g["D_over_D0"], g["norm"], "*", ms=5, label=name)
    x = np.linspace(0, 1, 50)
    a1.plot(x, x, "k--", lw=1, label="P_ref (no fit)")
    a1.set_ylim(0, 3.0)
    a1.set_xlabel("(D0 − D)/D0  (> 1: contacts squeezed, D < 0)")
    a1.set_ylabel("P λ⁴ / (192 κ d0)")
    a1.legend(fontsize=7)
    a1.set_title("ordered stacks", fontsize=9)
    g_all = t[t["set"].str.startswith("smd")]
    for name, g in g_all.groupby("set", sort=False):
        g = g[g["P2d"] > 1e-9 * g["P2d"].max()]
        a2.loglog(g["d"] / smd["amplitude"], g["norm"], "o", ms=3, alpha=0.5, label=name)
    ok = avg["P_mean"] > 0
    a2.loglog(avg["r"][ok], avg["P_mean"][ok] * lam**4 / (192 * kappa * smd["amplitude"]), "ks",
              ms=5, label=f"mean of {len(g_all['set'].unique())} seeds")  # fmt: skip
    r = np.geomspace(0.05, 1.999, 200)
    a2.loglog(r, p_smd_normalised(r), "b-", lw=1, label="SMD integral (no fit)")
    a2.set_xlabel("d / A")
    a2.set_ylabel("P λ⁴ / (192 κ A)")
    a2.set_title("single-mode disorder", fontsize=9)
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _fig13(pld, kappa, seed, path):
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for alpha, mk in zip(ALPHAS, ["D", "o", "s"], strict=True):
        st = make_stack("pld", kappa=kappa, alpha=alpha, seed=seed, **pld)
        q, z, _ = realised_spectrum(st)
        keep = z > 1e-8 * z.max()  # modes k < kmin are absent (projection noise only)
        a1.loglog(q[keep], np.sqrt(z[keep]), mk, ms=4, label=f"α = {alpha:g} (realised)")
        a1.loglog(st.design_q, np.sqrt(st.design_z), "k-", lw=0.6)
        a2.plot(st.x, st.zeta0[0] + 4 * ALPHAS.index(alpha), lw=1, label=f"α = {alpha:g}")
    a1.set_xlabel("q (1/σ)")
    a1.set_ylabel("⟨ζ²_{0,q}⟩^½ (σ)")
    a1.legend(fontsize=7)
    a2.set_xlabel("x (σ)")
    a2.set_ylabel("ζ0 (σ), offset")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _fig14(t, pld, kappa, path):
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    L = pld["n_beads"]
    colors = dict(zip(ALPHAS, ["tab:blue", "tab:red", "k"], strict=True))
    for (alpha, seed), g in t.groupby(["alpha", "seed"]):
        g = g[(g["P2d"] > 1e-9 * g["P2d"].max()) & (g["d"] > 0)]
        zr = g["zeta_rms"].iloc[0]
        norm = L**4 / (kappa * zr)
        x = zr / g["d"]
        lab = f"α = {alpha:g}" if seed == t[t["alpha"] == alpha]["seed"].min() else None
        ax.loglog(x, g["P2d"] * norm, "o", ms=3, color=colors[alpha], label=lab, alpha=0.7)
        if lab:
            ok = g["P_self"] > 0
            phi = g["phi"].iloc[0]
            ax.loglog(x[ok], g["P_self"][ok] * norm, "--", color=colors[alpha], lw=0.8)
            ax.loglog(x[ok], (g["P_ref"] + phi * g["P_self"])[ok] * norm, "-",
                      color=colors[alpha], lw=1)  # fmt: skip
            ax.loglog(x[ok], g["P_ref"][ok] * norm, ":", color=colors[alpha], lw=0.8)
    ax.set_xlabel("⟨ζ0²⟩^½ / d")
    ax.set_ylabel("P L⁴ / (κ ⟨ζ0²⟩^½)")
    ax.set_title("dashed P_self, dotted P_ref, solid P_ref + Φ P_self", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _fig15(phi, path):
    fig, ax = plt.subplots(figsize=(4.5, 3.6))
    ax.errorbar(phi.index, phi["phi_mean"], yerr=phi["phi_sem"].fillna(0), fmt="*", ms=9,
                capsize=3)  # fmt: skip
    ax.set_xlabel("α")
    ax.set_ylabel("Φ_num")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="sim-paper", type=Path)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--paper", action="store_true", help="paper-size settings (module notes)")
    ap.add_argument("--parts", nargs="+", default=["ref-smd", "pld"], choices=["ref-smd", "pld"],
                    help="which figures to compute (default both)")
    ap.add_argument("--seeds", type=int, default=None,
                    help="use only the first N seeds of each system (default: all)")
    args = ap.parse_args(argv)
    settings = copy.deepcopy(PAPER if args.paper else SMALL)
    if args.seeds is not None:
        if args.seeds < 1:
            raise SystemExit("--seeds must be >= 1")
        for key in ("smd", "pld"):
            settings[key]["seeds"] = settings[key]["seeds"][: args.seeds]
    ref_smd, _, phi = run(args.out, settings, jobs=args.jobs, parts=args.parts)
    if ref_smd is not None:
        print(pd.read_csv(args.out / "smd_average.csv").to_string(index=False))
    if phi is not None:
        print(phi.to_string())
    print(f"figures and CSV in {args.out}")


if __name__ == "__main__":
    main()
