"""Single-mode-disorder (SMD) stacks vs the SMD integral: sizes × seeds, and gap mappings.

Runs random-phase sinusoid stacks (``fiberlab.sim.systems.smd_stack``) of several fiber
counts 𝒩 and several seeds each through ``run_compression``, averages the wall stress P^(2d)
over seeds on a common grid of r = d/A, and prints Markdown tables of
⟨P_sim⟩ / P_theory(r), P_theory = 192 κ A/λ⁴ · I(r) (``fiberlab.theory.p_smd_2d`` with
D0 = A, exactly what ``fiberlab.sim.analysis.compare_smd`` uses), with the spread over seeds.

The same runs are mapped to the theory's r in several ways (hypothesis 2 of issue 6):

* ``M0``  r = d/A, d = (gap − 𝒩 σ_c)/𝒩: the convention of ``compare_smd`` (σ_c = 2^(1/6) σ).
* ``Mσ``  r = (gap − 𝒩 σ)/(𝒩 A): the fiber thickness taken as the bead size σ, not σ_c.
* ``Mpair`` r = ⟨ȳ_n − ȳ_{n−1} − σ_c⟩/A over the 𝒩 − 1 fiber–fiber interfaces only,
  measured from the relaxed positions (ȳ_n = mean height of fiber n): leaves out the two
  wall gaps, which a pair theory does not contain.
* ``Mcont`` as ``Mpair`` but subtracting each interface's *actual* contact thickness
  t_n = min(σ_c, smallest bead distance between fibers n − 1 and n), so contact
  compression under load is not counted as gap.
* ``M2``  r = 2 D/D0: the stack's own first contact mapped onto the integral's r = 2.

Units: reduced LJ (σ, ε); κ in ε σ, P^(2d) in ε/σ².

Example (the run in docs/sim_smd.md)::

    python benchmarks/sim_smd.py --sizes 8 16 32 --seeds 8 --jobs 2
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

from fiberlab.sim.analysis import SMD_R_GRID as R_GRID

MAPPINGS = ("M0", "Mσ", "Mpair", "Mcont", "M2")


def _init_worker():
    os.environ["NUMBA_NUM_THREADS"] = "1"
    os.environ["OMP_NUM_THREADS"] = "1"


def run_one(task):
    """One compression of one SMD stack; returns a dict of per-step arrays."""
    import pandas as pd  # noqa: F401

    from fiberlab.sim.forces import CONTACT_DIAMETER as SC
    from fiberlab.sim.minimize import FireParams
    from fiberlab.sim.protocol import Protocol, run_compression
    from fiberlab.sim.systems import smd_stack

    nf, seed, a = task["n_fibers"], task["seed"], task
    stack = smd_stack(nf, a["n_beads"], n_waves=a["n_waves"], amplitude=a["amplitude"],
                      kappa=a["kappa"], seed=seed,
                      wavelength_spread=a["wavelength_spread"])  # fmt: skip
    proto = Protocol(D_end_ratio=a["D_end_ratio"], n_steps=a["n_steps"],
                     fire=FireParams(max_iter=a["max_iter"], boost=a["boost"],
                                     precondition=not a["plain_fire"]),
                     save_snapshots=True)  # fmt: skip
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        df = run_compression(stack, proto, out_dir=tmp)
        fin = np.load(Path(tmp) / "final.npz")
        snaps = np.asarray(fin["snapshots"], dtype=float)
        D0 = float(fin["D0"])
    secs = time.perf_counter() - t0
    nb = stack.n_beads
    n_steps = len(df)
    d_pair = np.full(n_steps, np.nan)
    d_cont = np.full(n_steps, np.nan)
    h_walls = np.full(n_steps, np.nan)
    for k in range(n_steps):
        pos = snaps[k].reshape(nf, nb, 2)
        lx = float(df["Lx"].iloc[k])
        gap = float(df["gap"].iloc[k])
        ybar = pos[:, :, 1].mean(axis=1)
        dy = np.diff(ybar)
        t = np.empty(nf - 1)
        for n in range(1, nf):
            ddx = pos[n, :, 0][None, :] - pos[n - 1, :, 0][:, None]
            ddx -= lx * np.floor(ddx / lx + 0.5)
            ddy = pos[n, :, 1][None, :] - pos[n - 1, :, 1][:, None]
            t[n - 1] = np.sqrt(np.min(ddx * ddx + ddy * ddy))
        d_pair[k] = np.mean(dy - SC)
        d_cont[k] = np.mean(dy - np.minimum(t, SC))
        h_walls[k] = (ybar[0] - 0.5 * SC) + (gap - 0.5 * SC - ybar[-1])
    return dict(
        n_fibers=nf, seed=seed, D0=D0, A=a["amplitude"], seconds=secs,
        d=df["d"].to_numpy(float), D=df["D"].to_numpy(float),
        gap=df["gap"].to_numpy(float), D_over_D0=df["D_over_D0"].to_numpy(float),
        P=df["P2d"].to_numpy(float), status=df["status"].to_numpy(str),
        iterations=df["iterations"].to_numpy(int),
        d_pair=d_pair, d_cont=d_cont, h_walls=h_walls,
        # thin-fiber contact distance of each pair: max_x (ζ0_{n−1} − ζ0_n); for equal
        # wavelengths this is 2A|sin(Δφ/2)|, for unequal ones (a beat) it is ≈ 2A
        pair_contact=np.max(stack.zeta0[:-1] - stack.zeta0[1:], axis=1),
    )  # fmt: skip



def r_of(res, mapping):
    A, nf = res["A"], res["n_fibers"]
    if mapping == "M0":
        return res["d"] / A
    if mapping == "Mσ":
        return (res["gap"] - nf * 1.0) / (nf * A)
    if mapping == "Mpair":
        return res["d_pair"] / A
    if mapping == "Mcont":
        return res["d_cont"] / A
    if mapping == "M2":
        return 2.0 * res["D_over_D0"]
    raise ValueError(mapping)


def p_on_grid(res, mapping, grid):
    """P of one run at the r values of ``grid`` (``fiberlab.sim.analysis.on_common_grid``)."""
    from fiberlab.sim.analysis import on_common_grid

    return on_common_grid(r_of(res, mapping), res["P"], res["status"] == "converged", grid)


def theory(grid, kappa, wavelength, A):
    from fiberlab.theory import p_smd_2d

    g = np.asarray(grid, float)
    return p_smd_2d(g * A, kappa=kappa, wavelength=wavelength, D0=A)


def _fmt(mean, lo, hi):
    if not np.isfinite(mean):
        return "—"
    return f"{mean:.2f} ({lo:.2f}–{hi:.2f})"


def tables(results, args):
    lam = args.n_beads / args.n_waves
    pth = theory(R_GRID, args.kappa, lam, args.amplitude)
    lines = []
    for nf in args.sizes:
        runs = [r for r in results if r["n_fibers"] == nf]
        if not runs:
            continue
        d0 = np.array([r["D0"] / nf / r["A"] for r in runs])
        c = np.concatenate([r["pair_contact"] for r in runs]) / args.amplitude
        nbad = sum(int(np.sum(r["status"] != "converged")) for r in runs)
        lines.append(f"\n### 𝒩 = {nf}: {len(runs)} seeds, first contact d0/A = "
                     f"{d0.mean():.3f} (seeds {d0.min():.3f}–{d0.max():.3f}); mean pair "
                     f"contact distance max(ζ0_(n−1) − ζ0_n)/A = {c.mean():.3f}; "
                     f"unconverged steps {nbad}; {sum(r['seconds'] for r in runs):.0f} s\n")
        lines.append("⟨P_sim⟩/P_theory (min–max of the per-seed ratios)\n")
        lines.append("| r | P_theory λ⁴/(192κA) | " + " | ".join(MAPPINGS) + " |")
        lines.append("|---" * (2 + len(MAPPINGS)) + "|")
        for i, rr in enumerate(R_GRID):
            cells = []
            for m in MAPPINGS:
                Ps = np.array([p_on_grid(r, m, R_GRID)[i] for r in runs])
                good = np.isfinite(Ps)
                if good.sum() < max(2, len(runs) // 2) or pth[i] <= 0:
                    cells.append("—")
                    continue
                ratios = Ps[good] / pth[i]
                cells.append(_fmt(np.mean(Ps[good]) / pth[i], ratios.min(), ratios.max()))
            norm = pth[i] * lam**4 / (192 * args.kappa * args.amplitude)
            lines.append(f"| {rr:g} | {norm:.4g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 16, 32])
    ap.add_argument("--seeds", type=int, default=6, help="seeds 0 … n−1 per size")
    ap.add_argument("--n-beads", type=int, default=100)
    ap.add_argument("--n-waves", type=int, default=2)
    ap.add_argument("--amplitude", type=float, default=1.0)
    ap.add_argument("--kappa", type=float, default=2000.0)
    ap.add_argument("--wavelength-spread", type=float, default=0.0,
                    help="relative sd of λ_i (the paper's SMD runs: δλ² = 0.01, i.e. 0.1)")
    ap.add_argument("--n-steps", type=int, default=40)
    ap.add_argument("--D-end-ratio", type=float, default=0.08)
    ap.add_argument("--max-iter", type=int, default=200_000)
    ap.add_argument("--boost", type=float, default=10.0, help="plain FIRE only")
    ap.add_argument("--plain-fire", action="store_true",
                    help="plain FIRE instead of the preconditioned default (the earlier runs)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (at most 2 used)")
    ap.add_argument("--csv", type=Path, default=None, help="write every step of every run")
    args = ap.parse_args(argv)
    base = dict(n_beads=args.n_beads, n_waves=args.n_waves, amplitude=args.amplitude,
                kappa=args.kappa, wavelength_spread=args.wavelength_spread,
                n_steps=args.n_steps, D_end_ratio=args.D_end_ratio,
                max_iter=args.max_iter, boost=args.boost,
                plain_fire=args.plain_fire)  # fmt: skip
    tasks = [dict(base, n_fibers=nf, seed=s) for nf in sorted(args.sizes, reverse=True)
             for s in range(args.seeds)]  # fmt: skip
    jobs = max(1, min(2, args.jobs))
    t0 = time.perf_counter()
    _init_worker()
    if jobs == 1:
        results = [run_one(t) for t in tasks]
    else:
        with ProcessPoolExecutor(jobs, mp_context=get_context("spawn"),
                                 initializer=_init_worker) as ex:  # fmt: skip
            results = []
            for r in ex.map(run_one, tasks):
                results.append(r)
                print(f"  done 𝒩 = {r['n_fibers']} seed {r['seed']}: {r['seconds']:.0f} s",
                      file=sys.stderr, flush=True)
    wall = time.perf_counter() - t0
    fire = f"plain FIRE, boost = {args.boost:g}" if args.plain_fire else "preconditioned FIRE"
    print(f"# SMD stacks vs the SMD integral\n\nN_b = {args.n_beads}, λ = "
          f"{args.n_beads / args.n_waves:g} σ, λ spread {args.wavelength_spread:g}, "
          f"A = {args.amplitude:g} σ, κ = {args.kappa:g} εσ, "
          f"{args.n_steps} steps to D/D0 = {args.D_end_ratio:g}, "
          f"{fire}; "
          f"{len(tasks)} runs, {wall:.0f} s wall on {jobs} processes")
    print(tables(results, args))
    if args.csv is not None:
        import pandas as pd

        rows = []
        for r in results:
            for k in range(len(r["d"])):
                rows.append({key: (r[key][k] if isinstance(r[key], np.ndarray)
                                   and len(r[key]) == len(r["d"]) else r[key])
                             for key in ("n_fibers", "seed", "D0", "d", "D", "gap",
                                         "D_over_D0", "P", "status", "iterations",
                                         "d_pair", "d_cont", "h_walls")})  # fmt: skip
        pd.DataFrame(rows).to_csv(args.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
