"""Sway metrics of a trial table (posturography measures) and the catalog summary.

Input is the trial table of :class:`declab.trial.Trial`: column ``time`` (s) and,
where recorded, ``com_x`` (body COM horizontal position relative to the ankle
axis, m), ``cop_x`` (centre of pressure, m), ``com_angle`` (body COM angle in
space seen from the ankle, rad) and ``<link>_angle_space`` (rad).

Definitions (per signal ``s`` over the finite samples):

* RMS: root mean square about the mean (the sway standard deviation);
* peak-to-peak: ``max(s) - min(s)``;
* path length: ``sum |s[i+1] - s[i]|``;
* mean velocity: path length divided by the duration ``time[-1] - time[0]``;
* COM excursion: ``max |com_x - com_x[0]|``, how far the COM left its start.

Keys carry their unit (``com_rms_m``, ``com_angle_rms_rad``, ...).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from declab.errors import ParameterError

__all__ = ["SUMMARY_CORE_KEYS", "summary_metrics", "sway_metrics"]

FloatArray = NDArray[np.float64]

#: Keys that :func:`summary_metrics` always returns (0.0 when not measurable).
SUMMARY_CORE_KEYS: tuple[str, ...] = (
    "duration_s",
    "n_samples",
    "com_rms_m",
    "com_ptp_m",
    "com_mean_velocity_m_s",
    "com_path_length_m",
    "com_excursion_m",
    "cop_rms_m",
    "cop_ptp_m",
    "cop_mean_velocity_m_s",
    "cop_path_length_m",
    "com_angle_rms_rad",
    "com_angle_ptp_rad",
    "com_angle_max_abs_rad",
)

_ANGLE_SUFFIX = "_angle_space"


def sway_metrics(data: pd.DataFrame) -> dict[str, float]:
    """Sway measures of the signals present in ``data`` (see module docstring).

    Args:
        data: Trial table with a ``time`` column (s) and any of ``com_x``,
            ``cop_x``, ``com_angle``, ``<link>_angle_space``.

    Returns:
        Flat dict of floats; only metrics of the columns present. Tables with
        fewer than two samples give zeros.

    Raises:
        ParameterError: ``data`` is not a table with a ``time`` column.
    """
    if not isinstance(data, pd.DataFrame) or "time" not in data.columns:
        cols = list(data.columns) if isinstance(data, pd.DataFrame) else type(data).__name__
        raise ParameterError("data.columns", cols, "a table with a 'time' column (s)")
    t = _column(data, "time")
    duration = float(t[-1] - t[0]) if t.size >= 2 else 0.0
    out: dict[str, float] = {}
    if "com_x" in data.columns:
        com = _column(data, "com_x")
        out.update(_linear("com", com, duration))
        out["com_excursion_m"] = float(np.max(np.abs(com - com[0]))) if com.size else 0.0
    if "cop_x" in data.columns:
        out.update(_linear("cop", _column(data, "cop_x"), duration))
    links = sorted(str(c) for c in data.columns if str(c).endswith(_ANGLE_SUFFIX))
    angles = ["com_angle", *links]
    for name in angles:
        if name in data.columns:
            a = _column(data, str(name))
            out[f"{name}_rms_rad"] = _rms(a)
            out[f"{name}_ptp_rad"] = _ptp(a)
            out[f"{name}_max_abs_rad"] = float(np.max(np.abs(a))) if a.size else 0.0
    return out


def summary_metrics(data: pd.DataFrame) -> dict[str, float]:
    """Flat, NaN-free summary of a trial for the run catalog.

    Always contains :data:`SUMMARY_CORE_KEYS` (0.0 where a signal is missing
    or the table too short), plus the ``<link>_angle_space_*`` keys of the
    links in the table. Never raises for empty or short tables.

    Args:
        data: Trial table (see :func:`sway_metrics`).

    Returns:
        ``{key: value}``, every value a finite float.
    """
    out = dict.fromkeys(SUMMARY_CORE_KEYS, 0.0)
    if not isinstance(data, pd.DataFrame):
        return out
    out["n_samples"] = float(len(data))
    if "time" not in data.columns:
        return out
    t = _column(data, "time")
    out["duration_s"] = float(t[-1] - t[0]) if t.size >= 2 else 0.0
    out.update(sway_metrics(data))
    return {k: (float(v) if math.isfinite(v) else 0.0) for k, v in out.items()}


def _column(data: pd.DataFrame, name: str) -> FloatArray:
    """Finite samples of one column as floats, shape ``(n,)``."""
    values = pd.to_numeric(data[name], errors="coerce").to_numpy(dtype=float)
    return values[np.isfinite(values)]


def _linear(prefix: str, s: FloatArray, duration: float) -> dict[str, float]:
    path = float(np.sum(np.abs(np.diff(s)))) if s.size >= 2 else 0.0
    return {
        f"{prefix}_rms_m": _rms(s),
        f"{prefix}_ptp_m": _ptp(s),
        f"{prefix}_mean_velocity_m_s": path / duration if duration > 0 else 0.0,
        f"{prefix}_path_length_m": path,
    }


def _rms(s: FloatArray) -> float:
    return float(np.sqrt(np.mean((s - np.mean(s)) ** 2))) if s.size >= 2 else 0.0


def _ptp(s: FloatArray) -> float:
    return float(np.max(s) - np.min(s)) if s.size >= 2 else 0.0
