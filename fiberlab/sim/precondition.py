"""Preconditioner for FIRE: each fiber's bonded (Gauss–Newton) Hessian plus a shift.

Why: a fiber that touches its neighbours at a few points only has bending modes as long as
the box, with stiffness κq⁴ some 10⁸ times below the stiffest (bond, zig-zag) modes, so
plain FIRE needs 10⁴–10⁵ iterations per compression step on disordered stacks.  Dividing the
force by M = H_bonded + c·I, with H_bonded the bonds' and bending's Gauss–Newton Hessian at
the start positions (k_b t tᵀ per bond, k_θ ∇φ ∇φᵀ per angle), makes every free-fiber mode
about equally stiff; what is left to the dynamics is the contacts.

M is block-banded and cyclic per fiber (beads j ± 2 couple, and the fiber closes on itself
across the periodic boundary).  Ordering the beads 0, N−1, 1, N−2, 2, … makes it banded with
half-bandwidth 9 (two coordinates per bead), so it is factorised once per minimisation with
``scipy.linalg.cholesky_banded`` and applied with two banded triangular solves per fiber.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.linalg import cholesky_banded

__all__ = ["BANDWIDTH", "zigzag_order", "bonded_preconditioner", "apply_preconditioner"]

#: Lower half-bandwidth of M in the zig-zag order (beads j and j ± 2 end up ≤ 4 places apart).
BANDWIDTH = 9


def zigzag_order(n_beads: int) -> np.ndarray:
    """Position of bead j in the order 0, N−1, 1, N−2, 2, … (int array of length N)."""
    j = np.arange(n_beads)
    return np.where(j <= (n_beads - 1) // 2, 2 * j, 2 * (n_beads - 1 - j) + 1)


def bonded_preconditioner(pos, n_fibers, n_beads, lx, *, k_bond, k_theta, shift):
    """Banded Cholesky factors of M = H_bonded + shift·I, one per fiber.

    Parameters
    ----------
    pos : ndarray (n_fibers·n_beads, 2)
        Positions the Hessian is taken at (σ).
    n_fibers, n_beads : int
    lx : float
        Box length (σ).
    k_bond, k_theta : float
        Bond (ε/σ²) and angle (ε) stiffness.
    shift : float
        c (ε/σ²): the stiffness given to the bonded terms' zero modes (rigid motions).

    Returns
    -------
    factors : ndarray (2·n_beads, BANDWIDTH + 1, n_fibers)
        Lower banded Cholesky factors L of all fibers, ``factors[k, d, f]`` = L[k + d, k] of
        fiber f for d ≥ 1 and ``factors[k, 0, f]`` = 1/L[k, k]: the fiber index innermost,
        so that the solves run over all fibers at once (independent lanes instead of one
        latency-bound recurrence).  Rows are in the zig-zag order of :func:`zigzag_order`
        (coordinate c of the bead at place p is row 2p + c).
    """
    if n_beads < 5:
        raise ValueError("the preconditioner needs at least 5 beads per fiber")
    u = BANDWIDTH
    nb = n_beads
    place = zigzag_order(nb)
    out = np.empty((2 * nb, u + 1, n_fibers))
    jm = (np.arange(nb) - 1) % nb
    jp = (np.arange(nb) + 1) % nb
    for f in range(n_fibers):
        p = pos[f * nb : (f + 1) * nb]
        b = p[jp] - p  # bond j → j+1
        b[:, 0] -= lx * np.floor(b[:, 0] / lx + 0.5)
        l2 = np.einsum("ij,ij->i", b, b)
        t = b / np.sqrt(l2)[:, None]
        # gradients of φ_j with respect to beads j−1, j, j+1 (see forces.compute_forces)
        b1 = b[jm]
        g1 = np.stack([b1[:, 1], -b1[:, 0]], axis=1) / l2[jm][:, None]
        g2 = np.stack([-b[:, 1], b[:, 0]], axis=1) / l2[:, None]
        j = np.arange(nb)
        rows, cols, vals = [], [], []
        for beads, vecs, k in (((j, jp), (t, -t), k_bond),
                               ((jm, j, jp), (-g1, g1 - g2, g2), k_theta)):  # fmt: skip
            # k · v vᵀ, v stacked over the listed beads (one vector per bond or angle)
            for a, va in zip(beads, vecs, strict=True):
                for c, vc in zip(beads, vecs, strict=True):
                    for da in range(2):
                        for dc in range(2):
                            rows.append(2 * place[a] + da)
                            cols.append(2 * place[c] + dc)
                            vals.append(k * va[:, da] * vc[:, dc])
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        v = np.concatenate(vals)
        low = r >= c
        ab = np.zeros((u + 1, 2 * nb))
        if np.any(r[low] - c[low] > u):
            raise AssertionError("zig-zag bandwidth exceeded")  # a bug, not an input error
        np.add.at(ab, (r[low] - c[low], c[low]), v[low])
        ab[0] += shift
        L = cholesky_banded(ab, lower=True)
        L[0] = 1.0 / L[0]
        out[:, :, f] = L.T
    return out


@njit(cache=True)
def apply_preconditioner(factors, place, forces, out, n_fibers, n_beads, work):
    """out = M⁻¹ forces for every fiber (``work``: scratch array (2·n_beads, n_fibers))."""
    u = factors.shape[1] - 1
    m = 2 * n_beads
    for f in range(n_fibers):
        base = f * n_beads
        for j in range(n_beads):
            q = 2 * place[j]
            work[q, f] = forces[base + j, 0]
            work[q + 1, f] = forces[base + j, 1]
    # L y = b, column by column
    for k in range(m):
        for f in range(n_fibers):
            work[k, f] *= factors[k, 0, f]
        top = u if k + u < m else m - 1 - k
        for d in range(1, top + 1):
            for f in range(n_fibers):
                work[k + d, f] -= factors[k, d, f] * work[k, f]
    # Lᵀ x = y
    for i in range(m - 1, -1, -1):
        top = u if i + u < m else m - 1 - i
        for d in range(1, top + 1):
            for f in range(n_fibers):
                work[i, f] -= factors[i, d, f] * work[i + d, f]
        for f in range(n_fibers):
            work[i, f] *= factors[i, 0, f]
    for f in range(n_fibers):
        base = f * n_beads
        for j in range(n_beads):
            q = 2 * place[j]
            out[base + j, 0] = work[q, f]
            out[base + j, 1] = work[q + 1, f]
