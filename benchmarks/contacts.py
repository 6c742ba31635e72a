"""Contacts between neighbouring fibers along a compression: single-mode vs multi-mode stacks.

    python benchmarks/contacts.py --seeds 4 --jobs 2        # about 5 min on 2 cores

Runs SMD stacks (one sinusoid per fiber, the paper's wavelength spread 0.1: 10 waves of
λ = 50 σ, A = 1 σ) and PLD stacks (clamped-mode sums, α = 3.5, ⟨ζ0²⟩^½ = 1 σ, k ≤ 40) of
16 fibers × 500 beads from first contact to D/D0 = 0.25, keeps every step's positions and
counts, per step (``fiberlab.sim.analysis.interface_contacts``):

* ``touching``: the fraction of the 𝒩 − 1 interfaces that touch anywhere;
* ``contacts/λ``: touching runs per interface per 50 σ of box;
* ``gap CV``: the spread (s.d./mean) of the interfaces' gaps, i.e. how unequally the layers
  share D.  Mean field (the SMD integral, P_self) puts every interface at the common d.

and prints the seed means against d/A (SMD, with ⟨P_sim⟩/P_SMD) and d/⟨ζ0²⟩^½ (PLD, with
the local Φ).  Units: reduced LJ (σ, ε).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import pandas as pd

N_FIBERS, N_BEADS, KAPPA = 16, 500, 2000.0
GRID = (1.9, 1.7, 1.5, 1.3, 1.2, 1.1, 1.0, 0.9, 0.8, 0.7, 0.6)


def _init_worker():
    os.environ["NUMBA_NUM_THREADS"] = "1"
    os.environ["OMP_NUM_THREADS"] = "1"


def run_one(task) -> pd.DataFrame:
    """One compression with snapshots; one row per step with the contact statistics."""
    from fiberlab.sim.analysis import compare_pld, compare_smd, interface_contacts
    from fiberlab.sim.protocol import Protocol, run_compression
    from fiberlab.sim.systems import pld_stack, smd_stack

    kind, seed = task["kind"], task["seed"]
    if kind == "smd":
        stack = smd_stack(N_FIBERS, N_BEADS, n_waves=10, amplitude=1.0, kappa=KAPPA,
                          seed=seed, wavelength_spread=0.1)  # fmt: skip
    else:
        stack = pld_stack(N_FIBERS, N_BEADS, alpha=3.5, zeta_rms=1.0, kmin=1, kmax=40,
                          kappa=KAPPA, seed=seed)  # fmt: skip
    proto = Protocol(D_end_ratio=0.25, n_steps=task["n_steps"], save_snapshots=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        run = run_compression(stack, proto, out_dir=tmp)
        snaps = np.asarray(np.load(Path(tmp) / "final.npz")["snapshots"], float)
    table = compare_smd(run, stack) if kind == "smd" else compare_pld(run, stack)
    rows = []
    for k in range(len(run)):
        c = interface_contacts(snaps[k].reshape(N_FIBERS, N_BEADS, 2), run["Lx"].iloc[k])
        g = c["gap"].to_numpy()
        rows.append(dict(
            kind=kind, seed=seed, d=run["d"].iloc[k], D_over_D0=run["D_over_D0"].iloc[k],
            P2d=run["P2d"].iloc[k], status=run["status"].iloc[k],
            touching=float((c["contacts"] > 0).mean()),
            contacts_per_wavelength=float(c["contacts"].mean() * 50.0 / run["Lx"].iloc[k]),
            gap_cv=float(g.std() / g.mean()) if g.mean() > 0 else np.nan,
            P_theory=(table["P_theory"].iloc[k] if kind == "smd" else np.nan),
            P_ref=(table["P_ref"].iloc[k] if kind == "pld" else np.nan),
            P_self=(table["P_self"].iloc[k] if kind == "pld" else np.nan),
            zeta_rms=(table["zeta_rms"].iloc[k] if kind == "pld" else 1.0),
        ))  # fmt: skip
    out = pd.DataFrame(rows)
    out["seconds"] = time.perf_counter() - t0
    return out


def _on_grid(t: pd.DataFrame, x: str, cols, grid) -> pd.DataFrame:
    """Seed means of ``cols`` at the abscissae ``grid`` (linear between steps)."""
    from fiberlab.sim.analysis import on_common_grid

    out = {"x": list(grid)}
    for col in cols:
        vals = np.array([
            on_common_grid(g[x], g[col], (g["status"] == "converged").to_numpy(), grid)
            for _, g in t.groupby("seed")
        ])  # fmt: skip
        out[col] = np.nanmean(np.where(np.isfinite(vals), vals, np.nan), axis=0)
    return pd.DataFrame(out)


def report(all_rows: pd.DataFrame) -> str:
    lines = []
    smd = all_rows[all_rows["kind"] == "smd"].copy()
    if len(smd):
        smd["r"] = smd["d"]  # A = 1 σ
        m = _on_grid(smd, "r", ["P2d", "P_theory", "touching", "contacts_per_wavelength",
                                "gap_cv"], GRID)  # fmt: skip
        lines += [f"\n### SMD, {N_FIBERS} × {N_BEADS}, spread 0.1 (d/A; P_SMD: the integral)\n",
                  "| d/A | ⟨P_sim⟩/P_SMD | touching | contacts/λ | gap CV |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for _, r in m.iterrows():
            ratio = r["P2d"] / r["P_theory"] if r["P_theory"] > 0 else np.nan
            lines.append(f"| {r['x']:g} | {ratio:.2f} | {r['touching']:.2f} | "
                         f"{r['contacts_per_wavelength']:.2f} | {r['gap_cv']:.2f} |")  # fmt: skip
    pld = all_rows[all_rows["kind"] == "pld"].copy()
    if len(pld):
        pld["x"] = pld["d"] / pld["zeta_rms"]
        pld["phi_local"] = (pld["P2d"] - pld["P_ref"]) / pld["P_self"]
        grid = tuple(np.round(np.geomspace(pld["x"].max() * 0.95, pld["x"].min() * 1.05, 10), 3))
        m = _on_grid(pld, "x", ["phi_local", "touching", "contacts_per_wavelength", "gap_cv"],
                     grid)  # fmt: skip
        lines += [f"\n### PLD, {N_FIBERS} × {N_BEADS}, α = 3.5, k ≤ 40 (d/⟨ζ0²⟩^½; local Φ)\n",
                  "| d/⟨ζ0²⟩^½ | local Φ | touching | contacts/λ | gap CV |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for _, r in m.iterrows():
            lines.append(f"| {r['x']:.3g} | {r['phi_local']:.2f} | {r['touching']:.2f} | "
                         f"{r['contacts_per_wavelength']:.2f} | {r['gap_cv']:.2f} |")  # fmt: skip
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--kinds", nargs="+", default=["smd", "pld"], choices=["smd", "pld"])
    ap.add_argument("--n-steps", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--csv", type=Path, default=None, help="write every step of every run")
    args = ap.parse_args(argv)
    tasks = [dict(kind=k, seed=s, n_steps=args.n_steps) for k in args.kinds
             for s in range(args.seeds)]  # fmt: skip
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max(1, args.jobs), mp_context=get_context("spawn"),
                             initializer=_init_worker) as ex:  # fmt: skip
        rows = list(ex.map(run_one, tasks))
    wall = time.perf_counter() - t0
    all_rows = pd.concat(rows, ignore_index=True)
    if args.csv:
        all_rows.to_csv(args.csv, index=False)
    print(f"# contacts along the compression: {len(tasks)} runs, {wall:.0f} s wall on "
          f"{args.jobs} processes")
    print(report(all_rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
