"""fiberlab: shape disorder of fibers → equation of state of fiber stacks.

The public API is flat: the functions below are the stable entry points; the modules
(`fiberlab.modes`, `fiberlab.spectra`, `fiberlab.theory`, …) hold the rest.
"""

from importlib.metadata import PackageNotFoundError, version

from .centerline import extract_centerlines
from .compression import fit_compression, read_compression_log, stack_geometry
from .config import load_sample_config
from .errors import ConfigError, FiberlabError, InputError, StageError
from .io.images import read_image
from .masses import read_masses, weighing_result
from .modes import clamped_modes, clamped_roots, project, wavenumbers
from .oscillation import choose_kappa, combine_kappa, fit_damped_sinusoid, kappa_from_oscillation
from .pipeline import analyse_sample, run_experiment
from .relaxation import fit_relaxation, read_relaxation_log, strain_rate_check
from .shapes import fiber_modes, fit_spectrum, measure_image, modes_table
from .spectra import average_spectrum, pld_spectrum, random_pld_amplitudes
from .stretching import ReferenceShape, fit_stretching, summarize_stretching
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
    "FiberlabError",
    "InputError",
    "ConfigError",
    "StageError",
    "load_sample_config",
    "read_image",
    "extract_centerlines",
    "fiber_modes",
    "modes_table",
    "fit_spectrum",
    "measure_image",
    "run_experiment",
    "analyse_sample",
    "read_compression_log",
    "stack_geometry",
    "fit_compression",
    "read_masses",
    "weighing_result",
    "read_relaxation_log",
    "fit_relaxation",
    "strain_rate_check",
    "fit_damped_sinusoid",
    "kappa_from_oscillation",
    "combine_kappa",
    "choose_kappa",
    "ReferenceShape",
    "fit_stretching",
    "summarize_stretching",
    "clamped_roots",
    "clamped_modes",
    "project",
    "wavenumbers",
    "pld_spectrum",
    "random_pld_amplitudes",
    "average_spectrum",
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
