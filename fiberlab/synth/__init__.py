"""Synthetic data with exact truth, used by the tests, the benchmarks and the demo.

:mod:`.images` (fiber photos), :mod:`.recordings` (oscillation traces and videos, stretching
logs), :mod:`.compression` and :mod:`.relaxation` (force logs), :mod:`.demo` (the committed
demo experiment).  Every generator is deterministic by seed.
"""

from . import compression, images, recordings, relaxation  # noqa: F401  (submodules are the API)
