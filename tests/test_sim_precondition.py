"""The bonded-Hessian preconditioner of FIRE: exact Hessian, exact solve, same minimum."""

import numpy as np
import pytest

from fiberlab.sim.forces import K_BOND, compute_forces
from fiberlab.sim.minimize import FireParams
from fiberlab.sim.precondition import (
    BANDWIDTH,
    apply_preconditioner,
    bonded_preconditioner,
    zigzag_order,
)
from fiberlab.sim.protocol import StackModel, contact_positions
from fiberlab.sim.systems import pld_stack, smd_stack


def _bonded_forces(m, x, nf, nb):
    f = np.zeros((nf * nb, 2))
    none = np.zeros(1, np.int64)
    compute_forces(x.reshape(-1, 2), f, none, none, 0, nf, nb, m.lx, -1e6, 1e6, m.r0, m.phi0,
                   K_BOND, m.k_theta)  # fmt: skip
    return f.ravel()


def test_zigzag_order_keeps_cyclic_neighbours_within_the_band():
    for nb in (5, 8, 9, 40, 41):
        place = zigzag_order(nb)
        assert sorted(place) == list(range(nb))
        j = np.arange(nb)
        for step in (1, 2):
            assert np.max(np.abs(place[j] - place[(j + step) % nb])) <= (BANDWIDTH - 1) // 2


@pytest.mark.parametrize("shift", [1e-3, 1e-2, 1.0])
def test_preconditioner_is_the_bonded_hessian_at_the_intrinsic_shape(shift):
    # at the stress-free shape the Gauss–Newton Hessian *is* the Hessian, so
    # M⁻¹ (H + c I) v = v with H from central differences of the analytic forces
    nf, nb = 2, 40
    st = pld_stack(nf, nb, alpha=3.0, zeta_rms=0.5, kmin=1, kmax=4, kappa=50.0, seed=1)
    m = StackModel(st)
    pos, _ = contact_positions(st)
    x0 = pos.ravel().copy()
    n = x0.size
    H = np.empty((n, n))
    h = 1e-6
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        H[:, i] = -(_bonded_forces(m, x0 + e, nf, nb) - _bonded_forces(m, x0 - e, nf, nb)) / (2 * h)
    fac = bonded_preconditioner(pos, nf, nb, m.lx, k_bond=K_BOND, k_theta=m.k_theta, shift=shift)
    v = np.random.default_rng(0).standard_normal((nf * nb, 2))
    Mv = (H @ v.ravel()).reshape(-1, 2) + shift * v
    out = np.zeros_like(v)
    apply_preconditioner(fac, zigzag_order(nb), Mv, out, nf, nb, np.zeros((2 * nb, nf)))
    assert np.abs(out - v).max() < 1e-7 * np.abs(v).max() / min(shift, 1.0)


@pytest.mark.parametrize(
    "stack",
    [
        smd_stack(4, 200, n_waves=5, amplitude=1.0, seed=0, wavelength_spread=0.2),
        pld_stack(4, 128, alpha=3.0, zeta_rms=1.0, kmin=1, kmax=8, kappa=500.0, seed=0),
    ],
    ids=["smd", "pld"],
)
def test_preconditioned_fire_reaches_the_plain_fire_minimum_in_far_fewer_iterations(stack):
    m = StackModel(stack)
    pos0, gap0 = contact_positions(stack)
    D0 = m.D_from_gap(gap0)
    offs = m.thickness_offsets()
    pos0[:, 1] = offs + (pos0[:, 1] - offs) * 0.9
    gap = m.gap_from_D(0.9 * D0)
    out = {}
    for pre in (False, True):
        p = pos0.copy()
        out[pre] = m.minimize(p, gap, FireParams(precondition=pre))
        assert out[pre].converged
    plain, pc = out[False], out[True]
    # measured: 32 733 vs 824 (smd) and 24 016 vs 974 (pld) iterations
    assert pc.iterations < plain.iterations / 10
    assert pc.energy == pytest.approx(plain.energy, rel=2e-6)
    F_plain = 0.5 * (plain.f_lo + plain.f_hi)
    assert 0.5 * (pc.f_lo + pc.f_hi) == pytest.approx(F_plain, rel=1e-3)
    assert pc.lx == pytest.approx(plain.lx, rel=1e-8)


def test_preconditioner_needs_five_beads():
    with pytest.raises(ValueError, match="5 beads"):
        bonded_preconditioner(np.zeros((4, 2)), 1, 4, 10.0, k_bond=1.0, k_theta=1.0, shift=1.0)


def test_precondition_shift_must_be_positive():
    with pytest.raises(ValueError, match="precondition_shift"):
        FireParams(precondition_shift=0.0)


@pytest.mark.parametrize("pre", [False, True])
def test_non_finite_positions_are_reported_not_converged(pre):
    st = smd_stack(3, 64, n_waves=4, amplitude=0.5, seed=0)
    m = StackModel(st)
    pos, gap = contact_positions(st)
    pos[5, 1] = np.nan
    res = m.minimize(pos, gap, FireParams(precondition=pre, max_iter=50))
    assert res.status == "non_finite"


def test_preconditioned_fire_recovers_from_overlapping_start():
    # overlaps make the first step-size estimate tiny; it is re-estimated as they resolve
    st = smd_stack(3, 64, n_waves=4, amplitude=0.5, seed=0, kappa=200.0)
    m = StackModel(st)
    pos, gap = contact_positions(st)
    offs = m.thickness_offsets()
    pos[:, 1] = offs + (pos[:, 1] - offs) * 0.5  # squeeze the layers into each other
    out = {}
    for pre in (False, True):
        p = pos.copy()
        out[pre] = m.minimize(p, m.gap_from_D(0.5 * m.D_from_gap(gap)),
                              FireParams(precondition=pre))  # fmt: skip
        assert out[pre].converged
    assert out[True].energy == pytest.approx(out[False].energy, rel=1e-5)
