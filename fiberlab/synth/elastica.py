"""Independent forward model of the stretching experiment: a discrete extensible elastica.

Written separately from :mod:`fiberlab.stretching` on purpose, as the exact truth the
stretching fit is tested and benchmarked against (tests/test_elastica_reference.py,
benchmarks/mechanics.py): exact geometry (no small-slope expansion, no mode sums, no tension
matrix).  The fiber is a chain of N segments with rest lengths l0_i and rest turning angles
θ0_j taken from a polygon inscribed, at equal arc length, in the intrinsic shape ζ0(x) on the
chord [0, ℓ].  Unknowns: the segment lengths l_i and absolute tangent angles φ_i
(i = 0 … N−1).  Energy at tension f:

    E = Σ_i (μ0/2)(l_i − l0_i)²/l0_i + Σ_j (κ/2)(φ_j − φ_{j−1} − θ0_j)²/h_j − f Σ_i l_i cos φ_i

with the clamps as virtual tangents φ_{−1} = φ_N = 0 (turning angles j = 0 … N) and h_j the
dual lengths (half a segment at each clamp), under the constraint that the pulled end stays
on the chord, Σ l_i sin φ_i = 0.  Turning angles are exact differences of tangent angles, so
there is no kink at straight triplets.  The constrained minimum is found by Newton's method
on the KKT system (banded Hessian plus one border row, analytic first and second
derivatives), continued in force from the rest state.  The tests check the gradient by
finite differences and the minimum by the inertia of the KKT matrix.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.linalg import solve_banded

from ..modes import clamped_modes


class DiscreteElastica:
    """Clamped–clamped extensible elastica with intrinsic shape ζ0 = Σ a_k Φ_k(x/ℓ).

    Parameters
    ----------
    a_m : array_like
        Orthonormal clamped amplitudes of the intrinsic shape (m).
    chord_m : float
        Chord ℓ of the intrinsic shape (m).
    kappa_J_m, mu0_N : float
        Bending and stretching moduli.
    n_segments : int
    """

    def __init__(self, a_m, chord_m, *, kappa_J_m, mu0_N, n_segments=300):
        self.a = np.asarray(a_m, float)
        self.ell = float(chord_m)
        self.kappa = float(kappa_J_m)
        self.mu0 = float(mu0_N)
        self.N = int(n_segments)
        # intrinsic curve on a fine grid; equal-arc-length nodes by inverse interpolation
        xf = np.linspace(0.0, self.ell, 40001)
        s = xf / self.ell
        dzeta = self.a @ clamped_modes(s, self.a.size, derivative=1) / self.ell
        arc = cumulative_trapezoid(np.sqrt(1.0 + dzeta**2), xf, initial=0.0)
        self.contour_length_continuous = float(arc[-1])
        s_nodes = np.linspace(0.0, arc[-1], self.N + 1)
        xn = np.interp(s_nodes, arc, xf)
        xn[0], xn[-1] = 0.0, self.ell
        yn = self.a @ clamped_modes(xn / self.ell, self.a.size)
        yn[0] = yn[-1] = 0.0
        self.nodes0 = np.stack([xn, yn], 1)
        d = np.diff(self.nodes0, axis=0)
        self.l0 = np.hypot(d[:, 0], d[:, 1])
        self.phi0 = np.arctan2(d[:, 1], d[:, 0])
        ext = np.concatenate([[0.0], self.phi0, [0.0]])
        self.theta0 = np.diff(ext)  # N + 1 rest turning angles, clamps included
        self.h = np.concatenate(
            [[0.5 * self.l0[0]], 0.5 * (self.l0[:-1] + self.l0[1:]), [0.5 * self.l0[-1]]]
        )
        self.contour_length = float(self.l0.sum())

    # ------------------------------------------------------------------ energy
    def _turn(self, phi):
        return np.diff(np.concatenate([[0.0], phi, [0.0]])) - self.theta0

    def energy(self, lengths, phi, force):
        """Potential energy E(l, φ) at tension ``force`` (J)."""
        st = 0.5 * self.mu0 * np.sum((lengths - self.l0) ** 2 / self.l0)
        be = 0.5 * self.kappa * np.sum(self._turn(phi) ** 2 / self.h)
        return st + be - force * np.sum(lengths * np.cos(phi))

    def gradient(self, lengths, phi, lam, force):
        """∂𝓛/∂(l, φ, λ) of the Lagrangian 𝓛 = E + λ Σ l sin φ."""
        c, s = np.cos(phi), np.sin(phi)
        m = self.kappa * self._turn(phi) / self.h  # bending moments at the N + 1 nodes
        gl = self.mu0 * (lengths - self.l0) / self.l0 - force * c + lam * s
        gp = m[:-1] - m[1:] + force * lengths * s + lam * lengths * c
        return gl, gp, float(np.sum(lengths * s))

    def _hessian_parts(self, lengths, phi, lam, force):
        c, s = np.cos(phi), np.sin(phi)
        kh = self.kappa / self.h
        d_ll = self.mu0 / self.l0
        d_lp = force * s + lam * c
        d_pp = kh[:-1] + kh[1:] + force * lengths * c - lam * lengths * s
        o_pp = -kh[1:-1]  # φ_i–φ_{i+1}
        border = np.empty(2 * self.N)
        border[0::2] = s
        border[1::2] = lengths * c
        return d_ll, d_lp, d_pp, o_pp, border

    def kkt_matrix(self, lengths, phi, lam, force):
        """Dense KKT matrix, variables interleaved (l_0, φ_0, l_1, φ_1, …, λ)."""
        d_ll, d_lp, d_pp, o_pp, border = self._hessian_parts(lengths, phi, lam, force)
        n = 2 * self.N
        H = np.zeros((n + 1, n + 1))
        i = np.arange(self.N)
        H[2 * i, 2 * i] = d_ll
        H[2 * i + 1, 2 * i + 1] = d_pp
        H[2 * i, 2 * i + 1] = H[2 * i + 1, 2 * i] = d_lp
        j = np.arange(self.N - 1)
        H[2 * j + 1, 2 * j + 3] = H[2 * j + 3, 2 * j + 1] = o_pp
        H[:n, n] = H[n, :n] = border
        return H

    def _newton_step(self, lengths, phi, lam, force):
        gl, gp, gc = self.gradient(lengths, phi, lam, force)
        d_ll, d_lp, d_pp, o_pp, border = self._hessian_parts(lengths, phi, lam, force)
        n = 2 * self.N
        diag = np.empty(n)
        diag[0::2], diag[1::2] = d_ll, d_pp
        sc = 1.0 / np.sqrt(np.abs(diag))  # symmetric Jacobi scaling: stiffnesses differ by 1e10
        # banded storage of the scaled Hessian, bandwidth 2 in the interleaved order
        ab = np.zeros((5, n))
        ab[2] = diag * sc * sc
        off1 = np.zeros(n - 1)
        off1[0::2] = d_lp  # l_i–φ_i
        off1 = off1 * sc[:-1] * sc[1:]
        ab[1, 1:] = off1
        ab[3, :-1] = off1
        off2 = np.zeros(n - 2)
        off2[1::2] = o_pp  # φ_i–φ_{i+1}
        off2 = off2 * sc[:-2] * sc[2:]
        ab[0, 2:] = off2
        ab[4, :-2] = off2
        r = np.empty(n)
        r[0::2], r[1::2] = gl, gp
        rhs = np.stack([sc * r, sc * border], 1)
        sol = solve_banded((2, 2), ab, rhs)
        u, v = sc * sol[:, 0], sc * sol[:, 1]
        dlam = (gc - border @ u) / (border @ v)
        dz = -u - v * dlam
        return dz[0::2], dz[1::2], dlam

    def solve(self, forces, *, tol=1e-10, max_iter=60):
        """End-to-end distances at increasing tensions ``forces`` (N), by continuation.

        Returns
        -------
        dict with ``force_N``, ``length_m`` (x of the pulled end), ``iterations`` and the
        final states (``lengths``, ``phi``, ``lam``) for inspection.
        """
        forces = np.asarray(forces, float)
        if np.any(np.diff(forces) < 0) or forces[0] < 0:
            raise ValueError("forces must be non-negative and increasing")
        lengths, phi, lam = self.l0.copy(), self.phi0.copy(), 0.0
        out_L, iters, states = [], [], []
        for f in forces:
            for it in range(max_iter):
                dl, dp, dlam = self._newton_step(lengths, phi, lam, f)
                # cap the rotation per step: far from the minimum Newton can overshoot
                cap = min(1.0, 0.2 / max(np.max(np.abs(dp)), 1e-300))
                lengths, phi, lam = lengths + cap * dl, phi + cap * dp, lam + cap * dlam
                n_done = it + 1
                if cap == 1.0 and np.max(np.abs(dp)) < tol and np.max(np.abs(dl / self.l0)) < tol:
                    break
            else:
                raise RuntimeError(f"Newton did not converge at f = {f:g} N")
            iters.append(n_done)
            out_L.append(float(np.sum(lengths * np.cos(phi))))
            states.append((lengths.copy(), phi.copy(), float(lam)))
        return {
            "force_N": forces,
            "length_m": np.array(out_L),
            "iterations": np.array(iters),
            "states": states,
        }


def elastica_stretching_log(a_m, chord_m, *, kappa_J_m, mu0_N, force_N, force_noise_N=0.0,
                            length_noise_m=0.0, n_segments=None, seed=0):
    """A stretching log whose truth is the exact elastica: clamp distance at each force.

    The fiber's intrinsic shape is Σ a_k Φ_k on the chord ``chord_m``; at each true tension
    of ``force_N`` (increasing, from 0 if the log starts unloaded) the clamp distance is
    that of :class:`DiscreteElastica`, then the load cell reads it with additive Gaussian
    noise of ``force_noise_N``, clipped at 0 N as instruments report a slack fiber, and the
    stage with ``length_noise_m``.

    Parameters
    ----------
    a_m : array_like
        Orthonormal clamped amplitudes of the intrinsic shape (m).
    chord_m, kappa_J_m, mu0_N : float
    force_N : array_like
        True tensions (N), non-negative and increasing.
    force_noise_N, length_noise_m : float
        Standard deviations of the readings' noise.
    n_segments : int, optional
        Default 30 per mode of ``a_m`` (at least 300), 60 per wavelength of the highest: the
        chain's bending stiffness of a mode of wavenumber q is off by ~(q h)²/12, so 13
        segments per wavelength (400 for 60 modes) made κ fitted to it 2 % low, 53 (1600)
        0.13 %.
    seed : int

    Returns
    -------
    DataFrame with ``length_m``, ``force_N`` (the readings), ``length_true_m``,
    ``force_true_N``, and ``attrs["contour_length_m"]`` (the elastica's rest length).
    """
    import pandas as pd

    for nm, v in (("chord_m", chord_m), ("kappa_J_m", kappa_J_m), ("mu0_N", mu0_N)):
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f"{nm} must be positive and finite, got {v!r}")
    for nm, v in (("force_noise_N", force_noise_N), ("length_noise_m", length_noise_m)):
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"{nm} must be finite and >= 0, got {v!r}")
    a_m = np.asarray(a_m, float).ravel()
    if n_segments is None:
        n_segments = max(300, 30 * a_m.size)
    el = DiscreteElastica(a_m, chord_m, kappa_J_m=kappa_J_m, mu0_N=mu0_N,
                          n_segments=n_segments)  # fmt: skip
    f = np.asarray(force_N, float)
    L = el.solve(f)["length_m"]
    rng = np.random.default_rng(seed)
    F = np.maximum(f + rng.normal(0.0, force_noise_N, f.size), 0.0)
    out = pd.DataFrame({"length_m": L + rng.normal(0.0, length_noise_m, f.size),
                        "force_N": F, "length_true_m": L, "force_true_N": f})  # fmt: skip
    out.attrs["contour_length_m"] = el.contour_length
    return out


#: The polypropylene-like stretching sample of issue 31: κ, μ0, chord, the reference photo's
#: pixel, the true tensions of its log (a zero-load row, then 25 from 1e-6 to 0.05 N) and the
#: load cell's noise.
PP_LIKE = {
    "kappa_J_m": 3.2e-12,
    "mu0_N": 1.0,
    "chord_m": 0.04,
    "pixel_size_m": 20e-6,
    "force_N": np.concatenate([[0.0], np.geomspace(1e-6, 0.05, 25)]),
    "force_noise_N": 2e-7,
    "length_noise_m": 1e-6,
    "rms_slope": 0.1,
    "alpha": 3.0,
    "n_modes": 60,
    "width_px": 5.0,
}


def polypropylene_like_fiber(seed=0, **overrides):
    """One fiber of the polypropylene-like stretching sample (:data:`PP_LIKE`), exact truth.

    Its intrinsic shape is a PLD shape (``alpha``, ``rms_slope``, ``n_modes`` clamped modes)
    on the chord; the reference photo renders it at ``pixel_size_m`` with
    :func:`fiberlab.synth.images.synth_image` (noise, blur), and the log is that of the
    exact elastica (:func:`elastica_stretching_log`).

    Parameters
    ----------
    seed : int
        Seeds the shape, the photo and the log's noise.
    **overrides
        Keys of :data:`PP_LIKE` to change.

    Returns
    -------
    photo : fiberlab.synth.images.SynthImage
    log : DataFrame
        As :func:`elastica_stretching_log`.
    truth : fiberlab.stretching.ReferenceShape
        The intrinsic shape with the elastica's rest contour length.
    """
    from ..stretching import ReferenceShape
    from .images import synth_image
    from .recordings import random_reference_shape

    unknown = set(overrides) - set(PP_LIKE)
    if unknown:
        raise ValueError(f"unknown PP_LIKE keys {sorted(unknown)}; known: {sorted(PP_LIKE)}")
    p = {**PP_LIKE, **overrides}
    shape = random_reference_shape(chord_m=p["chord_m"], n_modes=p["n_modes"],
                                   rms_slope=p["rms_slope"], alpha=p["alpha"],
                                   seed=seed)  # fmt: skip
    chord_px = p["chord_m"] / p["pixel_size_m"]
    photo = synth_image(shape=(500, int(chord_px + 150)), n_fibers=1, length_px=chord_px,
                        width_px=p["width_px"], amplitudes_px=shape.a_m / p["pixel_size_m"],
                        angle_rad=0.0, pixel_size_m=p["pixel_size_m"],
                        seed=seed + 1000)  # fmt: skip
    log = elastica_stretching_log(shape.a_m, p["chord_m"], kappa_J_m=p["kappa_J_m"],
                                  mu0_N=p["mu0_N"], force_N=p["force_N"],
                                  force_noise_N=p["force_noise_N"],
                                  length_noise_m=p["length_noise_m"], seed=seed)  # fmt: skip
    truth = ReferenceShape(log.attrs["contour_length_m"], shape.q_per_m, shape.a_m)
    return photo, log, truth
