"""Sweeps of compression runs (α × seeds × settings) from a SWEEP.toml file.

One task is one whole sequential D-sweep of one system realisation
(:func:`fiberlab.sim.protocol.run_compression`); it writes its own folder, so a rerun skips
finished tasks and resumes interrupted ones.  Tasks run in local processes (default) or on
a Dask cluster (``scheduler="tcp://HOST:PORT"`` or ``"local"``; needs ``dask[distributed]``,
imported only then).  Every worker runs single-threaded (NUMBA_NUM_THREADS = OMP_NUM_THREADS
= 1): the parallelism is across tasks.  Snapshots go to disk, workers return one summary row.

The file schema is documented in docs/simulations.md; unknown keys raise
:class:`fiberlab.errors.ConfigError`.
"""

from __future__ import annotations

import itertools
import os
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import fields
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ConfigError, FiberlabError
from .minimize import FireParams
from .protocol import Protocol

__all__ = ["load_sweep", "run_sweep", "run_task", "SWEEP_KEYS"]

_SYSTEM_KEYS = {
    "ref": {"kind", "n_fibers", "n_beads", "n_waves", "d0", "kappa"},
    "smd": {"kind", "n_fibers", "n_beads", "n_waves", "amplitude", "kappa", "wavelength_spread"},
    "pld": {"kind", "n_fibers", "n_beads", "alpha", "zeta_rms", "kmin", "kmax", "kappa"},
}
_PROTOCOL_KEYS = {"D_end_ratio", "n_steps", "spacing", "save_snapshots"}
_FIRE_KEYS = {f.name for f in fields(FireParams)}
_SWEEP_KEYS = {"name", "out_dir", "seeds", "jobs"}
_ANALYSIS_KEYS = {"phi_range"}
#: Allowed tables and keys of SWEEP.toml.
SWEEP_KEYS = {
    "sweep": _SWEEP_KEYS,
    "system": set().union(*_SYSTEM_KEYS.values()),
    "protocol": _PROTOCOL_KEYS,
    "fire": _FIRE_KEYS,
    "analysis": _ANALYSIS_KEYS,
}


def _as_list(v):
    return list(v) if isinstance(v, list) else [v]


