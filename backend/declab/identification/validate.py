"""Validation of a fitted parameter set on conditions it was not fitted on.

A fit to the 1 deg tilt FRFs says little until the same parameters are run
where the fit could not look: other tilt amplitudes (the human response is
amplitude-dependent: gains fall as the amplitude grows, Peterka 2002) and a
support translation. For each condition :func:`validate` reports the
outcome, the mean binned gain of each segment over 0.05-0.4 Hz and its ratio
to the 1 deg value, and, where a human reference exists for the condition,
the human-likeness distance. The one human amplitude summary used is the
published one (leg gain at 0.5 deg about 1.2 times that at 1 deg over
0.05-0.4 Hz); the lab's own 0.5 deg rows are held out and never read here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from declab.analysis.reference import ReferenceFrf, human_likeness_by_segment
from declab.analysis.report import prts_frfs
from declab.experiment import run_experiment
from declab.spec import ExperimentSpec

__all__ = [
    "PUBLISHED_HALF_DEGREE_RATIO",
    "ValidationRow",
    "tilt_amplitudes",
    "translation",
    "validate",
]

#: Published summary: human leg gain at 0.5 deg p-p / at 1 deg over 0.05-0.4 Hz.
PUBLISHED_HALF_DEGREE_RATIO = 1.2

#: Band over which the low-frequency gains are averaged, Hz.
LOW_BAND_HZ = (0.04, 0.45)


@dataclass(frozen=True)
class ValidationRow:
    """One validation condition's result.

    Attributes:
        condition: Label, e.g. ``"tilt_2deg_ec"``, ``"translation_2cm_ec"``.
        outcome: The trial's outcome (``completed``, ``fell``, ``unstable``).
        low_gain: ``{segment: mean gain over 0.05-0.4 Hz}`` (deg/deg, or
            deg/cm for a translation); empty if the body fell.
        gain_ratio: ``{segment: low_gain / low_gain at the 1 deg tilt}`` for
            tilt conditions, when the 1 deg condition is in the run.
        scores: ``{segment: human-likeness}`` where a reference was given.
        note: What the row is compared with.
    """

    condition: str
    outcome: str
    low_gain: dict[str, float] = field(default_factory=dict)
    gain_ratio: dict[str, float] = field(default_factory=dict)
    scores: dict[str, float] = field(default_factory=dict)
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {
            "condition": self.condition,
            "outcome": self.outcome,
            "low_gain": self.low_gain,
            "gain_ratio": self.gain_ratio,
            "scores": self.scores,
            "note": self.note,
        }


def tilt_amplitudes(
    spec: ExperimentSpec, amplitudes_deg: Sequence[float] = (0.5, 1.0, 2.0, 4.0, 8.0)
) -> dict[str, ExperimentSpec]:
    """The spec's tilt PRTS at each peak-to-peak amplitude, by label."""
    out = {}
    for a in amplitudes_deg:
        raw = spec.model_dump(mode="json")
        for s in raw["stimuli"]:
            if s["protocol"] == "support_tilt_prts":
                s["peak_to_peak_deg"] = float(a)
        label = f"tilt_{a:g}deg".replace(".", "p") + ("_eo" if spec.vision == "open" else "_ec")
        out[label] = ExperimentSpec.model_validate(raw)
    return out


def translation(spec: ExperimentSpec, peak_to_peak_cm: float = 2.0) -> dict[str, ExperimentSpec]:
    """The spec's controller and body under a translation PRTS (80 x 0.125 s)."""
    raw = spec.model_dump(mode="json")
    raw["stimuli"] = [
        {
            "protocol": "support_translation_prts",
            "peak_to_peak_cm": peak_to_peak_cm,
            "n_states": 80,
            "state_duration_s": 0.125,
            "cycles": 8,
        }
    ]
    raw["duration_s"] = 80.0
    label = f"translation_{peak_to_peak_cm:g}cm" + ("_eo" if spec.vision == "open" else "_ec")
    return {label: ExperimentSpec.model_validate(raw)}


def validate(
    specs: Mapping[str, ExperimentSpec],
    references: Mapping[str, Mapping[str, ReferenceFrf]] | None = None,
    baseline: str | None = None,
) -> list[ValidationRow]:
    """Run every spec and report it (module docstring).

    Args:
        specs: ``{label: spec}``, e.g. from :func:`tilt_amplitudes` and
            :func:`translation`.
        references: ``{label: reference}`` for the labels that have one.
        baseline: Label of the 1 deg tilt condition for the gain ratios
            (default: the label containing ``tilt_1deg``).
    """
    refs = references or {}
    base = baseline or next((k for k in specs if "tilt_1deg" in k), None)
    gains: dict[str, dict[str, float]] = {}
    rows: dict[str, ValidationRow] = {}
    for label, spec in specs.items():
        trial = run_experiment(spec)
        if trial.outcome != "completed":
            rows[label] = ValidationRow(label, trial.outcome, note="body fell")
            continue
        item = prts_frfs(trial)[0]
        scale = item.edge_scale
        low: dict[str, float] = {}
        for seg, frf in item.binned.items():
            f = frf.frequencies
            inside = (f >= LOW_BAND_HZ[0]) & (f <= LOW_BAND_HZ[1])
            low[seg] = float(np.mean(frf.gain[inside]) * scale)
        gains[label] = low
        scores = {}
        if label in refs:
            sims = {s: f for s, f in item.binned.items() if s in refs[label]}
            scores = human_likeness_by_segment(sims, refs[label])
        rows[label] = ValidationRow(label, trial.outcome, low, {}, scores, "")
    out = []
    for label, row in rows.items():
        ratio = {}
        if base in gains and label in gains and label.startswith("tilt"):
            ratio = {s: g / gains[base][s] for s, g in gains[label].items() if gains[base][s] > 0}
        note = row.note
        if label.startswith("tilt_0p5deg"):
            note = (
                f"leg ratio vs 1 deg; published human summary about {PUBLISHED_HALF_DEGREE_RATIO}"
            )
        elif label.startswith("tilt") and label != base:
            note = note or "gains should fall as the amplitude grows (Peterka 2002)"
        elif label.startswith("translation"):
            note = note or "stability and gain (deg/cm) under a translation the fit never saw"
        out.append(ValidationRow(row.condition, row.outcome, row.low_gain, ratio, row.scores, note))
    return out
