"""Trace shaping for the API: column selection, decimation, JSON-safe values,
and resampling several runs onto one time grid (compare).

Pure functions on pandas/numpy; no HTTP and no simulation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from declab.store.flatten import Scalar

__all__ = ["common_grid", "decimate", "diff_parameters", "json_values", "resample", "unknown"]


def unknown(requested: Sequence[str], available: Sequence[str]) -> list[str]:
    """The requested columns that do not exist."""
    have = set(available)
    return [c for c in requested if c not in have]


def decimate(frame: pd.DataFrame, every: int) -> pd.DataFrame:
    """Every ``every``-th row (the first row always kept)."""
    return frame if every <= 1 else frame.iloc[::every]


def json_values(values: np.ndarray | pd.Series) -> list[float | None]:
    """A float column as a JSON-safe list (NaN and infinities become ``None``)."""
    array = np.asarray(values, dtype=float)
    if np.isfinite(array).all():
        return array.tolist()
    return [v if math.isfinite(v) else None for v in array.tolist()]


def common_grid(times: Sequence[np.ndarray], max_points: int) -> np.ndarray:
    """An evenly spaced grid over the span all runs cover (at most ``max_points``).

    Its spacing is no finer than the first run's sample spacing.
    """
    start = max(float(t[0]) for t in times)
    end = min(float(t[-1]) for t in times)
    if end <= start:
        return np.array([start])
    first = times[0]
    inside = int(np.count_nonzero((first >= start) & (first <= end)))
    n = max(2, min(max_points, inside))
    return np.linspace(start, end, n)


def resample(time: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of one column onto ``grid``."""
    return np.interp(grid, np.asarray(time, dtype=float), np.asarray(values, dtype=float))


def diff_parameters(
    params: Mapping[str, Mapping[str, Scalar]],
) -> tuple[dict[str, dict[str, Scalar]], int]:
    """``({key: {run_id: value}} for keys that differ, number of keys that agree)``.

    A key missing from a run counts as ``None`` there.
    """
    keys = sorted({k for p in params.values() for k in p})
    differing: dict[str, dict[str, Scalar]] = {}
    common = 0
    for key in keys:
        values = {run_id: p.get(key) for run_id, p in params.items()}
        if len({repr(v) for v in values.values()}) > 1:
            differing[key] = values
        else:
            common += 1
    return differing, common
