"""Analytic forces, virial and signed bending of the bead-spring engine."""

import numpy as np
import pytest

from fiberlab.sim.forces import R_WCA, bonded_geometry, signed_angle
from fiberlab.sim.protocol import StackModel, contact_positions
from fiberlab.sim.systems import pld_stack, ref_stack


def _compressed_state(seed=0):
    st = pld_stack(3, 128, alpha=3.0, zeta_rms=1.0, kmin=1, kmax=8, kappa=500.0, seed=seed)
    m = StackModel(st)
    pos, gap = contact_positions(st)
    rng = np.random.default_rng(seed)
    pos = pos + 0.05 * rng.standard_normal(pos.shape)
    # squeeze so that WCA pairs and both walls are active
    offs = m.thickness_offsets()
    pos[:, 1] = offs + (pos[:, 1] - offs) * 0.8
    return m, pos, m.gap_from_D(0.8 * m.D_from_gap(gap))


def test_forces_are_minus_gradient():
    m, pos, gap = _compressed_state()
    en, f = m.evaluate(pos, gap)
    assert en["e_wca"] > 0 and en["e_wall"] > 0 and en["e_bend"] > 0 and en["e_bond"] > 0
    rng = np.random.default_rng(1)
    h = 1e-6
    for i in rng.choice(pos.shape[0], 25, replace=False):
        for c in range(2):
            p1, p2 = pos.copy(), pos.copy()
            p1[i, c] += h
            p2[i, c] -= h
            num = -(m.evaluate(p1, gap)[0]["energy"] - m.evaluate(p2, gap)[0]["energy"]) / (2 * h)
            assert num == pytest.approx(f[i, c], rel=1e-5, abs=1e-6)


def test_wall_forces_balance_net_force():
    # internal forces cancel, so the net y force on the beads is F_lo − F_hi exactly
    m, pos, gap = _compressed_state(2)
    en, f = m.evaluate(pos, gap)
    assert f[:, 1].sum() == pytest.approx(en["F_lo"] - en["F_hi"], abs=1e-9)
    assert f[:, 0].sum() == pytest.approx(0.0, abs=1e-9)


def test_virial_is_box_derivative():
    m, pos, gap = _compressed_state(3)
    en, _ = m.evaluate(pos, gap)
    eps = 1e-7
    e = []
    for s in (1 + eps, 1 - eps):
        p = pos.copy()
        p[:, 0] *= s
        e.append(m.evaluate(p, gap, lx=m.lx * s)[0]["energy"])
    assert (e[0] - e[1]) / (2 * eps) == pytest.approx(en["virial"], rel=1e-5)


def test_intrinsic_shape_is_stress_free():
    st = ref_stack(3, 120, n_waves=3, d0=2.0, kappa=2000.0)
    m = StackModel(st)
    pos, gap = contact_positions(st)
    en, f = m.evaluate(pos, gap)
    assert en["energy"] == pytest.approx(0.0, abs=1e-10)
    assert np.abs(f).max() < 1e-9
    # touching exactly: nearest non-bonded beads at the WCA range
    assert m.min_distance(pos, gap) == pytest.approx(R_WCA, rel=1e-9)


def test_signed_angle_is_smooth_through_straight():
    # a triplet bent through straight: the signed angle changes sign and the bending energy
    # (k/2)(φ − φ0)² is a smooth parabola in the bend, with no kink at φ = 0
    t = np.linspace(-0.2, 0.2, 41)
    phis = []
    for dy in t:
        pos = np.array([[0.0, 0.0], [1.0, dy], [2.0, 0.0]])
        _, phi = bonded_geometry(pos, 1, 3, 100.0)
        phis.append(phi[1])
    phis = np.array(phis)
    assert np.all(np.diff(phis) < 0)  # monotonic, passes through zero
    second = np.diff(0.5 * (phis - 0.05) ** 2, 2)
    assert np.all(second > 0) and second.max() / second.min() < 1.3
    # the unsigned angle (LAMMPS/OpenMM harmonic styles) has a kink there: for contrast
    kinked = np.diff(0.5 * (np.abs(phis) - 0.05) ** 2, 2)
    assert kinked.min() < 0


def test_fast_signed_angle_matches_atan2_to_an_ulp():
    # the rational fast path (|cross/dot| ≤ 0.66, dot > 0) against 40-digit atan, and every
    # branch (fast path edge, large angles, dot ≤ 0, zero) against np.arctan2
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 40
    rng = np.random.default_rng(0)
    for _ in range(400):
        t = rng.uniform(-0.66, 0.66)
        d = 10.0 ** rng.uniform(-3, 3)
        exact = float(mpmath.atan2(mpmath.mpf(t * d), mpmath.mpf(d)))
        assert abs(signed_angle(t * d, d) - exact) <= 2.3e-16 * max(abs(exact), 1e-300)
    phi = np.concatenate([np.linspace(-np.pi, np.pi, 20001), [0.0, 0.583, -0.583, 0.5834]])
    for a in phi:
        c, d = np.sin(a), np.cos(a)
        assert signed_angle(c, d) == pytest.approx(np.arctan2(c, d), rel=3e-16, abs=1e-300)
    assert signed_angle(0.0, 0.0) == np.arctan2(0.0, 0.0)
    assert signed_angle(1.0, -1.0) == np.arctan2(1.0, -1.0)
