"""User text (sample names, materials, file names) made safe for where it is drawn."""

from __future__ import annotations

__all__ = ["plain"]


def plain(text) -> str:
    """``text`` with its dollar signs escaped, so that matplotlib draws it as it is.

    A name such as ``"DEN $\\undefinedcmd{x}$"`` would otherwise be parsed as mathtext and
    raise while the figure is saved.  HTML escaping is the HTML renderer's business.
    """
    return str(text).replace("$", r"\$")
