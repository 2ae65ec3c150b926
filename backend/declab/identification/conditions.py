"""The experimental conditions a joint fit compares with human data.

A :class:`Condition` is one experiment (a spec with a support-tilt PRTS) and
the human reference FRFs it must reproduce. The Freiburg conditions are the
1 deg PRTS tilt with eyes closed and with eyes open, the same spec but for
the ``vision`` switch (:func:`freiburg_conditions`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from declab.analysis.reference import ReferenceFrf, load_reference
from declab.errors import ParameterError
from declab.spec import ExperimentSpec

__all__ = ["Condition", "freiburg_conditions"]


@dataclass(frozen=True)
class Condition:
    """One fitted condition.

    Attributes:
        name: Short label, e.g. ``"ec_1deg"``.
        spec: The experiment (must contain a ``support_tilt_prts`` stimulus).
        reference: ``{segment: ReferenceFrf}`` to match.
        segments: The segments compared (``leg``, ``trunk``, ``com``).
    """

    name: str
    spec: ExperimentSpec
    reference: Mapping[str, ReferenceFrf]
    segments: tuple[str, ...]

    def __post_init__(self) -> None:
        if not any(s.protocol == "support_tilt_prts" for s in self.spec.stimuli):
            raise ParameterError(
                f"conditions.{self.name}.spec.stimuli",
                self.spec.protocol,
                "a support_tilt_prts stimulus (the FRF's input)",
            )
        missing = [s for s in self.segments if s not in self.reference]
        if missing or not self.segments:
            raise ParameterError(
                f"conditions.{self.name}.segments",
                list(self.segments),
                "segments of the reference: " + ", ".join(self.reference),
            )


def freiburg_conditions(
    spec: ExperimentSpec, visions: Sequence[str] = ("closed", "open")
) -> list[Condition]:
    """The Freiburg conditions for the body of ``spec``: its spec with
    ``vision`` set to each of ``visions`` against the shipped reference of
    that vision condition (segments: leg, and trunk if the body has one)."""
    out = []
    for vision in visions:
        ref = load_reference(vision=vision)
        raw = spec.model_dump(mode="json")
        raw["vision"] = vision
        one = ExperimentSpec.model_validate(raw)
        segments = ("leg",) if spec.body.chain == "sip" else ("leg", "trunk")
        label = "ec" if vision == "closed" else "eo"
        out.append(Condition(f"{label}_1deg", one, ref, segments))
    return out
