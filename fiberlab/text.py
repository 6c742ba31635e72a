"""User text (sample names, materials, file names, values from their files) made safe for
where it is shown: figures, and one-line error messages."""

from __future__ import annotations

import os
import reprlib
import unicodedata

__all__ = [
    "plain",
    "show_value",
    "one_line",
    "clean",
    "printable",
    "shown_path",
    "decodable",
    "has_hidden_characters",
]

#: Characters that move or reorder text without being visible: bidirectional overrides
#: and isolates (U+202A–U+202E, U+2066–U+2069), line and paragraph separators.
_INVISIBLE = {chr(c) for c in (*range(0x202A, 0x202F), *range(0x2066, 0x206A), 0x2028, 0x2029)}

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


def clean(text) -> str:
    """``text`` encodable as UTF-8: the undecodable bytes of a file name (which Python holds
    as lone surrogates) become ``\\xNN`` escapes instead of failing every write after."""
    text = str(text)
    try:
        text.encode("utf-8")
        return text
    except UnicodeEncodeError:
        pass
    try:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # surrogates that were never bytes
        return text.encode("utf-8", "backslashreplace").decode("utf-8")


def printable(text) -> str:
    """``text`` safe for one line of a terminal or a report: :func:`clean`, and newlines,
    escape sequences and invisible reordering characters written as escapes, so that a
    file name cannot forge an ``error:`` line or recolour the terminal."""
    out = []
    for ch in clean(text):
        if ch in _INVISIBLE or unicodedata.category(ch) == "Cc":
            out.append(ch.encode("unicode_escape").decode("ascii"))
        else:
            out.append(ch)
    return "".join(out)


def shown_path(path) -> str:
    """A path as text for messages and tables, whatever bytes its name holds."""
    return printable(os.fspath(path))


def decodable(name) -> bool:
    """Whether a file name is valid text (no bytes that UTF-8 cannot decode)."""
    try:
        os.fspath(name).encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def has_hidden_characters(text) -> bool:
    """Control characters, line separators or reordering marks: refused in names."""
    return any(
        c in _INVISIBLE or unicodedata.category(c) in ("Cc", "Cs", "Zl", "Zp") for c in str(text)
    )
