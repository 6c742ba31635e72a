"""The one progress display of the command line: a tqdm bar on stderr, on a terminal only."""

from __future__ import annotations

import sys

__all__ = ["ProgressBar"]


class ProgressBar:
    """A one-line progress bar on stderr, shown only when stderr is a terminal.

    Call it as ``bar(done, total, label)`` (the ``progress`` callback of
    :func:`fiberlab.pipeline.run_experiment`) or step it with ``bar.step(label)``; it closes
    itself when ``done`` reaches ``total``.

    Parameters
    ----------
    total : int
    unit : str
        What is counted ("stage", "task").
    enabled : bool
        False: nothing is shown (``--quiet``).
    """

    def __init__(self, total=0, *, unit="step", enabled=True, desc="fiberlab"):
        self.total = total
        self.done = 0
        self.enabled = enabled and sys.stderr.isatty()
        self._unit, self._desc, self._bar = unit, desc, None

    def __call__(self, done, total, label=""):
        self.total = total
        self.done = done
        if not self.enabled:
            return
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit=self._unit, desc=self._desc, file=sys.stderr)
        self._bar.set_postfix_str(str(label)[:50])
        self._bar.update(done - self._bar.n)
        if done >= total:
            self._bar.close()

    def step(self, label=""):
        """One more done."""
        self(self.done + 1, self.total, label)
