"""Independent forward model of the stretching experiment (a discrete extensible elastica)
and the tests of fiberlab.stretching against it.

Written separately from fiberlab.stretching on purpose: exact geometry (no small-slope
expansion, no mode sums, no tension matrix).  The fiber is a chain of N segments with rest
lengths l0_i and rest turning angles θ0_j taken from a polygon inscribed, at equal arc
length, in the intrinsic shape ζ0(x) on the chord [0, ℓ].  Unknowns: the segment lengths
l_i and absolute tangent angles φ_i (i = 0 … N−1).  Energy at tension f:

    E = Σ_i (μ0/2)(l_i − l0_i)²/l0_i + Σ_j (κ/2)(φ_j − φ_{j−1} − θ0_j)²/h_j − f Σ_i l_i cos φ_i

with the clamps as virtual tangents φ_{−1} = φ_N = 0 (turning angles j = 0 … N) and h_j the
dual lengths (half a segment at each clamp), under the constraint that the pulled end stays
on the chord, Σ l_i sin φ_i = 0.  Turning angles are exact differences of tangent angles, so
there is no kink at straight triplets.  The constrained minimum is found by Newton's method
on the KKT system (banded Hessian plus one border row, analytic first and second
derivatives), continued in force from the rest state.  The test module checks the gradient
by finite differences and the minimum by the inertia of the KKT matrix.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.linalg import solve_banded

from fiberlab.modes import clamped_modes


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


# ============================================================================ tests
# The model above is the independent reference; the tests check the model itself first
# (derivatives, minimum, limits, convergence) and then fiberlab.stretching against it.

import pytest  # noqa: E402

from fiberlab.modes import clamped_roots  # noqa: E402
from fiberlab.stretching import (  # noqa: E402
    ReferenceShape,
    fit_stretching,
    stretching_curve,
)
from fiberlab.synth.recordings import random_reference_shape  # noqa: E402

KAPPA = 3e-12  # J·m, a PP fiber of the paper's Table 1
MU0 = 1.0  # N
CHORD = 0.03  # m


def _fiber(seed=3, rms_slope=0.08, n_modes=20, n_segments=300):
    shape = random_reference_shape(chord_m=CHORD, n_modes=n_modes, rms_slope=rms_slope, seed=seed)
    el = DiscreteElastica(shape.a_m, CHORD, kappa_J_m=KAPPA, mu0_N=MU0, n_segments=n_segments)
    return shape, el


def _forces(n=60, f_max=0.03):
    # from far below the floppy crossover κ q1² (≈ 7e-8 N) to a 3 % strain
    return np.concatenate([[0.0], np.geomspace(1e-10, f_max, n)])


def test_gradient_matches_finite_differences():
    _, el = _fiber(n_segments=40)
    rng = np.random.default_rng(0)
    lengths = el.l0 * (1 + 1e-3 * rng.standard_normal(el.N))
    phi = el.phi0 + 1e-2 * rng.standard_normal(el.N)
    lam, f = 2e-6, 1e-5

    def lagr(lv, pv, lm):
        return el.energy(lv, pv, f) + lm * np.sum(lv * np.sin(pv))

    gl, gp, gc = el.gradient(lengths, phi, lam, f)
    for i in (0, 7, el.N - 1):
        h = 1e-7 * el.l0[i]
        e = np.zeros(el.N)
        e[i] = h
        num = (lagr(lengths + e, phi, lam) - lagr(lengths - e, phi, lam)) / (2 * h)
        assert num == pytest.approx(gl[i], rel=1e-5, abs=1e-12)
        e[i] = 1e-6
        num = (lagr(lengths, phi + e, lam) - lagr(lengths, phi - e, lam)) / 2e-6
        assert num == pytest.approx(gp[i], rel=1e-5, abs=1e-14)
    assert gc == pytest.approx(np.sum(lengths * np.sin(phi)))


def test_hessian_matches_finite_differences_of_gradient():
    _, el = _fiber(n_segments=30)
    rng = np.random.default_rng(1)
    lengths = el.l0 * (1 + 1e-3 * rng.standard_normal(el.N))
    phi = el.phi0 + 1e-2 * rng.standard_normal(el.N)
    lam, f = 1e-6, 1e-5
    H = el.kkt_matrix(lengths, phi, lam, f)

    def grad_vec(z):
        gl, gp, gc = el.gradient(z[0:-1:2], z[1:-1:2], z[-1], f)
        out = np.empty_like(z)
        out[0:-1:2], out[1:-1:2], out[-1] = gl, gp, gc
        return out

    z = np.empty(2 * el.N + 1)
    z[0:-1:2], z[1:-1:2], z[-1] = lengths, phi, lam
    for j in (0, 1, 10, 11, 2 * el.N - 1, 2 * el.N):
        h = 1e-9 if j % 2 == 0 and j < 2 * el.N else 1e-7
        e = np.zeros_like(z)
        e[j] = h
        col = (grad_vec(z + e) - grad_vec(z - e)) / (2 * h)
        np.testing.assert_allclose(col, H[:, j], rtol=1e-4, atol=1e-6 * np.abs(H[:, j]).max())


def test_rest_state_is_the_solution_at_zero_force():
    shape, el = _fiber()
    res = el.solve([0.0])
    lengths, phi, lam = res["states"][0]
    np.testing.assert_allclose(lengths, el.l0, rtol=1e-12)
    np.testing.assert_allclose(phi, el.phi0, atol=1e-10)
    assert res["length_m"][0] == pytest.approx(CHORD, rel=1e-9)
    # the discrete rest contour converges to the continuous one
    assert el.contour_length == pytest.approx(shape.contour_length_m, rel=1e-5)


def test_straight_fiber_stretches_linearly():
    el = DiscreteElastica(np.zeros(5), CHORD, kappa_J_m=KAPPA, mu0_N=MU0, n_segments=50)
    f = np.array([0.0, 1e-3, 1e-2, 5e-2])
    res = el.solve(f)
    np.testing.assert_allclose(res["length_m"] / el.contour_length, 1 + f / MU0, rtol=1e-12)


def test_solution_is_a_constrained_minimum():
    # a KKT point with one equality constraint is a minimum iff the KKT matrix has exactly
    # one negative eigenvalue (reduced Hessian positive definite)
    _, el = _fiber(n_segments=120)
    res = el.solve(_forces(30))
    for k in (5, 15, 30):
        lengths, phi, lam = res["states"][k]
        ev = np.linalg.eigvalsh(el.kkt_matrix(lengths, phi, lam, res["force_N"][k]))
        assert np.count_nonzero(ev < 0) == 1


def test_converged_in_the_number_of_segments():
    f = _forces(25)
    shape = random_reference_shape(chord_m=CHORD, n_modes=20, rms_slope=0.08, seed=3)
    ratios = []
    for n in (150, 300):
        el = DiscreteElastica(shape.a_m, CHORD, kappa_J_m=KAPPA, mu0_N=MU0, n_segments=n)
        ratios.append(el.solve(f)["length_m"] / el.contour_length)
    # (L/L0 changes by ~1e-3 in the floppy regime: this is better than 1 % of that)
    np.testing.assert_allclose(ratios[0], ratios[1], atol=5e-6)


def test_matrix_law_matches_elastica_diagonal_does_not():
    shape, el = _fiber()
    f = _forces()
    exact = el.solve(f)["length_m"] / el.contour_length
    deficit = 1 - exact[0]
    matrix = stretching_curve(f, kappa_J_m=KAPPA, mu0_N=MU0, shape=shape, method="matrix")
    diagonal = stretching_curve(f, kappa_J_m=KAPPA, mu0_N=MU0, shape=shape, method="diagonal")
    # the small-slope matrix law is exact to O(slope⁴): a few % of the deficit at this slope
    assert np.max(np.abs(matrix - exact)) < 0.02 * deficit
    # the diagonal law misses the mode coupling of the tension term by far more
    assert np.max(np.abs(diagonal - exact)) > 0.1 * deficit


def _uniform_length_forces(el, n=50, max_strain=0.03):
    """Forces at which the elastica's lengths are evenly spaced (a length-controlled run)."""
    dense = _forces(200, max_strain * MU0 * 1.5)
    L = el.solve(dense)["length_m"] / el.contour_length
    targets = np.linspace(L[1], 1 + max_strain, n)
    return np.exp(np.interp(targets, L[1:], np.log(dense[1:])))


