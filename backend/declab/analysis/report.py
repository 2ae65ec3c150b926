"""The lab report of one trial: stimulus detection, segment FRFs, scores, metrics, figures.

What a posture lab computes after a platform experiment, from a recorded
:class:`~declab.trial.Trial` alone (its table and metadata):

* **Segments.** ``leg``: the angle in space of the line from the ankle to the
  hip (the human reference's leg segment); for a chain without a hip joint,
  the lowest link. ``trunk``: the hip-to-shoulder line in space (the HAT; in
  4- to 6-link chains the trunk links below the neck); absent for a SIP.
  ``com``: the body COM angle seen from the ankle (column ``com_angle``). All
  in rad. Both are recorded columns (``leg_angle_space``,
  ``trunk_angle_space``, :mod:`declab.body.segments`); for trials recorded
  before they were, the leg is derived from the link angles and lengths in
  ``trial.metadata["body"]["links"]`` (:func:`leg_angle_space`).
* **Stimulus.** Read from ``metadata["stimulus"]`` (SI, written by every
  simulation) or, failing that, from the spec in ``metadata["spec"]``
  (:func:`detect_stimuli`).
* **PRTS** (tilt or translation): the FRF of every segment to the simulated
  platform pose, line-resolved and binned to the 11 lab frequencies
  (:func:`prts_frfs`). Simultaneous PRTS are separated by analysing each in
  the common window of all periods (20 s tilt with 10 s translation: the
  translation with ``window_cycles = 2``). The first cycle is discarded as
  transient when the record holds enough cycles.
* **Human likeness** (:func:`declab.analysis.reference.human_likeness`) of
  the binned leg and trunk FRFs to a support-tilt PRTS against the shipped
  Freiburg reference (or a user reference). It is only meaningful for a tilt
  PRTS; the shipped data were measured with a 1 deg peak-to-peak, 20 s PRTS,
  so other amplitudes are scored with a caveat (the human response is
  amplitude-dependent) and other protocols are not scored.
* **Sinusoids**: gain and phase per segment; **raised-cosine tilt**:
  transient metrics per segment; **push**: peak deviation and recovery per
  segment (:func:`push_metrics`); every trial: sway metrics.

Report units are the edge units: deg, deg/deg (deg/cm for translation), s,
with the unit in the key; sway metrics keep their SI keys (``*_rad``, ``*_m``).
NaN is written as JSON ``null``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from declab.analysis.frf import (
    LAB_TRANSLATION_BANDS_HZ,
    LAB_TRANSLATION_FREQUENCIES_HZ,
    FrequencyResponse,
    bin_frf,
    common_window,
    frequency_response,
)
from declab.analysis.plots import bode_plot, trace_plot
from declab.analysis.reference import ReferenceFrf, human_likeness_by_segment, load_reference
from declab.analysis.sinusoid import sinusoid_response
from declab.analysis.sway import sway_metrics
from declab.analysis.transient import transient_metrics
from declab.body.segments import leg_links, segment_angle
from declab.errors import ParameterError
from declab.trial import Trial
from declab.units import cm, deg, ms, to_deg

__all__ = [
    "PRTS_KINDS",
    "REFERENCE_PRTS",
    "SCORED_SEGMENTS",
    "PrtsFrf",
    "StimulusInfo",
    "analyze_trial",
    "detect_stimuli",
    "leg_angle_space",
    "prts_frfs",
    "push_metrics",
    "segment_angles",
    "trial_vision",
    "write_report",
]

FloatArray = NDArray[np.float64]

#: Stimulus kinds analysed as PRTS, with the trial column that is their input.
PRTS_KINDS: dict[str, str] = {
    "support_tilt_prts": "support_tilt",
    "support_translation_prts": "support_translation",
}

#: The protocol of the shipped human reference: peak-to-peak tilt (rad), states, state s.
REFERENCE_PRTS: dict[str, float] = {
    "peak_to_peak": deg(1.0),
    "n_states": 80,
    "state_duration": 0.25,
}

#: Segments compared with a human reference (``com`` is reported, not scored).
SCORED_SEGMENTS: tuple[str, ...] = ("leg", "trunk")

_SINE_KINDS = {
    "support_tilt_sine": "support_tilt",
    "support_translation_sine": "support_translation",
}
_TRUNK_LINKS = ("hat", "trunk", "upper_trunk", "thorax")


# ----------------------------------------------------------------- stimuli
@dataclass(frozen=True)
class StimulusInfo:
    """One stimulus of a trial, as described in its metadata.

    Attributes:
        kind: Protocol kind, e.g. ``"support_tilt_prts"``, ``"push"``.
        params: Its parameters in SI units (rad, m, s, N), e.g. for a PRTS
            ``peak_to_peak``, ``n_states``, ``state_duration``, ``cycles``,
            ``start``.
    """

    kind: str
    params: Mapping[str, Any]

    @property
    def start(self) -> float:
        """Onset, s."""
        return float(self.params.get("start", 0.0))

    @property
    def period(self) -> float:
        """PRTS period ``n_states * state_duration``, s (PRTS only)."""
        return float(self.params["n_states"]) * float(self.params["state_duration"])


def detect_stimuli(metadata: Mapping[str, Any]) -> list[StimulusInfo]:
    """The stimuli of a trial from its metadata (a sum is split into its parts).

    Args:
        metadata: ``trial.metadata``; uses ``"stimulus"`` (SI, from
            :func:`declab.simulate.simulate`) or else ``"spec"`` (edge units,
            from :func:`declab.experiment.run_experiment`).

    Returns:
        The stimuli in order; empty for quiet stance.
    """
    desc = metadata.get("stimulus")
    if isinstance(desc, Mapping):
        parts = desc.get("parts") if desc.get("kind") == "sum" else [desc]
        out = []
        for p in parts or []:
            kind = str(p.get("kind", ""))
            if kind and kind != "quiet_stance":
                out.append(StimulusInfo(kind, {k: v for k, v in p.items() if k != "kind"}))
        return out
    spec = metadata.get("spec")
    if isinstance(spec, Mapping):
        return [s for s in (_from_spec(dict(x)) for x in spec.get("stimuli", [])) if s is not None]
    return []


def _from_spec(s: dict[str, Any]) -> StimulusInfo | None:
    """A spec stimulus (edge units) as SI :class:`StimulusInfo`."""
    kind = str(s.get("protocol", ""))
    start = float(s.get("start_s", 0.0))
    if kind == "support_tilt_prts" or kind == "support_translation_prts":
        ptp = deg(s["peak_to_peak_deg"]) if "peak_to_peak_deg" in s else cm(s["peak_to_peak_cm"])
        p = {
            "peak_to_peak": ptp,
            "n_states": int(s["n_states"]),
            "state_duration": float(s["state_duration_s"]),
            "cycles": int(s["cycles"]),
            "start": start,
        }
        return StimulusInfo(kind, p)
    if kind in _SINE_KINDS:
        amp = deg(s["amplitude_deg"]) if "amplitude_deg" in s else cm(s["amplitude_cm"])
        p = {"amplitude": amp, "frequency": float(s["frequency_hz"]), "start": start}
        return StimulusInfo(kind, {**p, "fade_in": float(s.get("fade_in_s", 0.0))})
    if kind == "support_tilt_raised_cosine":
        p = {"amplitude": deg(s["amplitude_deg"]), "duration": float(s["duration_s"])}
        return StimulusInfo(kind, {**p, "start": start})
    if kind == "push":
        p = {"amplitude": float(s["amplitude_n"]), "duration": ms(s["duration_ms"])}
        return StimulusInfo(kind, {**p, "start": start, "link": s.get("link", "hat")})
    if kind and kind != "quiet_stance":
        return StimulusInfo(kind, {"start": start})
    return None


# ---------------------------------------------------------------- segments
def leg_angle_space(data: pd.DataFrame, links: Sequence[Mapping[str, Any]]) -> FloatArray:
    """Leg-in-space angle: the line from the ankle to the hip, rad, shape ``(T,)``.

    ``atan2(hip_x - ankle_x, hip_z - ankle_z)`` with the hip position the sum
    of ``length * (sin a, cos a)`` over the links below the hip joint (``a``:
    each link's ``<link>_angle_space`` column). For the DIP this is the
    ``legs`` link's angle; for a chain without a ``hip`` joint (the SIP) the
    lowest link's angle.

    Args:
        data: Trial table with the ``<link>_angle_space`` columns.
        links: ``trial.metadata["body"]["links"]``: dicts with ``name``,
            ``joint`` and ``length`` (m), bottom to top.
    """
    leg = [links[i] for i in leg_links([str(lk["joint"]) for lk in links])]
    return segment_angle(
        [_angle_column(data, str(lk["name"])) for lk in leg], [float(lk["length"]) for lk in leg]
    )


def segment_angles(trial: Trial) -> dict[str, FloatArray]:
    """The report's segment angles in space, rad: ``leg``, ``trunk`` (if any), ``com``.

    See the module docstring for the definitions. Each has shape ``(T,)``.
    """
    links = _links(trial)
    data = trial.data
    if "leg_angle_space" in data.columns:  # recorded since 0.3 (declab.body.segments)
        out = {"leg": data["leg_angle_space"].to_numpy(dtype=float)}
    else:
        out = {"leg": leg_angle_space(data, links)}
    trunk = _trunk_link(links)
    if trunk is not None:  # recorded since 0.3, else the trunk link itself
        out["trunk"] = _angle_column(data, "trunk" if "trunk_angle_space" in data else trunk)
    if "com_angle" in trial.data.columns:
        out["com"] = trial.data["com_angle"].to_numpy(dtype=float)
    return out


def _segment_descriptions(links: Sequence[Mapping[str, Any]]) -> dict[str, str]:
    leg = [str(links[i]["name"]) for i in leg_links([str(lk["joint"]) for lk in links])]
    out = {"leg": "ankle-to-hip line in space (" + " + ".join(leg) + ")"}
    trunk = _trunk_link(links)
    if trunk is not None:
        out["trunk"] = f"{trunk} in space"
    out["com"] = "body COM angle from the ankle (com_angle)"
    return out


def _links(trial: Trial) -> list[Mapping[str, Any]]:
    body = trial.metadata.get("body")
    links = body.get("links") if isinstance(body, Mapping) else None
    if not links:
        names = [
            c[: -len("_angle_space")] for c in trial.data.columns if c.endswith("_angle_space")
        ]
        raise ParameterError(
            "trial.metadata.body.links", "missing", f"the body's links ({', '.join(names)})"
        )
    return list(links)


def _trunk_link(links: Sequence[Mapping[str, Any]]) -> str | None:
    if len(links) < 2:
        return None
    names = [str(lk["name"]) for lk in links]
    for name in reversed(names):
        if name in _TRUNK_LINKS:
            return name
    return names[-1]


def _angle_column(data: pd.DataFrame, link: str) -> FloatArray:
    col = f"{link}_angle_space"
    if col not in data.columns:
        raise ParameterError("trial.data", f"no column {col!r}", "the links' angle columns")
    return data[col].to_numpy(dtype=float)


# -------------------------------------------------------------------- PRTS
@dataclass(frozen=True)
class PrtsFrf:
    """The segment FRFs to one PRTS stimulus of a trial.

    Attributes:
        stimulus: The PRTS (SI parameters).
        input: The trial column used as input (``support_tilt`` rad or
            ``support_translation`` m).
        window_cycles: Stimulus cycles per analysis window.
        discard_cycles: Cycles dropped as transient.
        lines: ``{segment: FRF at the stimulus lines}``, output rad per input
            unit (rad or m).
        binned: ``{segment: FRF binned to the lab frequencies}``.
    """

    stimulus: StimulusInfo
    input: str
    window_cycles: int
    discard_cycles: int
    lines: dict[str, FrequencyResponse]
    binned: dict[str, FrequencyResponse]

    @property
    def is_tilt(self) -> bool:
        """Whether the stimulus is a support tilt (the human reference's protocol)."""
        return self.input == "support_tilt"

    @property
    def edge_scale(self) -> float:
        """Factor from the SI FRF to the edge unit: 1 (deg/deg) or deg/cm per rad/m."""
        return 1.0 if self.is_tilt else float(to_deg(1.0)) * cm(1.0)

    @property
    def gain_unit(self) -> str:
        """Edge unit of the gain."""
        return "deg/deg" if self.is_tilt else "deg/cm"


def prts_frfs(
    trial: Trial,
    segments: Mapping[str, FloatArray] | None = None,
    *,
    discard_cycles: int = 1,
) -> list[PrtsFrf]:
    """FRFs of the segments to every PRTS stimulus in a trial.

    Args:
        trial: The trial (its table and metadata).
        segments: ``{name: angle (rad), shape (T,)}``; default
            :func:`segment_angles`.
        discard_cycles: Cycles dropped as transient, if at least one window
            remains after them (else none is dropped).

    Returns:
        One :class:`PrtsFrf` per PRTS stimulus, in the trial's order.

    Raises:
        ParameterError: The record holds no whole analysis window (e.g. the
            body fell early) or the periods have no usable common window.
    """
    prts = [s for s in detect_stimuli(trial.metadata) if s.kind in PRTS_KINDS]
    if not prts:
        return []
    segs = segment_angles(trial) if segments is None else dict(segments)
    window = common_window([s.period for s in prts])
    t = trial.data["time"].to_numpy(dtype=float)
    out = []
    for s in prts:
        column = PRTS_KINDS[s.kind]
        u = trial.data[column].to_numpy(dtype=float)
        per_window = round(window / s.period)
        cycles = int(s.params.get("cycles", 1))
        discard = discard_cycles if cycles - discard_cycles >= per_window else 0
        lines: dict[str, FrequencyResponse] = {}
        binned: dict[str, FrequencyResponse] = {}
        for name, y in segs.items():
            frf = frequency_response(
                t,
                u,
                y,
                s.period,
                discard,
                start=s.start,
                cycles=cycles,
                window_cycles=per_window,
            )
            lines[name] = frf
            binned[name] = (
                bin_frf(frf)
                if column == "support_tilt"
                else bin_frf(frf, LAB_TRANSLATION_FREQUENCIES_HZ, LAB_TRANSLATION_BANDS_HZ)
            )
        out.append(PrtsFrf(s, column, per_window, discard, lines, binned))
    return out


# ------------------------------------------------------------------ pushes
def push_metrics(
    time: FloatArray, signal: FloatArray, start: float, *, band: float = 0.1
) -> dict[str, float]:
    """Peak deviation and recovery of a signal after a push (or any pulse).

    The baseline is the mean over the 0.5 s before ``start`` (else the first
    sample at or after it). The peak is the largest deviation from it after
    ``start``; the recovery time is the time after ``start`` from which the
    deviation stays within ``band`` times the peak deviation to the end of
    the record (NaN if it never does).

    Args:
        time: s, shape ``(T,)``; signal: signal units, shape ``(T,)``.
        start: Push onset, s.
        band: Recovery band, fraction of the peak deviation, in (0, 1).

    Returns:
        ``baseline``, ``peak_deviation`` (signed, signal units), ``peak_time_s``,
        ``recovery_time_s``, ``final_deviation`` (mean of the last 10 %).
    """
    t = np.asarray(time, dtype=float)
    y = np.asarray(signal, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ParameterError("time/signal", f"{t.shape}/{y.shape}", "equal 1-D shapes")
    if not (0.0 < band < 1.0):
        raise ParameterError("band", band, "(0, 1)")
    after = t >= start
    if after.sum() < 2:
        raise ParameterError("start", start, f"a time before the record's end {t[-1]:g} s")
    before = (t < start) & (t >= start - 0.5)
    baseline = float(np.mean(y[before])) if before.any() else float(y[after][0])
    ta, dev = t[after], y[after] - baseline
    i_peak = int(np.argmax(np.abs(dev)))
    peak = float(dev[i_peak])
    outside = np.flatnonzero(np.abs(dev) > band * abs(peak))
    if peak == 0.0 or outside.size == 0:
        recovery = 0.0
    elif outside[-1] == dev.size - 1:
        recovery = math.nan
    else:
        recovery = float(ta[outside[-1] + 1]) - start
    tail = dev[ta >= ta[-1] - 0.1 * (ta[-1] - start)]
    return {
        "baseline": baseline,
        "peak_deviation": peak,
        "peak_time_s": float(ta[i_peak]) - start,
        "recovery_time_s": recovery,
        "final_deviation": float(np.mean(tail)),
    }


# ---------------------------------------------------------------- analysis
def analyze_trial(
    trial: Trial, reference: Mapping[str, ReferenceFrf] | None = None
) -> dict[str, Any]:
    """The lab report of a trial as a JSON-ready dict (see the module docstring).

    Args:
        trial: The trial.
        reference: ``{segment: ReferenceFrf}`` to score a tilt PRTS against;
            default: the shipped Freiburg reference of the trial's vision
            condition (eyes closed or open, :func:`trial_vision`).

    Returns:
        Keys ``name``, ``protocol``, ``outcome``, ``fall_time_s``, ``body``,
        ``segments``, ``stimuli``, ``frf`` (one entry per PRTS),
        ``human_likeness``, ``sinusoid``, ``transient``, ``push``, ``sway``,
        ``notes``. NaN values are ``None``.
    """
    report, _ = _analyse(trial, reference)
    return report


def write_report(
    trial: Trial,
    out_dir: str | Path,
    reference: Mapping[str, ReferenceFrf] | None = None,
    *,
    name: str | None = None,
    traces: bool = True,
) -> dict[str, Any]:
    """Analyse a trial and write ``<name>_analysis.json`` plus figures to ``out_dir``.

    Figures: ``<name>_bode_tilt.png`` / ``<name>_bode_translation.png`` for
    each PRTS (binned segment FRFs; the tilt one with the reference), and,
    with ``traces``, ``<name>_traces.png`` (stimulus and segment angles).

    Args:
        trial: The trial.
        out_dir: Output folder (created).
        reference: As for :func:`analyze_trial`.
        name: File-name stem; default ``trial.metadata["name"]`` or ``"trial"``.
        traces: Also draw the time-trace figure.

    Returns:
        The report of :func:`analyze_trial` with ``files``: ``{kind: path}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = name or str(trial.metadata.get("name") or "trial")
    report, frfs = _analyse(trial, reference)
    refs = _reference(reference, trial)
    files: dict[str, str] = {}
    for item in frfs:
        which = "tilt" if item.is_tilt else "translation"
        curves = {
            f"{seg} (simulated)": _scaled(f, item.edge_scale) for seg, f in item.binned.items()
        }
        title = f"{stem}: segments in space / support {which} (PRTS)"
        path = bode_plot(
            curves,
            reference={k: v for k, v in refs.items() if k in item.binned} if item.is_tilt else None,
            path=out / f"{stem}_bode_{which}.png",
            title=title,
            gain_unit=item.gain_unit,
            show_coherence=True,
        )
        files[f"bode_{which}"] = str(path)
    if traces:
        files["traces"] = str(_trace_figure(trial, out / f"{stem}_traces.png", stem))
    json_path = out / f"{stem}_analysis.json"
    files["analysis"] = str(json_path)
    report["files"] = files
    json_path.write_text(json.dumps(_clean(report), indent=2, allow_nan=False) + "\n")
    return report


def _reference(
    reference: Mapping[str, ReferenceFrf] | None, trial: Trial
) -> Mapping[str, ReferenceFrf]:
    """The user's reference, else the shipped one of the trial's vision condition."""
    return load_reference(vision=trial_vision(trial)) if reference is None else reference


def trial_vision(trial: Trial) -> str:
    """``"open"`` or ``"closed"``: whether the trial's controller used vision."""
    controller = trial.metadata.get("controller")
    if isinstance(controller, Mapping) and controller.get("vision"):
        return "open"
    spec = trial.metadata.get("spec")
    if isinstance(spec, Mapping) and spec.get("vision") == "open":
        return "open"
    return "closed"


def _analyse(
    trial: Trial, reference: Mapping[str, ReferenceFrf] | None
) -> tuple[dict[str, Any], list[PrtsFrf]]:
    meta = trial.metadata
    notes: list[str] = []
    stimuli = detect_stimuli(meta)
    links = _links(trial)
    segs = segment_angles(trial)
    t = trial.data["time"].to_numpy(dtype=float)
    report: dict[str, Any] = {
        "name": meta.get("name"),
        "protocol": meta.get("protocol", "+".join(s.kind for s in stimuli) or "quiet_stance"),
        "outcome": trial.outcome,
        "fall_time_s": trial.fall_time,
        "body": (meta.get("body") or {}).get("name"),
        "duration_s": float(t[-1] - t[0]) if t.size > 1 else 0.0,
        "segments": _segment_descriptions(links),
        "stimuli": [{"kind": s.kind, **_plain(s.params)} for s in stimuli],
    }
    if trial.outcome != "completed":
        notes.append(
            f"the trial ended early ({trial.outcome} at {trial.fall_time} s); metrics use the"
            " record up to then"
        )
    frfs: list[PrtsFrf] = []
    try:
        frfs = prts_frfs(trial, segs)
    except ParameterError as exc:
        notes.append(f"no PRTS FRF: {exc}")
    report["frf"] = [_frf_entry(item) for item in frfs]
    report["human_likeness"] = _score(frfs, stimuli, _reference(reference, trial), notes)
    report["human_likeness"]["vision"] = trial_vision(trial)
    report["sinusoid"] = _sinusoids(trial, stimuli, segs, notes)
    report["transient"] = _transients(t, stimuli, segs, notes)
    report["push"] = _pushes(t, stimuli, segs, notes)
    report["sway"] = sway_metrics(trial.data)
    report["notes"] = notes
    return report, frfs


def _frf_entry(item: PrtsFrf) -> dict[str, Any]:
    k = item.edge_scale
    s = item.stimulus
    peak = float(s.params["peak_to_peak"])
    return {
        "stimulus": s.kind,
        "input": item.input,
        "peak_to_peak": float(to_deg(peak)) if item.is_tilt else peak / cm(1.0),
        "peak_to_peak_unit": "deg" if item.is_tilt else "cm",
        "period_s": s.period,
        "window_cycles": item.window_cycles,
        "discard_cycles": item.discard_cycles,
        "cycles_analysed": next(iter(item.lines.values())).n_cycles if item.lines else 0,
        "gain_unit": item.gain_unit,
        "segments": {seg: _frf_dict(f, k, ci=True) for seg, f in item.binned.items()},
        "lines": {seg: _frf_dict(f, k, ci=False) for seg, f in item.lines.items()},
    }


def _frf_dict(f: FrequencyResponse, scale: float, *, ci: bool) -> dict[str, list[float]]:
    out = {
        "frequency_hz": f.frequencies.tolist(),
        "gain": (f.gain * scale).tolist(),
        "phase_deg": f.phase_deg.tolist(),
        "coherence": f.coherence.tolist(),
    }
    if ci:
        out["gain_ci_low"] = (f.gain_ci[0] * scale).tolist()
        out["gain_ci_high"] = (f.gain_ci[1] * scale).tolist()
        out["phase_ci_low_deg"] = f.phase_ci_deg[0].tolist()
        out["phase_ci_high_deg"] = f.phase_ci_deg[1].tolist()
    return out


def _score(
    frfs: Sequence[PrtsFrf],
    stimuli: Sequence[StimulusInfo],
    reference: Mapping[str, ReferenceFrf],
    notes: list[str],
) -> dict[str, Any]:
    name = next(iter(reference.values())).name if reference else None
    out: dict[str, Any] = {"applicable": False, "reference": name, "scores": {}, "mean": None}
    tilt = [item for item in frfs if item.is_tilt]
    if not tilt:
        if any(s.kind == "support_tilt_prts" for s in stimuli):
            out["note"] = "not scored: the record holds no whole PRTS analysis window"
        else:
            out["note"] = (
                "not scored: human likeness is defined for a PRTS support tilt only (the"
                " reference is a tilt FRF); this trial has "
                + (", ".join(s.kind for s in stimuli) or "no stimulus")
            )
        return out
    item = tilt[0]
    sims = {s: f for s, f in item.binned.items() if s in SCORED_SEGMENTS}
    try:
        scores = human_likeness_by_segment(sims, reference)
    except ParameterError as exc:
        out["note"] = f"not scored: {exc}"
        return out
    out.update(applicable=True, scores=scores, mean=float(np.mean(list(scores.values()))))
    caveats = []
    p = item.stimulus.params
    if not math.isclose(float(p["peak_to_peak"]), REFERENCE_PRTS["peak_to_peak"], rel_tol=1e-6):
        caveats.append(
            f"the reference was measured at 1 deg peak-to-peak, this trial at"
            f" {float(to_deg(float(p['peak_to_peak']))):g} deg (human FRFs depend on amplitude)"
        )
    if (int(p["n_states"]), float(p["state_duration"])) != (
        REFERENCE_PRTS["n_states"],
        REFERENCE_PRTS["state_duration"],
    ):
        caveats.append("the reference PRTS has 80 states of 0.25 s")
    if len(frfs) > 1 or any(s.kind not in PRTS_KINDS for s in stimuli):
        caveats.append("the tilt was combined with other stimuli")
    out["note"] = "; ".join(caveats) if caveats else "comparable protocol (1 deg PRTS tilt)"
    if caveats:
        notes.append("human likeness: " + out["note"])
    return out


def _sinusoids(
    trial: Trial,
    stimuli: Sequence[StimulusInfo],
    segs: Mapping[str, FloatArray],
    notes: list[str],
) -> list[dict[str, Any]]:
    t = trial.data["time"].to_numpy(dtype=float)
    out = []
    for s in stimuli:
        if s.kind not in _SINE_KINDS:
            continue
        column = _SINE_KINDS[s.kind]
        f = float(s.params["frequency"])
        u = trial.data[column].to_numpy(dtype=float)
        discard = float(s.params.get("fade_in", 0.0)) * f + 1.0
        tilt = column == "support_tilt"
        scale = 1.0 if tilt else float(to_deg(1.0)) * cm(1.0)
        entry: dict[str, Any] = {
            "stimulus": s.kind,
            "frequency_hz": f,
            "gain_unit": "deg/deg" if tilt else "deg/cm",
            "segments": {},
        }
        try:
            for seg, y in segs.items():
                g, p = sinusoid_response(t, u, y, f, discard, start=s.start)
                entry["segments"][seg] = {"gain": g * scale, "phase_deg": p}
        except ParameterError as exc:
            notes.append(f"no sinusoid response at {f:g} Hz: {exc}")
            continue
        out.append(entry)
    return out


def _recorded(
    t: FloatArray, stimuli: Sequence[StimulusInfo], kind: str, what: str, notes: list[str]
) -> Iterator[StimulusInfo]:
    """The stimuli of ``kind`` that start within the record (times ``t``); a
    note for each one that does not ("no <what> metrics: ...")."""
    for s in stimuli:
        if s.kind != kind:
            continue
        if t.size < 3 or s.start > t[-2]:
            notes.append(f"no {what} metrics: the record ends before {s.start:g} s")
            continue
        yield s


def _transients(
    t: FloatArray,
    stimuli: Sequence[StimulusInfo],
    segs: Mapping[str, FloatArray],
    notes: list[str],
) -> list[dict[str, Any]]:
    out = []
    for s in _recorded(t, stimuli, "support_tilt_raised_cosine", "transient", notes):
        entry: dict[str, Any] = {
            "stimulus": s.kind,
            "amplitude_deg": float(to_deg(float(s.params["amplitude"]))),
            "duration_s": float(s.params["duration"]),
            "start_s": s.start,
            "segments": {},
        }
        for seg, y in segs.items():
            m = transient_metrics(t, y, start=s.start).as_dict()
            m["initial_value_deg"] = float(to_deg(m.pop("initial_value")))
            m["steady_state_deg"] = float(to_deg(m.pop("steady_state")))
            entry["segments"][seg] = m
        out.append(entry)
    return out


def _pushes(
    t: FloatArray,
    stimuli: Sequence[StimulusInfo],
    segs: Mapping[str, FloatArray],
    notes: list[str],
) -> list[dict[str, Any]]:
    out = []
    for s in _recorded(t, stimuli, "push", "push", notes):
        entry: dict[str, Any] = {
            "amplitude_n": float(s.params.get("amplitude", math.nan)),
            "duration_s": float(s.params.get("duration", math.nan)),
            "start_s": s.start,
            "link": s.params.get("link"),
            "segments": {},
        }
        for seg, y in segs.items():
            m = push_metrics(t, y, s.start)
            entry["segments"][seg] = {
                "baseline_deg": float(to_deg(m["baseline"])),
                "peak_deviation_deg": float(to_deg(m["peak_deviation"])),
                "peak_time_s": m["peak_time_s"],
                "recovery_time_s": m["recovery_time_s"],
                "final_deviation_deg": float(to_deg(m["final_deviation"])),
            }
        out.append(entry)
    return out


# ----------------------------------------------------------------- helpers
def _scaled(f: FrequencyResponse, k: float) -> FrequencyResponse:
    """The FRF in other output units (``k`` times the output), statistics kept."""
    if k == 1.0:
        return f
    return replace(
        f,
        frf=f.frf * k,
        gain_ci=f.gain_ci * k,
        output_power=f.output_power * k * k,
        cross_spectrum=f.cross_spectrum * k,
    )


def _trace_figure(trial: Trial, path: Path, stem: str) -> Path:
    d = trial.data
    step = max(1, len(d) // 20_000)
    table = pd.DataFrame({"time": d["time"].to_numpy()[::step]})
    columns = []
    for s in detect_stimuli(trial.metadata):
        col = PRTS_KINDS.get(s.kind) or _SINE_KINDS.get(s.kind)
        if s.kind == "support_tilt_raised_cosine":
            col = "support_tilt"
        if s.kind == "push" and "push_force" in d.columns:
            col = "push_force"
        if col and col not in columns:
            columns.append(col)
            table[col] = d[col].to_numpy()[::step]
    for seg, y in segment_angles(trial).items():
        name = "com_angle" if seg == "com" else f"{seg}_angle_space"
        columns.append(name)
        table[name] = y[::step]
    return trace_plot(table, columns, path, title=f"{stem}: stimulus and segments in space")


def _plain(params: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in params.items() if isinstance(v, (int, float, str, bool)) or v is None}


def _clean(obj: Any) -> Any:
    """JSON-safe copy: NaN/inf -> None, numpy scalars -> Python, tuples -> lists."""
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_clean(v) for v in obj.tolist()]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
