"""How numbers are written in the report: a value with its error, a fraction as a percentage."""

from __future__ import annotations

import math

__all__ = ["format_pm", "format_pct"]


def format_pm(value, err=None, scale=1.0, digits=3):
    """'3.21 ± 0.04' with the value scaled; '–' for missing values."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    v = value * scale
    if err is None or not math.isfinite(err) or err <= 0:
        return f"{v:.{digits}g}"
    return f"{v:.{digits}g} ± {err * scale:.2g}"


def format_pct(x):
    """'12.3 %' for 0.123; '–' for missing values."""
    return "–" if x is None or not math.isfinite(x) else f"{100 * x:.1f} %"
