"""Quasi-static compression of a stack between two walls: placement, steps, records, resume.

Reduced LJ units (σ, ε).  The gap reported as ``D`` is the *thin-fiber* gap of the theory,
D = gap − 𝒩·σ_c, with gap the distance between the wall planes and σ_c = 2^(1/6)σ the
thickness one fiber adds at zero force (the bead–bead WCA range; each wall adds half of it).
For the reference stack this makes D0 = 𝒩 d0 exactly, so simulation and P_ref share the
same D0 with no fitted offset.  Under load the contacts are compressed below σ_c: that is the
excluded-volume regime at strong compression, visible as a stress well above the bending law.

Protocol
--------
1. Place the intrinsic shapes so that each fiber just touches the one below where they are
   closest (beads share the x grid, so that is a vertical bead–bead distance σ_c) and the
   walls touch the lowest trough and highest crest: zero force, the first-contact gap D0.
   (With an explicit ``spacing`` the fibers are stacked at that centre-line offset instead;
   mild overlaps are relaxed away by a soft pre-minimisation, bad ones are an error.)
2. Close the walls in geometric steps D_k = D0 (D_end/D0)^(k/n), k = 1 … n.  Before each
   minimisation the previous state is stretched affinely in the thin-fiber coordinate
   (y − (n + ½)σ_c scaled by D_k/D_{k−1}), the homogeneous guess that keeps FIRE short.
3. Minimise with FIRE (:mod:`fiberlab.sim.minimize`) and record D, the wall forces,
   P^(2d) = F/L_x (F the mean of both walls), energies per term, iterations, max force, the
   status and the energy cross-check P_E = −ΔE/(L_x ΔD) between consecutive steps.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ConfigError, InputError
from .forces import (
    CONTACT_DIAMETER,
    K_BOND,
    R_WCA,
    bonded_geometry,
    build_neighbor_list,
    compute_forces,
)
from .minimize import FireParams, MinResult, fire_minimize
from .systems import Stack

__all__ = [
    "Protocol",
    "StackModel",
    "contact_positions",
    "compression_gaps",
    "run_compression",
    "extend_run",
    "load_run",
    "RUN_COLUMNS",
    "OVERLAP_DISTANCE",
    "MIN_FIBER_THICKNESS",
    "MAX_REFINE",
]

#: Closer non-bonded beads than this (σ) in a start configuration are an error, not a mild
#: overlap for the pre-relaxation to fix (the WCA energy there is > 100 ε).
OVERLAP_DISTANCE = 0.75
#: A wall gap below 𝒩 × this (σ) cannot hold the fibers (WCA energy ≈ 8 ε per contact).
MIN_FIBER_THICKNESS = 0.9

RUN_COLUMNS = (
    "step", "D", "d", "D_over_D0", "gap", "Lx", "axial_force", "P2d", "P_energy", "F_lo",
    "F_hi", "balance", "e_bond", "e_bend", "e_wca", "e_wall", "energy", "iterations",
    "f_max", "status", "n_rebuilds", "seconds",
)  # fmt: skip


@dataclass(frozen=True)
class Protocol:
    """Compression protocol.

    Attributes
    ----------
    D_end_ratio : float
        Last thin-fiber gap over the first-contact one, D_end/D0, < 1.  In (0, 1) the steps
        are geometric in D; ≤ 0 reaches into the excluded-volume regime (contacts squeezed
        below σ_c) with steps geometric in the wall gap instead.
    n_steps : int
        Geometric compression steps after the contact state.
    fire : FireParams
        Minimiser settings (tolerances, iteration cap).
    spacing : float or None
        Centre-line offset between consecutive fibers at the start (σ); None = stack at
        first contact (no overlaps by construction).
    save_snapshots : bool
        Keep every step's positions in ``final.npz`` (float32).
    f_tol_rel : float or None
        A stress-relative force tolerance on top of ``fire.f_tol``: a step is relaxed only
        when also max_i |F_i| ≤ f_tol_rel · P^(2d) σ, the load one bead carries, with P^(2d)
        the step's recorded ``P2d`` (the step is minimised again, from where it stopped,
        aiming at :data:`REFINE_AIM` of that bound; at most :data:`MAX_REFINE` times, never
        tighter than 1e-3 ``fire.f_tol``, and a re-minimisation that does not converge is
        undone, so only those limits leave a step above the bound).  An absolute
        tolerance relaxes a stack that carries less stress less far relative to its load: a
        2× copy of a stack carries 1/8 of it (docs/simulations.md, "f_tol").  None: the
        absolute tolerance alone, as every run before this option.
    """

    D_end_ratio: float = 0.2
    n_steps: int = 30
    fire: FireParams = field(default_factory=FireParams)
    spacing: float | None = None
    save_snapshots: bool = True
    f_tol_rel: float | None = None

    def __post_init__(self):
        if not (np.isfinite(self.D_end_ratio) and self.D_end_ratio < 1):
            raise ValueError(f"D_end_ratio must be finite and < 1, got {self.D_end_ratio!r}")
        if self.n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {self.n_steps!r}")
        if self.spacing is not None and not self.spacing > 0:
            raise ValueError(f"spacing must be positive, got {self.spacing!r}")
        if self.f_tol_rel is not None and not (np.isfinite(self.f_tol_rel) and self.f_tol_rel > 0):
            raise ValueError(f"f_tol_rel must be positive or None, got {self.f_tol_rel!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Protocol:
        data = dict(data)
        fire = data.pop("fire", {})
        return cls(fire=FireParams(**fire), **data)


def contact_positions(stack: Stack, spacing: float | None = None):
    """Bead positions of the stack at first contact (or at a given centre-line spacing).

    Returns
    -------
    pos : ndarray (𝒩·N_b, 2) (σ)
    gap : float
        Wall gap (σ), lower wall at y = 0.
    """
    z = stack.zeta0
    sc = CONTACT_DIAMETER
    offsets = np.empty(stack.n_fibers)
    offsets[0] = 0.5 * sc - z[0].min()
    for n in range(1, stack.n_fibers):
        if spacing is None:
            step = np.max(z[n - 1] - z[n]) + sc
        else:
            step = float(spacing)
        offsets[n] = offsets[n - 1] + step
    gap = float(offsets[-1] + z[-1].max() + 0.5 * sc)
    pos = np.empty((stack.n_fibers * stack.n_beads, 2))
    pos[:, 0] = np.tile(stack.x, stack.n_fibers)
    pos[:, 1] = (z + offsets[:, None]).ravel()
    return pos, gap


def compression_gaps(D0: float, protocol: Protocol, n_fibers: int) -> np.ndarray:
    """Thin-fiber gaps D_0 … D_n from D0 down to D_end_ratio·D0 (σ).

    Geometric in D when D_end_ratio > 0; geometric in the wall gap D + 𝒩σ_c otherwise (D
    then crosses zero into the excluded-volume regime).
    """
    t = np.arange(protocol.n_steps + 1) / protocol.n_steps
    if protocol.D_end_ratio > 0:
        return D0 * protocol.D_end_ratio**t
    off = n_fibers * CONTACT_DIAMETER
    g0, g1 = D0 + off, protocol.D_end_ratio * D0 + off
    if g1 <= 0:
        raise InputError(f"D_end_ratio = {protocol.D_end_ratio} gives a negative wall gap")
    return g0 * (g1 / g0) ** t - off


class StackModel:
    """Topology and force field of one stack: reference geometry, energies, minimisation.

    Parameters
    ----------
    stack : Stack
        Intrinsic shapes; bond rest lengths and reference angles are taken from them, so the
        intrinsic shape is stress-free.
    """

    def __init__(self, stack: Stack):
        self.stack = stack
        self.n_fibers = stack.n_fibers
        self.n_beads = stack.n_beads
        self.lx = stack.Lx
        self.k_theta = stack.kappa / (stack.Lx / stack.n_beads)  # κ = k_θ h, h = σ
        pos, _ = contact_positions(stack)
        self.r0, self.phi0 = bonded_geometry(pos, self.n_fibers, self.n_beads, self.lx)

    def thickness_offsets(self) -> np.ndarray:
        """(n + ½)σ_c per bead: the excluded thickness below fiber n's centre line (σ)."""
        n = np.repeat(np.arange(self.n_fibers), self.n_beads)
        return (n + 0.5) * CONTACT_DIAMETER

    def gap_from_D(self, D):
        return np.asarray(D, float) + self.n_fibers * CONTACT_DIAMETER

    def D_from_gap(self, gap):
        return np.asarray(gap, float) - self.n_fibers * CONTACT_DIAMETER

    def evaluate(self, pos, gap, *, lx=None, skin=0.4):
        """Energies (ε) and forces (ε/σ) at ``pos`` with walls at 0 and ``gap``.

        Parameters
        ----------
        pos : ndarray (N, 2)
        gap : float
            Wall gap (σ).
        lx : float, optional
            Box length (σ); default the intrinsic L_x.

        Returns
        -------
        energies : dict with e_bond, e_bend, e_wca, e_wall, energy, F_lo, F_hi and the axial
            virial W = L_x ∂E/∂L_x
        forces : ndarray (N, 2)
        """
        lx = self.lx if lx is None else float(lx)
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        pi, pj, npair = self._pairs(pos, gap, 2.0 ** (1 / 6) + skin, lx)
        forces = np.zeros_like(pos)
        eb, ea, ew, ewall, flo, fhi, vir = compute_forces(
            pos, forces, pi, pj, npair, self.n_fibers, self.n_beads, lx, 0.0, float(gap),
            self.r0, self.phi0, K_BOND, self.k_theta,
        )  # fmt: skip
        en = dict(
            e_bond=eb,
            e_bend=ea,
            e_wca=ew,
            e_wall=ewall,
            energy=eb + ea + ew + ewall,
            F_lo=flo,
            F_hi=fhi,
            virial=vir,
        )
        return en, forces

    def _pairs(self, pos, gap, r_list, lx=None):
        lx = self.lx if lx is None else float(lx)
        capacity = 8 * pos.shape[0] + 64
        while True:
            pi, pj, npair = build_neighbor_list(
                pos, self.n_fibers, self.n_beads, lx, 0.0, float(gap), r_list, capacity
            )
            if npair >= 0:
                return pi, pj, npair
            capacity *= 2

    def min_distance(self, pos, gap) -> float:
        """Smallest non-bonded bead distance (σ) in the intrinsic box, inf if none within 2σ."""
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        pi, pj, npair = self._pairs(pos, gap, 2.0)
        if npair == 0:
            return float("inf")
        dx = pos[pj[:npair], 0] - pos[pi[:npair], 0]
        dx -= self.lx * np.floor(dx / self.lx + 0.5)
        dy = pos[pj[:npair], 1] - pos[pi[:npair], 1]
        return float(np.sqrt(np.min(dx * dx + dy * dy)))

    def minimize(self, pos, gap, params: FireParams | None = None, *, lx=None) -> MinResult:
        """FIRE-minimise ``pos`` in place with walls at 0 and ``gap`` (σ), box ``lx``."""
        lx = self.lx if lx is None else float(lx)
        if gap < self.n_fibers * MIN_FIBER_THICKNESS:
            raise InputError(
                f"wall gap {gap:.3f} σ is smaller than {self.n_fibers} fibers can fill "
                f"({self.n_fibers} × {MIN_FIBER_THICKNESS} σ)"
            )
        return fire_minimize(
            pos, n_fibers=self.n_fibers, n_beads=self.n_beads, lx=lx, y_lo=0.0,
            y_hi=float(gap), r0=self.r0, phi0=self.phi0, k_theta=self.k_theta, params=params,
        )  # fmt: skip


