"""Calibration of the Φ_exp (and D0) fit on synthetic compression logs with known truth.

    python benchmarks/compression.py [--n 12]

Prints the mean and scatter of the fitted Φ_exp and D0 over independent noisy logs next to the
median error the fit reports, with D0 fitted and with D0 given.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from fiberlab.compression import fit_compression, read_compression_log, stack_geometry
from fiberlab.spectra import pld_spectrum
from fiberlab.synth.compression import synth_compression_log, write_compression_csv


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=12)
    args = ap.parse_args(argv)
    q, z = pld_spectrum(0.05, 3e-4, 3.0, 0, 149, exact_q=True)
    stack = dict(kappa_J_m=3e-9, fiber_count=900, Lx_m=0.06, Ly_m=0.012, D0_m=0.02)
    geo = stack_geometry(Lx_m=0.06, Ly_m=0.012, fiber_count=900)
    rows = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.n):
            g, f, t, _ = synth_compression_log(
                q_per_m=q, z_m2=z, phi_exp=8.0, rng=seed, force_noise_N=1e-4, **stack
            )
            p = write_compression_csv(Path(tmp) / f"{seed}.csv", g, f, t)
            log = read_compression_log(p)
            for fitted in (True, False):
                r = fit_compression(
                    log,
                    geometry=geo,
                    q_per_m=q,
                    z_m2=z,
                    kappa_J_m=3e-9,
                    D0_m=None if fitted else 0.02,
                )
                rows[fitted].append((r.phi_exp, r.phi_exp_stderr, r.D0_m, r.D0_stderr_m))
    print(f"truth: Φ_exp = 8, D0 = 20 mm; {args.n} logs (3 % relative + 1e-4 N additive noise)\n")
    print(
        "| D0 | mean Φ | sd Φ | median reported σ_Φ | mean D0 (mm) | sd D0 (mm) "
        "| median reported σ_D0 (mm) |"
    )
    print("|---|---|---|---|---|---|---|")
    for fitted in (True, False):
        a = np.array(rows[fitted])
        print(
            f"| {'fitted' if fitted else 'given'} | {a[:, 0].mean():.3f} | {a[:, 0].std():.3f} "
            f"| {np.median(a[:, 1]):.3f} | {a[:, 2].mean() * 1e3:.2f} | "
            f"{a[:, 2].std() * 1e3:.2f} | {np.median(a[:, 3]) * 1e3:.2f} |"
        )


if __name__ == "__main__":
    main()
