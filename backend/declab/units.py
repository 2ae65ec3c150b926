"""Unit conversions at the edges of DEC Lab (presets, CLI, UI), in one place.

Inside the library every angle is in radians and every quantity SI; presets and
the dashboard speak degrees, milliseconds and centimetres. Convert here only.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["GRAVITY", "cm", "deg", "ms", "to_deg"]

#: Standard gravitational acceleration, m/s^2.
GRAVITY = 9.81


def deg(value: float) -> float:
    """Degrees to radians."""
    return value * math.pi / 180.0


def to_deg(value: ArrayLike) -> NDArray[np.float64]:
    """Radians to degrees (array-friendly, for plots and reports)."""
    return np.asarray(value, dtype=float) * (180.0 / math.pi)


def ms(value: float) -> float:
    """Milliseconds to seconds."""
    return value * 1e-3


def cm(value: float) -> float:
    """Centimetres to metres."""
    return value * 1e-2
