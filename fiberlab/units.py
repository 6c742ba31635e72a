"""The one pint unit registry of fiberlab (sample.toml values, units rows of force logs).

pint quantities from different registries cannot be combined, and building a registry takes
a few tenths of a second, so every module asks this one; it is built on first use, not at import.
"""

from __future__ import annotations

from functools import lru_cache

__all__ = ["registry"]


@lru_cache(maxsize=1)
def registry():
    """The shared :class:`pint.UnitRegistry` (created on the first call)."""
    import pint

    return pint.UnitRegistry()
