"""User text (sample names, materials, file names, values from their files) made safe for
where it is shown: figures, and one-line error messages."""

from __future__ import annotations

import reprlib

__all__ = ["plain", "show_value", "one_line"]

_SHOW = reprlib.Repr()
_SHOW.maxlevel = 2
_SHOW.maxlist = _SHOW.maxtuple = _SHOW.maxdict = 4
_SHOW.maxstring = _SHOW.maxother = 60
_SHOW.maxlong = 24


def show_value(value) -> str:
    """A short, bounded repr of a user's value for an error message.

    Huge lists, deep nesting, long text and 400-digit integers are cut, never printed whole
    (a repr of a 1 000-deep list would itself raise RecursionError).  Booleans are written
    as TOML writes them.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    try:
        return _SHOW.repr(value)
    except (RecursionError, ValueError):
        return f"<{type(value).__name__}>"


def one_line(text, limit: int = 200) -> str:
    """``text`` on one line (whitespace runs collapsed), cut to ``limit`` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def plain(text) -> str:
    """``text`` with its dollar signs escaped, so that matplotlib draws it as it is.

    A name such as ``"DEN $\\undefinedcmd{x}$"`` would otherwise be parsed as mathtext and
    raise while the figure is saved.  HTML escaping is the HTML renderer's business.
    """
    return str(text).replace("$", r"\$")
