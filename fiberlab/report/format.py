"""How numbers are written in the report: the rounding rule of :mod:`fiberlab.estimate`
(a value with its error, an error alone, a fraction as a percentage), re-exported under the
report's name."""

from __future__ import annotations

from ..estimate import MAX_VALUE_DIGITS, format_err, format_pct, format_pm, format_value

__all__ = ["format_pm", "format_value", "format_err", "format_pct", "MAX_VALUE_DIGITS"]