#: Re-minimisations of one step a stress-relative tolerance (Protocol.f_tol_rel) may ask for.
MAX_REFINE = 4

#: A re-minimisation aims this far below the stress-relative bound: the load it is relative
#: to moves as the step relaxes further, and an aim at the bound itself lands on either side
#: of it by a hair that depends on the BLAS and numba build.
REFINE_AIM = 0.8


def _load_per_bead(res: MinResult) -> float:
    """P^(2d) σ with σ = 1: the wall force per box length, as run.csv's ``P2d``."""
    return 0.5 * (res.f_lo + res.f_hi) / res.lx


def _relax(model: StackModel, pos, gap, protocol: Protocol, lx):
    """Minimise one step in place; with ``f_tol_rel``, again with a tighter tolerance until
    the largest bead force is at most that fraction of the load per bead of the state it
    ends in.  (result, iterations)."""
    fire = protocol.fire
    res = model.minimize(pos, gap, fire, lx=lx)
    iterations = res.iterations
    if protocol.f_tol_rel is None:
        return res, iterations
    floor = 1e-3 * protocol.fire.f_tol
    for _ in range(MAX_REFINE):
        bound = protocol.f_tol_rel * _load_per_bead(res)
        # an unloaded step (first contact) has nothing to be relative to
        if bound <= 0 or not res.converged or res.f_max <= bound or fire.f_tol <= floor:
            break
        fire = replace(fire, f_tol=max(REFINE_AIM * bound, floor))
        kept = pos.copy()
        again = model.minimize(pos, gap, fire, lx=res.lx)
        iterations += again.iterations
        if not again.converged:  # keep the state that met the absolute criterion
            pos[...] = kept
            break
        res = again
    return res, iterations


