"""The experimental conditions a joint fit compares with human data.

A :class:`Condition` is one experiment (a spec with a support-tilt PRTS) and
the human reference FRFs it must reproduce. The Freiburg conditions are the
1 deg PRTS tilt with eyes closed and with eyes open, the same spec but for
the ``vision`` switch (:func:`freiburg_conditions`). A condition may run
under several noise seeds (:attr:`Condition.seeds`): its residual rows are
then every seed's, each scaled by ``1 / sqrt(N)``, so its share of the
objective is the mean of the single-seed ones
(:func:`declab.identification.evaluator.merge_seeds`). A condition's
:attr:`Condition.weight` ``w`` scales its residual rows by ``sqrt(w)``, so
the objective counts it ``w`` times without simulating it again
(:class:`declab.identification.evaluator.JointEvaluator`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from declab.analysis.reference import ReferenceFrf, load_reference
from declab.errors import ParameterError
from declab.fit_eval import Task
from declab.fit_params import FitParameter, apply_values
from declab.spec import ExperimentSpec

FloatArray = NDArray[np.float64]

__all__ = [
    "MEASURES",
    "PUBLISHED_8DEG_GAIN_MAX",
    "PUBLISHED_AMPLITUDE_RATIOS",
    "WEIGHT_RANGE",
    "Bound",
    "Condition",
    "Target",
    "TargetEvaluation",
    "TargetTask",
    "check_targets",
    "check_weight",
    "condition_tasks",
    "freiburg_conditions",
    "low_band_gain",
    "measure_trial",
    "published_targets",
    "run_target",
    "target_costs",
    "target_residuals",
    "target_rows",
    "target_values",
]


@dataclass(frozen=True)
class Condition:
    """One fitted condition.

    Attributes:
        name: Short label, e.g. ``"ec_1deg"``.
        spec: The experiment (must contain a ``support_tilt_prts`` stimulus).
        reference: ``{segment: ReferenceFrf}`` to match.
        segments: The segments compared (``leg``, ``trunk``, ``com``).
        seeds: Noise seeds to run the spec under (its ``seed`` replaced by
            each), the condition's objective the mean of theirs; empty: the
            spec's own seed, one trial (the default).
        weight: How many times the objective counts the condition
            (:data:`WEIGHT_RANGE`, default 1): its residual rows (a fallen
            trial's penalty rows too) are scaled by ``sqrt(weight)``, the
            trial simulated once. The intervals count its rows once, as a
            weighted least-squares fit does (the weight is emphasis, not
            more data; :attr:`JointEvaluator.independent_rows`).
    """

    name: str
    spec: ExperimentSpec
    reference: Mapping[str, ReferenceFrf]
    segments: tuple[str, ...]
    seeds: tuple[int, ...] = ()
    weight: float = 1.0

    def __post_init__(self) -> None:
        check_weight(f"conditions.{self.name}.weight", self.weight)
        bad = [
            s
            for s in self.seeds
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= 2**32 - 1
        ]
        if bad or len(set(self.seeds)) != len(self.seeds):
            raise ParameterError(
                f"conditions.{self.name}.seeds",
                list(self.seeds),
                "distinct integer seeds in 0 - 4294967295 (empty: the spec's own)",
            )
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


#: The allowed condition weights: ``lower < weight <= upper``.
WEIGHT_RANGE = (0.0, 10.0)


def check_weight(name: str, weight: object) -> float:
    """``weight`` as a float if it is a number in :data:`WEIGHT_RANGE`
    (``0 < w <= 10``).

    Raises:
        ParameterError: Naming ``name`` and the allowed range otherwise.
    """
    lo, hi = WEIGHT_RANGE
    ok = isinstance(weight, numbers.Real) and not isinstance(weight, bool)
    if not ok or not lo < float(weight) <= hi:  # type: ignore[arg-type]
        raise ParameterError(name, weight, f"a number in ({lo:g}, {hi:g}] (1: counted once)")
    return float(weight)  # type: ignore[arg-type]


def freiburg_conditions(
    spec: ExperimentSpec,
    visions: Sequence[str] = ("closed", "open"),
    *,
    eo_seeds: int = 1,
    ec_weight: float = 1.0,
) -> list[Condition]:
    """The Freiburg conditions for the body of ``spec``: its spec with
    ``vision`` set to each of ``visions`` against the shipped reference of
    that vision condition (segments: leg, and trunk if the body has one).

    ``eo_seeds``: noise seeds of the eyes-open condition (1-10), its
    objective their mean: ``spec.seed``, ``spec.seed + 1``, ...; 1 (the
    default) runs the spec's own seed alone, as before. ``ec_weight``: the
    eyes-closed condition's :attr:`Condition.weight` (0 < w <= 10; default
    1: the conditions alike).
    """
    if isinstance(eo_seeds, bool) or not isinstance(eo_seeds, int) or not 1 <= eo_seeds <= 10:
        raise ParameterError("eo_seeds", eo_seeds, "an integer in 1 - 10")
    ec_weight = check_weight("ec_weight", ec_weight)
    out = []
    for vision in visions:
        ref = load_reference(vision=vision)
        raw = spec.model_dump(mode="json")
        raw["vision"] = vision
        one = ExperimentSpec.model_validate(raw)
        segments = ("leg",) if spec.body.chain == "sip" else ("leg", "trunk")
        label = "ec" if vision == "closed" else "eo"
        n = eo_seeds if vision == "open" else 1
        seeds = tuple(range(spec.seed, spec.seed + n)) if n > 1 else ()
        weight = ec_weight if vision == "closed" else 1.0
        out.append(Condition(f"{label}_1deg", one, ref, segments, seeds, weight))
    return out


# ---------------------------------------------------------------------------
# Behaviour targets: scalar measures of further trials kept inside published
# bounds (the amplitude behaviour of Peterka 2002, the paper's Figs. 3 and 4).
# ---------------------------------------------------------------------------

#: Band over which the low-frequency gains are averaged, Hz (as
#: :data:`declab.identification.validate.LOW_BAND_HZ`).
LOW_BAND_HZ = (0.04, 0.45)

#: The measures a :class:`Target` may name (computed in a worker from its trial).
MEASURES = ("low_band_gain", "fig3", "fig4")

#: Published amplitude behaviour of the leg (mean gain over 0.05-0.4 Hz,
#: eyes closed, relative to 1 deg p-p): ``{amplitude_deg: (lower, upper)}``.
#: 0.5 deg: about 1.2 (the published summary; the lab's own 0.5 deg rows are
#: held out and never read); 8 deg: at most 0.6 (Peterka 2002, the issue's
#: target); 2 and 4 deg: at most the power law through those two points,
#: ``ratio = amplitude^-0.25`` (0.84, 0.71), so the gain falls at every step.
PUBLISHED_AMPLITUDE_RATIOS: dict[float, tuple[float, float]] = {
    0.5: (1.1, 1.3),
    2.0: (-math.inf, 0.84),
    4.0: (-math.inf, 0.71),
    8.0: (-math.inf, 0.6),
}

#: The 8 deg leg gain itself stays below the platform's (deg/deg; target < 1).
PUBLISHED_8DEG_GAIN_MAX = 0.95


@dataclass(frozen=True)
class Bound:
    """One quantity's allowed band and the scale of its hinge residual.

    The residual is ``weight * (max(0, lower - v) + max(0, v - upper)) / scale``:
    zero inside the band, growing linearly outside (units of ``v``)."""

    lower: float
    upper: float
    scale: float

    def residual(self, value: float) -> float:
        """The hinge residual of ``value`` (unweighted)."""
        return (max(0.0, self.lower - value) + max(0.0, value - self.upper)) / self.scale


@dataclass(frozen=True)
class Target:
    """A behaviour the fit keeps inside published bounds: a further trial with
    the fitted values and hinge residuals on scalar measures of it.

    Attributes:
        name: Label, e.g. ``"amplitude_8deg"``, ``"fig4"``.
        spec: The trial (another amplitude, or another body: the fitted
            values are written into its modules of the fitted joints).
        measure: One of :data:`MEASURES`: ``low_band_gain`` (``leg``:
            mean tilt-PRTS gain over :data:`LOW_BAND_HZ`, deg/deg),
            ``fig3`` (``shank``, ``thigh``, ``hat``: sway amplitude /
            the platform's after 25 s; ``hat_margin``: the smaller leg
            ratio minus the trunk's), ``fig4`` (``com_cm``: the largest
            |COM - ankle|, cm; ``hat_deg`` and ``thigh_deg``: their mean
            angle in space after 6 s, deg), as the paper-figure tests
            measure them.
        bounds: ``{quantity: Bound}``; a quantity ending in ``_ratio`` is
            the measure's quantity of that stem divided by the same
            measure of the ``baseline`` condition (e.g. ``leg_ratio``).
        weight: Multiplies every residual of the target.
        baseline: The condition whose low-band gain divides ``*_ratio``
            quantities (the eyes-closed 1 deg condition).
    """

    name: str
    spec: ExperimentSpec
    measure: str
    bounds: Mapping[str, Bound]
    weight: float = 1.0
    baseline: str | None = None

    def __post_init__(self) -> None:
        if self.measure not in MEASURES:
            raise ParameterError(f"targets.{self.name}.measure", self.measure, ", ".join(MEASURES))
        if not self.bounds:
            raise ParameterError(f"targets.{self.name}.bounds", {}, "at least one bound")
        if self.weight < 0 or not math.isfinite(self.weight):
            raise ParameterError(f"targets.{self.name}.weight", self.weight, "a finite value >= 0")
        if any(q.endswith("_ratio") for q in self.bounds) and self.baseline is None:
            raise ParameterError(
                f"targets.{self.name}.baseline", None, "a condition name for the _ratio bounds"
            )


@dataclass(frozen=True)
class TargetTask:
    """One target trial to run (picklable: sent to worker processes)."""

    spec: dict[str, Any]
    measure: str


@dataclass(frozen=True)
class TargetEvaluation:
    """What one target trial gives back: its measured quantities."""

    fell: bool
    values: dict[str, float] = field(default_factory=dict)


def run_target(task: TargetTask) -> TargetEvaluation:
    """Simulate one target trial and measure it (:class:`Target`)."""
    from declab.experiment import run_experiment

    trial = run_experiment(ExperimentSpec.model_validate(task.spec))
    if trial.outcome != "completed":
        return TargetEvaluation(fell=True)
    return TargetEvaluation(False, measure_trial(trial, task.measure))


def measure_trial(trial: Any, measure: str) -> dict[str, float]:
    """The quantities of ``measure`` (:class:`Target`) of a completed trial."""
    d = trial.data
    if measure == "low_band_gain":
        from declab.analysis.report import prts_frfs

        tilt = next(item for item in prts_frfs(trial) if item.is_tilt)
        return {seg: low_band_gain(f.frequencies, f.frf) for seg, f in tilt.binned.items()}
    if measure == "fig3":
        steady = d.time > 25.0  # two cycles after the transient (the Fig. 3 test's window)
        platform = float(np.ptp(d.support_tilt[steady]) / 2)
        out = {
            k: float(np.ptp(d[f"{k}_angle_space"][steady]) / 2) / platform
            for k in ("shank", "thigh", "hat")
        }
        out["hat_margin"] = min(out["shank"], out["thigh"]) - out["hat"]
        return out
    late = d.time > 6.0  # the Fig. 4 test's window
    return {
        "com_cm": 100.0 * float(np.max(np.abs(d.com_x))),
        "hat_deg": math.degrees(float(d.hat_angle_space[late].mean())),
        "thigh_deg": math.degrees(float(d.thigh_angle_space[late].mean())),
    }


def low_band_gain(frequencies: Any, frf: Any) -> float:
    """Mean gain of a binned FRF over :data:`LOW_BAND_HZ` (its input's unit)."""
    f = np.asarray(frequencies, dtype=float)
    inside = (f >= LOW_BAND_HZ[0]) & (f <= LOW_BAND_HZ[1])
    return float(np.mean(np.abs(np.asarray(frf)[inside])))


def target_rows(
    target: Target, ev: TargetEvaluation, baseline: Mapping[str, float] | None
) -> list[float]:
    """The weighted hinge residuals of ``target`` (one per bound, in order);
    a fallen trial (or a missing baseline) scores ``fall_penalty`` per row."""
    from declab.fit_eval import FALL_PENALTY

    rows = []
    for quantity, bound in target.bounds.items():
        stem = quantity.removesuffix("_ratio")
        value = ev.values.get(stem, math.nan) if not ev.fell else math.nan
        if quantity != stem:
            base = (baseline or {}).get(stem, math.nan)
            value = value / base if base and math.isfinite(base) else math.nan
        r = bound.residual(value) if math.isfinite(value) else FALL_PENALTY
        rows.append(target.weight * r)
    return rows


def published_targets(
    spec: ExperimentSpec,
    *,
    baseline: str = "ec_1deg",
    cycles: int = 3,
    amplitudes: Sequence[float] = (0.5, 2.0, 4.0, 8.0),
    amplitude_weight: float = 1.0,
    figures: bool = True,
    figure_weight: float = 1.0,
) -> list[Target]:
    """The published behaviour a body's human set must keep, as targets.

    * Amplitude (``amplitude_<a>deg``): the eyes-closed tilt PRTS of ``spec``
      at each of ``amplitudes`` (deg p-p, ``cycles`` cycles, the first
      discarded), its leg low-band gain relative to ``baseline``'s within
      :data:`PUBLISHED_AMPLITUDE_RATIOS` (scale 0.1), at 8 deg also its gain
      below :data:`PUBLISHED_8DEG_GAIN_MAX` (scale 0.1).
    * With ``figures`` and a body with a hip (the paper's figures run the
      four-link humanoid, which takes the fitted body's ankle and hip): Fig. 3
      (``paper_fig3_tilt`` with the human set, every segment below 0.95 of
      the platform and the trunk at least 0.02 below either leg segment,
      scale 0.1) and Fig. 4 (``paper_fig4_trunk_lean`` with the human set:
      the COM within 0.9 cm of the ankle, scale 0.25 cm; the trunk's lean at
      least 3.6 deg and the thigh's at most -0.4 deg, scale 0.5 deg): a little
      inside the tests' limits (1 cm; 3.5 deg, -0.3 deg).
    """
    from declab._data import shipped_dir
    from declab.fit_params import with_cycles
    from declab.spec import load_spec

    out: list[Target] = []
    for a in amplitudes:
        if a not in PUBLISHED_AMPLITUDE_RATIOS:
            raise ParameterError("amplitudes", a, ", ".join(map(str, PUBLISHED_AMPLITUDE_RATIOS)))
        raw = spec.model_dump(mode="json")
        raw["vision"] = "closed"
        for s in raw["stimuli"]:
            if s["protocol"] == "support_tilt_prts":
                s["peak_to_peak_deg"] = float(a)
        lo, hi = PUBLISHED_AMPLITUDE_RATIOS[a]
        bounds = {"leg_ratio": Bound(lo, hi, 0.1)}
        if a == 8.0:
            bounds["leg"] = Bound(-math.inf, PUBLISHED_8DEG_GAIN_MAX, 0.1)
        one = ExperimentSpec.model_validate(with_cycles(raw, cycles))
        label = f"amplitude_{a:g}deg".replace(".", "p")
        out.append(Target(label, one, "low_band_gain", bounds, amplitude_weight, baseline))
    if figures and spec.body.chain != "sip":
        presets = shipped_dir("experiments")
        fig3 = load_spec(presets / "paper_fig3_tilt.toml")
        fig3.controller.parameter_set = "human"
        fig3.controller.modules = {}  # the human set's own estimates (as the Fig. 3 test)
        below = Bound(-math.inf, 0.95, 0.1)
        f3 = {
            "shank": below,
            "thigh": below,
            "hat": below,
            "hat_margin": Bound(0.02, math.inf, 0.1),
        }
        out.append(Target("fig3", fig3, "fig3", f3, figure_weight))
        fig4 = load_spec(presets / "paper_fig4_trunk_lean.toml")
        fig4.controller.parameter_set = "human"
        f4 = {
            "com_cm": Bound(-math.inf, 0.9, 0.25),
            "hat_deg": Bound(3.6, math.inf, 0.5),
            "thigh_deg": Bound(-math.inf, -0.4, 0.5),
        }
        out.append(Target("fig4", fig4, "fig4", f4, figure_weight))
    return out


def target_residuals(
    conditions: Sequence[Condition], targets: Sequence[Target]
) -> Callable[[Sequence[Any], Sequence[TargetEvaluation]], FloatArray]:
    """``(condition evaluations, target evaluations) ->`` the targets' hinge rows;
    a ``*_ratio`` quantity divides by its baseline condition's low-band gain."""
    index = {c.name: i for i, c in enumerate(conditions)}

    def rows(evs: Sequence[Any], tevs: Sequence[TargetEvaluation]) -> FloatArray:
        out: list[float] = []
        for t, te in zip(targets, tevs, strict=True):
            base = None
            if t.baseline is not None and not evs[index[t.baseline]].fell:
                frfs = evs[index[t.baseline]].frfs
                base = {seg: low_band_gain(f, h) for seg, (f, h) in frfs.items()}
            out += target_rows(t, te, base)
        return np.asarray(out, dtype=float)

    return rows


def target_costs(
    conditions: Sequence[Condition], targets: Sequence[Target], evs: Sequence[Any]
) -> dict[str, float]:
    """Each target's sum of squared hinge rows at one point's evaluations."""
    n = len(conditions)
    out = {}
    for i, t in enumerate(targets):
        r = target_residuals(conditions, [t])(evs[:n], [evs[n + i]])
        out[t.name] = float(r @ r)
    return out


def target_values(
    conditions: Sequence[Condition], targets: Sequence[Target], evs: Sequence[Any]
) -> dict[str, dict[str, float]]:
    """``{target: {quantity: value}}`` at one point's evaluations (conditions',
    then targets'): each target's measures and its ``*_ratio`` quantities
    (empty where its trial fell)."""
    n = len(conditions)
    index = {c.name: i for i, c in enumerate(conditions)}
    out: dict[str, dict[str, float]] = {}
    for i, t in enumerate(targets):
        te = evs[n + i]
        values = dict(te.values)
        if t.baseline is not None and not te.fell and not evs[index[t.baseline]].fell:
            frfs = evs[index[t.baseline]].frfs
            for q in t.bounds:
                stem = q.removesuffix("_ratio")
                if q != stem and stem in frfs and stem in values:
                    values[q] = values[stem] / low_band_gain(*frfs[stem])
        out[t.name] = values
    return out


def check_targets(conditions: Sequence[Condition], targets: Sequence[Target]) -> None:
    """Every target's baseline names a condition; target names distinct."""
    names = {c.name for c in conditions}
    for t in targets:
        if t.baseline is not None and t.baseline not in names:
            raise ParameterError(
                f"targets.{t.name}.baseline", t.baseline, "one of " + ", ".join(sorted(names))
            )
    labels = [t.name for t in targets]
    if len(set(labels)) != len(labels):
        raise ParameterError("targets", labels, "distinct target names")


def condition_tasks(
    conditions: Sequence[Condition],
    raws: Sequence[Mapping[str, Any]],
    joints: Sequence[str],
    params: Sequence[FitParameter],
    targets: Sequence[Target] = (),
) -> Callable[[FloatArray], list[Task | TargetTask]]:
    """The simulations of a normalised point ``x``: every condition's spec with
    its values (one per seed of :attr:`Condition.seeds`, in order), then every
    target's (written into the fitted body's joints)."""
    target_raws = [t.spec.model_dump(mode="json") for t in targets]
    seeded = [
        [raw] if not c.seeds else [{**raw, "seed": s} for s in c.seeds]
        for raw, c in zip(raws, conditions, strict=True)
    ]

    def tasks(x: FloatArray) -> list[Task | TargetTask]:
        out: list[Task | TargetTask] = [
            Task(apply_values(raw, joints, params, x), c.segments, dict(c.reference))
            for group, c in zip(seeded, conditions, strict=True)
            for raw in group
        ]
        out += [
            TargetTask(apply_values(raw, joints, params, x), t.measure)
            for raw, t in zip(target_raws, targets, strict=True)
        ]
        return out

    return tasks
