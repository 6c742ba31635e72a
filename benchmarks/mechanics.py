"""Benchmark of the single-fiber mechanics estimators (issue 4).

    python benchmarks/mechanics.py [--quick] [--update-docs]

1. f0 from a damped-sinusoid fit against the Cramér–Rao bound, over noise levels and
   damping ratios, next to the plain FFT-peak estimate;
2. f0 from synthetic 200 fps videos through the tip tracker;
3. κ and μ0 from the stretching fit, diagonal (published) law against the exact small-slope
   matrix law, on data from the independent discrete elastica of
   fiberlab/synth/elastica.py (exact geometry, truth known);
4. wall time of one fit of each kind.

Prints Markdown tables; ``--update-docs`` also writes them into docs/mechanics.md between
the ``<!-- bench:start -->`` and ``<!-- bench:end -->`` markers.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from fiberlab.io.video import track_tip
from fiberlab.oscillation import (
    f0_cramer_rao_bound,
    fft_peak_frequency,
    fit_damped_sinusoid,
)
from fiberlab.stretching import ReferenceShape, fit_stretching
from fiberlab.synth.elastica import DiscreteElastica
from fiberlab.synth.recordings import (
    oscillation_trace,
    random_reference_shape,
    write_oscillation_video,
)

ROOT = Path(__file__).resolve().parents[1]


def bench_f0(n_runs):
    rows = []
    f0, periods, fs = 7.0, 12.0, 500.0
    for zeta in (0.01, 0.05):
        for noise in (0.01, 0.02, 0.05, 0.10):
            fit_e, fft_e, rep = [], [], []
            for seed in range(n_runs):
                tr = oscillation_trace(
                    f0_Hz=f0,
                    damping_ratio=zeta,
                    n_periods=periods,
                    sample_rate_Hz=fs,
                    noise_fraction=noise,
                    seed=seed,
                    phase_rad=0.5,
                )
                fit = fit_damped_sinusoid(tr.time_s, tr.position_m)
                fit_e.append(fit.f0_Hz / f0 - 1)
                rep.append(fit.f0_stderr_Hz / f0)
                fft_e.append(fft_peak_frequency(tr.time_s, tr.position_m) / f0 - 1)
            crb = (
                f0_cramer_rao_bound(
                    tr.time_s,
                    frequency_Hz=tr.fd_Hz,
                    decay_rate_per_s=tr.decay_rate_per_s,
                    amplitude=tr.amplitude_m,
                    noise_sd=tr.noise_sd_m,
                    phase_rad=0.5,
                )
                / f0
            )
            fit_e, fft_e = np.array(fit_e), np.array(fft_e)
            # samples per period for which 4 × CRB reaches the 0.1 % target (CRB ∝ N^−½)
            spp = fs / f0 * (4 * crb / 1e-3) ** 2
            rows.append(
                (
                    zeta,
                    noise,
                    crb,
                    np.sqrt(np.mean(fit_e**2)),
                    np.mean(rep),
                    np.abs(np.mean(fit_e)),
                    np.sqrt(np.mean(fft_e**2)),
                    np.mean(fft_e),
                    spp,
                )
            )
    head = (
        f"f0 = {f0} Hz, {periods:g} periods, {fs:g} samples/s ({fs / f0:.0f} per period), "
        f"{n_runs} noise draws per row; errors relative to f0.\n\n"
        "| ζ | noise/A | CRB σ | fit rms error | fit reported σ | fit bias (abs) "
        "| FFT-peak rms error | FFT-peak bias | samples/period for 4·CRB < 0.1 % |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {z:g} | {n:.0%} | {c:.2e} | {e:.2e} | {r:.2e} | {b:.1e} | {fe:.2e} | {fb:+.2e} "
        f"| {max(s, 1):.0f} |\n"
        for z, n, c, e, r, b, fe, fb, s in rows
    )
    return head + body


def bench_video(n_videos):
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(n_videos):
            for codec, ext in (("MJPG", "avi"), ("mp4v", "mp4")):
                p = Path(tmp) / f"v{seed}.{ext}"
                v = write_oscillation_video(
                    p, fps=200, n_periods=10, damping_ratio=0.03, codec=codec, seed=seed
                )
                t0 = time.perf_counter()
                tr = track_tip(p)
                dt = time.perf_counter() - t0
                fit = fit_damped_sinusoid(tr.time_s, tr.position_px)
                err = fit.f0_stderr_Hz / v.f0_Hz
                rows.append((codec, seed, fit.f0_Hz / v.f0_Hz - 1, err, dt, v.n_frames))
    head = (
        "Synthetic 320×160 videos, 200 fps, 10 periods of f0 = 6 Hz, ζ = 0.03, tip amplitude "
        "30 px, line FWHM 3 px, noise σ = 2 grey levels.\n\n"
        "| codec | seed | f0 error | reported σ | tracking time (s) | frames |\n"
        "|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {c} | {s} | {e:+.1e} | {r:.1e} | {t:.2f} | {n} |\n" for c, s, e, r, t, n in rows
    )
    return head + body


def bench_stretching(seeds, slopes):
    kappa, mu0, chord, n_modes = 3e-12, 1.0, 0.03, 20
    forces = np.geomspace(1e-10, 0.03, 60)
    rows = []
    for slope in slopes:
        for seed in seeds:
            shape = random_reference_shape(
                chord_m=chord, n_modes=n_modes, rms_slope=slope, seed=seed
            )
            el = DiscreteElastica(shape.a_m, chord, kappa_J_m=kappa, mu0_N=mu0, n_segments=300)
            L = el.solve(forces)["length_m"]
            ref = ReferenceShape(el.contour_length, shape.q_per_m, shape.a_m)
            res = {}
            for m in ("matrix", "diagonal"):
                t0 = time.perf_counter()
                ft = fit_stretching(L, forces, shape=ref, method=m)
                res[m] = (ft.kappa_J_m / kappa, ft.mu0_N / mu0, time.perf_counter() - t0)
            rows.append((slope, seed, res))
    head = (
        f"Discrete elastica, 300 segments, chord {chord * 1e3:g} mm, {n_modes} PLD modes "
        "(α = 3), κ = 3e-12 J·m, μ0 = 1 N, 60 log-spaced forces 1e-10 … 0.03 N; "
        "fits with the length-zero offset free.\n\n"
        "| rms slope | seed | κ matrix/true | κ diagonal/true | κ diagonal/matrix "
        "| μ0 matrix/true | μ0 diagonal/true |\n|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {s:g} | {sd} | {r['matrix'][0]:.3f} | {r['diagonal'][0]:.3f} "
        f"| {r['diagonal'][0] / r['matrix'][0]:.3f} | {r['matrix'][1]:.4f} "
        f"| {r['diagonal'][1]:.4f} |\n"
        for s, sd, r in rows
    )
    dk = np.array([r["diagonal"][0] / r["matrix"][0] for _, _, r in rows])
    em = np.array([r["matrix"][0] - 1 for _, _, r in rows])
    ed = np.array([r["diagonal"][0] - 1 for _, _, r in rows])
    tail = (
        f"\nOver these {len(rows)} fibers: |κ error| matrix max {np.max(np.abs(em)):.1%}, "
        f"diagonal max {np.max(np.abs(ed)):.1%}; κ_diagonal/κ_matrix from {dk.min():.2f} to "
        f"{dk.max():.2f} (median {np.median(dk):.2f}).  Fit time ≈ "
        f"{np.median([r['matrix'][2] for _, _, r in rows]) * 1e3:.0f} ms (matrix), "
        f"{np.median([r['diagonal'][2] for _, _, r in rows]) * 1e3:.0f} ms (diagonal).\n"
    )
    return head + body + tail


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer draws (about 20 s)")
    ap.add_argument("--update-docs", action="store_true", help="write into docs/mechanics.md")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    n_runs = 20 if args.quick else 200
    seeds = (1, 2, 3) if args.quick else (1, 2, 3, 4, 5, 6)
    slopes = (0.05, 0.1) if args.quick else (0.03, 0.05, 0.08, 0.1)
    parts = [
        "### 1. f0: damped-sinusoid fit vs Cramér–Rao bound vs FFT peak\n\n" + bench_f0(n_runs),
        "### 2. f0 from videos (tip tracker + fit)\n\n" + bench_video(2 if args.quick else 5),
        "### 3. Stretching: diagonal vs matrix law against the elastica\n\n"
        + bench_stretching(seeds, slopes),
    ]
    cmd = "python benchmarks/mechanics.py" + (" --quick" if args.quick else "")
    footer = (
        f"\nCommand: `{cmd}` — {time.perf_counter() - t0:.0f} s on {platform.machine()}, "
        f"Python {platform.python_version()}, numpy {np.__version__}.\n"
    )
    text = "\n".join(parts) + footer
    print(text)
    if args.update_docs:
        doc = ROOT / "docs" / "mechanics.md"
        src = doc.read_text()
        a, b = "<!-- bench:start -->", "<!-- bench:end -->"
        if a not in src or b not in src:
            raise SystemExit(f"{doc}: markers {a} … {b} not found")
        pre, rest = src.split(a, 1)
        _, post = rest.split(b, 1)
        doc.write_text(pre + a + "\n" + text + b + post)
        print(f"updated {doc}")


if __name__ == "__main__":
    main()
