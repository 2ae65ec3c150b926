"""Raised-cosine support tilt transient: a smooth ramp from 0 to a new tilt that holds.

A raised cosine has continuous position and velocity and bounded acceleration,
so it probes the transient (step-like) response of the posture controller
without the infinite accelerations of an ideal step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from declab.errors import check_finite, check_range
from declab.protocols.base import Stimulus, StimulusProfile
from declab.protocols.basic import raised_cosine_ramp

__all__ = ["RaisedCosineSupportTilt", "raised_cosine_ramp"]

FloatArray = NDArray[np.float64]


class RaisedCosineSupportTilt(Stimulus):
    """Support tilt from 0 to ``amplitude`` along a raised cosine, then held.

    ``tilt(t) = amplitude * (1 - cos(pi * (t - start) / duration)) / 2`` for
    ``start <= t <= start + duration``; 0 before, ``amplitude`` after.

    Args:
        amplitude: Final tilt, rad (toes down positive; may be negative).
        duration: Rise duration, s (> 0).
        start: Onset, s (>= 0).
    """

    kind = "support_tilt_raised_cosine"

    def __init__(self, amplitude: float, duration: float, start: float = 0.0) -> None:
        self.amplitude = check_finite("amplitude", amplitude)
        self.duration = check_range("duration", duration, 0.0, lo_open=True)
        self.start = check_range("start", start, 0.0)

    def sample(self, time: FloatArray) -> StimulusProfile:
        t = np.asarray(time, dtype=float)
        profile = StimulusProfile.zeros(t)
        profile.support_tilt = self.amplitude * raised_cosine_ramp(t, self.start, self.duration)
        return profile
