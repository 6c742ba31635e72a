"""Accuracy of the clamped-mode basis and of the projection (a script, not a test).

    python benchmarks/modes.py

Prints the Gram-matrix error of the first 300 modes and the projection error of a known
25-mode shape against samples per shortest wavelength, spline degree and sampling (even /
jittered), as Markdown tables.
"""

from __future__ import annotations

import time

import numpy as np

from fiberlab.modes import clamped_modes, clamped_roots, project


def gram_error(n=300, panels=300, order=40):
    x, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(0.0, 1.0, panels + 1)
    h = np.diff(edges)[:, None]
    s = (edges[:-1, None] + 0.5 * h * (x + 1)).ravel()
    wq = (0.5 * h * w).ravel()
    phi = clamped_modes(s, n)
    return float(np.max(np.abs((phi * wq) @ phi.T - np.eye(n))))


def main():
    print(f"Gram matrix of the first 300 modes: max |G − I| = {gram_error():.1e}\n")
    rng = np.random.default_rng(1)
    K, L = 25, 3.0
    a = rng.normal(size=K)
    lam = 2 * np.pi * L / clamped_roots(K)[-1]
    print("| points per shortest wavelength | sampling | spline degree | max error / max |a| "
          "| time (ms) |")
    print("|---|---|---|---|---|")
    for ppw in (10, 20, 40):
        m = int(L / lam * ppw) + 1
        for uneven in (False, True):
            x = np.linspace(0, L, m)
            if uneven:
                x[1:-1] += rng.uniform(-0.3, 0.3, m - 2) * (L / (m - 1))
                x.sort()
            z = a @ clamped_modes(x / L, K)
            for deg in (3, 5, 7):
                t = time.perf_counter()
                got = project(x, z, K + 10, spline_degree=deg)
                dt = time.perf_counter() - t
                err = max(np.abs(got[:K] - a).max(), np.abs(got[K:]).max()) / np.abs(a).max()
                print(f"| {ppw} | {'jittered' if uneven else 'even'} | {deg} | {err:.1e} "
                      f"| {dt * 1e3:.1f} |")


if __name__ == "__main__":
    main()
