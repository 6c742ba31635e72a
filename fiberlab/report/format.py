"""How numbers are written in the report: a value with its error, a fraction as a percentage.

The rule for a value with an error (:func:`format_pm`):

* the error is rounded to **2 significant digits**, and the value to the same decimal place
  (the error's last significant digit): 3.2147 ± 0.0412 → ``3.215 ± 0.041``,
  1234.5 ± 56 → ``1235 ± 56``, 1.23456 ± 0.0996 → ``1.23 ± 0.10``;
* rounding is half up, on the float's shortest decimal form (``repr``), so 1234.5 → 1235
  and 0.125 → 0.13 as one would round them by hand;
* when the larger of |value| and error is ≥ 10⁵ or < 10⁻³, both share one power of ten
  (that of the larger): 1.5e-05 ± 3e-07 → ``(1.500 ± 0.030)e-05``;
* a value that this would give more than 6 significant digits (an error whose first digit
  lies 5 or more places below the value's) is written with 6, and the error on its own
  with 2: ``3.00000 ± 1.2e-12``;
* no error (None, NaN, ≤ 0): the value with ``digits`` significant digits; no value: ``–``.

Nothing here ever writes a float's full ``repr`` (``1.4999999999999999e-05``).
"""

from __future__ import annotations

import math
from decimal import ROUND_HALF_UP, Decimal

__all__ = ["format_pm", "format_pct", "MAX_VALUE_DIGITS"]

#: Most significant digits a value is written with next to its error.
MAX_VALUE_DIGITS = 6

# shared exponent outside 1e-3 <= max(|value|, error) < 1e5
_SCI_ABOVE, _SCI_BELOW = 5, -4


def _finite(x) -> bool:
    try:
        return x is not None and math.isfinite(x)
    except TypeError:
        return False


def _round(d: Decimal, exp: int) -> Decimal:
    """``d`` rounded half up to a multiple of 10**exp (never "-0")."""
    r = d.quantize(Decimal(1).scaleb(exp), rounding=ROUND_HALF_UP)
    return abs(r) if r == 0 else r


def _fixed(d: Decimal, exp: int) -> str:
    """``d`` (a multiple of 10**exp) in plain decimal notation, -exp decimals when exp < 0."""
    return format(d, f".{max(0, -exp)}f")


def _sci(d: Decimal, exp: int, top: int) -> str:
    """The mantissa of ``d`` (a multiple of 10**exp) for the power 10**top."""
    return _fixed(d.scaleb(-top), exp - top)


def _alone(d: Decimal, exp: int) -> str:
    """``d`` (a multiple of 10**exp) by itself: plain, or with its own power of ten."""
    top = d.adjusted() if d != 0 else exp
    if _SCI_BELOW < top < _SCI_ABOVE:
        return _fixed(d, exp)
    return f"{_sci(d, exp, top)}e{top:+03d}"


def _pm(v: float, e: float) -> str:
    de = Decimal(repr(e))
    q = de.adjusted() - 1  # the error's 2nd significant digit is at 10**q
    if _round(de, q).scaleb(-q) >= 100:  # 0.0996 → 0.100: one place up
        q += 1
    er = _round(de, q)
    dv = Decimal(repr(v))
    if v != 0 and dv.adjusted() - q + 1 > MAX_VALUE_DIGITS:
        # an error below the value's 6th digit: the value with 6, the error on its own
        qv = dv.adjusted() - MAX_VALUE_DIGITS + 1
        return f"{_alone(_round(dv, qv), qv)} ± {_alone(er, q)}"
    vr = _round(dv, q)
    top = max(er.adjusted(), vr.adjusted() if vr != 0 else er.adjusted())
    if _SCI_BELOW < top < _SCI_ABOVE:
        return f"{_fixed(vr, q)} ± {_fixed(er, q)}"
    # one power of ten for both, that of the larger
    return f"({_sci(vr, q, top)} ± {_sci(er, q, top)})e{top:+03d}"


def format_pm(value, err=None, scale=1.0, digits=3):
    """``value ± err`` (both times ``scale``) by the rule in this module's docstring.

    >>> format_pm(3.2147, 0.0412)
    '3.215 ± 0.041'
    >>> format_pm(1.5e-5, 3e-7)
    '(1.500 ± 0.030)e-05'
    >>> format_pm(2.5e-3, scale=1e3)
    '2.5'
    """
    if not _finite(value):
        return "–"
    v = float(value) * scale
    if not math.isfinite(v):
        return "–"
    if not _finite(err) or err * abs(scale) <= 0 or not math.isfinite(err * abs(scale)):
        return f"{v:.{digits}g}"
    return _pm(v, float(err) * abs(scale))


def format_pct(x):
    """'12.3 %' for 0.123; '–' for missing values."""
    return "–" if not _finite(x) else f"{100 * x:.1f} %"
