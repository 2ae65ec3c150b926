"""Stimulus protocols; compose them by summing (``tilt + push``)."""

from declab.protocols.base import PushProfile, Stimulus, StimulusProfile, SumStimulus
from declab.protocols.basic import (
    Push,
    QuietStance,
    SupportTiltSine,
    SupportTranslationSine,
    VoluntaryLean,
    raised_cosine_ramp,
)
from declab.protocols.prts import PrtsSupportTilt, PrtsSupportTranslation, prts_sequence
from declab.protocols.transient import RaisedCosineSupportTilt

__all__ = [
    "PrtsSupportTilt",
    "PrtsSupportTranslation",
    "Push",
    "PushProfile",
    "QuietStance",
    "RaisedCosineSupportTilt",
    "Stimulus",
    "StimulusProfile",
    "SumStimulus",
    "SupportTiltSine",
    "SupportTranslationSine",
    "VoluntaryLean",
    "prts_sequence",
    "raised_cosine_ramp",
]
