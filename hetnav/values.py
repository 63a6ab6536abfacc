"""Checks the file parsers share on the values JSON, YAML and TOML give them.

JSON and YAML integers have no size limit, so a number can be an ``int`` too large for a
float (``math.isfinite`` raises ``OverflowError`` on it); :func:`is_finite_number` calls it
not finite. :func:`short_repr` keeps a huge value from making a huge error line.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["is_finite_number", "short_repr"]


def is_finite_number(v: Any) -> bool:
    """``v`` is an int or float (not a bool) that a float holds, and finite."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def short_repr(v: Any, limit: int = 60) -> str:
    """``repr(v)``, cut to about ``limit`` characters for an error message."""
    try:
        text = repr(v)
    except ValueError:  # an int of more digits than repr converts
        return f"an integer of {v.bit_length()} bits"
    return text if len(text) <= limit else f"{text[: limit - 20]}...({len(text)} characters)"
