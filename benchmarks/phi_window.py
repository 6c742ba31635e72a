"""Where one Φ describes a PLD compression: the local Φ and the mean-field window (issue 15).

    python benchmarks/phi_window.py        # ~15 s: 10 fibers x 400 beads, alpha = 2, seed 1

Prints (P_sim − P_ref)/P_self along the compression, Φ fitted in the default window
D/D0 0.1–0.4, and Φ fitted in the widest window where one Φ holds to rms ln 0.1.
"""

from __future__ import annotations

import time

from fiberlab.sim.analysis import compare_pld, fit_phi, mean_field_window, phi_profile
from fiberlab.sim.protocol import Protocol, run_compression
from fiberlab.sim.systems import pld_stack


def main():
    t0 = time.perf_counter()
    st = pld_stack(10, 400, alpha=2.0, zeta_rms=1.5, kmin=1, kmax=30, kappa=2000.0, seed=1)
    table = compare_pld(run_compression(st, Protocol(D_end_ratio=0.03, n_steps=30)), st)
    n_ok = int((table["status"] == "converged").sum())
    print(f"run {time.perf_counter() - t0:.0f} s, converged {n_ok}/{len(table)}")
    print(phi_profile(table).to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    f = fit_phi(table)
    print(f"window 0.1-0.4: Φ = {f.phi:.3f}, rms ln {f.rms_log:.3f}, {f.n_points} points")
    w = mean_field_window(table, max_rms_log=0.1)
    print("mean-field window (rms ln ≤ 0.1):", w)
    if w:
        g = fit_phi(table, d_over_d0=w)
        print(f"  Φ = {g.phi:.3f}, rms ln {g.rms_log:.3f}, {g.n_points} points")


if __name__ == "__main__":
    main()
