"""Synthetic stress-relaxation logs with known law and parameters."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..relaxation import log_law, stretched_exponential

__all__ = ["synth_relaxation", "write_relaxation_csv"]


def synth_relaxation(
    *,
    law="stretched exponential",
    params=None,
    force0_N=10.0,
    duration_s=36000.0,
    n_points=300,
    noise=0.002,
    rng=None,
):
    """(time_s, force_N) of a held stack: log-spaced times from 0.1 s, relative noise."""
    rng = np.random.default_rng(rng)
    t = np.concatenate([[0.0], np.geomspace(0.1, duration_s, n_points - 1)])
    if law == "logarithmic":
        p = params or {"a": 0.04, "tau": 2.0}
        y = log_law(t, **p)
    else:
        p = params or {"p_inf": 0.45, "tau": 3000.0, "beta": 0.35}
        y = stretched_exponential(t, **p)
    f = force0_N * y * (1 + noise * rng.standard_normal(t.size))
    f[0] = force0_N
    return t, f


def write_relaxation_csv(path, time_s, force_N):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = "\n".join(f"{t:.6g},{f:.8g}" for t, f in zip(time_s, force_N, strict=True))
    path.write_text("time_s,force_N\n" + rows + "\n", encoding="utf-8")
    return path
