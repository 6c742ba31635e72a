"""One small exception hierarchy: every error a user can cause names the file and the reason.

The CLI prints ``str(error)`` as one line (no traceback unless ``--debug``).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["FiberlabError", "InputError", "ConfigError", "StageError", "UsageError"]


class FiberlabError(Exception):
    """Base class: ``path`` (may be None) and a human-readable ``reason``.

    Examples
    --------
    Every error a user can cause is one of these, so one ``except`` catches them all:

    >>> from fiberlab import FiberlabError, read_image
    >>> try:
    ...     read_image("no_such_photo.png")
    ... except FiberlabError as error:
    ...     print(type(error).__name__, error.path, "|", error.reason)
    ...     print(error)
    InputError no_such_photo.png | file does not exist
    no_such_photo.png: file does not exist
    """

    def __init__(self, reason: str, path: str | Path | None = None):
        self.reason = str(reason)
        self.path = None if path is None else Path(path)
        super().__init__(self.reason if self.path is None else f"{self.path}: {self.reason}")


class InputError(FiberlabError):
    """A data file is unreadable, malformed or physically impossible."""


class ConfigError(FiberlabError):
    """sample.toml (or a sweep file) has an unknown key, a bad unit or an invalid value."""


class StageError(FiberlabError):
    """A pipeline stage could not produce a result from otherwise valid input."""


class UsageError(FiberlabError):
    """A command-line argument cannot be used (``--out``, ``--scheduler``): refused before any
    work starts; the CLI exits with status 2."""
