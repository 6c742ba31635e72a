"""Coverage of the stated errors: does the truth lie within ±1σ / ±2σ as often as it should?

    nice -n 10 python benchmarks/coverage_errors.py               # 50 seeds per case, 2 processes
    nice -n 10 python benchmarks/coverage_errors.py --quick       # 6 seeds, a first look
    python benchmarks/coverage_errors.py --csv rows.csv           # keep every realisation's values

Each realisation is a whole sample folder written by :func:`fiberlab.synth.samples.write_sample`
from a recipe with exact truth (shape photos of PLD fibres, single-fibre weighings,
cantilever recordings at three free lengths and, for clamped shapes, a compression log
P = ρ (P_ref + Φ P_self) of the population's spectrum) and analysed by the real pipeline,
:func:`fiberlab.pipeline.analyse_sample` at ``--quality standard``.  Per quantity it prints
the realisations, how many gave no value (withheld, counted as a miss in the coverage: a
population the pipeline cannot measure in some of its samples is not covered there), the
fraction with |value − truth| ≤ 1σ and ≤ 2σ of the stated error, and the median |z|
(0.674 for a Gaussian).  The bounds of issue 29 item 7: ≥ 60 % and ≥ 90 %.

Cases (``--cases``; the first two by default):

* ``polypropylene``: the demo's PP1 (``fiberlab.synth.samples.POLYPROPYLENE``): 16 PNG
  photos of 2 clamped fibres (800–1000 px, 5 px wide, 20 µm px, rms slope 0.05), α = 3,
  κ = 7.4e-9 J·m, μ = 7.1e-6 kg/m (8 weighed fibres, 5 % spread), recordings at 20, 20 and
  25 mm, Φ = 6, D0 = 20 mm, N = 900.  Quantities α, oscillation κ, Φ_exp.
* ``jpeg``: the same photographed worse: JPEG quality 60, fibres 3 px wide, rms slope 0.03,
  so the noise floor ends the α range inside the optical band.  α and Φ_exp (its weighings
  and recordings are polypropylene's draws: its κ row would repeat that one).
* ``free``: polypropylene's fibres as snippets lying free (``ends="free"``): α only (no
  Φ_exp truth: P_self needs the lowest clamped modes a snippet does not have).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import pandas as pd

#: Lower bounds on the coverage (issue 29 item 7).
BOUND_1SIGMA, BOUND_2SIGMA = 0.60, 0.90

#: (result key of the value, of its stated error, of the truth) per quantity.
QUANTITIES = {
    "alpha": ("alpha", "alpha_stderr", "alpha"),
    "kappa_osc": ("kappa_J_m", "kappa_stderr_J_m", "kappa_J_m"),
    "phi_exp": ("phi_exp", "phi_exp_stderr", "phi_exp"),
}

CASE_QUANTITIES = {"polypropylene": ("alpha", "kappa_osc", "phi_exp"),
                   "jpeg": ("alpha", "phi_exp"),
                   "free": ("alpha",)}  # fmt: skip
#: Cases run unless --cases says otherwise (free: see the module's docstring).
DEFAULT_CASES = ("polypropylene", "jpeg")


def recipe_of(case: str):
    from fiberlab.synth.samples import POLYPROPYLENE

    if case == "polypropylene":
        return POLYPROPYLENE
    if case == "jpeg":
        return replace(POLYPROPYLENE, jpeg_quality=60, width_px=3.0, slope_rms=0.03)
    if case == "free":
        return replace(POLYPROPYLENE, ends="free")
    raise ValueError(f"unknown case {case!r}: one of {sorted(CASE_QUANTITIES)}")


def _init_worker():
    # one process = one core (the pool's size is the number of cores used), at low priority
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"
    try:
        os.nice(max(0, 10 - os.nice(0)))  # at least nice 10, not more if run under `nice`
    except OSError:
        pass


def run_one(task: dict) -> dict:
    """Write one sample (case, seed), analyse it, and return its values beside the truth."""
    from fiberlab.pipeline import analyse_sample
    from fiberlab.synth.samples import write_sample

    case, seed = task["case"], task["seed"]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fiberlab-coverage-") as tmp:
        folder = Path(tmp) / f"{case}_{seed:03d}"
        truth = write_sample(folder, recipe_of(case), seed=seed)
        res = analyse_sample(folder, quality=task.get("quality", "standard"))
    if task.get("tables") and res.shapes is not None:  # to refit the spectrum without photos
        res.shapes.modes.to_csv(Path(task["tables"]) / f"{case}_{seed:03d}_modes.csv.gz",
                                index=False)  # fmt: skip
    v = res.values
    row = {"case": case, "seed": seed, "status": res.status, "wall_s": time.perf_counter() - t0,
           "n_fibers": v.get("n_fibers"), "alpha_withheld": v.get("alpha_withheld"),
           "phi_exp_withheld": v.get("phi_exp_withheld"), "kappa_source": v.get("kappa_source"),
           "D0_m": v.get("D0_m"),
           "errors": "; ".join(f"{k}: {e}" for k, e in res.errors.items())}  # fmt: skip
    q_range = v.get("alpha_fit_range_per_m") or [np.nan, np.nan]
    row["alpha_q_span"] = float(q_range[1]) / float(q_range[0]) if q_range[0] else np.nan
    for name, (key, err, true_key) in QUANTITIES.items():
        row[f"{name}_value"] = v.get(key)
        row[f"{name}_stderr"] = v.get(err)
        row[f"{name}_truth"] = truth.to_dict()[true_key]
    if v.get("kappa_source") != "oscillation":  # κ from elsewhere is not this row's
        row["kappa_osc_value"] = None
    for part, s in (v.get("phi_exp_stderr_parts") or {}).items():
        row[f"phi_part_{part}"] = s
    return row


def coverage_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per case and quantity: n, withheld, fraction within ±1σ and ±2σ, median |z|.

    A realisation without a value or without a finite positive error counts as withheld and,
    in the fractions, as a miss (the fractions are of all n).
    """
    out = []
    for case, group in rows.groupby("case", sort=False):
        for name in CASE_QUANTITIES[case]:
            value = pd.to_numeric(group[f"{name}_value"], errors="coerce").to_numpy(float)
            err = pd.to_numeric(group[f"{name}_stderr"], errors="coerce").to_numpy(float)
            truth = pd.to_numeric(group[f"{name}_truth"], errors="coerce").to_numpy(float)
            ok = np.isfinite(value) & np.isfinite(err) & (err > 0)
            z = np.abs(value[ok] - truth[ok]) / err[ok]
            n = len(group)
            out.append({"case": case, "quantity": name, "n": n, "withheld": int(n - ok.sum()),
                        "within_1sigma": float(np.sum(z <= 1.0)) / n,
                        "within_2sigma": float(np.sum(z <= 2.0)) / n,
                        "median_abs_z": float(np.median(z)) if z.size else np.nan,
                        "median_rel_err": float(np.median(err[ok] / truth[ok])) if z.size
                        else np.nan})  # fmt: skip
    return pd.DataFrame(out)


