"""A 10-million-row compression log read and fitted: time and peak memory.

    python benchmarks/compression_huge.py [--rows 10000000]

Writes a synthetic loading curve (``gap_mm,force_N,time_s``, from P_tot = ρ(P_ref + Φ P_self)
with 3 % log-normal and additive noise, Φ = 8), then, in a fresh process, runs what the
compression stage runs: :func:`fiberlab.compression.read_compression_ramps` and
:func:`fiberlab.compression.fit_compression` (which fits long ramps on bins equal in log D,
``MAX_FIT_POINTS``).  Reports the read and fit times, the peak resident memory
(VmHWM of /proc/self/status: ``ru_maxrss`` would carry the parent's peak across exec) and
Φ_exp against the truth.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def write_log(path: Path, rows: int):
    from fiberlab.spectra import pld_spectrum
    from fiberlab.synth.compression import synth_compression_log

    q, z = pld_spectrum(0.05, 3e-4, 3.0, 0, 149, exact_q=True)
    g, f, t, _ = synth_compression_log(
        q_per_m=q, z_m2=z, phi_exp=8.0, kappa_J_m=3e-9, fiber_count=900, Lx_m=0.06,
        Ly_m=0.012, D0_m=0.02, n_points=rows, force_noise_N=1e-4, rng=0, duration_s=1e4,
    )  # fmt: skip
    with open(path, "w", newline="") as fh:
        fh.write("gap_mm,force_N,time_s\n")
        for s in range(0, rows, 500_000):
            block = np.column_stack([g[s : s + 500_000] * 1e3, f[s : s + 500_000],
                                     t[s : s + 500_000]])  # fmt: skip
            np.savetxt(fh, block, fmt=("%.7f", "%.7g", "%.4f"), delimiter=",")


def _vm_hwm_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) / 1024


def child(path):
    from fiberlab.compression import fit_compression, read_compression_ramps, stack_geometry
    from fiberlab.spectra import pld_spectrum

    q, z = pld_spectrum(0.05, 3e-4, 3.0, 0, 149, exact_q=True)
    base = _vm_hwm_mib()
    t0 = time.perf_counter()
    ramps = read_compression_ramps(path)
    t1 = time.perf_counter()
    geo = stack_geometry(Lx_m=0.06, Ly_m=0.012, fiber_count=900)
    fit = fit_compression(ramps.loading[0], geometry=geo, q_per_m=q, z_m2=z, kappa_J_m=3e-9)
    t2 = time.perf_counter()
    peak = _vm_hwm_mib()
    print(json.dumps({"read_s": t1 - t0, "fit_s": t2 - t1, "peak_MiB": peak,
                      "after_imports_MiB": base, "phi": fit.phi_exp,
                      "phi_err": fit.phi_exp_stderr, "rows": int(ramps.loading[0].gap_m.size),
                      "notes": list(fit.notes)}))  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=10_000_000)
    ap.add_argument("--child")
    args = ap.parse_args(argv)
    if args.child:
        child(args.child)
        return
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "huge.csv"
        t0 = time.perf_counter()
        write_log(path, args.rows)
        print(f"wrote {args.rows} rows, {path.stat().st_size / 2**20:.0f} MiB, "
              f"in {time.perf_counter() - t0:.0f} s")  # fmt: skip
        out = subprocess.run([sys.executable, __file__, "--child", str(path)], capture_output=True,
                             text=True, check=True)  # fmt: skip
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"read {r['read_s']:.1f} s, fit {r['fit_s']:.1f} s, peak RSS {r['peak_MiB']:.0f} MiB "
              f"({r['after_imports_MiB']:.0f} after imports); Φ_exp = {r['phi']:.4f} ± "
              f"{r['phi_err']:.4f} (truth 8); {r['notes']}")  # fmt: skip


if __name__ == "__main__":
    main()
