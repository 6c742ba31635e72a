"""Closed-loop check of ``fiberlab design``: three targets (α = 2, 3, 4) made from known
designs, designed, and the best design's stack simulated and compared with no fit.

    python benchmarks/closed_loop.py --out closed-loop [--jobs 2] [--seeds 2] [--alphas 2 3 4]
                                     [--runs DIR] [--phi window|local|both] [--rejudge]

Each target is 20 points P(D0/D), D0/D = 1.2 … 36, tolerance 10 %, from the EOS of a known
design (L = 5 cm, ⟨ζ0²⟩^½ = 150 µm, k = 1 … 40, κ = 1e-9 N m², N = 10⁴, L_y = 2 cm) with the
shipped Φ_num(α); D0 is the first-contact gap the design's fibers have (√N d0, d0 from 16
stacks drawn with seeds 0–15, geometry only), so the compression axis is one such a stack
has.  α and κ are free.  ``fiberlab design TARGET --close-loop`` then simulates the best design
(seeds 100…, not the table's) and the table of verdicts goes to ``OUT/closed_loop.md``.

``--phi`` is the Φ model of the design (and of the known design that made the target):
``window`` one Φ_num per α, ``local`` the compression-dependent local Φ of the table's runs
(``[phi] local = true``), ``both`` runs the loop with ``local`` and judges the same simulated
stacks also against the ``window`` target (the stacks depend on the design only, which both
models recover to the truth).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fiberlab.closed_loop import LoopSettings, contact_gap_m
from fiberlab.design import PhiModel, design_pressure
from fiberlab.phi_num import phi_num

TRUE = dict(zeta_rms_m=1.5e-4, length_m=0.05, kmin=1, kmax=40, kappa_J_m=1e-9, fiber_count=1e4,
            Ly_m=0.02)  # fmt: skip
# up to 36: past the deepest simulated step (D/D0 = 0.03 of the stacks' own first contact,
# D0/D ≈ 33–34 on the design's axis), so that every step of a window can meet a target point
X = np.geomspace(1.2, 36.0, 20)
TOLERANCE = 0.1


def target_file(path: Path, alpha: float, local: bool = False) -> dict:
    """Write the target of the known design at ``alpha`` (its EOS with one Φ_num per α, or
    with the local Φ); return that design."""
    p = dict(TRUE, alpha=alpha, D0_m=1.0)
    # plain draws: the gap a stack of such fibers touches at, whatever the loop then builds
    d0 = contact_gap_m(p, LoopSettings(exact_spectrum=False), seeds=range(16)).value
    p["D0_m"] = float(np.sqrt(p["fiber_count"]) * d0)
    phi = PhiModel(local=True) if local else phi_num(alpha).value
    P = design_pressure(X, p, phi=phi)
    # α free within ±0.5, inside the α range where the model knows Φ
    a_lo, a_hi = PhiModel(local=local).alpha_range()
    lo, hi = max(a_lo, alpha - 0.5), min(a_hi, alpha + 0.5)
    path.write_text(
        f"# made by benchmarks/closed_loop.py: the design alpha = {alpha:g}, kappa = 1e-9\n"
        f"[target]\ntolerance = {TOLERANCE}\n"
        f"D0_over_D = [{', '.join(f'{v:.6g}' for v in X)}]\n"
        f"pressure = [{', '.join(f'{v:.6g}' for v in P)}]\n\n"
        f"[fibers]\nalpha = [{lo:g}, {hi:g}]\nzeta_rms = \"150 um\"\nlength = \"5 cm\"\n"
        f"kmin = 1\nkmax = 40\nkappa = [\"1e-10 N*m**2\", \"1e-8 N*m**2\"]\n\n"
        f"[stack]\nfiber_count = 10000\nD0 = \"{p['D0_m'] * 1e3:.6g} mm\"\nLy = \"2 cm\"\n"
        + f"\n[phi]\nlocal = {'true' if local else 'false'}\n"
    )  # fmt: skip
    return p


def rejudge(target: Path, design: dict, runs: Path, tolerance: float):
    """The same simulated stacks judged against the same target at another tolerance (the
    design and its runs are unchanged: no fit, no rerun)."""
    from dataclasses import replace

    from fiberlab.closed_loop import compare_loop, load_loop_runs
    from fiberlab.design import load_design

    problem = load_design(target)
    problem = replace(problem, target=replace(problem.target, tolerance=tolerance))
    big, small = load_loop_runs(runs)
    settings = LoopSettings(exact_spectrum=design["closed_loop"]["settings"]["exact_spectrum"])
    return compare_loop(problem, design["best"], big, small, settings=settings)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="closed-loop")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--alphas", type=float, nargs="+", default=[2.0, 3.0, 4.0])
    ap.add_argument("--runs", help="keep the simulations in RUNS/alpha<α> (a rerun reads them "
                    "back: --loop-runs)")  # fmt: skip
    ap.add_argument("--draws", choices=["exact", "plain"], default="exact",
                    help="fibers of the simulated stacks (--loop-draws)")
    ap.add_argument("--also", type=float, default=0.2,
                    help="also judge the same stacks at this tolerance (default 0.2)")
    ap.add_argument("--phi", choices=["window", "local", "both"], default="window",
                    help="the design's Φ model (both: run with local, also judge against the "
                    "window target)")  # fmt: skip
    ap.add_argument("--rejudge", action="store_true",
                    help="solve and simulate nothing: judge the designs already in OUT and "
                    "their kept runs (--runs) with the current code")  # fmt: skip
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for a in args.alphas:
        local = args.phi != "window"
        tgt = out / f"target_alpha{a:g}.toml"
        if args.rejudge:
            if not args.runs:
                ap.error("--rejudge needs --runs")
            doc = json.loads((out / f"alpha{a:g}" / "design.json").read_text())
            cl = rejudge(tgt, doc, Path(args.runs) / f"alpha{a:g}", TOLERANCE).to_dict()
            wall = doc["closed_loop"].get("seconds") or math.nan
            local = "local = true" in tgt.read_text()  # the kept target's own model
        else:
            target_file(tgt, a, local=local)
            t0 = time.perf_counter()
            cmd = [sys.executable, "-m", "fiberlab.cli", "design", str(tgt), "--out",
                   str(out / f"alpha{a:g}"), "--close-loop", "--loop-seeds", str(args.seeds),
                   "--jobs", str(args.jobs), "--loop-draws", args.draws]  # fmt: skip
            if args.runs:
                cmd += ["--loop-runs", str(Path(args.runs) / f"alpha{a:g}")]
            subprocess.run(cmd, check=False)  # exit 1 = the loop missed: read its verdict
            wall = time.perf_counter() - t0
            doc = json.loads((out / f"alpha{a:g}" / "design.json").read_text())
            cl = doc["closed_loop"]
        runs = Path(args.runs) / f"alpha{a:g}" if args.runs else out / f"alpha{a:g}" / \
            "closed_loop" / "runs"
        compared = "window_D0_over_D" in cl
        also = rejudge(tgt, doc, runs, args.also) if compared else None
        rows.append((a, "local" if local else "window", doc, cl, wall, also))
        if args.phi == "both" and compared:
            # the same stacks against the target the one-Φ-per-α model makes of the same design
            other = out / f"target_alpha{a:g}_window.toml"
            target_file(other, a, local=False)
            rows.append((a, "window (same stacks)", doc,
                         rejudge(other, doc, runs, TOLERANCE).to_dict(), math.nan,
                         rejudge(other, doc, runs, args.also)))  # fmt: skip
    head = ["α (true)", "Φ model", "best α", "best κ (N m²)", "window Φ_num (table)",
            "Φ of the simulated stack",
            "window D0/D", "worst vs target", "over every step (info)", "without extrapolation",
            "vs the model on the simulated fibers", "stated errors: s.e. / seeds / residual / "
            "sampling", "verdict", f"at ±{args.also:.0%}", "wall (s)"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    nan = float("nan")
    lt = np.log1p(TOLERANCE)

    def worst(v):  # tolerance units → "1.53 (15.7 %)"
        return f"{v:.2f} ({np.expm1(v * lt):.1%})" if np.isfinite(v) else "—"

    def short(ok, verdict):
        return ("meets" if ok else "within the stated errors" if "widened" in verdict
                else verdict.split(" (")[0])  # fmt: skip

    for a, model, doc, cl, wall, also in rows:
        w = cl.get("window_D0_over_D")
        # design.json writes NaN as null
        cl = {k: nan if v is None else v for k, v in cl.items()}
        cal = {k: nan if v is None else v for k, v in (cl.get("calibration") or {}).items()}
        cells = [
            f"{a:g}", model, f"{doc['best']['alpha']:.3f}", f"{doc['best']['kappa_J_m']:.3g}",
            f"{cl.get('phi', nan):.3f} ± {cl.get('phi_stderr', nan):.3f}",
            f"{cl.get('phi_sim', nan):.3f}",
            "—" if not w else f"{w[0]:.3g}–{w[1]:.3g}", worst(cl.get("dev_target", nan)),
            worst(cl.get("dev_all_steps", nan)),
            worst(cl.get("dev_without_extrapolation", nan)), worst(cl.get("dev_realised", nan)),
            " / ".join(f"{cal.get(k, nan):.1%}" if np.isfinite(cal.get(k, nan)) else "—"
                       for k in ("phi_stderr", "phi_seed_spread", "window_residual",
                                 "sampling")),
            short(cl.get("ok"), cl.get("verdict", "")),
            "—" if also is None else short(also.ok, also.verdict),
            f"{wall:.0f}" if np.isfinite(wall) else "—",
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    (out / "closed_loop.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if all(r[3].get("ok") for r in rows if not r[1].endswith("(same stacks)")) else 1


if __name__ == "__main__":
    sys.exit(main())