def _check_start(model: StackModel, pos, gap, path=None):
    ymin, ymax = pos[:, 1].min(), pos[:, 1].max()
    if ymin <= 0 or ymax >= gap:
        raise InputError("initial beads lie outside the walls", path)
    dmin = model.min_distance(pos, gap)
    if dmin < OVERLAP_DISTANCE:
        raise InputError(
            f"overlapping initial beads: two non-bonded beads are {dmin:.3f} σ apart "
            f"(< {OVERLAP_DISTANCE} σ); increase the spacing",
            path,
        )
    return dmin


def _soft_prerelax(model: StackModel, pos, gap, fire: FireParams, path=None):
    """Push mildly overlapping fibers apart with the walls out of reach, then re-wall.

    FIRE's step cap keeps the first steps of the (steep but finite) WCA repulsion gentle.
    The box is kept fixed so L_x stays the intrinsic one.  Returns positions and the wall
    gap that just encloses them (zero wall force).
    """
    pos = pos.copy()
    extra = 2.0 * model.n_fibers * CONTACT_DIAMETER
    pos[:, 1] += 0.5 * extra
    params = FireParams(**{**asdict(fire), "relax_box": False})
    res = model.minimize(pos, gap + extra, params)
    if not res.converged:
        raise InputError(
            f"soft pre-relaxation of overlapping beads did not converge ({res.status}); "
            "increase the spacing",
            path,
        )
    pos[:, 1] -= pos[:, 1].min() - 0.5 * CONTACT_DIAMETER
    return pos, float(pos[:, 1].max() + 0.5 * CONTACT_DIAMETER)


