"""2D bead-spring compression simulations of fiber stacks (reduced LJ units: σ, ε).

Modules: :mod:`~fiberlab.sim.systems` (intrinsic shapes: ref, smd, pld),
:mod:`~fiberlab.sim.forces` (numba energies and forces), :mod:`~fiberlab.sim.minimize`
(numba FIRE), :mod:`~fiberlab.sim.protocol` (compression runs, CSV/npz, resume),
:mod:`~fiberlab.sim.analysis` (comparison with P_ref, SMD, P_self; Φ_num) and
:mod:`~fiberlab.sim.sweep` (SWEEP.toml sweeps in processes or on Dask).
See docs/simulations.md.
"""

from .minimize import FireParams, MinResult, fire_minimize
from .protocol import Protocol, StackModel, contact_positions, load_run, run_compression
from .sweep import load_sweep, run_sweep
from .systems import Stack, make_stack, pld_stack, realised_spectrum, ref_stack, smd_stack

__all__ = [
    "Stack",
    "ref_stack",
    "smd_stack",
    "pld_stack",
    "make_stack",
    "realised_spectrum",
    "FireParams",
    "MinResult",
    "fire_minimize",
    "Protocol",
    "StackModel",
    "contact_positions",
    "run_compression",
    "load_run",
    "load_sweep",
    "run_sweep",
]
