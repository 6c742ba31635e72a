"""FIRE energy minimisation of a stack at fixed wall gap, compiled with numba.

The loop is the *original* FIRE of Bitzek et al. (PRL 97, 170201, 2006): N_min = 5,
f_inc = 1.1, f_dec = 0.5, α0 = 0.1, f_α = 0.99, dt_max = 10 dt0, unit bead mass,
semi-implicit Euler steps and a cap on the largest bead displacement per step (it lets the
same loop resolve mild initial overlaps).  These parameters relax the stacks in about a
thousand iterations per compression step, where FIRE 2.0 with LAMMPS's defaults needs tens
of thousands (issue 6).

Preconditioning (``FireParams.precondition``, on by default): the dynamics move along
M⁻¹F with M each fiber's bonded Hessian at the start of the step plus a small shift
(:mod:`fiberlab.sim.precondition`), which removes the 10⁸ stiffness ratio between the long
free bending spans of loosely packed fibers and their zig-zag modes; measured 5–55× fewer
iterations to the same criterion (docs/simulations.md).

Constraint: the x position of each fiber's centre of mass is held fixed (the mean x force
of every fiber is removed).  Fibers can deform freely but cannot slide past each other along
x, as in the paper's simulations ("fiber rearrangements are forbidden"); it also removes the
zero mode of rigid translation along the periodic axis.

Box relaxation (``relax_box``, default on): the box length L_x is a degree of freedom too,
driven by the axial virial, so the fibers carry no mean axial stress.  The continuum theory
has no inextensibility constraint (ζ(x) lives on a fixed x range and only bends); at a fixed
period, flattening a wavy fiber would shorten its contour and compress its stiff bonds, which
was measured to stiffen the reference stack by 5–12 % over P_ref.  The box coordinate is
s = ln L_x with mass N (beads), every x scales affinely with e^s.

Convergence needs
* max_i |F_i| < ``f_tol`` (per-bead force, ε/σ), and
* the wall-force balance |F_lo − F_hi| / (F_lo + F_hi) < ``balance_tol`` whenever the walls
  carry a force above ``f_tol`` (the net y force on the stack is exactly F_lo − F_hi, so a
  small per-bead force alone does not guarantee a meaningful wall force near contact), and
* with box relaxation, a mean axial force per fiber |∂E/∂L_x| / 𝒩 < ``f_tol``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .forces import K_BOND, R_WCA, build_neighbor_list, compute_forces
from .precondition import apply_preconditioner, bonded_preconditioner, zigzag_order

__all__ = ["FireParams", "MinResult", "fire_minimize", "STATUS"]

#: Status codes of the compiled loop and their names in the run CSV.
STATUS = {0: "converged", 1: "max_iter", 2: "non_finite"}


@dataclass(frozen=True)
class FireParams:
    """Settings of the FIRE minimiser (reduced LJ units, bead mass 1).

    Attributes
    ----------
    dt : float or None
        Initial time step dt0 (LJ time).  None (default): dt_max = 0.75 · 2/ω_max with
        ω_max² = 16 k_θ + 4 k_b + 2500 ε/σ² (zig-zag bending mode, bond mode, and a
        compressed WCA contact), the explicit-Euler stability bound of the stiffest mode,
        and dt0 = dt_max / dt_max_factor.  A dt_max above that bound makes FIRE reset
        thousands of times (measured: 128 000 instead of 1 900 iterations at κ = 2000 ε σ).
    dt_max_factor : float
        dt_max = dt_max_factor · dt0.
    n_min, f_inc, f_dec, alpha0, f_alpha : original FIRE parameters.
    max_step : float
        Largest displacement of any bead in one step (σ).
    f_tol : float
        Per-bead force tolerance (ε/σ).
    balance_tol : float
        Relative wall-force balance tolerance.
    max_iter : int
        Iteration cap; the minimisation stops with status ``max_iter`` (never hangs).
    skin : float
        Verlet skin (σ): the list holds pairs within R_WCA + skin and is rebuilt when a bead
        has moved more than skin/2.
    relax_box : bool
        Let L_x relax to zero mean axial stress (see the module notes).
    boost : float
        0 (default) is plain FIRE.  > 0 adds ``boost`` × (the fiber's mean y force) to each
        bead's y velocity update, which lowers the effective mass of rigid layer translations
        (the slowest mode near first contact) by 1 + boost; the minimum is unchanged.
        Measured 1.2–1.6× fewer iterations at boost = 10 (benchmarks/sim.py).
        Ignored when ``precondition`` is on (the preconditioner already makes rigid
        translations light).
    precondition : bool
        Move along M⁻¹F, M = each fiber's bonded Gauss–Newton Hessian at the start positions
        + ``precondition_shift``·I (:mod:`fiberlab.sim.precondition`), instead of F.  The
        time step then comes from the largest eigenvalue of M⁻¹H (power iteration at the
        start, after 500 iterations and every 5 000) unless ``dt`` is given.  Same minimum, same
        criterion; far fewer iterations on stacks whose fibers touch at few points (see
        docs/simulations.md).
    precondition_shift : float
        c (ε/σ²), the stiffness the preconditioner gives to rigid motions and to bending
        modes softer than c.
    """

    dt: float | None = None
    dt_max_factor: float = 10.0
    n_min: int = 5
    f_inc: float = 1.1
    f_dec: float = 0.5
    alpha0: float = 0.1
    f_alpha: float = 0.99
    max_step: float = 0.1
    f_tol: float = 1e-6
    balance_tol: float = 1e-4
    max_iter: int = 200_000
    skin: float = 0.4
    relax_box: bool = True
    boost: float = 0.0
    precondition: bool = True
    precondition_shift: float = 1e-2

    def time_steps(self, k_theta: float, k_bond: float = K_BOND) -> tuple[float, float]:
        """(dt0, dt_max) for a given bending and bond stiffness."""
        if self.dt is not None:
            return float(self.dt), float(self.dt * self.dt_max_factor)
        omega = np.sqrt(16.0 * k_theta + 4.0 * k_bond + 2500.0)
        dt_max = 0.75 * 2.0 / omega
        return dt_max / self.dt_max_factor, dt_max

    def __post_init__(self):
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"FireParams.dt must be positive or None, got {self.dt!r}")
        for name in ("dt_max_factor", "f_inc", "max_step", "f_tol", "balance_tol", "skin",
                     "precondition_shift"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"FireParams.{name} must be positive, got {v!r}")
        if not (0 < self.f_dec < 1 and 0 < self.f_alpha < 1 and 0 < self.alpha0 < 1):
            raise ValueError("FireParams: f_dec, f_alpha and alpha0 must lie in (0, 1)")
        if self.max_iter < 1 or self.n_min < 0:
            raise ValueError("FireParams: max_iter must be >= 1 and n_min >= 0")


@dataclass(frozen=True)
class MinResult:
    """Outcome of one minimisation (energies in ε, forces in ε/σ)."""

    status: str
    iterations: int
    f_max: float
    balance: float
    e_bond: float
    e_bend: float
    e_wca: float
    e_wall: float
    f_lo: float
    f_hi: float
    n_rebuilds: int
    n_resets: int
    dt_final: float
    lx: float
    axial_force: float

    @property
    def energy(self) -> float:
        return self.e_bond + self.e_bend + self.e_wca + self.e_wall

    @property
    def converged(self) -> bool:
        return self.status == "converged"


@njit(cache=True)
def _precond_lambda_max(
    pos, n_fibers, n_beads, lx, y_lo, y_hi, r0, phi0, k_bond, k_theta, skin, factors, place,
    n_iter,
):  # fmt: skip
    """Largest eigenvalue of M⁻¹H at ``pos`` (power iteration, H·v by central differences)."""
    n = pos.shape[0]
    capacity = 8 * n + 64
    pi, pj, npair = build_neighbor_list(pos, n_fibers, n_beads, lx, y_lo, y_hi, R_WCA + skin,
                                        capacity)  # fmt: skip
    while npair < 0:
        capacity *= 2
        pi, pj, npair = build_neighbor_list(pos, n_fibers, n_beads, lx, y_lo, y_hi,
                                            R_WCA + skin, capacity)  # fmt: skip
    v = np.empty((n, 2))
    for i in range(n):  # a deterministic, rough start vector (zig-zag plus a slow wave)
        v[i, 0] = np.sin(1.3 * i)
        v[i, 1] = np.cos(0.7 * i) + (1.0 if i % 2 == 0 else -1.0)
    fp = np.zeros((n, 2))
    fm = np.zeros((n, 2))
    hv = np.zeros((n, 2))
    w = np.zeros((n, 2))
    work = np.zeros((2 * n_beads, n_fibers))
    xp = np.empty((n, 2))
    lam = 0.0
    eps = 1e-5
    for _ in range(n_iter):
        vmax = 0.0
        for i in range(n):
            vmax = max(vmax, abs(v[i, 0]), abs(v[i, 1]))
        if not (vmax > 0.0 and np.isfinite(vmax)):
            return 1.0  # H v = 0 (no forces vary): the bonded scale M⁻¹H ~ 1
        h = eps / vmax
        for i in range(n):
            xp[i, 0] = pos[i, 0] + h * v[i, 0]
            xp[i, 1] = pos[i, 1] + h * v[i, 1]
        compute_forces(xp, fp, pi, pj, npair, n_fibers, n_beads, lx, y_lo, y_hi, r0, phi0,
                       k_bond, k_theta)  # fmt: skip
        for i in range(n):
            xp[i, 0] = pos[i, 0] - h * v[i, 0]
            xp[i, 1] = pos[i, 1] - h * v[i, 1]
        compute_forces(xp, fm, pi, pj, npair, n_fibers, n_beads, lx, y_lo, y_hi, r0, phi0,
                       k_bond, k_theta)  # fmt: skip
        for i in range(n):
            hv[i, 0] = (fm[i, 0] - fp[i, 0]) / (2.0 * h)
            hv[i, 1] = (fm[i, 1] - fp[i, 1]) / (2.0 * h)
        apply_preconditioner(factors, place, hv, w, n_fibers, n_beads, work)
        nv = 0.0
        nw = 0.0
        for i in range(n):
            nv += v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
            nw += w[i, 0] * w[i, 0] + w[i, 1] * w[i, 1]
        lam = np.sqrt(nw / nv)
        if not (lam > 0.0 and np.isfinite(lam)):
            return 1.0
        inv = 1.0 / np.sqrt(nw)  # keep |v| = 1: the iterates would overflow as λ^k
        for i in range(n):
            v[i, 0] = w[i, 0] * inv
            v[i, 1] = w[i, 1] * inv
    return lam


@njit(cache=True)
def _dt_max_from_lambda(lam):
    # 0.75 of the explicit-Euler bound 2/√λ, with 20 % head-room for contacts that stiffen
    return 0.75 * 2.0 / np.sqrt(1.2 * lam)


@njit(cache=True)
def _fire_loop(
    pos, n_fibers, n_beads, lx, y_lo, y_hi, r0, phi0, k_bond, k_theta,
    dt0, dt_max, n_min, f_inc, f_dec, alpha0, f_alpha, max_step,
    f_tol, balance_tol, max_iter, skin, relax_box, boost, precond, factors, place, m_box,
    auto_dt,
):  # fmt: skip
    # Each iteration makes three passes over the beads besides the force evaluation (fiber
    # means; constraint + FIRE sums; velocity and position update + neighbour-list
    # displacement check): the loop is memory-bound, so fused passes are what make it fast.
    # Preconditioned (precond): the dynamics move along G = M⁻¹F (fiberlab.sim.precondition)
    # with the box coordinate's force divided by m_box; the power F·v still decides uphill.
    n = pos.shape[0]
    dirn = np.zeros((n, 2)) if precond else np.zeros((0, 2))
    work = np.zeros((2 * n_beads, n_fibers))
    fxm = np.zeros(n_fibers)
    fym = np.zeros(n_fibers)
    # box coordinate X = √M s, s = ln L_x, M = n: unit mass like the beads
    sqrt_m = np.sqrt(float(n))
    v_box = 0.0
    f_box = 0.0
    vel = np.zeros((n, 2))
    forces = np.zeros((n, 2))
    r_list = R_WCA + skin
    capacity = 8 * n + 64
    ref = pos.copy()
    n_rebuild = 0
    rebuild = True
    half_skin2 = 0.25 * skin * skin
    dt = dt0
    alpha = alpha0
    n_pos = 0
    n_reset = 0
    status = 1
    it = 0
    fmax = np.inf
    balance = np.inf
    e = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    axial = 0.0
    pi = np.empty(0, dtype=np.int64)
    pj = np.empty(0, dtype=np.int64)
    npair = 0
    inv_nb = 1.0 / n_beads
    while True:
        # neighbour list: rebuilt once any bead has moved more than skin/2 since the last one
        if rebuild:
            pi, pj, npair = build_neighbor_list(
                pos, n_fibers, n_beads, lx, y_lo, y_hi, r_list, capacity
            )
            while npair < 0:
                capacity *= 2
                pi, pj, npair = build_neighbor_list(
                    pos, n_fibers, n_beads, lx, y_lo, y_hi, r_list, capacity
                )
            ref[:, :] = pos
            n_rebuild += 1
        e = compute_forces(
            pos, forces, pi, pj, npair, n_fibers, n_beads, lx, y_lo, y_hi, r0, phi0,
            k_bond, k_theta,
        )  # fmt: skip
        # no sliding: remove each fiber's mean x force; boost: add to each bead's y velocity
        # update boost × the fiber's mean y force (see FireParams.boost)
        for f in range(n_fibers):
            sx = 0.0
            sy = 0.0
            for i in range(f * n_beads, (f + 1) * n_beads):
                sx += forces[i, 0]
                sy += forces[i, 1]
            fxm[f] = sx * inv_nb
            fym[f] = 0.0 if precond else boost * sy * inv_nb
        if relax_box:
            f_box = -e[6] / sqrt_m  # −∂E/∂X
            axial = abs(e[6]) / (lx * n_fibers)
        fmax2 = 0.0
        p = f_box * v_box
        vv = v_box * v_box
        ff = f_box * f_box
        for f in range(n_fibers):
            mx = fxm[f]
            for i in range(f * n_beads, (f + 1) * n_beads):
                fx = forces[i, 0] - mx
                fy = forces[i, 1]
                forces[i, 0] = fx
                f2 = fx * fx + fy * fy
                ff += f2
                if not f2 <= fmax2:  # NaN-safe: a NaN force makes fmax NaN (non_finite)
                    fmax2 = f2
                p += fx * vel[i, 0] + fy * vel[i, 1]
                vv += vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]
        fmax = np.sqrt(fmax2)
        g_box = f_box
        if precond:
            apply_preconditioner(factors, place, forces, dirn, n_fibers, n_beads, work)
            g_box = f_box / m_box
            ff = g_box * g_box
            for f in range(n_fibers):
                sx = 0.0
                for i in range(f * n_beads, (f + 1) * n_beads):
                    sx += dirn[i, 0]
                mx = sx * inv_nb
                for i in range(f * n_beads, (f + 1) * n_beads):
                    gx = dirn[i, 0] - mx
                    dirn[i, 0] = gx
                    ff += gx * gx + dirn[i, 1] * dirn[i, 1]
        else:
            dirn = forces
        f_lo = e[4]
        f_hi = e[5]
        wall = f_lo + f_hi
        balance = abs(f_lo - f_hi) / wall if wall > 0 else 0.0
        if not np.isfinite(fmax):
            status = 2
            break
        if fmax < f_tol and (wall <= f_tol or balance < balance_tol) and axial < f_tol:
            status = 0
            break
        if it >= max_iter:
            status = 1
            break
        it += 1
        if precond and auto_dt and (it == 500 or it % 5000 == 0):
            # overlaps resolved or contacts changed since the start: take dt_max afresh
            dt_max = _dt_max_from_lambda(_precond_lambda_max(
                pos, n_fibers, n_beads, lx, y_lo, y_hi, r0, phi0, k_bond, k_theta, skin,
                factors, place, 20))  # fmt: skip
            dt = min(dt, dt_max)
        # FIRE mixing v ← (1 − α) v + α |v| F/|F| (uphill: v ← 0), then the Euler step
        if p > 0.0:
            keep = 1.0 - alpha
            scale = alpha * np.sqrt(vv / ff) if ff > 0 else 0.0
            v_box = keep * v_box + scale * g_box
            if n_pos > n_min:
                dt = min(dt * f_inc, dt_max)
                alpha *= f_alpha
            n_pos += 1
        else:
            keep = 0.0
            scale = 0.0
            v_box = 0.0
            n_reset += 1
            if precond and n_pos <= n_min and vv > 0.0:
                # uphill again before dt could grow: dt_max is above the stability bound of
                # a contact that has stiffened since the start estimate, so lower it
                dt_max *= 0.9
            dt *= f_dec
            alpha = alpha0
            n_pos = 0
        a = scale + dt
        g = 1.0
        if relax_box:
            v_box += dt * g_box
            # affine stretch, capped at 1e-3 relative per step (bond strains are ~1e-3)
            g = np.exp(min(max(dt * v_box / sqrt_m, -1e-3), 1e-3))
        # velocity and position in one pass; the step cap (max_step) is checked on the way
        # and, when it binds (rare, far from the minimum), the step is redone shortened
        step2 = 0.0
        moved = 0.0
        for f in range(n_fibers):
            by = dt * fym[f]
            for i in range(f * n_beads, (f + 1) * n_beads):
                vx = keep * vel[i, 0] + a * dirn[i, 0]
                vy = keep * vel[i, 1] + a * dirn[i, 1] + by
                vel[i, 0] = vx
                vel[i, 1] = vy
                s2 = vx * vx + vy * vy
                if s2 > step2:
                    step2 = s2
                x = (pos[i, 0] + dt * vx) * g
                y = pos[i, 1] + dt * vy
                pos[i, 0] = x
                pos[i, 1] = y
                dx = x - ref[i, 0]
                dy = y - ref[i, 1]
                d2 = dx * dx + dy * dy
                if d2 > moved:
                    moved = d2
        longest = dt * np.sqrt(step2)
        if longest > max_step:
            h = dt * max_step / longest
            g_new = 1.0
            if relax_box:
                g_new = np.exp(min(max(h * v_box / sqrt_m, -1e-3), 1e-3))
            for i in range(n):
                pos[i, 0] = ((pos[i, 0] / g - dt * vel[i, 0]) + h * vel[i, 0]) * g_new
                pos[i, 1] = (pos[i, 1] - dt * vel[i, 1]) + h * vel[i, 1]
            moved = np.max((pos[:, 0] - ref[:, 0]) ** 2 + (pos[:, 1] - ref[:, 1]) ** 2)
            g = g_new
        lx *= g
        rebuild = moved > half_skin2
    return (
        status, it, fmax, balance, e[0], e[1], e[2], e[3], e[4], e[5],
        n_rebuild, n_reset, dt, lx, axial,
    )  # fmt: skip


def fire_minimize(
    pos, *, n_fibers, n_beads, lx, y_lo, y_hi, r0, phi0, k_theta, params=None, k_bond=K_BOND
) -> MinResult:
    """Minimise the energy of ``pos`` in place at fixed walls with FIRE.

    Parameters
    ----------
    pos : ndarray (n_fibers·n_beads, 2), float64, C-contiguous
        Start positions (σ); overwritten with the minimised ones.
    n_fibers, n_beads : int
    lx : float
        Box length (σ).
    y_lo, y_hi : float
        Wall positions (σ).
    r0, phi0 : ndarray (N,)
        Bond rest lengths (σ) and reference signed angles (rad).
    k_theta : float
        Angular stiffness k_θ = κ/σ (ε).
    params : FireParams, optional
    k_bond : float
        Bond stiffness (ε/σ²).

    Returns
    -------
    MinResult
        ``lx`` is the final box length (σ); with box relaxation the x coordinates in ``pos``
        are stretched to it.
    """
    p = FireParams() if params is None else params
    if pos.dtype != np.float64 or not pos.flags.c_contiguous or pos.ndim != 2:
        raise ValueError("pos must be a C-contiguous float64 array of shape (N, 2)")
    if pos.shape[0] != n_fibers * n_beads:
        raise ValueError("pos has the wrong number of beads")
    r0 = np.ascontiguousarray(r0, dtype=np.float64)
    phi0 = np.ascontiguousarray(phi0, dtype=np.float64)
    # non-finite positions go straight to the loop, which reports them as non_finite
    precond = bool(p.precondition) and bool(np.isfinite(pos).all())
    if precond:
        factors = bonded_preconditioner(pos, n_fibers, n_beads, lx, k_bond=k_bond,
                                        k_theta=k_theta, shift=p.precondition_shift)  # fmt: skip
        place = zigzag_order(n_beads).astype(np.int64)
        if p.dt is None:
            lam = _precond_lambda_max(pos, int(n_fibers), int(n_beads), float(lx), float(y_lo),
                                      float(y_hi), r0, phi0, float(k_bond), float(k_theta),
                                      float(p.skin), factors, place, 20)  # fmt: skip
            dt_max = _dt_max_from_lambda(lam)
            dt0 = dt_max / p.dt_max_factor
        else:
            dt0, dt_max = p.time_steps(k_theta, k_bond)
        m_box = k_bond + p.precondition_shift
    else:
        dt0, dt_max = p.time_steps(k_theta, k_bond)
        factors = np.zeros((0, 1, 1))
        place = np.zeros(0, dtype=np.int64)
        m_box = 1.0
    out = _fire_loop(
        pos, int(n_fibers), int(n_beads), float(lx), float(y_lo), float(y_hi),
        r0, phi0, float(k_bond), float(k_theta), float(dt0), float(dt_max),
        int(p.n_min), float(p.f_inc), float(p.f_dec), float(p.alpha0), float(p.f_alpha),
        float(p.max_step), float(p.f_tol), float(p.balance_tol), int(p.max_iter), float(p.skin),
        bool(p.relax_box), float(p.boost), precond, factors, place, float(m_box),
        p.dt is None,
    )  # fmt: skip
    status, it, fmax, bal, eb, ea, ew, ewall, flo, fhi, nreb, nres, dt_end, lx_end, ax = out
    return MinResult(
        status=STATUS[int(status)],
        iterations=int(it),
        f_max=float(fmax),
        balance=float(bal),
        e_bond=float(eb),
        e_bend=float(ea),
        e_wca=float(ew),
        e_wall=float(ewall),
        f_lo=float(flo),
        f_hi=float(fhi),
        n_rebuilds=int(nreb),
        n_resets=int(nres),
        dt_final=float(dt_end),
        lx=float(lx_end),
        axial_force=float(ax),
    )