def _atomic_write(path: Path, writer):
    from ..io.atomic import atomic_write_file

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_file(path, writer)


def _npz_writer(arrays):
    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    return write


def _meta(stack: Stack, protocol: Protocol) -> dict:
    return _meta_of(stack.params, protocol)


def _meta_of(system: dict, protocol: Protocol) -> dict:
    return {"system": system, "protocol": protocol.to_dict(), "format": 1}


def _same_run(old: dict, meta: dict) -> bool:
    # compare through the dataclasses, so that a field added later with a default value
    # does not orphan runs written before it existed
    try:
        old_protocol = Protocol.from_dict(old["protocol"])
    except (KeyError, TypeError, ValueError):
        return False
    same_system = old.get("system") == json.loads(json.dumps(meta["system"]))
    return same_system and old_protocol == Protocol.from_dict(meta["protocol"])


def extend_run(src_dir, dst_dir, protocol: Protocol) -> Path:
    """Seed ``dst_dir`` with the finished run in ``src_dir`` as the first steps of a deeper
    run of ``protocol``, so that continuing it costs only the new steps.

    ``protocol`` must be the finished run's with more steps along the same gaps (its first
    ``n_steps + 1`` gaps equal the finished run's to 1e-12; every other field equal).
    ``dst_dir`` then holds what an interrupted run of ``protocol`` leaves after the finished
    run's last step (``run.csv``, ``state.npz``, ``meta.json``), and
    :func:`run_compression` resumes it from there, as it resumes any interrupted run (or a
    sweep does, where ``dst_dir`` is one of its task folders).  ``src_dir`` is only read.

    Parameters
    ----------
    src_dir, dst_dir : path
        A finished run folder; a new or empty folder.
    protocol : Protocol

    Returns
    -------
    Path of ``dst_dir``.

    Raises
    ------
    ConfigError
        ``src_dir`` holds no finished run; ``protocol`` does not continue its steps;
        ``dst_dir`` is not empty.
    """
    src, dst = Path(src_dir), Path(dst_dir)
    names = ("meta.json", "run.csv", "final.npz")
    if not all((src / n).is_file() for n in names):
        raise ConfigError("no finished run to extend (meta.json, run.csv and final.npz "
                          "needed)", src)  # fmt: skip
    if dst.exists() and (not dst.is_dir() or any(dst.iterdir())):
        raise ConfigError("the folder to extend a run into must be new or empty", dst)
    old = json.loads((src / "meta.json").read_text())
    try:
        old_protocol = Protocol.from_dict(old["protocol"])
    except (KeyError, TypeError, ValueError):
        raise ConfigError("meta.json holds no protocol fiberlab can read", src) from None
    run = pd.read_csv(src / "run.csv")
    fin = np.load(src / "final.npz")
    n_old = old_protocol.n_steps
    if protocol.n_steps <= n_old:
        raise ConfigError(f"protocol has {protocol.n_steps} steps, the run already "
                          f"{n_old}: nothing to extend", src)  # fmt: skip
    same = replace(old_protocol, D_end_ratio=protocol.D_end_ratio, n_steps=protocol.n_steps)
    if same != protocol:
        raise ConfigError("protocol differs from the run's in more than its depth "
                          "(D_end_ratio, n_steps)", src)  # fmt: skip
    gaps = compression_gaps(float(fin["D0"]), protocol, int(fin["n_fibers"]))[: n_old + 1]
    if len(run) != n_old + 1 or not np.allclose(gaps, fin["D"], rtol=1e-12, atol=0):
        raise ConfigError(f"protocol's first {n_old + 1} gaps are not the run's steps "
                          f"(D_end_ratio = {protocol.D_end_ratio:g} over {protocol.n_steps} "
                          f"steps does not continue {old_protocol.D_end_ratio:g} over "
                          f"{n_old})", src)  # fmt: skip
    state = {"pos": np.asarray(fin["pos_final"], np.float64),
             "lx": np.float64(fin["Lx_final"]), "next_step": np.int64(len(run))}  # fmt: skip
    if protocol.save_snapshots:  # the same flag as the finished run's, which kept them
        state["snapshots"] = fin["snapshots"]
    # any part of this written alone (an interruption) leaves a folder run_compression still
    # runs right, resumed or afresh
    _atomic_write(dst / "run.csv", lambda t: run.to_csv(t, index=False))
    _atomic_write(dst / "state.npz", _npz_writer(state))
    meta = _meta_of(old["system"], protocol)
    _atomic_write(dst / "meta.json", lambda t: Path(t).write_text(json.dumps(meta, indent=1)))
    return dst


