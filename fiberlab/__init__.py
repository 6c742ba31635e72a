"""fiberlab: shape disorder of fibers → equation of state of fiber stacks.

The public API is flat: the functions below are the stable entry points; the modules
(`fiberlab.modes`, `fiberlab.spectra`, `fiberlab.theory`, …) hold the rest.

The names are resolved lazily (PEP 562): ``import fiberlab.theory`` or ``fiberlab --help``
loads only what they use, not every stage (lmfit, scikit-image, OpenCV, pandas, …);
``fiberlab.fit_compression`` imports :mod:`fiberlab.compression` on first access.
"""

from importlib import import_module

#: public name → the module (relative to the package) that defines it
_API = {
    "FiberlabError": "errors",
    "InputError": "errors",
    "ConfigError": "errors",
    "StageError": "errors",
    "load_sample_config": "config",
    "read_image": "io.images",
    "extract_centerlines": "centerline",
    "fiber_modes": "shapes",
    "modes_table": "shapes",
    "fit_spectrum": "shapes",
    "measure_image": "shapes",
    "run_experiment": "pipeline",
    "analyse_sample": "pipeline",
    "read_compression_log": "compression",
    "stack_geometry": "compression",
    "fit_compression": "compression",
    "read_masses": "masses",
    "weighing_result": "masses",
    "read_relaxation_log": "relaxation",
    "fit_relaxation": "relaxation",
    "strain_rate_check": "relaxation",
    "fit_damped_sinusoid": "oscillation",
    "kappa_from_oscillation": "oscillation",
    "combine_kappa": "kappa",
    "choose_kappa": "kappa",
    "ReferenceShape": "stretching",
    "fit_stretching": "stretching",
    "summarize_stretching": "stretching",
    "clamped_roots": "modes",
    "clamped_modes": "modes",
    "project": "modes",
    "wavenumbers": "modes",
    "pld_spectrum": "spectra",
    "random_pld_amplitudes": "spectra",
    "average_spectrum": "spectra",
    "p_ref_2d": "theory",
    "p_smd_normalised": "theory",
    "p_self_2d": "theory",
    "self_consistent_eos": "theory",
    "SelfConsistentEOS": "theory",
    "kappa_from_frequency": "theory",
    "frequency_from_kappa": "theory",
    "stretching_law": "theory",
    "p_tot": "theory",
}

__all__ = ["__version__", *_API]


def _version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("fiberlab")
    except PackageNotFoundError:  # running from a source tree without install
        return "0.0.0+unknown"


def __getattr__(name):
    if name in _API:
        value = getattr(import_module(f".{_API[name]}", __name__), name)
    elif name == "__version__":
        value = _version()
    elif not name.startswith("_"):
        # a submodule not imported yet (``fiberlab.shapes`` after ``import fiberlab``), as
        # the eager imports used to make available
        from importlib.util import find_spec

        if find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        return import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # resolved once
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
