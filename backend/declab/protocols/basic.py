"""Basic protocols: sinusoidal support tilt/translation, push, voluntary lean, quiet stance.

Constructors take SI units (rad, m, s, N); presets and the UI convert degrees
and centimetres at the edge (:mod:`declab.units`). Each samples to a
:class:`~declab.protocols.base.StimulusProfile` and they sum with ``+``.
"""

from __future__ import annotations

import numpy as np

from declab.errors import check_range
from declab.protocols.base import FloatArray, PushProfile, Stimulus, StimulusProfile

__all__ = [
    "Push",
    "QuietStance",
    "SupportTiltSine",
    "SupportTranslationSine",
    "VoluntaryLean",
    "raised_cosine_ramp",
]


def raised_cosine_ramp(time: FloatArray, start: float, duration: float) -> FloatArray:
    """0 before ``start``, ``(1 - cos(pi (t - start) / duration)) / 2`` during the
    ramp, 1 after it; shape of ``time``. ``duration = 0`` gives a step."""
    if duration <= 0.0:
        return (time >= start).astype(float)
    x = np.clip((time - start) / duration, 0.0, 1.0)
    out: FloatArray = 0.5 * (1.0 - np.cos(np.pi * x))
    return out


class _Sine(Stimulus):
    def __init__(
        self,
        amplitude: float,
        frequency: float,
        start: float = 0.0,
        fade_in: float = 0.0,
        phase: float = 0.0,
    ) -> None:
        self.amplitude = check_range(f"{self.kind}.amplitude", amplitude, -1.0, 1.0)
        self.frequency = check_range(f"{self.kind}.frequency", frequency, 0.0, 50.0, lo_open=True)
        self.start = check_range(f"{self.kind}.start", start, 0.0)
        self.fade_in = check_range(f"{self.kind}.fade_in", fade_in, 0.0)
        self.phase = check_range(f"{self.kind}.phase", phase, -2 * np.pi, 2 * np.pi)

    def signal(self, time: FloatArray) -> FloatArray:
        tt = time - self.start
        s = self.amplitude * np.sin(2 * np.pi * self.frequency * tt + self.phase)
        s = s * raised_cosine_ramp(time, self.start, self.fade_in)
        out: FloatArray = np.where(tt >= 0.0, s, 0.0)
        return out


class SupportTiltSine(_Sine):
    """Sinusoidal support tilt ``A sin(2 pi f (t - start) + phase)``, rad (toes down +).

    Args:
        amplitude: rad; frequency: Hz; start: s; fade_in: raised-cosine
            amplitude ramp, s; phase: rad.
    """

    kind = "support_tilt_sine"

    def sample(self, time: FloatArray) -> StimulusProfile:
        p = StimulusProfile.zeros(time)
        p.support_tilt = self.signal(p.time)
        return p


class SupportTranslationSine(_Sine):
    """Sinusoidal anterior-posterior support translation, m (forward +)."""

    kind = "support_translation_sine"

    def sample(self, time: FloatArray) -> StimulusProfile:
        p = StimulusProfile.zeros(time)
        p.support_translation = self.signal(p.time)
        return p


class Push(Stimulus):
    """A rectangular horizontal force pulse on a link.

    Args:
        amplitude: Force, N (positive pushes forward).
        duration: Pulse length, s.
        start: Onset, s.
        link: Name of the link it acts on.
        height: Point of application along the link from its joint, m.
    """

    kind = "push"

    def __init__(
        self,
        amplitude: float,
        duration: float,
        start: float = 1.0,
        link: str = "hat",
        height: float = 0.3,
    ) -> None:
        self.amplitude = check_range("push.amplitude", amplitude, -5000.0, 5000.0)
        self.duration = check_range("push.duration", duration, 0.0, 3600.0, lo_open=True)
        self.start = check_range("push.start", start, 0.0)
        self.link = link
        self.height = check_range("push.height", height, 0.0, 3.0)

    def sample(self, time: FloatArray) -> StimulusProfile:
        p = StimulusProfile.zeros(time)
        on = (p.time >= self.start) & (p.time < self.start + self.duration)
        p.pushes.append(PushProfile(self.link, self.height, np.where(on, self.amplitude, 0.0)))
        return p


class VoluntaryLean(Stimulus):
    """A voluntary movement: raised-cosine set-point change of one DEC module.

    The set point of the module at ``joint`` (in its controlled variable: for
    the hip, the trunk's orientation in space) goes from 0 to ``amplitude``
    over ``duration``, holds for ``hold`` (forever if ``None``), then returns
    the same way. The controller fuses the matching prediction of the gravity
    estimate at unity gain (paper, Sec. V).

    Args:
        joint: Joint name (e.g. ``"hip"``); amplitude: rad; duration, start,
            hold: s.
    """

    kind = "voluntary_lean"

    def __init__(
        self,
        joint: str,
        amplitude: float,
        duration: float,
        start: float = 1.0,
        hold: float | None = None,
    ) -> None:
        self.joint = joint
        self.amplitude = check_range("voluntary_lean.amplitude", amplitude, -np.pi / 4, np.pi / 4)
        self.duration = check_range("voluntary_lean.duration", duration, 0.0, 600.0, lo_open=True)
        self.start = check_range("voluntary_lean.start", start, 0.0)
        self.hold = None if hold is None else check_range("voluntary_lean.hold", hold, 0.0)

    def sample(self, time: FloatArray) -> StimulusProfile:
        p = StimulusProfile.zeros(time)
        s = raised_cosine_ramp(p.time, self.start, self.duration)
        if self.hold is not None:
            s = s - raised_cosine_ramp(
                p.time, self.start + self.duration + self.hold, self.duration
            )
        p.set_points[self.joint] = self.amplitude * s
        return p


class QuietStance(Stimulus):
    """Nothing happens: sway comes from sensor noise alone."""

    kind = "quiet_stance"

    def sample(self, time: FloatArray) -> StimulusProfile:
        return StimulusProfile.zeros(time)
