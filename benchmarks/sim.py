"""Time fiberlab's bead-spring engine: one compression step to full convergence.

    python benchmarks/sim.py [--sizes 1000 10000 50000] [--systems ref pld]
                             [--precondition on off] [--boost 0 10] [--csv FILE]

For each size N = 𝒩 × N_b (𝒩 fibers of N_b beads, table below) and system, the stack is
placed at first contact, the walls are closed by ``--strain`` (default 5 %) of D0 with the
protocol's affine guess, and FIRE (preconditioned, the default, and/or plain) runs to the
default criterion (max bead force < 1e-6 ε/σ, wall balance < 1e-4, axial force per fiber
< 1e-6 ε/σ; κ = 2000 ε σ).  Reported: iterations, wall time, time per
iteration and per bead-iteration, and the force-evaluation time alone.  Numba compilation is
done (or loaded from the cache) before timing.  Single-threaded: one core.
"""

from __future__ import annotations

import argparse
import itertools
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import pandas as pd  # noqa: E402

from fiberlab.sim.minimize import FireParams  # noqa: E402
from fiberlab.sim.protocol import StackModel, contact_positions  # noqa: E402
from fiberlab.sim.systems import pld_stack, ref_stack  # noqa: E402

#: size → (fibers, beads per fiber)
SHAPES = {1000: (4, 250), 10000: (20, 500), 50000: (50, 1000)}


def make(system, n_fibers, n_beads):
    if system == "ref":
        return ref_stack(n_fibers, n_beads, n_waves=n_beads // 100, d0=2.0, kappa=2000.0)
    return pld_stack(n_fibers, n_beads, alpha=3.5, zeta_rms=2.0, kmin=1,
                     kmax=min(40, n_beads // 12), kappa=2000.0, seed=0)  # fmt: skip


def bench_one(system, size, max_iter=400_000, boost=0.0, strain=0.05, precondition=True):
    nf, nb = SHAPES[size]
    st = make(system, nf, nb)
    m = StackModel(st)
    pos0, gap0 = contact_positions(st)
    D0 = float(m.D_from_gap(gap0))
    offs = m.thickness_offsets()
    D = (1.0 - strain) * D0
    pos = pos0.copy()
    pos[:, 1] = offs + (pos[:, 1] - offs) * (D / D0)
    gap = float(m.gap_from_D(D))
    # force evaluation alone (includes a neighbour-list build each call)
    t = time.perf_counter()
    n_eval = 20
    for _ in range(n_eval):
        m.evaluate(pos, gap)
    t_eval = (time.perf_counter() - t) / n_eval
    t = time.perf_counter()
    res = m.minimize(pos, gap, FireParams(max_iter=max_iter, boost=boost,
                                          precondition=precondition))  # fmt: skip
    wall = time.perf_counter() - t
    return dict(
        system=system, strain=strain, precondition=precondition, boost=boost, beads=size,
        fibers=nf, beads_per_fiber=nb,
        status=res.status,
        iterations=res.iterations, seconds=wall, ms_per_iter=1e3 * wall / max(res.iterations, 1),
        ns_per_bead_iter=1e9 * wall / max(res.iterations, 1) / size,
        eval_ms=1e3 * t_eval, resets=res.n_resets, rebuilds=res.n_rebuilds,
        P2d=0.5 * (res.f_lo + res.f_hi) / res.lx,
    )  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 50000])
    ap.add_argument("--systems", nargs="+", default=["ref", "pld"], choices=["ref", "pld"])
    ap.add_argument("--max-iter", type=int, default=400_000)
    ap.add_argument(
        "--boost",
        type=float,
        nargs="+",
        default=[0.0],
        help="FireParams.boost values to time (0 = plain original FIRE)",
    )
    ap.add_argument(
        "--strain",
        type=float,
        default=0.05,
        help="compression of the step, 1 − D/D0 (from first contact)",
    )
    ap.add_argument(
        "--precondition",
        nargs="+",
        default=["on", "off"],
        choices=["on", "off"],
        help="time the preconditioned FIRE (default), plain FIRE, or both",
    )
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    t = time.perf_counter()
    bench_one("ref", 1000, max_iter=10)  # compile or load the numba cache
    bench_one("ref", 1000, max_iter=10, precondition=False)
    print(f"warm-up (numba compile/cache load): {time.perf_counter() - t:.1f} s")
    rows = []
    for size in args.sizes:
        if size not in SHAPES:
            raise SystemExit(f"size {size} not in {sorted(SHAPES)}")
        for system, pre, boost in itertools.product(args.systems, args.precondition, args.boost):
            if pre == "on" and boost != args.boost[0]:
                continue  # boost is ignored by the preconditioned loop
            rows.append(bench_one(system, size, args.max_iter, boost, args.strain, pre == "on"))
            r = rows[-1]
            print(
                f"{system:4s} precondition={pre:3s} boost={boost:g} N={size:6d}: "
                f"{r['status']}, {r['iterations']} it, "
                f"{r['seconds']:.2f} s, {r['ns_per_bead_iter']:.1f} ns/bead/it",
                flush=True,
            )
    df = pd.DataFrame(rows)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(df.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if args.csv:
        df.to_csv(args.csv, index=False)
    return df


if __name__ == "__main__":
    main()
