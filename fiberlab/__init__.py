"""fiberlab: shape disorder of fibers → equation of state of fiber stacks.

The public API is flat: the functions below are the stable entry points; the modules
(`fiberlab.modes`, `fiberlab.spectra`, `fiberlab.theory`, …) hold the rest.
"""

from importlib.metadata import PackageNotFoundError, version

from .modes import clamped_modes, clamped_roots, project, wavenumbers
from .spectra import average_spectrum, fit_alpha, pld_spectrum, random_pld_amplitudes
from .theory import (
    SelfConsistentEOS,
    frequency_from_kappa,
    kappa_from_frequency,
    p_ref_2d,
    p_self_2d,
    p_smd_normalised,
    p_tot,
    self_consistent_eos,
    stretching_law,
)

try:
    __version__ = version("fiberlab")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = [
    "__version__",
    "clamped_roots",
    "clamped_modes",
    "project",
    "wavenumbers",
    "pld_spectrum",
    "random_pld_amplitudes",
    "average_spectrum",
    "fit_alpha",
    "p_ref_2d",
    "p_smd_normalised",
    "p_self_2d",
    "self_consistent_eos",
    "SelfConsistentEOS",
    "kappa_from_frequency",
    "frequency_from_kappa",
    "stretching_law",
    "p_tot",
]
