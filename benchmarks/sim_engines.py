"""fiberlab's bead-spring engine side by side with OpenMM and LAMMPS on the same system.

    python benchmarks/sim_engines.py [--sizes 1000 10000 50000] [--systems ref pld]
                                     [--fire2] [--f-tol 1e-6] [--skip-single-point]
                                     [--single-point-sizes 1000] [--csv FILE]

Needs the optional engines: ``pip install openmm "lammps[mpi]"`` (the ``engines`` extra).

(a) Single point: energies per term and forces of a compressed, randomly perturbed ref and
    pld stack (every term active), fiberlab (``StackModel.evaluate``) vs OpenMM's Reference
    platform (:func:`fiberlab.sim.engines.openmm_single_point`).
(b) Minimum: one compression step (walls closed by ``--strain`` = 5 % of D0 from first
    contact, the protocol's affine guess), relaxed from the *same* start with fiberlab's FIRE
    and LAMMPS's FIRE (original FIRE parameters, :func:`fiberlab.sim.engines.lammps_minimize`)
    to the *same* criterion: max bead force < 1e-6 ε/σ (``--f-tol``) and wall balance
    < 1e-4, at fixed L_x (``FireParams(relax_box=False)``: LAMMPS has no counterpart of
    fiberlab's box relaxation) and with fiberlab's no-sliding constraint in both.  Energy at
    the minimum and wall force F = (F_lo + F_hi)/2 are compared.
(c) Time to solution for (b) at each size, one core each (NUMBA/OMP threads = 1, one MPI
    rank), as a Markdown table.  LAMMPS's time is that of its ``minimize`` command; the
    Python ``fix external`` callback (bending, constraint, criterion) is part of it and is
    also given on its own.  Sizes: 1 000 = 4 × 250, 10 000 = 20 × 500, 50 000 = 50 × 1000
    beads (as benchmarks/sim.py).  ``--fire2`` adds LAMMPS runs with its FIRE 2.0 defaults.

Every table row is printed as soon as it is measured.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from fiberlab.sim.engines import lammps_minimize, openmm_single_point  # noqa: E402
from fiberlab.sim.minimize import FireParams  # noqa: E402
from fiberlab.sim.protocol import StackModel, contact_positions  # noqa: E402
from fiberlab.sim.systems import pld_stack, ref_stack  # noqa: E402

#: size → (fibers, beads per fiber)
SHAPES = {1000: (4, 250), 10000: (20, 500), 50000: (50, 1000)}


def make(system, n_fibers, n_beads):
    if system == "ref":
        return ref_stack(n_fibers, n_beads, n_waves=n_beads // 100 or 1, d0=2.0, kappa=2000.0)
    return pld_stack(n_fibers, n_beads, alpha=3.5, zeta_rms=2.0, kmin=1,
                     kmax=min(40, n_beads // 12), kappa=2000.0, seed=0)  # fmt: skip


def step_start(stack, strain):
    """Positions and wall gap of the first compression step (affine guess)."""
    m = StackModel(stack)
    pos0, gap0 = contact_positions(stack)
    D0 = float(m.D_from_gap(gap0))
    offs = m.thickness_offsets()
    D = (1.0 - strain) * D0
    pos = pos0.copy()
    pos[:, 1] = offs + (pos[:, 1] - offs) * (D / D0)
    return m, pos, float(m.gap_from_D(D))


def perturbed_state(stack, seed=0, squeeze=0.8, noise=0.05):
    """A compressed, randomly perturbed state in which every energy term is active."""
    m = StackModel(stack)
    pos, gap = contact_positions(stack)
    rng = np.random.default_rng(seed)
    pos = pos + noise * rng.standard_normal(pos.shape)
    offs = m.thickness_offsets()
    pos[:, 1] = offs + (pos[:, 1] - offs) * squeeze
    return m, pos, float(m.gap_from_D(squeeze * m.D_from_gap(gap)))


def single_point_rows(size):
    rows = []
    nf, nb = SHAPES[size]
    for system in ("ref", "pld"):
        st = make(system, nf, nb)
        m, pos, gap = perturbed_state(st)
        en, f = m.evaluate(pos, gap)
        t = time.perf_counter()
        eo, fo = openmm_single_point(st, pos, gap, model=m)
        t = time.perf_counter() - t
        row = dict(system=system, beads=size)
        for k in ("e_bond", "e_bend", "e_wca", "e_wall", "energy"):
            row[k] = en[k]
            row[f"rel_{k}"] = abs(eo[k] - en[k]) / abs(en[k])
        row["rel_force_max"] = float(np.max(np.abs(fo - f)) / np.max(np.abs(f)))
        row["openmm_seconds"] = t
        rows.append(row)
    return rows


def minimum_rows(system, size, strain, max_iter, fire2=False, f_tol=1e-6):
    nf, nb = SHAPES[size]
    st = make(system, nf, nb)
    m, pos, gap = step_start(st, strain)
    # plain FIRE is the same algorithm as LAMMPS's; the preconditioned one is fiberlab's default
    fp = FireParams(relax_box=False, max_iter=max_iter, f_tol=f_tol, precondition=False)
    rows = []
    fp_pc = FireParams(relax_box=False, max_iter=max_iter, f_tol=f_tol)
    for name, params in (("fiberlab FIRE (numba)", fp),
                         ("fiberlab preconditioned FIRE (default)", fp_pc)):  # fmt: skip
        p = pos.copy()
        t = time.perf_counter()
        r = m.minimize(p, gap, params)
        secs = time.perf_counter() - t
        if not rows:
            res, F_fl = r, 0.5 * (r.f_lo + r.f_hi)
        F = 0.5 * (r.f_lo + r.f_hi)
        rows.append(
            dict(
                system=system, beads=size, f_tol=f_tol, engine=name, status=r.status,
                iterations=r.iterations, seconds=secs, callback_seconds=np.nan,
                ns_per_bead_iter=1e9 * secs / max(r.iterations, 1) / size,
                energy=r.energy, F_wall=F, f_max=r.f_max, balance=r.balance,
                rel_dE=abs(r.energy - res.energy) / abs(res.energy),
                rel_dF=abs(F - F_fl) / abs(F_fl),
            )
        )  # fmt: skip
    variants = [("LAMMPS FIRE (original params)", True)]
    if fire2:
        variants.append(("LAMMPS FIRE 2.0 (defaults)", False))
    for name, original in variants:
        lr = lammps_minimize(st, pos, gap, fp, original_fire=original, model=m)
        F = 0.5 * (lr.f_lo + lr.f_hi)
        rows.append(
            dict(
                system=system, beads=size, f_tol=f_tol, engine=name, status=lr.status,
                iterations=lr.iterations, seconds=lr.seconds,
                callback_seconds=lr.callback_seconds,
                seconds_minus_callback=lr.seconds - lr.callback_seconds,
                ns_per_bead_iter=1e9 * lr.seconds / max(lr.iterations, 1) / size,
                energy=lr.energy, F_wall=F, f_max=lr.f_max, balance=lr.balance,
                rel_dE=abs(lr.energy - res.energy) / abs(res.energy),
                rel_dF=abs(F - F_fl) / abs(F_fl),
                lammps_pe_vs_fiberlab=abs(lr.lammps_pe - lr.energy) / abs(lr.energy),
                lammps_wall_vs_fiberlab=abs(
                    0.5 * (abs(lr.lammps_f_lo) + abs(lr.lammps_f_hi)) - F
                ) / abs(F),
                setup_seconds=lr.setup_seconds,
            )
        )  # fmt: skip
    return rows


MD_COLS = [
    ("system", "{}"), ("beads", "{:,}"), ("f_tol", "{:g}"), ("engine", "{}"), ("status", "{}"),
    ("iterations", "{:,}"), ("seconds", "{:.3g}"), ("callback_seconds", "{:.3g}"),
    ("seconds_minus_callback", "{:.3g}"),
    ("ns_per_bead_iter", "{:.0f}"), ("energy", "{:.10g}"), ("F_wall", "{:.6g}"),
    ("rel_dE", "{:.1e}"), ("rel_dF", "{:.1e}"),
]  # fmt: skip


def md_row(r):
    cells = []
    for k, fmt in MD_COLS:
        v = r.get(k, np.nan)
        cells.append("–" if isinstance(v, float) and np.isnan(v) else fmt.format(v))
    return "| " + " | ".join(cells) + " |"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 50000])
    ap.add_argument("--systems", nargs="+", default=["ref"], choices=["ref", "pld"])
    ap.add_argument("--strain", type=float, default=0.05)
    ap.add_argument("--max-iter", type=int, default=200_000)
    ap.add_argument("--f-tol", type=float, default=1e-6, help="max bead force criterion")
    ap.add_argument("--fire2", action="store_true", help="also LAMMPS's FIRE 2.0 defaults")
    ap.add_argument("--skip-single-point", action="store_true")
    ap.add_argument("--single-point-sizes", type=int, nargs="+", default=[1000])
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)

    if not args.skip_single_point:
        print("## (a) single point: fiberlab vs OpenMM Reference (relative differences)\n")
        print("| system | beads | E_bond | E_bend | E_WCA | E_wall | E total | max |ΔF|/max |F| |")
        print("|---|---|---|---|---|---|---|---|")
        for size in args.single_point_sizes:
            for r in single_point_rows(size):
                print(
                    f"| {r['system']} | {size:,} | {r['rel_e_bond']:.1e} | {r['rel_e_bend']:.1e}"
                    f" | {r['rel_e_wca']:.1e} | {r['rel_e_wall']:.1e} | {r['rel_energy']:.1e}"
                    f" | {r['rel_force_max']:.1e} |",
                    flush=True,
                )
        print()

    t = time.perf_counter()
    st = make("ref", 4, 64)
    m, pos, gap = step_start(st, args.strain)
    m.minimize(pos.copy(), gap, FireParams(relax_box=False, max_iter=10))
    m.minimize(pos.copy(), gap, FireParams(relax_box=False, max_iter=10, precondition=False))
    lammps_minimize(st, pos, gap, FireParams(relax_box=False, max_iter=10), model=m)
    print(f"warm-up (numba compile/cache load, LAMMPS load): {time.perf_counter() - t:.1f} s\n")

    print("## (b, c) minimum and time to solution, same start and criterion, one core each\n")
    print("| " + " | ".join(k for k, _ in MD_COLS) + " |")
    print("|" + "---|" * len(MD_COLS), flush=True)
    rows = []
    for size in args.sizes:
        if size not in SHAPES:
            raise SystemExit(f"size {size} not in {sorted(SHAPES)}")
        for system in args.systems:
            for r in minimum_rows(system, size, args.strain, args.max_iter, args.fire2, args.f_tol):
                rows.append(r)
                print(md_row(r), flush=True)
    df = pd.DataFrame(rows)
    print()
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(df.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if args.csv:
        df.to_csv(args.csv, index=False)
    return df


if __name__ == "__main__":
    main()