def load_sweep(path) -> dict:
    """Read and validate SWEEP.toml; return the expanded task list and settings.

    Returns
    -------
    dict with ``tasks`` (list of dicts: id, system params, seed), ``protocol`` (Protocol),
    ``out_dir`` (Path), ``jobs`` (int or None), ``phi_range``, ``name``.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ConfigError("sweep file not found", path) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", path) from exc
    for table in data:
        if table not in SWEEP_KEYS:
            raise ConfigError(f"unknown table [{table}] (allowed: {sorted(SWEEP_KEYS)})", path)
        if not isinstance(data[table], dict):
            raise ConfigError(f"{table} must be a table", path)
    system = dict(data.get("system", {}))
    kind = system.get("kind")
    if kind not in _SYSTEM_KEYS:
        raise ConfigError(
            f"[system] kind must be one of {sorted(_SYSTEM_KEYS)}, got {kind!r}", path
        )
    for table, allowed in (
        ("sweep", _SWEEP_KEYS), ("system", _SYSTEM_KEYS[kind]), ("protocol", _PROTOCOL_KEYS),
        ("fire", _FIRE_KEYS), ("analysis", _ANALYSIS_KEYS),
    ):  # fmt: skip
        for key in data.get(table, {}):
            if key not in allowed:
                raise ConfigError(
                    f"unknown key {key!r} in [{table}] (allowed: {sorted(allowed)})", path
                )
    sweep = data.get("sweep", {})
    try:
        fire = FireParams(**data.get("fire", {}))
        protocol = Protocol(fire=fire, **data.get("protocol", {}))
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc), path) from exc
    seeds = _as_list(sweep.get("seeds", [0]))
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise ConfigError("[sweep] seeds must be an integer or a list of integers", path)
    if kind == "ref":
        seeds = [0]  # the ordered stack has no randomness
    axes = {k: _as_list(v) for k, v in system.items() if k != "kind"}
    for k, v in axes.items():
        if not v:
            raise ConfigError(f"[system] {k} is an empty list", path)
    names = sorted(axes)
    tasks = []
    for combo in itertools.product(*(axes[k] for k in names)):
        params = dict(zip(names, combo, strict=True))
        for seed in seeds:
            tid = kind + "".join(
                f"_{k}{params[k]:g}" if isinstance(params[k], float) else f"_{k}{params[k]}"
                for k in names
                if len(axes[k]) > 1
            )
            tid += f"_s{seed}" if kind != "ref" else ""
            tasks.append({"id": tid, "kind": kind, "params": params, "seed": seed})
    ids = [t["id"] for t in tasks]
    if len(set(ids)) != len(ids):
        raise ConfigError("sweep expands to duplicate tasks (repeated values in a list?)", path)
    phi_range = tuple(data.get("analysis", {}).get("phi_range", (0.1, 0.4)))
    if len(phi_range) != 2 or not (0 < phi_range[0] < phi_range[1] <= 1):
        raise ConfigError("[analysis] phi_range must be two increasing numbers in (0, 1]", path)
    out_dir = sweep.get("out_dir")
    name = str(sweep.get("name", path.stem))
    out_dir = (path.parent / out_dir) if out_dir else (path.parent / f"{name}-runs")
    jobs = sweep.get("jobs")
    if jobs is not None and (not isinstance(jobs, int) or jobs < 1):
        raise ConfigError("[sweep] jobs must be a positive integer", path)
    return dict(tasks=tasks, protocol=protocol, out_dir=Path(out_dir), jobs=jobs,
                phi_range=phi_range, name=name)  # fmt: skip


def _single_thread_env():
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def _warm_worker():
    """Single-thread the worker and compile (or load from the numba cache) the engine once."""
    _single_thread_env()
    from .protocol import StackModel, contact_positions
    from .systems import ref_stack

    st = ref_stack(2, 32, n_waves=2, d0=1.0, kappa=10.0)
    pos, gap = contact_positions(st)
    StackModel(st).minimize(pos, gap)
    return True


def run_task(task: dict, protocol_dict: dict, out_dir: str, phi_range=(0.1, 0.4)) -> dict:
    """Run (or read back) one task and return its summary row; safe to call in a worker."""
    _single_thread_env()
    from .analysis import compare_pld, compare_ref, compare_smd, fit_phi
    from .protocol import run_compression
    from .systems import make_stack

    params = dict(task["params"])
    if task["kind"] != "ref":
        params["seed"] = task["seed"]
    row = {"task": task["id"], "kind": task["kind"], "seed": task["seed"], **task["params"]}
    folder = Path(out_dir) / "tasks" / task["id"]
    t0 = time.perf_counter()
    try:
        stack = make_stack(task["kind"], **params)
        already = (folder / "final.npz").exists()
        run = run_compression(stack, Protocol.from_dict(protocol_dict), out_dir=folder)
    except FiberlabError as exc:
        row.update(status="error", error=str(exc), seconds=time.perf_counter() - t0)
        return row
    row.update(
        status="converged" if (run["status"] == "converged").all() else "partial",
        n_steps=len(run), n_unconverged=int((run["status"] != "converged").sum()),
        iterations=int(run["iterations"].sum()), D0=float(run["D"].iloc[0]),
        seconds=float(run["seconds"].sum()), wall_seconds=time.perf_counter() - t0,
        skipped=already, folder=str(folder),
    )  # fmt: skip
    try:
        if task["kind"] == "pld":
            table = compare_pld(run, stack)
        else:
            table = (compare_ref if task["kind"] == "ref" else compare_smd)(run, stack)
        table.insert(0, "task", task["id"])
        table.to_csv(folder / "compare.csv", index=False)
        if task["kind"] == "pld":
            fit = fit_phi(table, d_over_d0=phi_range)
            row.update(phi=fit.phi, phi_rms_log=fit.rms_log, zeta_rms=table["zeta_rms"].iloc[0])
        else:
            lin = table[(table["D_over_D0"] < 1) & (table["D_over_D0"] >= 0.3)]
            dev = np.abs(lin["ratio"] - 1)
            row["max_rel_dev"] = float(np.nanmax(dev)) if len(lin) else np.nan
    except ValueError as exc:  # the run is kept; only its comparison with theory failed
        row.update(error=f"analysis: {exc}")
    return row


class _Progress:
    def __init__(self, total, enabled):
        self.total = total
        self.done = 0
        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def update(self, label):
        self.done += 1
        if self.enabled:
            el = time.perf_counter() - self.t0
            sys.stderr.write(f"\r[{self.done}/{self.total}] {el:7.1f} s  {label[:50]:<50}")
            if self.done == self.total:
                sys.stderr.write("\n")
            sys.stderr.flush()


def _dask_client(scheduler, path):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise ConfigError(
            f"scheduler={scheduler!r} needs dask.distributed, which is not installed "
            "(pip install 'fiberlab[dask]'); leave the scheduler out to use local processes",
            path,
        ) from exc
    if scheduler == "local":
        return Client(LocalCluster(threads_per_worker=1, dashboard_address=":0"))
    return Client(scheduler)


def run_sweep(sweep_path, *, out_dir=None, jobs=None, scheduler=None, progress=True):
    """Run every task of SWEEP.toml; write ``summary.csv`` and ``summary.png``.

    Parameters
    ----------
    sweep_path : path
        The sweep file (schema in docs/simulations.md).
    out_dir : path, optional
        Output folder; default ``[sweep] out_dir`` or ``<name>-runs`` next to the file.
    jobs : int, optional
        Local worker processes; default ``[sweep] jobs`` or the CPU count (capped by the
        number of tasks).  1 runs in this process.
    scheduler : str, optional
        ``"tcp://HOST:PORT"`` of a Dask scheduler, or ``"local"`` for a local Dask cluster.
    progress : bool
        A one-line progress display on stderr (only when stderr is a terminal).

    Returns
    -------
    DataFrame: one summary row per task (task, kind, seed, the system parameters, status,
    n_unconverged steps, total FIRE iterations, D0 (σ), seconds (minimisation time of the
    run, also when read back), wall_seconds (this call), skipped, folder, and phi,
    phi_rms_log, zeta_rms for PLD or max_rel_dev (largest |P/P_theory − 1| for
    0.3 ≤ D/D0 < 1) for ref/SMD; ``error`` holds the reason of a failed task).
    """
    cfg = load_sweep(sweep_path)
    out = Path(out_dir) if out_dir is not None else cfg["out_dir"]
    out.mkdir(parents=True, exist_ok=True)
    tasks = cfg["tasks"]
    proto = cfg["protocol"].to_dict()
    bar = _Progress(len(tasks), progress)
    rows = []
    if scheduler is not None:
        client = _dask_client(scheduler, sweep_path)
        try:
            client.run(_warm_worker)
            futures = [
                client.submit(run_task, t, proto, str(out), cfg["phi_range"], pure=False)
                for t in tasks
            ]
            from dask.distributed import as_completed as dask_completed

            for fut in dask_completed(futures):
                rows.append(fut.result())
                bar.update(rows[-1]["task"])
        finally:
            client.close()
    else:
        n_jobs = jobs or cfg["jobs"] or os.cpu_count() or 1
        n_jobs = max(1, min(int(n_jobs), len(tasks)))
        if n_jobs == 1:
            for t in tasks:
                rows.append(run_task(t, proto, str(out), cfg["phi_range"]))
                bar.update(t["id"])
        else:
            saved = {v: os.environ.get(v) for v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
            _single_thread_env()  # inherited by the workers at start
            try:
                import multiprocessing as mp

                ctx = mp.get_context("spawn")
                with ProcessPoolExecutor(n_jobs, mp_context=ctx, initializer=_warm_worker) as pool:
                    futs = [pool.submit(run_task, t, proto, str(out), cfg["phi_range"])
                            for t in tasks]  # fmt: skip
                    for fut in as_completed(futs):
                        rows.append(fut.result())
                        bar.update(rows[-1]["task"])
            finally:
                for v, val in saved.items():
                    if val is None:
                        os.environ.pop(v, None)
                    else:
                        os.environ[v] = val
    order = {t["id"]: i for i, t in enumerate(tasks)}
    summary = pd.DataFrame(rows).sort_values("task", key=lambda s: s.map(order))
    summary = summary.reset_index(drop=True)
    summary.to_csv(out / "summary.csv", index=False)
    _summary_figure(summary, out / "summary.png")
    return summary


def _summary_figure(summary: pd.DataFrame, path: Path):
    """Stress curves of every task (and Φ_num vs α for PLD sweeps) as one PNG page."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    has_phi = "phi" in summary and summary["phi"].notna().any() and "alpha" in summary
    fig, axes = plt.subplots(1, 2 if has_phi else 1, figsize=(10 if has_phi else 5.5, 4.2),
                             squeeze=False)  # fmt: skip
    ax = axes[0, 0]
    for _, row in summary.iterrows():
        f = Path(str(row.get("folder", ""))) / "compare.csv"
        if row.get("status") == "error" or not f.exists():
            continue
        t = pd.read_csv(f)
        t = t[t["P2d"] > 0]
        ax.loglog(1.0 / t["D_over_D0"], t["P2d"], ".-", lw=0.8, ms=3, label=row["task"])
    ax.set_xlabel("D0/D")
    ax.set_ylabel("P$^{(2d)}$ (ε/σ²)")
    if len(summary) <= 12 and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=6)
    if has_phi:
        g = summary.groupby("alpha")["phi"]
        m, s, n = g.mean(), g.std(ddof=1), g.count()
        axes[0, 1].errorbar(m.index, m.values, yerr=(s / np.sqrt(n)).fillna(0).values,
                            fmt="o", capsize=3)  # fmt: skip
        axes[0, 1].set_xlabel("α")
        axes[0, 1].set_ylabel("Φ_num (mean ± s.e. over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
