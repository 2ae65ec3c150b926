"""Transient metrics of a response, e.g. to a raised-cosine support tilt.

Classic step-response measures, taken relative to the response's own change
from its initial to its steady-state value (so they apply to any signal: a
segment angle in rad, a COM position in m, a torque in N m):

* rise time: from the first 10 % to the first 90 % crossing of the change;
* overshoot: largest excursion beyond the steady state, % of the change;
* settling time: time after ``start`` at which the response enters, for good,
  the band of +-2 % of the change around the steady state;
* steady-state value: mean over the last part of the record.

Crossing times are linearly interpolated between samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from declab.errors import ParameterError, check_range

__all__ = ["TransientMetrics", "transient_metrics"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TransientMetrics:
    """Transient response measures (NaN where undefined, e.g. no change at all).

    Attributes:
        initial_value: Response before the stimulus (signal units).
        steady_state: Final value (signal units).
        rise_time: 10-90 % rise time, s.
        overshoot_percent: Peak beyond the steady state, % of the change (>= 0).
        peak_time: Time of the peak after ``start``, s.
        settling_time: Time after ``start`` to stay within the band, s.
    """

    initial_value: float
    steady_state: float
    rise_time: float
    overshoot_percent: float
    peak_time: float
    settling_time: float

    def as_dict(self) -> dict[str, float]:
        """Flat dict with unit-suffixed keys (``rise_time_s``, ...)."""
        return {
            "initial_value": self.initial_value,
            "steady_state": self.steady_state,
            "rise_time_s": self.rise_time,
            "overshoot_percent": self.overshoot_percent,
            "peak_time_s": self.peak_time,
            "settling_time_s": self.settling_time,
        }


def transient_metrics(
    time: ArrayLike,
    response: ArrayLike,
    start: float | None = None,
    *,
    settle_band: float = 0.02,
    steady_window: float | None = None,
) -> TransientMetrics:
    """Rise time, overshoot, settling time and steady state of ``response``.

    Args:
        time: Sample times, s, shape ``(T,)``, increasing.
        response: Signal, shape ``(T,)``.
        start: Stimulus onset, s (default ``time[0]``). The initial value is the
            mean of the samples before ``start`` if there are any, else the
            first sample at or after it. Times are reported from ``start``.
        settle_band: Half-width of the settling band, fraction of the change.
        steady_window: Duration at the end of the record averaged for the
            steady state, s (default: the last 10 % of the time after ``start``).

    Returns:
        The metrics; all but the initial and steady-state values are NaN when
        the response does not change, and the settling time is NaN if the
        response is outside the band at the end of the record.
    """
    t = np.asarray(time, dtype=float)
    y = np.asarray(response, dtype=float)
    if t.ndim != 1 or y.shape != t.shape or t.size < 3:
        raise ParameterError(
            "time/response", f"shapes {t.shape}/{y.shape}", "equal 1-D shapes of >= 3 samples"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ParameterError("time/response", "non-finite samples", "finite values only")
    if np.any(np.diff(t) <= 0):
        raise ParameterError("time", "not increasing", "strictly increasing sample times")
    band = check_range("settle_band", settle_band, 0.0, 1.0, lo_open=True, hi_open=True)
    t0 = float(t[0]) if start is None else check_range("start", start, float(t[0]), float(t[-2]))
    before = t < t0
    after = ~before
    ta, ya = t[after], y[after]
    initial = float(np.mean(y[before])) if before.any() else float(ya[0])
    span = float(ta[-1] - t0)
    window = 0.1 * span if steady_window is None else steady_window
    window = check_range("steady_window", window, 0.0, span)
    tail = ta >= ta[-1] - window
    steady = float(np.mean(ya[tail]))
    change = steady - initial
    scale = max(float(np.max(np.abs(ya - initial))), abs(initial), 1e-300)
    nan = math.nan
    if abs(change) <= 1e-12 * scale:
        return TransientMetrics(initial, steady, nan, nan, nan, nan)
    u = (ya - initial) / change  # normalised: 0 initially, 1 at steady state
    t10 = _first_crossing(ta, u, 0.1)
    t90 = _first_crossing(ta, u, 0.9)
    rise = t90 - t10 if math.isfinite(t10) and math.isfinite(t90) else nan
    i_peak = int(np.argmax(u))
    overshoot = max(float(u[i_peak]) - 1.0, 0.0) * 100.0
    err = u - 1.0
    outside = np.flatnonzero(np.abs(err) > band)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == u.size - 1:
        settling = nan
    else:
        j = int(outside[-1])
        level = band if err[j] > 0 else -band
        frac = (level - err[j]) / (err[j + 1] - err[j])
        settling = float(ta[j] + frac * (ta[j + 1] - ta[j])) - t0
    return TransientMetrics(
        initial_value=initial,
        steady_state=steady,
        rise_time=rise,
        overshoot_percent=overshoot,
        peak_time=float(ta[i_peak]) - t0,
        settling_time=settling,
    )


def _first_crossing(t: FloatArray, u: FloatArray, level: float) -> float:
    """First time ``u`` reaches ``level`` (rising), linearly interpolated; NaN if never."""
    idx = np.flatnonzero(u >= level)
    if idx.size == 0:
        return math.nan
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    frac = (level - u[i - 1]) / (u[i] - u[i - 1])
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))
