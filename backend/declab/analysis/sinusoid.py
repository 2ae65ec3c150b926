"""Gain and phase of the response to a sinusoidal stimulus, by least squares.

Stimulus and response are each fitted with ``a sin(2 pi f t) + b cos(2 pi f t)
+ c`` over whole stimulus periods after discarding the transient (and any
fade-in); the ratio of the two complex amplitudes is the FRF at ``f``. Over
whole periods the fit is the single-bin DFT, but it also works when a period is
not an integer number of samples, and the constant ``c`` absorbs offsets.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from declab.errors import ParameterError, check_range

__all__ = ["sinusoid_response"]

FloatArray = NDArray[np.float64]


def sinusoid_response(
    time: ArrayLike,
    stimulus: ArrayLike,
    response: ArrayLike,
    frequency: float,
    discard: float = 1.0,
    *,
    start: float | None = None,
) -> tuple[float, float]:
    """Gain and phase of ``response`` relative to ``stimulus`` at ``frequency``.

    Args:
        time: Sample times, s, shape ``(T,)``, increasing.
        stimulus: Input signal, shape ``(T,)`` (e.g. support tilt, rad).
        response: Output signal, shape ``(T,)``.
        frequency: Stimulus frequency, Hz (> 0).
        discard: Stimulus periods after ``start`` dropped as transient (>= 0;
            may be fractional). The fit then uses as many whole periods as the
            record holds.
        start: Stimulus onset, s (default ``time[0]``).

    Returns:
        ``(gain, phase_deg)``: output amplitude per input amplitude, and the
        phase of the response relative to the stimulus in degrees, wrapped to
        (-180, 180] (negative: the response lags).

    Raises:
        ParameterError: Mismatched arrays, too short a record, or a stimulus
            without a component at ``frequency``.
    """
    t = np.asarray(time, dtype=float)
    x = np.asarray(stimulus, dtype=float)
    y = np.asarray(response, dtype=float)
    if t.ndim != 1 or x.shape != t.shape or y.shape != t.shape or t.size < 4:
        raise ParameterError(
            "time/stimulus/response",
            f"shapes {t.shape}/{x.shape}/{y.shape}",
            "equal 1-D shapes of at least 4 samples",
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ParameterError("time/stimulus/response", "non-finite samples", "finite values only")
    if np.any(np.diff(t) <= 0):
        raise ParameterError("time", "not increasing", "strictly increasing sample times")
    f = check_range("frequency", frequency, 0.0, lo_open=True)
    discard = check_range("discard", discard, 0.0)
    period = 1.0 / f
    dt = float(np.median(np.diff(t)))
    t0 = float(t[0]) if start is None else check_range("start", start, float(t[0]) - dt)
    first = t0 + discard * period
    # The record covers [t[0], t[-1] + dt): count whole periods in it after `first`.
    n_periods = math.floor((t[-1] + dt - first) / period + 1e-9)
    if n_periods < 1:
        raise ParameterError(
            "time",
            f"{(t[-1] + dt - t0) / period:.3g} periods",
            f"at least discard + 1 = {discard + 1:g} periods after start",
        )
    eps = 1e-9 * dt
    sel = (t >= first - eps) & (t < first + n_periods * period - eps)
    if np.count_nonzero(sel) < 4:
        raise ParameterError("time", "fewer than 4 samples per fit", "a finer sampling")
    ts = t[sel]
    w = 2.0 * np.pi * f
    design = np.column_stack([np.sin(w * ts), np.cos(w * ts), np.ones_like(ts)])
    coef, *_ = np.linalg.lstsq(design, np.column_stack([x[sel], y[sel]]), rcond=None)
    # a sin + b cos = Re((b - j a) exp(j w t))
    px = complex(coef[1, 0], -coef[0, 0])
    py = complex(coef[1, 1], -coef[0, 1])
    scale = max(float(np.max(np.abs(x[sel]))), 1e-300)
    if abs(px) <= 1e-9 * scale:
        raise ParameterError("stimulus", "no component at frequency", f"a sinusoid at {f:g} Hz")
    h = py / px
    phase = math.degrees(math.atan2(h.imag, h.real))
    if phase <= -180.0:
        phase += 360.0
    return abs(h), phase
