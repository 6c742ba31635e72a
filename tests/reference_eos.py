"""Moved to :mod:`fiberlab.synth.reference` (the benchmarks use it too); kept for the
``from reference_eos import ReferenceEOS`` of tests/test_theory.py until that file imports
``fiberlab.synth.reference`` itself, then delete this file."""

from fiberlab.synth.reference import ReferenceEOS  # noqa: F401
