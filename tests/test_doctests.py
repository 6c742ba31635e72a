"""The ``Examples`` sections of the public docstrings, run as doctests.

Only the modules listed here are imported (not ``--doctest-modules``, which would import
every module, optional engines included).  One case per module; a failure shows the
doctest report.  A module listed here must have at least one example.
"""

import doctest
import importlib
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

MODULES = [
    "fiberlab.modes",
    "fiberlab.spectra",
    "fiberlab.shapes",
    "fiberlab.oscillation",
    "fiberlab.kappa",
    "fiberlab.theory",
    "fiberlab.compression",
    "fiberlab.design",
    "fiberlab.phi_num",
    "fiberlab.stretching",
    "fiberlab.masses",
    "fiberlab.relaxation",
    "fiberlab.config",
    "fiberlab.io.images",
    "fiberlab.centerline",
    "fiberlab.pipeline",
    "fiberlab.errors",
    "fiberlab.fitcheck",
    "fiberlab.replicates",
    "fiberlab.heavy_cantilever",
    "fiberlab.intrinsic",
    "fiberlab.estimate",
]

FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    tests = [t for t in doctest.DocTestFinder(exclude_empty=True).find(module) if t.examples]
    assert tests, f"{name} has no docstring examples"
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report = []
    for test in sorted(tests, key=lambda t: t.name):
        runner.run(test, out=report.append)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, "".join(report)
