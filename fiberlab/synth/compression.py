"""Synthetic compression logs with exact truth (Φ_exp, D0, ρ), in several instrument formats."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..theory import p_ref_2d, p_self_2d

__all__ = ["CompressionTruth", "synth_compression_log", "write_compression_csv"]


@dataclass(frozen=True)
class CompressionTruth:
    phi_exp: float
    D0_m: float
    rho_per_m: float
    planes_count: float
    kappa_J_m: float
    wavelength_m: float


def synth_compression_log(
    *,
    q_per_m,
    z_m2,
    kappa_J_m,
    fiber_count,
    Lx_m,
    Ly_m,
    D0_m,
    phi_exp,
    D_min_over_D0=0.2,
    n_points=200,
    pre_contact=0.15,
    rel_noise=0.03,
    force_noise_N=1e-3,
    rng=None,
    duration_s=20.0,
):
    """A loading curve F(D) from P_tot = ρ(P_ref + Φ P_self) with log-normal and additive noise.

    Gaps are geometric from (1 + pre_contact)·D0 down to D_min_over_D0·D0 (so the log starts
    before contact and the contact detector has a baseline).

    Returns
    -------
    gap_m, force_N, time_s, CompressionTruth
    """
    rng = np.random.default_rng(rng)
    n_planes = np.sqrt(fiber_count)
    rho = n_planes / Ly_m
    gap = D0_m * np.geomspace(1 + pre_contact, D_min_over_D0, n_points)
    lam = 2 * np.pi / float(np.asarray(q_per_m)[0])
    d0 = D0_m / n_planes
    P = np.zeros_like(gap)
    c = gap < D0_m
    P_ref = p_ref_2d(gap[c], kappa=kappa_J_m, d0=d0, wavelength=lam, D0=D0_m)
    P_self = p_self_2d(gap[c] / n_planes, q=q_per_m, z=z_m2, kappa=kappa_J_m, d0=d0)
    P[c] = rho * (P_ref + phi_exp * P_self)
    force = P * Lx_m * Ly_m
    force = force * np.exp(rel_noise * rng.standard_normal(gap.size))
    force = force + force_noise_N * rng.standard_normal(gap.size)
    t = np.linspace(0.0, duration_s, gap.size)
    return gap, force, t, CompressionTruth(phi_exp, D0_m, rho, n_planes, kappa_J_m, lam)


def write_compression_csv(path, gap_m, force_N, time_s=None, *, style="plain"):
    """Write a log as ``plain`` (gap_mm,force_N), ``bluehill`` (two header rows, kN) or
    ``units`` (Position (mm), Load (N), Time (s))."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    g_mm = np.asarray(gap_m) * 1e3
    f = np.asarray(force_N)
    if style == "plain":
        head, cols = "gap_mm,force_N", [g_mm, f]
    elif style == "bluehill":
        head, cols = '"Gap","Load"\n"(mm)","(kN)"', [g_mm, f * 1e-3]
    elif style == "units":
        head, cols = "Position (mm),Load (N)", [g_mm, f]
    else:
        raise ValueError(f"unknown style {style!r}")
    if time_s is not None:
        head = (
            head.replace("\n", ',"Time"\n') + ',"(s)"'
            if style == "bluehill"
            else (head + (",time_s" if style == "plain" else ",Time (s)"))
        )
        cols.append(np.asarray(time_s))
    body = "\n".join(",".join(f"{v:.9g}" for v in row) for row in zip(*cols, strict=True))
    preamble = '"Sample","synthetic"\n"Rate","1 mm/s"\n\n' if style == "bluehill" else ""
    path.write_text(preamble + head + "\n" + body + "\n", encoding="utf-8")
    return path
