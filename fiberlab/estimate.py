"""A value with its standard error (:class:`Estimate`), and how every number is written.

The bottom layer: stages, results, the report and the console all write numbers by this one
rule (:mod:`fiberlab.report.format` re-exports it for the report).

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
* no error (None, NaN, ≤ 0): the value rounded half up to ``digits`` significant digits
  (trailing zeros dropped), in plain decimals inside 10⁻³–10⁵ and with its own power of ten
  outside (36 012 → ``36000``, 1.234e-05 → ``1.23e-05``); no value: ``–``
  (:func:`format_value` is this case by name);
* an error by itself (a part of an error budget, :func:`format_err`): 2 significant digits,
  as beside its value.

Nothing here ever writes a float's full ``repr`` (``1.4999999999999999e-05``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import ROUND_HALF_UP, Decimal

__all__ = [
    "Estimate",
    "format_pm",
    "format_value",
    "format_err",
    "format_pct",
    "MAX_VALUE_DIGITS",
]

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


def _err_place(e: float) -> tuple[Decimal, int]:
    """``e`` rounded to 2 significant digits, and the place ``q`` (10**q) of its last one."""
    de = Decimal(repr(e))
    q = de.adjusted() - 1  # the error's 2nd significant digit is at 10**q
    if _round(de, q).scaleb(-q) >= 100:  # 0.0996 → 0.100: one place up
        q += 1
    return _round(de, q), q


def _lone(v: float, digits: int) -> str:
    """``v`` rounded half up to ``digits`` significant digits, trailing zeros dropped."""
    d = Decimal(repr(v))
    if d == 0:
        return "0"
    r = _round(d, d.adjusted() - digits + 1)
    if r == 0:
        return "0"
    top = r.adjusted()  # rounding may carry a place up (99.96 → 100)
    if _SCI_BELOW < top < _SCI_ABOVE:
        return format(r.normalize(), "f")
    return f"{format(r.scaleb(-top).normalize(), 'f')}e{top:+03d}"


def _pm(v: float, e: float) -> str:
    er, q = _err_place(e)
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
        return _lone(v, int(digits))
    return _pm(v, float(err) * abs(scale))


def format_value(value, scale=1.0, digits=3):
    """A value without an error: ``value`` times ``scale`` to ``digits`` significant digits
    (the rule in this module's docstring); ``–`` when there is none.

    >>> format_value(36012.0)
    '36000'
    >>> format_value(2.25e-8, digits=4)
    '2.25e-08'
    """
    return format_pm(value, None, scale=scale, digits=digits)


def format_err(err, scale=1.0):
    """An error by itself (e.g. one part of an error budget), to 2 significant digits as
    :func:`format_pm` writes it beside its value; ``–`` when there is none.

    >>> format_err(0.012488)
    '0.012'
    >>> format_err(4.3e-9)
    '4.3e-09'
    """
    if not _finite(err) or not math.isfinite(float(err) * abs(scale)) or err * abs(scale) <= 0:
        return "–"
    er, q = _err_place(float(err) * abs(scale))
    return _alone(er, q)


def format_pct(x, err=None):
    """A fraction as a percentage: '12.3 %' for 0.123 (one decimal), or with its error by
    :func:`format_pm`'s rule ('12.3 ± 1.5 %'); '–' for missing values."""
    if not _finite(x):
        return "–"
    if _finite(err) and err > 0:
        return f"{format_pm(100 * x, 100 * err)} %"
    return f"{_fixed(_round(Decimal(repr(100 * float(x))), -1), -1)} %"


@dataclass(frozen=True)
class Estimate:
    """A value with its standard error (NaN when unknown); ``str()`` writes it by
    :func:`format_pm`, and it unpacks as ``value, stderr = estimate``."""

    value: float
    stderr: float = float("nan")

    def __iter__(self):
        return iter((self.value, self.stderr))

    def __str__(self):
        return format_pm(self.value, self.stderr)
