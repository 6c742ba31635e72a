"""Optional adapters that run fiberlab's bead-spring stack in established engines.

Two engines, both optional (``pip install "fiberlab[engines]"``, i.e. ``lammps[mpi]`` and
``openmm``); each is imported only when its function is called.

* :func:`openmm_single_point` — energies per term and forces of one configuration from
  OpenMM's Reference platform (double precision), for an exact comparison with
  :meth:`fiberlab.sim.protocol.StackModel.evaluate`.
* :func:`lammps_minimize` — FIRE minimisation at fixed walls in LAMMPS, one atom per bead,
  with fiberlab's convergence criterion, for a side-by-side of the minimum and the time to
  solution.

Both build the *same* system as :class:`~fiberlab.sim.protocol.StackModel` (reduced LJ
units, bead mass 1): harmonic bonds (k_b/2)(r − r0_j)² with the intrinsic rest lengths, WCA
between every pair except bonded neighbours (next-nearest neighbours of a fiber interact),
signed bending (k_θ/2)(φ_j − φ0_j)² with φ = atan2(b1 × b2, b1 · b2), WCA walls with
σ_w = σ/2 at y = 0 and y = gap, periodic along x with L_x = the stack's box.

What each engine needs to reproduce it (see docs/sim_engines.md):

* OpenMM: the bending term is a ``CustomCompoundBondForce`` over each triplet; raw particle
  coordinates in such a force are not minimum-imaged, so the expression takes the x
  differences modulo L_x itself (``dx − L_x floor(dx/L_x + 1/2)``, exactly fiberlab's
  minimum image; ``floor`` has derivative 0).
* LAMMPS: bending is not a native style (its angle styles use the unsigned angle), so it is
  supplied by ``fix external pf/callback``, computed by a numba kernel with fiberlab's
  formulas (the bending part of :func:`~fiberlab.sim.forces.compute_forces` alone).  The
  same callback applies fiberlab's no-sliding constraint (removes each fiber's mean x force,
  read from LAMMPS's force array after pair, bond and wall forces are in) and evaluates
  fiberlab's convergence criterion, which stops LAMMPS through ``fix halt``.
  Box relaxation (fiberlab's default ``relax_box``) has no counterpart here: compare with
  ``FireParams(relax_box=False)``.

The PyPI ``lammps[mpi]`` wheel links against ``libmpi.so.12`` from the ``mpich`` wheel,
installed into ``<prefix>/lib``, which is not on the loader path: ``import lammps`` then
fails with "libmpi.so.12: cannot open shared object file".  :func:`import_lammps` preloads
that library (``ctypes.CDLL(..., RTLD_GLOBAL)``) so no ``LD_LIBRARY_PATH`` is needed; setting
``LD_LIBRARY_PATH=$(python -c 'import sys; print(sys.prefix)')/lib`` before starting Python
works too.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from .forces import K_BOND, R_WCA, SIGMA_WALL, signed_angle
from .minimize import FireParams

__all__ = [
    "ENGINES_HINT",
    "import_openmm",
    "import_lammps",
    "openmm_single_point",
    "lammps_minimize",
    "LammpsResult",
]

ENGINES_HINT = (
    'install the optional engines with: pip install "fiberlab[engines]" '
    '(i.e. pip install openmm "lammps[mpi]")'
)


def import_openmm():
    """Import and return the ``openmm`` module, or raise ImportError naming the extra."""
    try:
        import openmm
    except ImportError as exc:
        raise ImportError(f"OpenMM is not installed; {ENGINES_HINT}") from exc
    return openmm


def _libmpi_candidates():
    roots = {sys.prefix, sys.exec_prefix, getattr(sys, "base_prefix", sys.prefix)}
    out = []
    for root in roots:
        out += sorted(glob.glob(os.path.join(root, "lib", "libmpi.so.12*")))
    for entry in sys.path:
        out += sorted(glob.glob(os.path.join(entry, "mpich", "lib", "libmpi.so.12*")))
    return out


def import_lammps():
    """Import and return the ``lammps`` module (preloading the wheel's libmpi if needed)."""
    try:
        import lammps
    except ImportError as exc:
        raise ImportError(f"LAMMPS is not installed; {ENGINES_HINT}") from exc
    try:
        lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"]).close()
        return lammps
    except OSError as first:
        for lib in _libmpi_candidates():
            try:
                ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
            except OSError:
                continue
            try:
                lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"]).close()
                return lammps
            except OSError:
                continue
        raise ImportError(
            f"LAMMPS is installed but its library does not load ({first}); the PyPI "
            "lammps[mpi] wheel needs libmpi.so.12 from the mpich wheel: set "
            "LD_LIBRARY_PATH to <python prefix>/lib, or reinstall with "
            f"{ENGINES_HINT}"
        ) from first


def _bonded_pairs_excluded(n_fibers, n_beads):
    """(i, i+1 mod N_b) of every fiber: the bonds, also the only non-bonded exclusions."""
    j = np.arange(n_beads)
    base = (np.arange(n_fibers) * n_beads)[:, None]
    a = (base + j[None, :]).ravel()
    b = (base + ((j + 1) % n_beads)[None, :]).ravel()
    return a, b


# --------------------------------------------------------------------------------------
# OpenMM


def openmm_single_point(stack, pos, gap, *, lx=None, model=None):
    """Energies per term and forces of ``pos`` from OpenMM's Reference platform.

    Parameters
    ----------
    stack : Stack
        The system; rest lengths and reference angles come from its
        :class:`~fiberlab.sim.protocol.StackModel` (or ``model``).
    pos : ndarray (N, 2)
        Bead positions (σ), unwrapped or not.
    gap : float
        Wall gap (σ); walls at y = 0 and y = gap.
    lx : float, optional
        Box length (σ); default the stack's L_x.

    Returns
    -------
    energies : dict
        e_bond, e_bend, e_wca, e_wall, energy (ε) — the keys of ``StackModel.evaluate``.
    forces : ndarray (N, 2)
        −∇U (ε/σ).  The z components OpenMM computes are zero (all beads at z = 0).
    """
    mm = import_openmm()
    from .protocol import StackModel

    m = StackModel(stack) if model is None else model
    lx = m.lx if lx is None else float(lx)
    pos = np.asarray(pos, dtype=float)
    n = m.n_fibers * m.n_beads
    if pos.shape != (n, 2):
        raise ValueError(f"pos must have shape ({n}, 2), got {pos.shape}")
    gap = float(gap)
    # periodic box: x = L_x; y and z large enough that no image interacts across them
    ly = max(gap, float(np.ptp(pos[:, 1]))) + 10.0
    system = mm.System()
    system.setDefaultPeriodicBoxVectors(mm.Vec3(lx, 0, 0), mm.Vec3(0, ly, 0), mm.Vec3(0, 0, 10.0))
    for _ in range(n):
        system.addParticle(1.0)
    a, b = _bonded_pairs_excluded(m.n_fibers, m.n_beads)

    bonds = mm.HarmonicBondForce()  # (k/2)(r − r0)², minimum image with PBC on
    bonds.setUsesPeriodicBoundaryConditions(True)
    for i, j in zip(a, b, strict=True):
        bonds.addBond(int(i), int(j), float(m.r0[i]), K_BOND)
    bonds.setForceGroup(0)
    system.addForce(bonds)

    # signed turning angle at bead j (atom 2) from b1 = r2 − r1 and b2 = r3 − r2
    bend = mm.CustomCompoundBondForce(
        3,
        "0.5*kt*(atan2(cr, dt) - phi0)^2;"
        "cr = b1x*b2y - b1y*b2x; dt = b1x*b2x + b1y*b2y;"
        "b1x = u1 - Lx*floor(u1/Lx + 0.5); u1 = x2 - x1; b1y = y2 - y1;"
        "b2x = u2 - Lx*floor(u2/Lx + 0.5); u2 = x3 - x2; b2y = y3 - y2",
    )
    bend.addGlobalParameter("kt", float(m.k_theta))
    bend.addGlobalParameter("Lx", lx)
    bend.addPerBondParameter("phi0")
    nb = m.n_beads
    for f in range(m.n_fibers):
        for j in range(nb):
            i1 = f * nb + j
            bend.addBond([f * nb + (j - 1) % nb, i1, f * nb + (j + 1) % nb], [float(m.phi0[i1])])
    bend.setForceGroup(1)
    system.addForce(bend)

    wca = mm.CustomNonbondedForce("4*(s6*s6 - s6) + 1; s6 = (1/r)^6")
    wca.setNonbondedMethod(mm.CustomNonbondedForce.CutoffPeriodic)
    wca.setCutoffDistance(R_WCA)  # hard cut-off: the WCA energy is 0 there anyway
    wca.setUseSwitchingFunction(False)
    wca.setUseLongRangeCorrection(False)
    for _ in range(n):
        wca.addParticle([])
    for i, j in zip(a, b, strict=True):
        wca.addExclusion(int(i), int(j))
    wca.setForceGroup(2)
    system.addForce(wca)

    hc = R_WCA * SIGMA_WALL
    wall_expr = f"step({hc!r} - h)*(4*(s6*s6 - s6) + 1); s6 = ({SIGMA_WALL!r}/h)^6; h = {{h}}"
    for h in ("y", f"{gap!r} - y"):
        wall = mm.CustomExternalForce(wall_expr.format(h=h))
        for i in range(n):
            wall.addParticle(i, [])
        wall.setForceGroup(3)
        system.addForce(wall)

    integ = mm.VerletIntegrator(1e-4)
    ctx = mm.Context(system, integ, mm.Platform.getPlatformByName("Reference"))
    xyz = np.zeros((n, 3))
    xyz[:, :2] = pos
    ctx.setPositions([mm.Vec3(*p) for p in xyz])
    names = ("e_bond", "e_bend", "e_wca", "e_wall")
    energies = {}
    for g, name in enumerate(names):
        st = ctx.getState(getEnergy=True, groups={g})
        energies[name] = float(st.getPotentialEnergy()._value)
    st = ctx.getState(getEnergy=True, getForces=True)
    energies["energy"] = float(st.getPotentialEnergy()._value)
    forces = np.asarray(st.getForces(asNumpy=True)._value, dtype=float)
    del ctx, integ
    return energies, np.ascontiguousarray(forces[:, :2])


# --------------------------------------------------------------------------------------
# LAMMPS


@dataclass(frozen=True)
class LammpsResult:
    """Outcome of :func:`lammps_minimize` (energies ε, forces ε/σ, times s).

    ``energy`` and the terms are fiberlab's evaluation of LAMMPS's final positions;
    ``lammps_pe`` is LAMMPS's own potential energy (pair + bond + walls + the callback's
    bending energy), ``lammps_f_lo``/``lammps_f_hi`` its wall fixes' forces.
    """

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
    lammps_pe: float
    lammps_f_lo: float
    lammps_f_hi: float
    seconds: float
    setup_seconds: float
    callback_seconds: float
    callback_calls: int
    pos: np.ndarray

    @property
    def energy(self) -> float:
        return self.e_bond + self.e_bend + self.e_wca + self.e_wall

    @property
    def converged(self) -> bool:
        return self.status == "converged"


@dataclass(frozen=True)
class _LammpsFire:
    """LAMMPS ``min_modify`` settings that make its FIRE the original FIRE (Bitzek 2006)."""

    original: bool = True

    def commands(self, max_step):
        if not self.original:  # LAMMPS's FIRE 2.0 defaults, only the step cap matched
            return [f"min_modify norm max dmax {max_step!r}"]
        return [
            "min_modify norm max integrator eulerimplicit tmax 10.0 tmin 1e-12 "
            "delaystep 5 dtgrow 1.1 dtshrink 0.5 alpha0 0.1 alphashrink 0.99 "
            f"vdfmax 1000000000 halfstepback no initialdelay no dmax {max_step!r}"
        ]


@njit(cache=True)
def _bend_forces(pos, fb, nf, nb, lx, phi0, k_theta):
    """Signed-bending energy and forces only (fiberlab's formulas), into ``fb``.

    Same terms as the bending part of :func:`~fiberlab.sim.forces.compute_forces`, without
    its bond work: this is what LAMMPS gets from the callback.
    """
    n = pos.shape[0]
    for i in range(n):
        fb[i, 0] = 0.0
        fb[i, 1] = 0.0
    e = 0.0
    for f in range(nf):
        base = f * nb
        for j in range(nb):
            i0 = base + (j - 1 if j > 0 else nb - 1)
            i1 = base + j
            i2 = base + (j + 1 if j < nb - 1 else 0)
            b1x = pos[i1, 0] - pos[i0, 0]
            b1x -= lx * np.floor(b1x / lx + 0.5)
            b1y = pos[i1, 1] - pos[i0, 1]
            b2x = pos[i2, 0] - pos[i1, 0]
            b2x -= lx * np.floor(b2x / lx + 0.5)
            b2y = pos[i2, 1] - pos[i1, 1]
            dphi = signed_angle(b1x * b2y - b1y * b2x, b1x * b2x + b1y * b2y) - phi0[i1]
            e += 0.5 * k_theta * dphi * dphi
            c = k_theta * dphi
            l1 = b1x * b1x + b1y * b1y
            l2 = b2x * b2x + b2y * b2y
            g1x = b1y / l1
            g1y = -b1x / l1
            g2x = -b2y / l2
            g2y = b2x / l2
            fb[i0, 0] += c * g1x
            fb[i0, 1] += c * g1y
            fb[i1, 0] -= c * (g1x - g2x)
            fb[i1, 1] -= c * (g1y - g2y)
            fb[i2, 0] -= c * g2x
            fb[i2, 1] -= c * g2y
    return e


@njit(cache=True)
def _callback_kernel(tag, x, f, fext, nlocal, ordered, fb, nf, nb, lx, gap, phi0, k_theta):
    """The fix-external work, compiled: bending forces, no-sliding projection, criterion.

    ``f`` holds LAMMPS's pair, bond and wall forces (local order); ``fext`` receives the
    bending forces minus each fiber's mean x force of the total.  Returns (E_bend, max bead
    force of the total, F_lo, F_hi).
    """
    for k in range(nlocal):
        i = tag[k] - 1
        ordered[i, 0] = x[k, 0]
        ordered[i, 1] = x[k, 1]
    e_bend = _bend_forces(ordered, fb, nf, nb, lx, phi0, k_theta)
    mean = np.zeros(nf)
    for k in range(nlocal):
        i = tag[k] - 1
        mean[i // nb] += fb[i, 0] + f[k, 0]
    for q in range(nf):
        mean[q] /= nb
    hc = R_WCA * SIGMA_WALL
    sw2 = SIGMA_WALL * SIGMA_WALL
    fmax2 = 0.0
    flo = 0.0
    fhi = 0.0
    for k in range(nlocal):
        i = tag[k] - 1
        gx = fb[i, 0] - mean[i // nb]
        gy = fb[i, 1]
        fext[k, 0] = gx
        fext[k, 1] = gy
        fext[k, 2] = 0.0
        tx = gx + f[k, 0]
        ty = gy + f[k, 1]
        f2 = tx * tx + ty * ty
        if f2 > fmax2:
            fmax2 = f2
        y = x[k, 1]
        h = y
        if h < hc:
            s6 = (sw2 / (h * h)) ** 3
            flo += 24.0 * (2.0 * s6 * s6 - s6) / h
        h = gap - y
        if h < hc:
            s6 = (sw2 / (h * h)) ** 3
            fhi += 24.0 * (2.0 * s6 * s6 - s6) / h
    return e_bend, np.sqrt(fmax2), flo, fhi


def _write_data(path, m, pos, lx, ylo, yhi):
    n = m.n_fibers * m.n_beads
    a, b = _bonded_pairs_excluded(m.n_fibers, m.n_beads)
    r0 = m.r0[a]
    types, inverse = np.unique(r0, return_inverse=True)
    x = np.mod(pos[:, 0], lx)
    mol = np.repeat(np.arange(1, m.n_fibers + 1), m.n_beads)
    with open(path, "w") as fh:
        fh.write("fiberlab stack\n\n")
        fh.write(f"{n} atoms\n{n} bonds\n1 atom types\n{len(types)} bond types\n\n")
        fh.write(f"0.0 {lx!r} xlo xhi\n{ylo!r} {yhi!r} ylo yhi\n-0.5 0.5 zlo zhi\n\n")
        fh.write("Masses\n\n1 1.0\n\nBond Coeffs\n\n")
        # LAMMPS harmonic bond: E = K (r − r0)², so K = k_b/2
        fh.write("".join(f"{t + 1} {0.5 * K_BOND!r} {float(r)!r}\n" for t, r in enumerate(types)))
        fh.write("\nAtoms # bond\n\n")
        fh.write(
            "".join(
                f"{i + 1} {mol[i]} 1 {float(x[i])!r} {float(pos[i, 1])!r} 0.0\n" for i in range(n)
            )
        )
        fh.write("\nBonds\n\n")
        fh.write(
            "".join(f"{k + 1} {inverse[k] + 1} {a[k] + 1} {b[k] + 1}\n" for k in range(len(a)))
        )


def lammps_minimize(
    stack,
    pos,
    gap,
    params: FireParams | None = None,
    *,
    lx=None,
    original_fire: bool = True,
    model=None,
    log_file=None,
) -> LammpsResult:
    """Minimise ``pos`` at walls 0 and ``gap`` with LAMMPS FIRE to fiberlab's criterion.

    The system is fiberlab's (module notes): ``atom_style bond``, one atom per bead, one
    molecule per fiber; ``pair_style lj/cut 2^(1/6)`` with ``pair_modify shift yes``
    (= WCA); ``special_bonds lj 0 1 1`` (only bonded neighbours excluded, as in fiberlab);
    ``bond_style harmonic`` with K = k_b/2 and one bond type per distinct rest length;
    ``fix wall/lj126`` faces at y = 0 and y = gap with σ_w = 1/2 and cut-off 2^(1/6)/2 (its
    energy is shifted to 0 at the cut-off: exactly fiberlab's wall); signed bending,
    the no-sliding constraint and the convergence test in ``fix external pf/callback``;
    ``fix halt`` on the callback's flag; ``fix enforce2d``; ``boundary p f p``,
    ``dimension 2``, ``thermo_modify norm no``, ``min_style fire``, ``min_modify norm max``.

    Parameters
    ----------
    stack : Stack
    pos : ndarray (N, 2)
        Start positions (σ); not modified.
    gap : float
        Wall gap (σ).
    params : FireParams, optional
        Used for dt0 (= LAMMPS ``timestep``; dt_max = 10 dt0 via ``tmax``), ``max_step``
        (``dmax``), ``f_tol``, ``balance_tol``, ``max_iter``, ``skin`` (``neighbor``).
        ``relax_box`` must be False and ``boost`` 0 (no LAMMPS counterpart).
    original_fire : bool
        True (default): ``min_modify`` set to the original FIRE parameters that fiberlab
        uses (N_min 5, f_inc 1.1, f_dec 0.5, α0 0.1, f_α 0.99, no half step back, no initial
        delay).  False: LAMMPS's FIRE 2.0 defaults (only ``dmax`` and the criterion set).
    log_file : str, optional
        LAMMPS log file (default: none).

    Returns
    -------
    LammpsResult
    """
    lmp_mod = import_lammps()
    from .protocol import StackModel

    p = FireParams(relax_box=False) if params is None else params
    if p.relax_box or p.boost != 0.0:
        raise ValueError(
            "lammps_minimize compares at fixed L_x with plain FIRE: pass "
            "FireParams(relax_box=False, boost=0)"
        )
    m = StackModel(stack) if model is None else model
    lx = m.lx if lx is None else float(lx)
    gap = float(gap)
    n = m.n_fibers * m.n_beads
    pos = np.ascontiguousarray(pos, dtype=float)
    if pos.shape != (n, 2):
        raise ValueError(f"pos must have shape ({n}, 2), got {pos.shape}")
    dt0 = float(p.time_steps(m.k_theta)[0])
    hc = R_WCA * SIGMA_WALL
    nf, nb = m.n_fibers, m.n_beads
    phi0 = np.ascontiguousarray(m.phi0)

    t_setup = time.perf_counter()
    lmp = lmp_mod.lammps(cmdargs=["-log", log_file or "none", "-screen", "none", "-nocite"])
    tmpdir = tempfile.mkdtemp(prefix="fiberlab-lammps-")
    data = os.path.join(tmpdir, "stack.data")
    try:
        _write_data(data, m, pos, lx, -1.0, gap + 1.0)
        lmp.commands_list(
            [
                "units lj",
                "dimension 2",
                "boundary p f p",
                "atom_style bond",
                "atom_modify map array",
                "bond_style harmonic",
                f"read_data {data}",
                f"pair_style lj/cut {R_WCA!r}",
                f"pair_coeff * * 1.0 1.0 {R_WCA!r}",
                "pair_modify shift yes",
                "special_bonds lj 0.0 1.0 1.0",
                f"neighbor {p.skin!r} bin",
                "neigh_modify delay 0 every 1 check yes",
                f"fix wall all wall/lj126 ylo 0.0 1.0 {SIGMA_WALL!r} {hc!r} "
                f"yhi {gap!r} 1.0 {SIGMA_WALL!r} {hc!r} units box",
                "fix_modify wall energy yes",
                "fix ext all external pf/callback 1 1",
                "fix_modify ext energy yes",
                "variable done equal f_ext[1]",
                "fix stop all halt 1 v_done > 0.5 error continue message no",
                "fix twod all enforce2d",
                "thermo_style custom step pe fnorm fmax",
                "thermo_modify norm no",
                "thermo 0",
                f"timestep {dt0!r}",
                "min_style fire",
                *_LammpsFire(original_fire).commands(p.max_step),
            ]
        )
        lmp.fix_external_set_vector_length("ext", 4)
        state = dict(cb=0.0, calls=0, fmax=np.inf, bal=np.inf, done=False)
        ordered = np.zeros((n, 2))
        fb = np.zeros((n, 2))

        def callback(caller, step, nlocal, tag, x, fext):
            t0 = time.perf_counter()
            f = lmp.numpy.extract_atom("f")  # pair + bond + walls so far (local order)
            e_bend, fmax, flo, fhi = _callback_kernel(
                tag, x, f, fext, nlocal, ordered, fb, nf, nb, lx, gap, phi0, m.k_theta
            )
            wall = flo + fhi
            bal = abs(flo - fhi) / wall if wall > 0 else 0.0
            done = fmax < p.f_tol and (wall <= p.f_tol or bal < p.balance_tol)
            lmp.fix_external_set_energy_global("ext", e_bend)
            lmp.fix_external_set_vector("ext", 1, 1.0 if done else 0.0)
            state["fmax"], state["bal"], state["done"] = fmax, bal, done
            state["calls"] += 1
            state["cb"] += time.perf_counter() - t0

        lmp.set_fix_external_callback("ext", callback, None)
        setup = time.perf_counter() - t_setup
        t0 = time.perf_counter()
        lmp.command(f"minimize 0.0 0.0 {int(p.max_iter)} {int(10 * p.max_iter)}")
        seconds = time.perf_counter() - t0
        iterations = int(lmp.extract_global("ntimestep"))
        done = bool(state["done"])
        pe = float(lmp.get_thermo("pe"))
        # fix wall global vector: force on each face (LMP_STYLE_GLOBAL = 0, LMP_TYPE_VECTOR = 1)
        wlo = float(lmp.extract_fix("wall", 0, 1, 0))
        whi = float(lmp.extract_fix("wall", 0, 1, 1))
        calls = int(state["calls"])
        x = lmp.numpy.extract_atom("x")
        tag = lmp.numpy.extract_atom("id")
        nloc = lmp.extract_global("nlocal")
        final = np.empty((n, 2))
        final[np.asarray(tag[:nloc], dtype=np.int64) - 1] = x[:nloc, :2]
        # undo LAMMPS's wrapping: each bead's image is the one nearest its start
        final[:, 0] += lx * np.rint((pos[:, 0] - final[:, 0]) / lx)
        cb_seconds = state["cb"]
    finally:
        lmp.close()
        try:
            os.remove(data)
            os.rmdir(tmpdir)
        except OSError:
            pass
    en, _ = m.evaluate(final, gap, lx=lx)
    if not np.isfinite(state["fmax"]):
        status = "non_finite"
    elif done:
        status = "converged"
    else:
        status = "max_iter"
    return LammpsResult(
        status=status,
        iterations=iterations,
        f_max=float(state["fmax"]),
        balance=float(state["bal"]),
        e_bond=float(en["e_bond"]),
        e_bend=float(en["e_bend"]),
        e_wca=float(en["e_wca"]),
        e_wall=float(en["e_wall"]),
        f_lo=float(en["F_lo"]),
        f_hi=float(en["F_hi"]),
        lammps_pe=pe,
        lammps_f_lo=wlo,
        lammps_f_hi=whi,
        seconds=seconds,
        setup_seconds=setup,
        callback_seconds=cb_seconds,
        callback_calls=calls,
        pos=final,
    )
