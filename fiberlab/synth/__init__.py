"""Synthetic data with exact truth, used by the tests, the benchmarks and the demo.

:mod:`.images` (fiber photos), :mod:`.recordings` (oscillation traces and videos, stretching
logs), :mod:`.compression` and :mod:`.relaxation` (force logs), :mod:`.samples` (whole sample
folders with exact truth, for the coverage benchmark), :mod:`.demo` (the committed demo
experiment).  Every generator is deterministic by seed.  Independent references, written
without fiberlab's own methods, to test them against: :mod:`.reference` (the self-consistent
equation of state by ODE integration, the SMD integral in mpmath) and :mod:`.elastica` (a
discrete extensible elastica, the stretching experiment in exact geometry).
"""

from . import compression, images, recordings, relaxation, samples  # noqa: F401  (the API)
