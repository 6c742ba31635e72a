"""``fiberlab`` command line: run (the main job), simulate, design, synth-demo.

Thin on purpose: parse, call the library, print one line per problem.  Exit codes: 0 every
sample ``ok``, 1 some sample ``partial`` or ``failed`` (the others are still reported), 2 a
usage error found before any analysis (bad folder, ``--out``, ``--scheduler``, sample or
sweep file), 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
import threading
from pathlib import Path

from . import __version__
from .errors import FiberlabError, UsageError
from .text import one_line, printable

__all__ = ["main"]


def _say(text, err=False):
    """One line on the terminal: a file name cannot break it, forge a line or recolour it."""
    print(printable(text), file=sys.stderr if err else sys.stdout)


def _sample_line(r) -> str:
    """The headline of one sample: its status, Φ_exp, α and κ, each with its error.

    Values are written as the report writes them (:func:`fiberlab.report.format.format_pm`);
    α carries its verdict when that is not "ok", and a withheld α is said (it is not only
    among the warnings), with the intrinsic α when that one is a result; a Φ_exp outside the
    small-slope model is marked flagged.  A κ copied from sample.toml is not a measurement:
    not shown.
    """
    from .report.format import format_pm

    v = r.values
    parts = [f"{r.name}: {r.status}"]
    if v.get("phi_exp") is not None:
        flagged = " (flagged: small-slope model)" if v.get("phi_exp_model_flag") else ""
        parts.append(f"Φ_exp = {format_pm(v['phi_exp'], v.get('phi_exp_stderr'))}{flagged}")
    verdict = v.get("alpha_verdict")
    if v.get("alpha") is not None:
        alpha = f"α = {format_pm(v['alpha'], v.get('alpha_stderr'))}"
        parts.append(alpha if verdict in (None, "ok") else f"{alpha} ({verdict})")
    elif v.get("alpha_withheld") or verdict not in (None, "ok"):
        parts.append(f"α {verdict if verdict not in (None, 'ok') else 'withheld'}")
        if v.get("alpha_intrinsic") is not None:  # the tangent-angle spectrum's, when it is one
            parts.append(f"α intrinsic = "
                         f"{format_pm(v['alpha_intrinsic'], v.get('alpha_intrinsic_stderr'))}")
    if v.get("kappa_J_m") is not None and v.get("kappa_source") != "config":
        parts.append(f"κ = {format_pm(v['kappa_J_m'], v.get('kappa_stderr_J_m'))} J·m")
    return "  ".join(parts)


def _print_sample(r):
    _say(_sample_line(r))
    for path, msg in r.errors.items():
        _say(f"  error: {path}: {msg}", err=True)
    for w in r.warnings:
        _say(f"  warning: {w}", err=True)
    for stage, why in r.skipped.items():
        _say(f"  skipped {stage}: {why}")
    for path, why in r.not_used.items():
        _say(f"  not used: {path}: {why}")


def _cmd_run(args) -> int:
    from .outputs import OutputFolder, write_experiment
    from .parallel import check_scheduler
    from .pipeline import find_samples, run_experiment
    from .progress import ProgressBar

    experiment = Path(args.experiment)
    # every argument is checked before any analysis: a bad --out or --scheduler costs nothing
    find_samples(experiment)
    out_path = args.out if args.out is not None else Path("reports") / experiment.resolve().name
    out = OutputFolder(out_path, protect=[experiment], version=__version__)
    scheduler = check_scheduler(args.scheduler)
    out.reserve()
    try:
        for stale in out.removed_stale:
            _say(f"removed {stale}, left by an interrupted run", err=True)
        show = sys.stderr.isatty() and not args.quiet
        results, notes = run_experiment(
            experiment,
            quality=args.quality,
            jobs=args.jobs,
            scheduler=scheduler,
            progress=ProgressBar(unit="stage", enabled=show),
            debug=args.debug,
        )
        settings = {"quality": args.quality, "jobs": args.jobs, "scheduler": scheduler}
        write_experiment(
            results,
            out_dir=out,
            title=f"fiberlab report: {experiment.resolve().name}",
            command=" ".join(shlex.quote(a) for a in sys.argv),
            settings=settings,
            notes=notes,
            version=__version__,
            pdf=not args.no_pdf,
        )
    finally:
        out.abort()  # nothing left to remove once committed
    for r in results:
        _print_sample(r)
    for n in notes:
        _say(n)
    _say(f"report: {out.target / 'report.html'}")
    return 0 if all(r.status == "ok" for r in results) else 1


def _cmd_simulate(args) -> int:
    from .sim.sweep import run_sweep

    summary = run_sweep(
        args.sweep,
        out_dir=args.out,
        jobs=args.jobs,
        scheduler=args.scheduler,
        progress=sys.stderr.isatty() and not args.quiet,
    )
    print(summary.to_string(index=False))
    # 0: every task converged; 1: some task ended in error or with unconverged steps (the
    # others are kept and summarised); 2 (refusals before any task ran) comes from main()
    bad = summary[summary["status"] != "converged"]
    for _, row in bad.iterrows():
        why = row.get("error")
        if not isinstance(why, str):
            why = f"{int(row.get('n_unconverged', 0))} step(s) reached max_iter"
        print(f"  {row['status']}: {row['task']}: {why}", file=sys.stderr)
    if "error" in summary:
        for _, row in summary[summary["status"] == "converged"].iterrows():
            if isinstance(row["error"], str):
                print(f"  note: {row['task']}: {row['error']}", file=sys.stderr)
    if len(bad):
        print(f"{len(bad)} of {len(summary)} tasks did not converge", file=sys.stderr)
    return 1 if len(bad) else 0


def _cmd_design(args) -> int:
    import json

    from .design import load_design, solve_design
    from .outputs import OutputFolder, atomic_write_file, to_jsonable
    from .report.design import corner_figure, eos_figure, render_design_html

    if args.from_results is not None:
        return _cmd_what_if(args)
    if args.target is None:
        raise UsageError("give a TARGET.toml, or --from results.json --sample NAME --change …")
    if args.change:
        raise UsageError("--change goes with --from (a what-if from a measured sample)")
    target = Path(args.target)
    if (args.calibration is None) != (args.sample is None):
        raise UsageError("--calibration and --sample go together")
    loop_settings = _loop_settings(args) if args.close_loop else None
    problem = load_design(target, calibration=args.calibration, sample=args.sample)
    out_path = args.out if args.out is not None else target.with_name(target.stem + "-design")
    if args.loop_runs is not None:
        a, b = Path(args.loop_runs).resolve(), Path(out_path).resolve()
        if a == b or b in a.parents or a in b.parents:
            raise UsageError("--loop-runs must lie outside the output folder (the output "
                             "folder is replaced as a whole)")  # fmt: skip
    out = OutputFolder(out_path, protect=[target], version=__version__)
    out.reserve()
    try:
        res = solve_design(problem, n_samples=args.samples, seed=args.seed)
        tmp = out.tmp
        summary = dict(res.to_dict(), target=str(target), command=" ".join(sys.argv),
                       fiberlab_version=__version__)  # fmt: skip
        res.samples.to_csv(tmp / "samples.csv", index=False)
        loop = loop_text = loop_png = None
        if loop_settings is not None and res.feasible:
            try:
                loop, loop_text, loop_png = _close_loop(problem, res, loop_settings, tmp, args)
                summary["closed_loop"] = loop.to_dict()
            except FiberlabError as exc:  # the design is kept; only its check failed
                loop_text = f"closed loop failed: {one_line(str(exc))}"
                summary["closed_loop"] = {"verdict": loop_text, "ok": False}
        elif loop_settings is not None:
            loop_text = "closed loop not run: no feasible design to simulate"
            summary["closed_loop"] = {"verdict": loop_text, "ok": False}
        atomic_write_file(tmp / "design.json", lambda t: Path(t).write_text(
            json.dumps(to_jsonable(summary), indent=1), encoding="utf-8"))  # fmt: skip
        simulated = None if loop is None or not len(loop.mean) else (
            loop.mean["x"], loop.mean["P_sim_Pa"])  # fmt: skip
        eos_figure(problem, res, simulated=simulated).savefig(tmp / "eos.png", dpi=120)
        if len(problem.free) > 1:
            corner_figure(problem, res).savefig(tmp / "corner.png", dpi=110)
        page = render_design_html(problem, res, title=f"fiberlab design: {target.name}",
                                  provenance=summary["command"], loop=loop_text,
                                  loop_figure=loop_png)  # fmt: skip
        (tmp / "design.html").write_text(page, encoding="utf-8")
        out.commit()
    finally:
        out.abort()
    _say(f"{'feasible' if res.feasible else 'no feasible design'}: best misfit "
         f"{res.best_misfit:.3g} (≤ 1 meets every target item); {res.evaluations} EOS "
         f"evaluations, {res.seconds:.1f} s")  # fmt: skip
    for name, (lo, hi) in res.ranges.items():
        _say(f"  {name}: best {res.best[name]:.4g}, feasible {lo:.4g} – {hi:.4g}")
    for d in res.degenerate:
        _say(f"  not pinned by the target: {d['exponents']} (sensitivity {d['sensitivity']:.2g})")
    for t in res.tradeoffs:
        _say(f"  trade-off along {t['direction']} ({t['extent']:.0%} of the bounds)")
    if loop_text is not None:
        _say(f"closed loop: {loop_text.splitlines()[0]}")
    _say(f"design page: {out.target / 'design.html'}")
    return 0 if res.feasible and (loop_settings is None or (loop is not None and loop.ok)) else 1


def _loop_settings(args):
    from .closed_loop import LoopSettings

    try:
        return LoopSettings(n_fibers=args.loop_fibers, n_beads=args.loop_beads,
                            seeds=tuple(range(100, 100 + args.loop_seeds)),
                            exact_spectrum=args.loop_draws == "exact")  # fmt: skip
    except ValueError as exc:
        raise UsageError(f"--loop-beads/--loop-fibers: {exc}") from None


def _close_loop(problem, res, settings, tmp, args):
    """Simulate the best design into ``tmp/closed_loop``; (result, page text, figure PNG)."""
    from .closed_loop import run_closed_loop
    from .report.design import closed_loop_figure
    from .report.model import _png

    folder = tmp / "closed_loop"
    n = len(settings.seeds)
    _say(f"closed loop: simulating the best design ({n} stack{'s' if n > 1 else ''} of "
         f"{settings.n_fibers} × {settings.n_beads} beads"
         f"{' and their half-size copies' if settings.extrapolate else ''}) …")  # fmt: skip
    loop = run_closed_loop(problem, res.best, folder, settings=settings, jobs=args.jobs,
                           progress=sys.stderr.isatty(), runs_dir=args.loop_runs)  # fmt: skip
    loop.runs.to_csv(folder / "runs.csv", index=False)
    loop.mean.to_csv(folder / "mean.csv", index=False)
    fig = closed_loop_figure(problem, loop)
    fig.savefig(folder / "closed_loop.png", dpi=120)
    cal = loop.calibration
    own = [f"±{v:.1%} of the stress from {what}" for v, what in (
        (cal["phi_stderr"], "its standard error"),
        (cal["phi_seed_spread"], f"the table's seed spread (mean of {n} stack"
                                 f"{'s' if n > 1 else ''})"),
        (cal["window_residual"], "the residual of one Φ over a window (the table's rms ln P)"),
        (cal["sampling"], f"the spectrum of the {n * settings.n_fibers} simulated fibers"),
    ) if v == v]  # fmt: skip
    how = (f"extrapolated to infinite bead resolution with their half-size copies (without "
           f"it: worst {loop.dev_big:.2f} tolerance units)") if settings.extrapolate else (
           "not extrapolated (bead-limited)")  # fmt: skip
    text = (f"{loop.verdict}. The simulated stack: {n} seed{'s' if n > 1 else ''} "
            f"({', '.join(map(str, settings.seeds))}) of {settings.n_fibers} fibers × "
            f"{settings.n_beads} beads, {how}; against the design's model applied to the "
            f"simulated fibers' own spectrum, worst {loop.dev_realised:.2f} tolerance units. "
            f"The prediction uses {_loop_phi_text(problem, loop)}"
            f"{', whose own errors are ' + '; '.join(own) if own else ''}; "
            f"{loop.seconds:.0f} s.")  # fmt: skip
    for f in loop.features.itertuples():
        text += (f" Feature {f.kind} at {f.at:.4g}: simulated {f.simulated:.4g} against "
                 f"{f.target:.4g} ({f.dev:.2f} tolerance units)." if f.dev == f.dev else
                 f" Feature {f.kind} at {f.at:.4g}: not measured ({f.note}).")  # fmt: skip
    if loop.notes:
        text += " Notes: " + "; ".join(loop.notes) + "."
    return loop, text, _png(fig)


def _loop_phi_text(problem, loop) -> str:
    if not problem.phi.local:
        return f"Φ = {loop.phi}"
    m = loop.mean[loop.mean["in_window"]] if len(loop.mean) else loop.mean
    if not len(m):
        return "the local Φ of the table's runs"
    return (f"the local Φ of the table's runs, {m['phi_design'].min():.3g}–"
            f"{m['phi_design'].max():.3g} over the window")  # fmt: skip


def _parse_changes(items) -> dict:
    """``--change KEY=VALUE`` items → {key: SI value}; a length or κ needs its unit."""
    import math

    from .config import parse_quantity
    from .design import WHAT_IF_KEYS

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or key not in WHAT_IF_KEYS:
            raise UsageError(f"--change {item!r}: expected KEY=VALUE with KEY one of "
                             f"{sorted(WHAT_IF_KEYS)}")  # fmt: skip
        unit = WHAT_IF_KEYS[key]
        if unit:
            out[key] = parse_quantity(value, unit, where=f"--change {key}")
            continue
        try:
            number = float(value)
        except ValueError:
            raise UsageError(f"--change {item!r}: {key} is a number") from None
        if not math.isfinite(number) or number <= 0:
            raise UsageError(f"--change {item!r}: {key} must be a positive number")
        out[key] = number
    return out


def _cmd_what_if(args) -> int:
    import json

    from .design import what_if
    from .outputs import OutputFolder, to_jsonable
    from .report.design import what_if_figure

    if args.sample is None:
        raise UsageError("--from needs --sample NAME")
    changes = _parse_changes(args.change or [])
    if not changes:
        raise UsageError("--from needs at least one --change KEY=VALUE")
    src = Path(args.from_results)
    res = what_if(src, args.sample, changes, seed=args.seed)
    # beside the report folder, not in it: that folder is fiberlab run's, guarded by its manifest
    default = src.resolve().parent
    out_path = args.out if args.out is not None else default.with_name(
        f"{default.name}-what-if-{args.sample}")  # fmt: skip
    out = OutputFolder(out_path, protect=[src.parent], version=__version__)
    out.reserve()
    try:
        tmp = out.tmp
        doc = dict(res.to_dict(), results=str(src), command=" ".join(sys.argv),
                   fiberlab_version=__version__)  # fmt: skip
        (tmp / "whatif.json").write_text(json.dumps(to_jsonable(doc), indent=1), encoding="utf-8")
        res.table.to_csv(tmp / "whatif.csv", index=False)
        what_if_figure(res).savefig(tmp / "whatif.png", dpi=120)
        out.commit()
    finally:
        out.abort()
    t = res.table
    for x0 in (1.5, 2.0, 3.0):
        if t["D0_over_D"].max() >= x0:
            i = int((t["D0_over_D"] - x0).abs().idxmin())
            r = t.loc[i]
            band = f"16–84 %: {r['ratio_lo']:.3g}–{r['ratio_hi']:.3g}"
            _say(f"  D0/D = {r['D0_over_D']:.3g}: P {r['P_base_Pa']:.4g} → {r['P_new_Pa']:.4g} "
                 f"Pa (× {r['ratio']:.3g}, {band})")  # fmt: skip
    for n in res.notes:
        _say(f"  note: {n}")
    _say(f"what-if: {out.target / 'whatif.png'}")
    return 0


def _cmd_synth_demo(args) -> int:
    from .outputs import OutputFolder
    from .synth.demo import make_demo

    # written as a report is (docs/safety.md): built in a hidden folder and swapped into
    # place, replacing only a folder fiberlab wrote, never a folder of the user's files
    try:
        out = OutputFolder(args.out, version=__version__)
        out.reserve()
        try:
            # made under the folder's own name, which its README quotes, then moved up
            made = make_demo(out.tmp / out.target.name, seed=args.seed)
            for entry in sorted(made.iterdir()):
                entry.rename(out.tmp / entry.name)
            made.rmdir()
            out.commit()
        finally:
            out.abort()
    except UsageError as exc:  # the folder is the positional OUT here, not an --out option
        reason = exc.reason
        raise UsageError("OUT " + reason[6:] if reason.startswith("--out ") else reason) from None
    _say(f"demo experiment written to {out.target}")
    return 0


def _at_least(lowest: int):
    """An argparse type: a whole number ≥ ``lowest`` (a bad one is a one-line usage error)."""

    def whole_number(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < lowest:
            raise argparse.ArgumentTypeError(f"must be >= {lowest}, got {value}")
        return value

    return whole_number


class _Parser(argparse.ArgumentParser):
    """A usage mistake is one line and exit status 2: the message and where to read more,
    instead of the whole usage block."""

    def error(self, message):
        line = f"{self.prog}: error: {one_line(message, 400)} (see {self.prog} --help)"
        self.exit(2, printable(line) + "\n")


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Epilogs (the examples) kept as written; each option's default shown after its help.
    An option without one (None, an off flag) says in its help what happens instead."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default is None or action.default is False:
            return text
        if action.default == argparse.SUPPRESS:
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return f"{text} (default: %(default)s)"
        return text


def _subcommand(sub, name, common, *, help):
    """A subcommand whose --help ends with its :data:`EXAMPLES`."""
    parser = sub.add_parser(
        name,
        parents=[common],
        help=help,
        description=help[0].upper() + help[1:] + ".",
        epilog="examples:\n" + "\n".join(f"  {line}" for line in EXAMPLES[name]),
        formatter_class=_HelpFormatter,
    )
    parser.set_defaults(parser=parser)  # main() names it in an unrecognized-argument error
    return parser


#: Each subcommand's examples (``fiberlab CMD --help``); tests/test_cli_help.py parses every
#: one, so an example cannot drift from the options.
EXAMPLES = {
    "run": [
        "fiberlab run sample_images                 # the demo: report in reports/sample_images/",
        "fiberlab run EXPERIMENT --out reports/mine --quality fast --jobs 2",
        "fiberlab run EXPERIMENT/PP1 --no-pdf       # one sample folder (it holds sample.toml)",
        "fiberlab run EXPERIMENT --scheduler tcp://10.0.0.5:8786   # on a Dask cluster",
    ],
    "simulate": [
        "fiberlab simulate SWEEP.toml --jobs 2      # summary.csv and summary.png",
        "fiberlab simulate SWEEP.toml --out runs    # again later: finished tasks are kept",
        "fiberlab simulate SWEEP.toml --scheduler local --quiet",
    ],
    "design": [
        "fiberlab design TARGET.toml --out DIR      # the feasible set and design.html",
        "fiberlab design TARGET.toml --close-loop   # ... and simulate the best design (minutes)",
        "fiberlab design TARGET.toml --calibration reports/mine/results.json --sample PP1",
        "fiberlab design --from reports/mine/results.json --sample PP1 --change alpha=2.2",
        "fiberlab design --from reports/mine/results.json --sample PP1 --change 'D0=1 cm'",
    ],
    "synth-demo": [
        "fiberlab synth-demo demo                   # then: fiberlab run demo",
        "fiberlab synth-demo demo-7 --seed 7        # another draw of the same three samples",
    ],
}


def build_parser():
    """The ``fiberlab`` argument parser: every argument has its help, and every subcommand
    its examples (``fiberlab CMD --help``)."""
    ap = _Parser(
        prog="fiberlab",
        description="Fiber shapes → equation of state "
        "of fiber stacks: image analysis, mechanics, compression fits.",
        epilog="`fiberlab COMMAND --help` gives a command's options and examples.\n\n"
        "exit status: 0 every sample ok; 1 some sample partial or failed (all are reported);\n"
        "2 a usage error found before any analysis; 130 interrupted; 143 terminated.",
        formatter_class=_HelpFormatter,
    )
    ap.add_argument("--version", action="version", version=f"fiberlab {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--debug", action="store_true", help="raise errors with their traceback, not one line"
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_run(sub, common)
    _add_simulate(sub, common)
    _add_design(sub, common)
    _add_synth_demo(sub, common)
    return ap


def _add_run(sub, common):
    run = _subcommand(sub, "run", common, help="analyse an experiment folder and write the report")
    run.add_argument(
        "experiment",
        metavar="EXPERIMENT",
        help="folder of sample folders (each with a sample.toml), or one sample folder",
    )
    run.add_argument(
        "--out",
        metavar="DIR",
        help="output folder: new, empty, or a report fiberlab wrote "
        "(default: reports/<experiment name>)",
    )
    run.add_argument(
        "--quality",
        choices=("fast", "standard", "precise"),
        default="standard",
        help="numerics preset of every stage: refinement passes, bootstrap resamples, P_self "
        "quadrature (what each costs and buys: docs/benchmarks.md)",
    )
    run.add_argument(
        "--jobs",
        type=_at_least(1),
        default=1,
        metavar="N",
        help="samples analysed in parallel processes",
    )
    run.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="'local' or tcp://HOST:PORT: run the samples on Dask "
        '(pip install ".[dask]"; default: local processes, see --jobs)',
    )
    run.add_argument("--no-pdf", action="store_true", help="skip report.pdf")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)


def _add_simulate(sub, common):
    sim = _subcommand(
        sub, "simulate", common, help="run a bead-spring simulation sweep (SWEEP.toml)"
    )
    sim.add_argument(
        "sweep",
        metavar="SWEEP.toml",
        help="sweep file: systems × seeds × settings (schema in docs/simulations.md)",
    )
    sim.add_argument(
        "--out",
        metavar="DIR",
        help="output folder, added to and resumed, never replaced "
        "(default: [sweep] out_dir, else <name>-runs next to the sweep file)",
    )
    sim.add_argument(
        "--jobs",
        type=_at_least(1),
        default=None,
        metavar="N",
        help="local worker processes (default: [sweep] jobs, else the CPU count, capped by "
        "the tasks and the memory; 1 runs in this process)",
    )
    sim.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="'local' or tcp://HOST:PORT: run the tasks on Dask "
        "(default: local processes, see --jobs)",
    )
    sim.add_argument("--quiet", action="store_true", help="no progress line")
    sim.set_defaults(func=_cmd_simulate)


def _add_design(sub, common):
    des = _subcommand(
        sub,
        "design",
        common,
        help="find the fiber populations whose stack EOS meets a target (TARGET.toml)",
    )
    des.add_argument(
        "target",
        nargs="?",
        metavar="TARGET.toml",
        help="target file, docs/design.md (not with --from)",
    )
    des.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default: <target>-design next to it; with --from: "
        "<report>-what-if-<sample> beside the report)",
    )
    des.add_argument(
        "--calibration", metavar="RESULTS", help="results.json of fiberlab run: Φ from a sample"
    )
    des.add_argument(
        "--sample",
        metavar="NAME",
        help="the sample of --calibration (or --from) whose values are used",
    )
    des.add_argument(
        "--samples",
        type=_at_least(16),
        default=512,
        metavar="N",
        help="Sobol points per round",
    )
    des.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="N",
        help="seed of the Sobol points and of the what-if's error bands",
    )
    des.add_argument(
        "--from",
        dest="from_results",
        metavar="RESULTS",
        help="what-if: a results.json of fiberlab run (with --sample, --change)",
    )
    des.add_argument(
        "--change",
        action="append",
        metavar="KEY=VALUE",
        help="what-if change: alpha=2.2, zeta_rms='50 um', kappa='2e-9 N*m**2', "
        "fiber_count=2000, D0='1 cm', phi=1.0 (repeatable)",
    )
    des.add_argument(
        "--close-loop",
        action="store_true",
        help="simulate the best design's stack and compare it with the target "
        "(minutes: 2 stacks of 20 × 1000 beads and their copies by default)",
    )
    des.add_argument(
        "--loop-seeds",
        type=_at_least(1),
        default=2,
        metavar="N",
        help="stacks simulated (seeds 100…)",
    )
    des.add_argument(
        "--loop-beads", type=int, default=1000, metavar="N", help="beads per simulated fiber"
    )
    des.add_argument(
        "--loop-fibers", type=int, default=20, metavar="N", help="layers of the simulated stack"
    )
    des.add_argument(
        "--loop-draws",
        choices=["exact", "plain"],
        default="exact",
        help="closed-loop fibers: exact realises the design spectrum exactly, plain "
        "draws them at random from it",
    )
    des.add_argument(
        "--loop-runs",
        metavar="DIR",
        help="keep the closed-loop simulations in DIR, not in the output folder: "
        "a rerun of the same design reads them back",
    )
    des.add_argument(
        "--jobs",
        type=_at_least(1),
        default=None,
        metavar="N",
        help="simulation processes of --close-loop (default: the CPU count, capped by the "
        "tasks and the memory)",
    )
    des.set_defaults(func=_cmd_design)


def _add_synth_demo(sub, common):
    demo = _subcommand(
        sub,
        "synth-demo",
        common,
        help="write the synthetic demo experiment (three samples with their truth) "
        "into a new folder",
    )
    demo.add_argument(
        "out",
        metavar="OUT",
        help="folder to write: new, empty, or one synth-demo wrote (a folder of other "
        "files is refused)",
    )
    demo.add_argument(
        "--seed",
        type=int,
        default=2026,
        metavar="N",
        help="random seed of the photos, recordings and logs (the committed "
        "sample_images/ is seed 2026)",
    )
    demo.set_defaults(func=_cmd_synth_demo)


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: temporary outputs are removed on the way out."""


def _on_sigterm(signum, frame):
    raise Terminated()


def main(argv=None) -> int:
    ap = build_parser()
    args, extra = ap.parse_known_args(argv)
    if extra:  # said by the subcommand, whose --help lists what it takes
        getattr(args, "parser", ap).error(f"unrecognized arguments: {' '.join(extra)}")
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return args.func(args)
    except FiberlabError as exc:
        if args.debug:
            raise
        _say(f"error: {' '.join(str(exc).split())}", err=True)
        return 2
    except Terminated:
        print("terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