@pytest.mark.parametrize("seed", [3, 11])
@pytest.mark.parametrize("sampling", ["log-force", "uniform-length"])
def test_fit_recovers_kappa_and_mu0_from_the_elastica(seed, sampling):
    shape, el = _fiber(seed=seed)
    f = _forces()[1:] if sampling == "log-force" else _uniform_length_forces(el)
    L = el.solve(f)["length_m"]
    # the fit sees what the image stage would give: contour length and amplitudes
    ref = ReferenceShape(el.contour_length, clamped_roots(20) / CHORD, shape.a_m)
    fit = fit_stretching(L, f, shape=ref)
    assert fit.method == "matrix"
    assert fit.kappa_J_m == pytest.approx(KAPPA, rel=0.15)
    assert fit.mu0_N == pytest.approx(MU0, rel=0.08)


def test_fit_with_noise_and_a_misplaced_length_zero():
    shape, el = _fiber(seed=5)
    f = _uniform_length_forces(el, n=60)
    L = el.solve(f)["length_m"]
    rng = np.random.default_rng(2)
    zero = 0.4e-3  # the stage's zero is 0.4 mm off
    L_meas = L + zero + rng.normal(0, 2e-6, L.size)
    f_meas = f * (1 + rng.normal(0, 0.02, f.size))
    fit = fit_stretching(
        L_meas, f_meas, shape=ReferenceShape(el.contour_length, shape.q_per_m, shape.a_m)
    )
    assert fit.kappa_J_m == pytest.approx(KAPPA, rel=0.15)
    assert fit.mu0_N == pytest.approx(MU0, rel=0.08)
    assert fit.length_offset_m == pytest.approx(-zero, abs=5e-6)


def test_matrix_fit_beats_diagonal_fit_on_elastica_data():
    shape, el = _fiber(seed=3)
    f = _forces()[1:]
    L = el.solve(f)["length_m"]
    ref = ReferenceShape(el.contour_length, shape.q_per_m, shape.a_m)
    err = {
        m: abs(fit_stretching(L, f, shape=ref, method=m).kappa_J_m / KAPPA - 1)
        for m in ("matrix", "diagonal")
    }
    assert err["matrix"] < 0.05
    assert err["diagonal"] > 2 * err["matrix"]
