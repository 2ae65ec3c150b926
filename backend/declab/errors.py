"""Parameter validation with errors that name the field and the allowed range."""

from __future__ import annotations

import math
from collections.abc import Iterable

__all__ = ["ParameterError", "check_choice", "check_finite", "check_range"]


class ParameterError(ValueError):
    """A parameter is outside its allowed range.

    The message always names the field (dotted path, e.g. ``modules.ankle.kp``)
    and the allowed range, so a user can fix the input without reading code.
    """

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is invalid: allowed {allowed}")


def check_finite(field: str, value: float) -> float:
    """Return ``value`` as float if it is a finite number, else raise."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(field, value, "a finite number") from None
    if not math.isfinite(v):
        raise ParameterError(field, value, "a finite number")
    return v


def check_range(
    field: str,
    value: float,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """Check ``lo <= value <= hi`` (or open bounds) and return the value as float."""
    v = check_finite(field, value)
    bad = (lo is not None and (v <= lo if lo_open else v < lo)) or (
        hi is not None and (v >= hi if hi_open else v > hi)
    )
    if bad:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise ParameterError(field, value, f"{left}{lo_s}, {hi_s}{right}")
    return v


def check_choice(field: str, value: str, choices: Iterable[str]) -> str:
    """Check that ``value`` is one of ``choices``."""
    options = list(choices)
    if value not in options:
        raise ParameterError(field, value, "one of " + ", ".join(repr(c) for c in options))
    return value