def load_run(out_dir):
    """Read a finished or partial run: (DataFrame of steps, dict of final arrays or None)."""
    out_dir = Path(out_dir)
    csv = out_dir / "run.csv"
    df = pd.read_csv(csv) if csv.exists() else pd.DataFrame(columns=list(RUN_COLUMNS))
    fin = out_dir / "final.npz"
    arrays = dict(np.load(fin)) if fin.exists() else None
    return df, arrays


def run_compression(
    stack: Stack, protocol: Protocol | None = None, *, out_dir=None, progress=None
) -> pd.DataFrame:
    """Compress a stack from first contact to D_end and record every step.

    Parameters
    ----------
    stack : Stack
    protocol : Protocol, optional
    out_dir : path, optional
        Where ``run.csv`` (one row per step), ``state.npz`` (positions after the last finished
        step, for resuming), ``final.npz`` (intrinsic and final positions, snapshots, gaps) and
        ``meta.json`` go.  An existing folder of the *same* system and protocol is resumed
        (finished: read back; partial: continued from the last step); a different one is a
        :class:`~fiberlab.errors.ConfigError`.
    progress : callable, optional
        Called as ``progress(step, n_steps)`` after each step.

    Returns
    -------
    DataFrame with the columns :data:`RUN_COLUMNS` (units: lengths σ, energies ε, forces ε/σ,
    P2d and P_energy ε/σ²).  Rows whose minimisation hit the iteration cap have
    ``status == "max_iter"``; the run goes on from that state.
    """
    protocol = Protocol() if protocol is None else protocol
    model = StackModel(stack)
    out = None if out_dir is None else Path(out_dir)
    meta = _meta(stack, protocol)
    rows: list[dict] = []
    meta_path = None if out is None else out / "meta.json"
    if meta_path is not None and meta_path.exists():
        old = json.loads(meta_path.read_text())
        if not _same_run(old, meta):
            raise ConfigError(
                "folder holds a run of a different system or protocol; use another out_dir",
                out,
            )
        if (out / "final.npz").exists():
            return pd.read_csv(out / "run.csv")

    pos0, gap0 = contact_positions(stack, protocol.spacing)
    dmin = _check_start(model, pos0, gap0, out)
    if dmin < R_WCA * (1 - 1e-9):
        pos0, gap0 = _soft_prerelax(model, pos0, gap0, protocol.fire, out)
    D0 = float(model.D_from_gap(gap0))
    gaps_D = compression_gaps(D0, protocol, stack.n_fibers)
    gap_end = float(model.gap_from_D(gaps_D[-1]))
    if gap_end < stack.n_fibers * MIN_FIBER_THICKNESS:
        raise InputError(
            f"final wall gap {gap_end:.3f} σ is smaller than {stack.n_fibers} fibers can fill "
            f"({stack.n_fibers} × {MIN_FIBER_THICKNESS} σ); raise D_end_ratio"
        )
    # written only once the input has passed its checks, so a rejected run leaves no folder
    # that would block a corrected one
    if meta_path is not None and not meta_path.exists():
        out.mkdir(parents=True, exist_ok=True)
        _atomic_write(meta_path, lambda t: Path(t).write_text(json.dumps(meta, indent=1)))
    pos = pos0.copy()
    lx = stack.Lx
    first = 0
    snaps: list[np.ndarray] = []
    if out is not None and (out / "state.npz").exists() and (out / "run.csv").exists():
        st = np.load(out / "state.npz")
        done = pd.read_csv(out / "run.csv")
        if int(st["next_step"]) == len(done) and st["pos"].shape == pos.shape:
            pos = np.ascontiguousarray(st["pos"], dtype=np.float64)
            lx = float(st["lx"])
            first = len(done)
            rows = done.to_dict("records")
            if protocol.save_snapshots and "snapshots" in st.files:
                snaps = list(st["snapshots"])
    offsets = model.thickness_offsets()
    for k in range(first, protocol.n_steps + 1):
        D = float(gaps_D[k])
        gap = float(model.gap_from_D(D))
        if k > 0:
            # homogeneous guess: stretch the previous state in the thin-fiber coordinate
            # (in the wall gap once D is near or below zero)
            prev = float(gaps_D[k - 1])
            if D > 0.02 * D0 and prev > 0.02 * D0:
                pos[:, 1] = offsets + (pos[:, 1] - offsets) * (D / prev)
            else:
                pos[:, 1] *= gap / float(model.gap_from_D(prev))
        t0 = time.perf_counter()
        res, iterations = _relax(model, pos, gap, protocol, lx)
        seconds = time.perf_counter() - t0
        lx = res.lx
        P = 0.5 * (res.f_lo + res.f_hi) / lx
        if rows:
            # minimised over the box as well, so −dE/dD is still F (envelope theorem)
            dE = res.energy - rows[-1]["energy"]
            P_energy = -dE / (0.5 * (lx + rows[-1]["Lx"]) * (D - rows[-1]["D"]))
        else:
            P_energy = float("nan")
        rows.append(
            dict(step=k, D=D, d=D / stack.n_fibers, D_over_D0=D / D0, gap=gap, Lx=lx,
                 axial_force=res.axial_force, P2d=P,
                 P_energy=P_energy, F_lo=res.f_lo, F_hi=res.f_hi, balance=res.balance,
                 e_bond=res.e_bond, e_bend=res.e_bend, e_wca=res.e_wca, e_wall=res.e_wall,
                 energy=res.energy, iterations=iterations, f_max=res.f_max,
                 status=res.status, n_rebuilds=res.n_rebuilds, seconds=seconds)
        )  # fmt: skip
        if protocol.save_snapshots:
            snaps.append(pos.astype(np.float32))
        if out is not None:
            df = pd.DataFrame(rows, columns=list(RUN_COLUMNS))
            _atomic_write(out / "run.csv", lambda t, df=df: df.to_csv(t, index=False))
            state = {"pos": pos, "lx": np.float64(lx), "next_step": np.int64(k + 1)}
            if protocol.save_snapshots:
                state["snapshots"] = np.asarray(snaps)
            _atomic_write(out / "state.npz", _npz_writer(state))
        if progress is not None:
            progress(k, protocol.n_steps)
    df = pd.DataFrame(rows, columns=list(RUN_COLUMNS))
    if out is not None:
        final = dict(
            x=stack.x, zeta0=stack.zeta0, Lx=np.float64(stack.Lx), pos_start=pos0,
            pos_final=pos, Lx_final=np.float64(lx), D=gaps_D, D0=np.float64(D0),
            n_fibers=np.int64(stack.n_fibers),
        )  # fmt: skip
        if protocol.save_snapshots:
            final["snapshots"] = np.asarray(snaps)
        _atomic_write(out / "final.npz", _npz_writer(final))
        (out / "state.npz").unlink(missing_ok=True)
    df.attrs["D0"] = D0
    return df
