"""Analytic energies and forces of the 2D bead-spring stack, compiled with numba.

Reduced LJ units (ε, σ, bead mass 1).  Beads are numbered fiber by fiber: bead j of fiber n
is ``n * n_beads + j``.  Positions are *not* wrapped into the box; every difference in x is
taken as a minimum image with period L_x, which is safe because bonds and interaction
ranges are far shorter than L_x/2.

Terms
-----
* bonds (k_b/2)(r − r0_j)² between j and j+1 (mod n_beads) of the same fiber;
* bending (k_θ/2)(φ_j − φ0_j)² with φ_j = atan2(b1 × b2, b1 · b2) the *signed* turning angle
  at bead j (b1 = r_j − r_{j−1}, b2 = r_{j+1} − r_j).  The signed angle is smooth through
  φ = 0, unlike the unsigned bond angle, whose energy has a kink when a curved triplet goes
  straight (minimisers stall on that kink);
* WCA 4ε[(σ/r)¹² − (σ/r)⁶] + ε for r < 2^(1/6)σ between all bead pairs except bonded
  neighbours (next-nearest neighbours of the same fiber are included);
* walls at y_lo and y_hi: the same WCA form in the distance h to the wall with σ_w = σ/2,
  i.e. the energy a bead would have with its mirror image; a bead touches a wall when its
  centre is 2^(1/6)σ/2 from it, half of the bead–bead contact distance.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "K_BOND",
    "R_WCA",
    "SIGMA_WALL",
    "CONTACT_DIAMETER",
    "build_neighbor_list",
    "compute_forces",
    "bonded_geometry",
    "signed_angle",
]

#: Bond stiffness k_b (ε/σ²).
K_BOND = 600.0
#: WCA cut-off 2^(1/6) σ: the bead–bead contact distance at zero force.
R_WCA = 2.0 ** (1.0 / 6.0)
#: Wall WCA length σ_w = σ/2 (contact at h = R_WCA/2).
SIGMA_WALL = 0.5
#: Thickness a fiber adds to the stack at zero force (σ): D = gap − 𝒩·CONTACT_DIAMETER.
CONTACT_DIAMETER = R_WCA


@njit(cache=True)
def _min_image(dx, lx):
    return dx - lx * np.floor(dx / lx + 0.5)


# Cephes atan: x + x z P(z)/Q(z), z = x², for |x| ≤ 0.66 (within 1 ulp of the correctly
# rounded atan there; measured against mpmath in tests/test_sim_forces.py)
_AP = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
       -1.228866684490136173410e2, -6.485021904942025371773e1)  # fmt: skip
_AQ = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
       4.853903996359136964868e2, 1.945506571482613964425e2)  # fmt: skip


@njit(cache=True, inline="always")
def signed_angle(cross, dot):
    """atan2(cross, dot): the signed turning angle between two bonds (rad).

    Consecutive bonds of a fiber turn by far less than 33°, so the angle is almost always
    atan(cross/dot) with cross/dot ≤ 0.66 in magnitude, where a rational approximation is
    as accurate as libm and about twice as fast (it is a third of the force evaluation);
    anything else goes to ``np.arctan2``.
    """
    if dot > 0.0:
        x = cross / dot
        if -0.66 <= x <= 0.66:
            z = x * x
            p = (((_AP[0] * z + _AP[1]) * z + _AP[2]) * z + _AP[3]) * z + _AP[4]
            q = ((((z + _AQ[0]) * z + _AQ[1]) * z + _AQ[2]) * z + _AQ[3]) * z + _AQ[4]
            return x + x * z * p / q
    return np.arctan2(cross, dot)


@njit(cache=True, inline="always")
def _wall_wca(h):
    """WCA energy (ε) and repulsive force (ε/σ) of a bead at distance h < 2^(1/6)σ_w."""
    s2 = SIGMA_WALL * SIGMA_WALL / (h * h)
    s6 = s2 * s2 * s2
    return 4.0 * (s6 * s6 - s6) + 1.0, 24.0 * (2.0 * s6 * s6 - s6) / h


@njit(cache=True)
def bonded_geometry(pos, n_fibers, n_beads, lx):
    """Bond lengths r_j (bead j → j+1) and signed turning angles φ_j at bead j.

    Returns
    -------
    r : ndarray (N,), phi : ndarray (N,)
    """
    n = n_fibers * n_beads
    r = np.empty(n)
    phi = np.empty(n)
    for f in range(n_fibers):
        base = f * n_beads
        for j in range(n_beads):
            i0 = base + (j - 1) % n_beads
            i1 = base + j
            i2 = base + (j + 1) % n_beads
            b1x = _min_image(pos[i1, 0] - pos[i0, 0], lx)
            b1y = pos[i1, 1] - pos[i0, 1]
            b2x = _min_image(pos[i2, 0] - pos[i1, 0], lx)
            b2y = pos[i2, 1] - pos[i1, 1]
            r[i1] = np.sqrt(b2x * b2x + b2y * b2y)
            phi[i1] = signed_angle(b1x * b2y - b1y * b2x, b1x * b2x + b1y * b2y)
    return r, phi


@njit(cache=True)
def build_neighbor_list(pos, n_fibers, n_beads, lx, y_lo, y_hi, r_list, capacity):
    """Pairs (i, j), i < j in bead order, closer than ``r_list``, from a cell list.

    Cells are at least ``r_list`` wide, periodic in x and bounded in y (beads outside
    [y_lo, y_hi] are put in the edge cells).  Bonded neighbours are excluded.

    Returns
    -------
    pi, pj : int64 arrays of length ``capacity``; n : number of pairs, or −1 when more than
    ``capacity`` pairs were found (call again with a larger capacity).
    """
    n = pos.shape[0]
    ncx = max(1, int(lx / r_list))
    height = max(y_hi - y_lo, r_list)
    ncy = max(1, int(height / r_list))
    wx = lx / ncx
    wy = height / ncy
    head = -np.ones(ncx * ncy, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    for i in range(n):
        xi = pos[i, 0] - lx * np.floor(pos[i, 0] / lx)
        ix = min(int(xi / wx), ncx - 1)
        iy = int((pos[i, 1] - y_lo) / wy)
        iy = min(max(iy, 0), ncy - 1)
        cx[i] = ix
        cy[i] = iy
        c = iy * ncx + ix
        nxt[i] = head[c]
        head[c] = i
    pi = np.empty(capacity, dtype=np.int64)
    pj = np.empty(capacity, dtype=np.int64)
    npair = 0
    r2 = r_list * r_list
    # with fewer than 3 cells in x the periodic stencil would visit a cell twice: then scan
    # every x cell of the neighbouring rows instead
    full_x = ncx < 3
    for i in range(n):
        fi = i // n_beads
        ji = i - fi * n_beads
        for dyc in range(-1, 2):
            jy = cy[i] + dyc
            if jy < 0 or jy >= ncy:
                continue
            nx_range = ncx if full_x else 3
            for k in range(nx_range):
                if full_x:
                    jx = k
                else:
                    jx = (cx[i] + k - 1) % ncx
                j = head[jy * ncx + jx]
                while j >= 0:
                    if j > i:
                        fj = j // n_beads
                        excluded = False
                        if fj == fi:
                            dj = abs(j - fj * n_beads - ji)
                            excluded = dj == 1 or dj == n_beads - 1
                        if not excluded:
                            dx = _min_image(pos[j, 0] - pos[i, 0], lx)
                            dy = pos[j, 1] - pos[i, 1]
                            if dx * dx + dy * dy < r2:
                                if npair >= capacity:
                                    return pi, pj, -1
                                pi[npair] = i
                                pj[npair] = j
                                npair += 1
                    j = nxt[j]
    return pi, pj, npair


@njit(cache=True)
def compute_forces(
    pos, forces, pi, pj, npair, n_fibers, n_beads, lx, y_lo, y_hi, r0, phi0, k_bond, k_theta
):
    """Fill ``forces`` (N, 2) with −∇U and return the energies and wall forces.

    Parameters
    ----------
    pos : ndarray (N, 2)
        Bead positions (σ).
    forces : ndarray (N, 2)
        Output, overwritten (ε/σ).
    pi, pj, npair
        Neighbour list from :func:`build_neighbor_list` (must include every pair within the
        WCA range).
    n_fibers, n_beads : int
    lx : float
        Box length (σ).
    y_lo, y_hi : float
        Wall positions (σ).
    r0 : ndarray (N,)
        Rest length of the bond from bead j to j+1 (σ).
    phi0 : ndarray (N,)
        Reference signed turning angle at bead j (rad).
    k_bond : float
        k_b (ε/σ²).
    k_theta : float
        k_θ (ε/rad²); κ = k_θ σ.

    Returns
    -------
    (E_bond, E_bend, E_wca, E_wall, F_lo, F_hi, W) : energies (ε), the forces the beads exert
    on the lower and upper wall (ε/σ, both ≥ 0 when the walls are pushed apart), and the
    axial virial W = L_x ∂E/∂L_x (ε) under an affine stretch of x (no wall term: the walls
    are flat in x).  W < 0 means the fibers push to lengthen the box.
    """
    n = pos.shape[0]
    for i in range(n):
        forces[i, 0] = 0.0
        forces[i, 1] = 0.0
    e_bond = 0.0
    e_bend = 0.0
    vir = 0.0
    e_wall = 0.0
    f_lo = 0.0
    f_hi = 0.0
    hc = R_WCA * SIGMA_WALL
    inv_lx = 1.0 / lx
    for f in range(n_fibers):
        base = f * n_beads
        last = base + n_beads - 1
        # One pass per fiber, bond j → j+1 built once: bond j−1 and its angle gradient are
        # carried over from the previous bead (∂φ_j/∂b1 = −∂φ_{j−1}/∂b2), and the forces on
        # beads j and j+1 are accumulated in registers; bead j−1 is complete after bead j.
        b1x = pos[base, 0] - pos[last, 0]
        b1x -= lx * np.floor(b1x * inv_lx + 0.5)
        b1y = pos[base, 1] - pos[last, 1]
        inv_l1sq = 1.0 / (b1x * b1x + b1y * b1y)
        g1x = b1y * inv_l1sq  # ∂φ/∂b1 = −(−b1y, b1x)/|b1|²
        g1y = -b1x * inv_l1sq
        a1x = 0.0  # force on bead j so far
        a1y = 0.0
        first_x = 0.0  # force on bead 0 from bead 0's own terms (added at the end)
        first_y = 0.0
        for j in range(n_beads):
            i1 = base + j
            i2 = i1 + 1 if j < n_beads - 1 else base
            b2x = pos[i2, 0] - pos[i1, 0]
            b2x -= lx * np.floor(b2x * inv_lx + 0.5)
            b2y = pos[i2, 1] - pos[i1, 1]
            # bond j -> j+1 (= b2)
            l2 = b2x * b2x + b2y * b2y
            l = np.sqrt(l2)
            inv_l = 1.0 / l
            dl = l - r0[i1]
            e_bond += 0.5 * k_bond * dl * dl
            g = k_bond * dl * inv_l
            vir += g * b2x * b2x
            # signed bending at bead j: φ = θ(b2) − θ(b1), ∂θ(b)/∂b = (−b_y, b_x)/|b|²
            dphi = signed_angle(b1x * b2y - b1y * b2x, b1x * b2x + b1y * b2y) - phi0[i1]
            e_bend += 0.5 * k_theta * dphi * dphi
            c = k_theta * dphi
            inv_l2 = inv_l * inv_l
            g2x = -b2y * inv_l2
            g2y = b2x * inv_l2
            vir += c * (g1x * b1x + g2x * b2x)
            # b1 = r_j − r_{j−1} and b2 = r_{j+1} − r_j, so F = −c ∂φ/∂r by the chain rule
            if j > 0:
                forces[i1 - 1, 0] += c * g1x
                forces[i1 - 1, 1] += c * g1y
            else:
                forces[last, 0] += c * g1x
                forces[last, 1] += c * g1y
            a1x += g * b2x - c * (g1x - g2x)
            a1y += g * b2y - c * (g1y - g2y)
            # walls (in this pass: one read of the bead instead of a second loop)
            y1 = pos[i1, 1]
            if y1 - y_lo < hc:
                ew, gw = _wall_wca(y1 - y_lo)
                e_wall += ew
                a1y += gw
                f_lo += gw
            if y_hi - y1 < hc:
                ew, gw = _wall_wca(y_hi - y1)
                e_wall += ew
                a1y -= gw
                f_hi += gw
            if j > 0:
                forces[i1, 0] += a1x
                forces[i1, 1] += a1y
            else:
                first_x = a1x
                first_y = a1y
            a1x = -g * b2x - c * g2x  # the next bead's share of this bond and angle
            a1y = -g * b2y - c * g2y
            b1x = b2x
            b1y = b2y
            g1x = -g2x
            g1y = -g2y
        forces[base, 0] += first_x + a1x
        forces[base, 1] += first_y + a1y
    e_wca = 0.0
    rc2 = R_WCA * R_WCA
    for p in range(npair):
        i = pi[p]
        j = pj[p]
        dx = pos[j, 0] - pos[i, 0]
        dx -= lx * np.floor(dx * inv_lx + 0.5)
        dy = pos[j, 1] - pos[i, 1]
        r2 = dx * dx + dy * dy
        if r2 < rc2:
            s2 = 1.0 / r2
            s6 = s2 * s2 * s2
            e_wca += 4.0 * (s6 * s6 - s6) + 1.0
            # −dU/dr / r = 24 (2 s12 − s6)/r²
            g = 24.0 * (2.0 * s6 * s6 - s6) * s2
            vir -= g * dx * dx
            forces[i, 0] -= g * dx
            forces[i, 1] -= g * dy
            forces[j, 0] += g * dx
            forces[j, 1] += g * dy
    return e_bond, e_bend, e_wca, e_wall, f_lo, f_hi, vir
