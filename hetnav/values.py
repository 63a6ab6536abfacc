"""Checks the file parsers share on the values JSON, YAML and TOML give them.

JSON and YAML integers have no size limit, so a number can be an ``int`` too large for a
float (``math.isfinite`` raises ``OverflowError`` on it); :func:`is_finite_number` calls it
not finite. :func:`short_repr` keeps a huge value from making a huge error line.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from typing import Any

__all__ = ["finite_mean", "is_finite_number", "short_repr"]


def is_finite_number(v: Any) -> bool:
    """``v`` is an int or float (not a bool) that a float holds, and finite."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def finite_mean(values: Iterable[Any], empty: Any = math.nan) -> Any:
    """The mean of the finite numbers among ``values`` (None, NaN, inf and non-numbers left
    out; numpy scalars count), or ``empty`` when there are none."""
    vals = [float(v) for v in values if isinstance(v, numbers.Real) and is_finite_number(float(v))]
    return sum(vals) / len(vals) if vals else empty


def short_repr(v: Any, limit: int = 60) -> str:
    """``repr(v)``, cut to about ``limit`` characters for an error message."""
    try:
        text = repr(v)
    except ValueError:  # an int of more digits than repr converts
        return f"an integer of {v.bit_length()} bits"
    return text if len(text) <= limit else f"{text[: limit - 20]}...({len(text)} characters)"
