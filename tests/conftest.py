"""Fixtures shared by the test files (the plain builders they use are in tests/helpers.py)."""

from __future__ import annotations

from typing import NamedTuple

import pytest
from helpers import run_demo


class DemoRun(NamedTuple):
    results: list  # SampleResult of each sample
    notes: list  # the experiment's notes
    doc: dict  # results.json, as written


@pytest.fixture(scope="session")
def demo_standard(tmp_path_factory) -> DemoRun:
    """The committed demo analysed once per session, in this process, at --quality standard
    (~15 s), and written as ``fiberlab run`` writes it (no PDF). Read it; do not modify it."""
    return DemoRun(*run_demo(tmp_path_factory.mktemp("demo_standard"), quality="standard"))