def markdown(table: pd.DataFrame) -> str:
    lines = ["| case | quantity | n | withheld | within ±1σ | within ±2σ | median abs z | "
             "median σ/truth | meets bound |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in table.itertuples():
        meets = r.within_1sigma >= BOUND_1SIGMA and r.within_2sigma >= BOUND_2SIGMA
        lines.append(f"| {r.case} | {r.quantity} | {r.n} | {r.withheld} | "
                     f"{100 * r.within_1sigma:.0f} % | {100 * r.within_2sigma:.0f} % | "
                     f"{r.median_abs_z:.2f} | {100 * r.median_rel_err:.1f} % | "
                     f"{'yes' if meets else 'NO'} |")  # fmt: skip
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50, help="realisations per case")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--cases", nargs="+", default=list(DEFAULT_CASES),
                    choices=list(CASE_QUANTITIES))  # fmt: skip
    ap.add_argument("--jobs", type=int, default=2, help="processes (at most 2)")
    ap.add_argument("--quick", action="store_true", help="6 seeds per case (a first look)")
    ap.add_argument("--csv", type=Path, help="write every realisation's values here")
    ap.add_argument(
        "--tables",
        type=Path,
        help="write each sample's modes table (<case>_<seed>_modes.csv.gz) here",
    )
    args = ap.parse_args(argv)
    if not 1 <= args.jobs <= 2:
        ap.error("--jobs must be 1 or 2 (the benchmark shares a 2-core machine)")
    n = 6 if args.quick else args.seeds
    if args.tables:
        args.tables.mkdir(parents=True, exist_ok=True)
    tasks = [{"case": c, "seed": s, "tables": args.tables} for c in args.cases
             for s in range(args.first_seed, args.first_seed + n)]  # fmt: skip
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs, mp_context=get_context("spawn"),
                             initializer=_init_worker) as ex:  # fmt: skip
        rows = pd.DataFrame(list(ex.map(run_one, tasks)))
    wall = time.perf_counter() - t0
    if args.csv:
        rows.to_csv(args.csv, index=False)
    print(
        f"# coverage of the stated errors: {len(tasks)} samples, {wall:.0f} s wall on "
        f"{args.jobs} process(es), seeds {args.first_seed}–{args.first_seed + n - 1}"
    )
    print(markdown(coverage_table(rows)))
    bad = rows[rows["status"] != "ok"]
    for r in bad.itertuples():
        print(f"# {r.case} seed {r.seed}: {r.status}: {r.errors}")
    for name in ("alpha", "phi_exp"):
        col = f"{name}_withheld"
        for r in rows[rows[col].notna()].itertuples():
            print(f"# {r.case} seed {r.seed}: {name} withheld: {getattr(r, col)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
