"""Parameter identification: DEC parameters whose simulated FRFs match a reference FRF.

Posture labs identify a model by fitting its parameters to a subject's PRTS
frequency response (Peterka 2002; the Freiburg DEC studies). This module does
the same by simulation: every evaluation runs the experiment (a base
:class:`~declab.spec.ExperimentSpec` with a PRTS support tilt, parameters
replaced) through :func:`declab.experiment.run_experiment`, computes the
segment FRFs binned to the lab frequencies (:mod:`declab.analysis.report`)
and compares them with the reference.

**Parameters** are named ``<joint>.<field>`` or ``<joint>.<estimate>.<field>``
in the spec's edge units, e.g. ``ankle.kp_mgh``, ``hip.kd_mgh``,
``ankle.servo_delay_ms``, ``ankle.tilt.gain``, ``ankle.tilt.threshold``
(deg/s), ``hip.gravity.delay_ms``, ``hip.vision.gain`` (the visual weight);
the joint ``*`` ties the field of every joint to one value, the estimate ``*``
the field of all four estimates (``ankle.*.delay_ms``: the lumped delay of
the module's DEC loop). Each has bounds (:data:`DEFAULT_BOUNDS`, or the user's,
within the spec's allowed range). The optimiser works on normalised
parameters ``x = (value - lower) / (upper - lower)`` in [0, 1].

**Objective.** The residuals are the real and imaginary parts of the relative
complex errors ``(H_sim(f) - H_ref(f)) / |H_ref(f)|`` of every fitted segment
at every reference frequency (:func:`declab.analysis.reference.relative_errors`),
so the fit minimises the squared version of the human-likeness distance, and
the score reported before and after is the human-likeness distance itself
(mean over segments; lower is better). A trial in which the body falls scores
a fixed penalty residual of :data:`FALL_PENALTY` per component.

**Optimisers** (scipy.optimize): ``least_squares`` (trust-region reflective
with bounds; the Jacobian by forward differences of ``fd_step`` in normalised
units, evaluated in parallel), the default, a few minutes for a DIP; and
``differential_evolution`` (global, bounded, the population evaluated in
parallel), for rugged objectives, at many more evaluations. The simulations
are deterministic (fixed seed: the same noise in every evaluation), so
finite differences are meaningful; delays move in whole control steps (1 ms),
hence ``fd_step`` should span several steps of a delay's range.

Evaluations run in a process pool of ``workers`` processes (``1``: in this
process). Every evaluation is counted against ``max_evaluations``; when the
budget is spent the best point so far is returned.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from declab.analysis.frf import FrequencyResponse
from declab.analysis.plots import bode_plot
from declab.analysis.reference import ReferenceFrf, load_reference, relative_errors
from declab.analysis.report import prts_frfs
from declab.dec.params import ESTIMATES, default_module_params
from declab.dec.physiology import edge_values
from declab.errors import ParameterError, check_range
from declab.experiment import build_body, run_experiment
from declab.spec import BodySpec, EstimateSpec, ExperimentSpec, ModuleSpec
from declab.trial import Trial

__all__ = [
    "DEFAULT_BOUNDS",
    "FALL_PENALTY",
    "FitParameter",
    "FitProgress",
    "FitResult",
    "fit_parameters",
    "parse_parameter",
    "reference_from_trial",
    "write_fit_report",
]

FloatArray = NDArray[np.float64]
Method = Literal["least_squares", "differential_evolution"]

#: Default bounds of every fittable field, edge units. Module fields: servo
#: gains and passive stiffness/damping as fractions of m g h (1, s, 1/s), the
#: proprioceptive delay in ms. Estimate fields: gain (1), threshold (deg/s for
#: the tilt estimate, deg of angle equivalent otherwise), low-pass and delay in ms.
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "kp_mgh": (0.3, 3.0),
    "kd_mgh": (0.0, 1.5),
    "ki_mgh": (0.0, 1.0),
    "passive_k_mgh": (0.0, 8.0),
    "passive_d_mgh": (0.0, 2.0),
    "servo_delay_ms": (0.0, 200.0),
    "muscle_lowpass_ms": (0.0, 200.0),
    "gain": (0.0, 1.5),
    "threshold": (0.0, 2.0),
    "lowpass_ms": (0.0, 1000.0),
    "delay_ms": (0.0, 400.0),
}

_MODULE_FIELDS = (
    "kp_mgh",
    "kd_mgh",
    "ki_mgh",
    "passive_k_mgh",
    "passive_d_mgh",
    "servo_delay_ms",
    "muscle_lowpass_ms",
)
_ESTIMATE_FIELDS = ("gain", "threshold", "lowpass_ms", "delay_ms")
#: The estimate-like parameter blocks of a module: the four estimates and vision.
_CHANNELS = (*ESTIMATES, "vision")

#: Residual per component (relative error) of an evaluation whose body fell.
FALL_PENALTY = 2.0


# -------------------------------------------------------------- parameters
@dataclass(frozen=True)
class FitParameter:
    """One fitted parameter: a spec field of one joint (or of all, ``*``) and its bounds.

    Attributes:
        name: ``<joint>.<field>`` or ``<joint>.<estimate>.<field>`` (see the
            module docstring); ``joint`` may be ``*``.
        lower, upper: Bounds in the field's edge unit, ``lower < upper``.
    """

    name: str
    lower: float
    upper: float

    @property
    def joint(self) -> str:
        """Joint name, or ``*`` for all joints."""
        return self.name.split(".")[0]

    @property
    def estimate(self) -> str | None:
        """Estimate name (``tilt``, ``gravity``, ...) or ``None`` for a module field."""
        parts = self.name.split(".")
        return parts[1] if len(parts) == 3 else None

    @property
    def field(self) -> str:
        """Spec field name, e.g. ``kp_mgh`` or ``gain``."""
        return self.name.split(".")[-1]

    @property
    def unit(self) -> str:
        """Edge unit of the value."""
        f = self.field
        if f.endswith("_ms"):
            return "ms"
        if f == "kd_mgh" or f == "passive_d_mgh":
            return "m g h s"
        if f == "ki_mgh":
            return "m g h / s"
        if f.endswith("_mgh"):
            return "m g h"
        if f == "threshold":
            return "deg/s" if self.estimate == "tilt" else "deg"
        return "1"

    def normalise(self, value: float) -> float:
        """``(value - lower) / (upper - lower)``."""
        return (value - self.lower) / (self.upper - self.lower)

    def denormalise(self, x: float) -> float:
        """``lower + x (upper - lower)``."""
        return self.lower + float(x) * (self.upper - self.lower)


def parse_parameter(text: str, bounds: tuple[float, float] | None = None) -> FitParameter:
    """A :class:`FitParameter` from ``"<joint>.[<estimate>.]<field>[=<lower>:<upper>]"``.

    Args:
        text: E.g. ``"ankle.kp_mgh"``, ``"*.tilt.gain=0.2:1.2"``.
        bounds: Bounds overriding both the text's and :data:`DEFAULT_BOUNDS`.

    Raises:
        ParameterError: Unknown field or estimate, malformed text, bounds not
            finite, out of order or outside the spec's allowed range.
    """
    name, _, rng = str(text).strip().partition("=")
    parts = name.split(".")
    where = f"parameter {name!r}"
    if len(parts) not in (2, 3) or not parts[0]:
        raise ParameterError(
            where, text, "'<joint>.<field>' or '<joint>.<estimate>.<field>', joint may be '*'"
        )
    if len(parts) == 2 and parts[1] not in _MODULE_FIELDS:
        raise ParameterError(f"{where}.field", parts[1], "one of " + ", ".join(_MODULE_FIELDS))
    if len(parts) == 3:
        if parts[1] not in (*_CHANNELS, "*"):
            raise ParameterError(
                f"{where}.estimate", parts[1], "one of " + ", ".join((*_CHANNELS, "*"))
            )
        if parts[2] not in _ESTIMATE_FIELDS:
            raise ParameterError(
                f"{where}.field", parts[2], "one of " + ", ".join(_ESTIMATE_FIELDS)
            )
    fld = parts[-1]
    if bounds is None and rng:
        lo_s, sep, hi_s = rng.partition(":")
        try:
            bounds = (float(lo_s), float(hi_s))
        except ValueError:
            bounds = None
        if not sep or bounds is None:
            raise ParameterError(f"{where}.bounds", rng, "'<lower>:<upper>' numbers") from None
    lo, hi = DEFAULT_BOUNDS[fld] if bounds is None else bounds
    lim_lo, lim_hi = _spec_limits(EstimateSpec if len(parts) == 3 else ModuleSpec, fld)
    lo = check_range(f"{where}.lower", lo, lim_lo, lim_hi)
    hi = check_range(f"{where}.upper", hi, lim_lo, lim_hi)
    if not lo < hi:
        raise ParameterError(f"{where}.bounds", (lo, hi), "lower < upper")
    return FitParameter(name, lo, hi)


def _spec_limits(model: type[ModuleSpec] | type[EstimateSpec], name: str) -> tuple[float, float]:
    """The ``ge``/``le`` limits pydantic enforces on a spec field."""
    lo, hi = -math.inf, math.inf
    for m in model.model_fields[name].metadata:
        lo = float(getattr(m, "ge", lo))
        hi = float(getattr(m, "le", hi))
    return lo, hi


# ------------------------------------------------------------------ result
@dataclass(frozen=True)
class FitProgress:
    """State of a fit after one evaluation (for progress bars).

    Attributes:
        evaluation: Evaluations done (1-based); budget: ``max_evaluations``.
        score: Human-likeness distance of this evaluation (inf if it fell).
        best_score: Score of the best evaluation so far (by squared error).
        fell: Whether this evaluation's body fell.
    """

    evaluation: int
    budget: int
    score: float
    best_score: float
    fell: bool


@dataclass
class FitResult:
    """The outcome of :func:`fit_parameters`.

    Attributes:
        parameters: The fitted parameters (names, bounds).
        initial, fitted: ``{name: value}`` in edge units.
        score_before, score_after: Human-likeness distance (mean over the
            fitted segments) at the initial and the fitted values.
        segment_scores_before, segment_scores_after: ``{segment: distance}``.
        cost_before, cost_after: Half the sum of squared residuals.
        n_evaluations: Simulations run; wall_time_s: elapsed time, s.
        method: Optimiser; message: its stop reason; converged: whether it
            met its tolerances (False when the budget ran out).
        segments: Fitted segments.
        reference: ``{segment: ReferenceFrf}``.
        frf_before, frf_after: ``{segment: FRF}`` at the reference's (binned
            lab) frequencies, simulated with the initial and fitted values.
        spec: The base spec with the fitted values.
    """

    parameters: tuple[FitParameter, ...]
    initial: dict[str, float]
    fitted: dict[str, float]
    score_before: float
    score_after: float
    segment_scores_before: dict[str, float]
    segment_scores_after: dict[str, float]
    cost_before: float
    cost_after: float
    n_evaluations: int
    wall_time_s: float
    method: str
    message: str
    converged: bool
    segments: tuple[str, ...]
    reference: dict[str, ReferenceFrf]
    frf_before: dict[str, FrequencyResponse]
    frf_after: dict[str, FrequencyResponse]
    spec: ExperimentSpec

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (edge units; FRF gains in deg/deg, phases in deg)."""

        def frfs(d: Mapping[str, FrequencyResponse]) -> dict[str, Any]:
            return {
                s: {
                    "frequency_hz": f.frequencies.tolist(),
                    "gain": f.gain.tolist(),
                    "phase_deg": f.phase_deg.tolist(),
                }
                for s, f in d.items()
            }

        modules = self.spec.controller.model_dump(mode="json", exclude_none=True)["modules"]
        return {
            "name": self.spec.name,
            "body": self.spec.body.chain,
            "method": self.method,
            "parameters": [
                {
                    "name": p.name,
                    "unit": p.unit,
                    "lower": p.lower,
                    "upper": p.upper,
                    "initial": self.initial[p.name],
                    "fitted": self.fitted[p.name],
                }
                for p in self.parameters
            ],
            "score_before": self.score_before,
            "score_after": self.score_after,
            "segment_scores_before": self.segment_scores_before,
            "segment_scores_after": self.segment_scores_after,
            "cost_before": self.cost_before,
            "cost_after": self.cost_after,
            "n_evaluations": self.n_evaluations,
            "wall_time_s": self.wall_time_s,
            "converged": self.converged,
            "message": self.message,
            "segments": list(self.segments),
            "reference": next(iter(self.reference.values())).name,
            "fitted_controller_modules": modules,
            "frf_before": frfs(self.frf_before),
            "frf_after": frfs(self.frf_after),
            "frf_reference": {
                s: {
                    "frequency_hz": r.frequencies.tolist(),
                    "gain": r.gain.tolist(),
                    "phase_deg": r.phase_deg.tolist(),
                }
                for s, r in self.reference.items()
                if s in self.segments
            },
        }


# ---------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class _Task:
    """One simulation to run (picklable: sent to worker processes)."""

    spec: dict[str, Any]
    segments: tuple[str, ...]
    reference: dict[str, ReferenceFrf]


@dataclass(frozen=True)
class _Evaluation:
    """What one simulation gives back: residuals, scores, binned FRFs."""

    fell: bool
    residuals: FloatArray | None = None
    scores: dict[str, float] = field(default_factory=dict)
    frfs: dict[str, tuple[FloatArray, NDArray[np.complex128]]] = field(default_factory=dict)

    @property
    def score(self) -> float:
        return float(np.mean(list(self.scores.values()))) if self.scores else math.inf


def _run_task(task: _Task) -> _Evaluation:
    """Simulate one parameter set and compare its FRFs with the reference."""
    spec = ExperimentSpec.model_validate(task.spec)
    trial = run_experiment(spec)
    if trial.outcome != "completed":
        return _Evaluation(fell=True)
    tilt = next(item for item in prts_frfs(trial) if item.is_tilt)
    parts, scores, frfs = [], {}, {}
    for seg in task.segments:
        sim = tilt.binned[seg]
        _, err = relative_errors(sim, task.reference[seg])
        parts.extend([err.real, err.imag])
        scores[seg] = float(np.mean(np.abs(err)))
        frfs[seg] = (sim.frequencies.copy(), sim.frf.copy())
    return _Evaluation(False, np.concatenate(parts), scores, frfs)


class _BudgetSpentError(Exception):
    """Raised inside the optimiser's callbacks when ``max_evaluations`` is reached."""


class _Evaluator:
    """Runs evaluations (in a pool), caches them, counts them, keeps the best."""

    def __init__(
        self,
        make_task: Callable[[FloatArray], _Task],
        budget: int,
        pool: Executor | None,
        progress: Callable[[FitProgress], None] | None,
    ) -> None:
        self.make_task = make_task
        self.budget = budget
        self.pool = pool
        self.progress = progress
        self.cache: dict[tuple[float, ...], _Evaluation] = {}
        self.count = 0
        self.n_residuals = 0
        self.best: tuple[float, FloatArray, _Evaluation] | None = None

    def residuals(self, ev: _Evaluation) -> FloatArray:
        if ev.residuals is None:
            return np.full(self.n_residuals, FALL_PENALTY)
        return ev.residuals

    def cost(self, ev: _Evaluation) -> float:
        r = self.residuals(ev)
        return 0.5 * float(r @ r)

    def many(self, xs: Sequence[FloatArray]) -> list[_Evaluation]:
        keys = [tuple(np.round(np.asarray(x, dtype=float), 12).tolist()) for x in xs]
        todo = list(dict.fromkeys(k for k in keys if k not in self.cache))
        if self.count + len(todo) > self.budget:
            todo = todo[: max(0, self.budget - self.count)]
            self._run(todo)
            raise _BudgetSpentError
        self._run(todo)
        return [self.cache[k] for k in keys]

    def one(self, x: FloatArray) -> _Evaluation:
        return self.many([x])[0]

    def _run(self, keys: list[tuple[float, ...]]) -> None:
        tasks = [self.make_task(np.array(k)) for k in keys]
        results: Iterable[_Evaluation]
        if self.pool is None or len(tasks) < 2:
            results = (_run_task(t) for t in tasks)
        else:
            results = self.pool.map(_run_task, tasks)
        for k, ev in zip(keys, results, strict=True):
            self.cache[k] = ev
            self.count += 1
            if ev.residuals is not None and not self.n_residuals:
                self.n_residuals = ev.residuals.size
            cost = self.cost(ev)
            if self.best is None or cost < self.best[0]:
                self.best = (cost, np.array(k), ev)
            if self.progress is not None:
                self.progress(
                    FitProgress(self.count, self.budget, ev.score, self.best[2].score, ev.fell)
                )


# --------------------------------------------------------------------- fit
def fit_parameters(
    spec: ExperimentSpec,
    parameters: Sequence[FitParameter | str],
    reference: Mapping[str, ReferenceFrf] | None = None,
    *,
    initial: Mapping[str, float] | None = None,
    segments: Sequence[str] | None = None,
    cycles: int | None = None,
    method: Method = "least_squares",
    max_evaluations: int = 150,
    workers: int = 1,
    fd_step: float = 0.01,
    seed: int = 0,
    progress: Callable[[FitProgress], None] | None = None,
) -> FitResult:
    """Identify DEC parameters so that the simulated segment FRFs match a reference.

    Args:
        spec: Base experiment; must contain a ``support_tilt_prts`` stimulus
            (the FRF's input) and should be noise-free or have a fixed seed.
        parameters: What to fit: :class:`FitParameter` or names for
            :func:`parse_parameter` (default bounds).
        reference: ``{segment: ReferenceFrf}``; default: the shipped Freiburg
            reference (segments ``leg``, ``trunk``).
        initial: Start values by parameter name, edge units; default: the
            spec's value, else the library default (for ``*``: the lowest
            joint's). Clipped into the bounds.
        segments: Segments to fit (default: those of the reference the body
            has, among ``leg``, ``trunk``, ``com``).
        cycles: Override the PRTS cycles (and the duration to match), e.g. 3
            or 4 cycles of 20 s for speed; the first cycle is discarded.
        method: ``"least_squares"`` or ``"differential_evolution"``.
        max_evaluations: Simulation budget (>= 2).
        workers: Parallel simulation processes (1: in this process).
        fd_step: Finite-difference step, normalised units, in (0, 0.5].
        seed: Seed of differential evolution.
        progress: Called after every evaluation with a :class:`FitProgress`.

    Returns:
        The :class:`FitResult`.

    Raises:
        ParameterError: No tilt PRTS in the spec, an unknown joint or field,
            duplicate parameters, an unknown segment, or an initial parameter
            set whose body falls.
    """
    started = time.perf_counter()
    params = tuple(p if isinstance(p, FitParameter) else parse_parameter(p) for p in parameters)
    if not params:
        raise ParameterError("parameters", [], "at least one parameter to fit")
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise ParameterError("parameters", names, "distinct parameter names")
    if method not in ("least_squares", "differential_evolution"):
        raise ParameterError("method", method, "'least_squares' or 'differential_evolution'")
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int):
        raise ParameterError("max_evaluations", max_evaluations, "an integer >= 2")
    check_range("max_evaluations", max_evaluations, 2)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError("workers", workers, "an integer >= 1")
    fd_step = check_range("fd_step", fd_step, 0.0, 0.5, lo_open=True)
    raw = spec.model_dump(mode="json")
    if not any(s["protocol"] == "support_tilt_prts" for s in raw["stimuli"]):
        raise ParameterError(
            "spec.stimuli", spec.protocol, "a support_tilt_prts stimulus (the FRF's input)"
        )
    if cycles is not None:
        raw = _with_cycles(raw, cycles)
    joints = build_body(spec.body).joint_names
    for p in params:
        if p.joint != "*" and p.joint not in joints:
            raise ParameterError(
                f"parameter {p.name!r}.joint", p.joint, "'*' or one of " + ", ".join(joints)
            )
    ref = dict(load_reference() if reference is None else reference)
    segs = _segments(segments, ref, len(joints))
    x0 = np.empty(len(params))
    start_values = {}
    for i, p in enumerate(params):
        v = float(initial[p.name]) if initial and p.name in initial else _current(raw, joints, p)
        v = min(max(v, p.lower), p.upper)
        start_values[p.name] = v
        x0[i] = p.normalise(v)
    x0 = np.clip(x0, 1e-9, 1.0 - 1e-9)

    def make_task(x: FloatArray) -> _Task:
        return _Task(_apply(raw, joints, params, x), segs, ref)

    pool: ProcessPoolExecutor | None = None
    if workers > 1:
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
    ev = _Evaluator(make_task, max_evaluations, pool, progress)
    try:
        first = ev.one(x0)
        if first.fell:
            raise ParameterError(
                "initial", start_values, "parameters whose body stands through the trial"
            )
        message, converged = _optimise(ev, x0, method, fd_step, max_evaluations, seed)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    assert ev.best is not None
    cost_after, x_best, best = ev.best
    fitted_raw = _apply(raw, joints, params, x_best)
    return FitResult(
        parameters=params,
        initial=start_values,
        fitted={p.name: p.denormalise(x) for p, x in zip(params, x_best, strict=True)},
        score_before=first.score,
        score_after=best.score,
        segment_scores_before=dict(first.scores),
        segment_scores_after=dict(best.scores),
        cost_before=ev.cost(first),
        cost_after=cost_after,
        n_evaluations=ev.count,
        wall_time_s=time.perf_counter() - started,
        method=method,
        message=message,
        converged=converged,
        segments=segs,
        reference=ref,
        frf_before={s: FrequencyResponse.from_frf(*first.frfs[s]) for s in segs},
        frf_after={s: FrequencyResponse.from_frf(*best.frfs[s]) for s in segs},
        spec=ExperimentSpec.model_validate(fitted_raw),
    )


def _optimise(
    ev: _Evaluator, x0: FloatArray, method: Method, fd_step: float, budget: int, seed: int
) -> tuple[str, bool]:
    """Run the optimiser on ``ev``; returns (message, converged)."""
    n = x0.size

    def fun(x: FloatArray) -> FloatArray:
        return ev.residuals(ev.one(x))

    def jac(x: FloatArray, *_: Any) -> FloatArray:
        f0 = fun(x)
        steps, points = fd_points(x, fd_step)
        cols = [(ev.residuals(e) - f0) / h for e, h in zip(ev.many(points), steps, strict=True)]
        return np.column_stack(cols)

    try:
        if method == "least_squares":
            res = optimize.least_squares(
                fun,
                x0,
                jac=jac,
                bounds=(np.zeros(n), np.ones(n)),
                method="trf",
                x_scale=1.0,
                ftol=1e-4,
                xtol=1e-4,
                gtol=1e-6,
                max_nfev=budget,
            )
        else:
            popsize = max(4, 15 // n)

            def mapper(
                _func: Callable[[FloatArray], float], xs: Iterable[FloatArray]
            ) -> list[float]:
                return [ev.cost(e) for e in ev.many(list(xs))]

            res = optimize.differential_evolution(
                lambda x: ev.cost(ev.one(x)),
                bounds=[(0.0, 1.0)] * n,
                x0=x0,
                popsize=popsize,
                maxiter=max(1, budget // (popsize * n) - 1),
                tol=1e-3,
                seed=seed,
                polish=False,
                init="latinhypercube",
                updating="deferred",
                workers=mapper,
            )
    except _BudgetSpentError:
        return f"evaluation budget of {budget} spent; best point so far returned", False
    return str(res.message), bool(res.success)


# ------------------------------------------------------------------ helpers
def fd_points(x: FloatArray, fd_step: float) -> tuple[FloatArray, list[FloatArray]]:
    """Forward-difference steps and points around ``x`` (normalised, (n,)):
    ``x + h_i e_i`` with ``h_i = fd_step``, or ``-fd_step`` where a step up
    would leave the unit box."""
    steps = np.where(x + fd_step <= 1.0, fd_step, -fd_step)
    return steps, [x + steps[i] * np.eye(x.size)[i] for i in range(x.size)]


def _with_cycles(raw: dict[str, Any], cycles: int) -> dict[str, Any]:
    """The spec with every PRTS set to ``cycles`` cycles and the duration to match."""
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 2:
        raise ParameterError("cycles", cycles, "an integer >= 2 (one is discarded)")
    out = json.loads(json.dumps(raw))
    end = 0.0
    for s in out["stimuli"]:
        if s["protocol"].endswith("_prts"):
            s["cycles"] = cycles
            end = max(end, s["start_s"] + cycles * s["n_states"] * s["state_duration_s"])
    out["duration_s"] = end
    return out


def _segments(
    segments: Sequence[str] | None, reference: Mapping[str, ReferenceFrf], n_joints: int
) -> tuple[str, ...]:
    have = ["leg", "com"] if n_joints == 1 else ["leg", "trunk", "com"]
    if segments is None:
        out = tuple(s for s in have if s in reference)
        if not out:
            raise ParameterError(
                "reference segments",
                sorted(reference),
                "at least one of " + ", ".join(have) + " (a 'segment' column in the table)",
            )
        return out
    for s in segments:
        if s not in have or s not in reference:
            allowed = [x for x in have if x in reference]
            raise ParameterError("segments", s, "one of " + ", ".join(allowed))
    return tuple(dict.fromkeys(segments))


def _current(raw: Mapping[str, Any], joints: Sequence[str], p: FitParameter) -> float:
    """The value a spec gives the parameter (else the library default), edge units."""
    joint = joints[0] if p.joint == "*" else p.joint
    module = (raw.get("controller", {}).get("modules") or {}).get(joint) or {}
    estimate = "tilt" if p.estimate == "*" else p.estimate
    node = (module.get(estimate) or {}) if estimate else module
    if node.get(p.field) is not None:
        return float(node[p.field])
    body = build_body(BodySpec.model_validate(raw["body"])).name if "body" in raw else None
    parameter_set = str(raw.get("controller", {}).get("parameter_set", "human"))
    d = default_module_params(joint, list(joints).index(joint), body, parameter_set)
    key = p.field if estimate is None else f"{estimate}.{p.field}"
    return edge_values(d, skip_disabled=False)[key]


def _apply(
    raw: Mapping[str, Any], joints: Sequence[str], params: Sequence[FitParameter], x: FloatArray
) -> dict[str, Any]:
    """A copy of the spec dict with the (normalised) values ``x`` written in."""
    out = json.loads(json.dumps(raw))
    modules = out.setdefault("controller", {}).setdefault("modules", {})
    for p, xi in zip(params, x, strict=True):
        value = p.denormalise(float(np.clip(xi, 0.0, 1.0)))
        for joint in joints if p.joint == "*" else [p.joint]:
            module = modules.get(joint) or {}
            modules[joint] = module
            if p.estimate is None:
                module[p.field] = value
                continue
            for name in ESTIMATES if p.estimate == "*" else [p.estimate]:
                est = module.get(name) or {}
                module[name] = est
                est[p.field] = value
    return out


def reference_from_trial(
    trial: Trial, segments: Sequence[str] = ("leg", "trunk"), name: str = "simulated"
) -> dict[str, ReferenceFrf]:
    """A reference from a simulated tilt-PRTS trial (binned lab-frequency FRFs).

    For fitting one model to another's response, or recovering known
    parameters from a synthetic reference.

    Args:
        trial: A trial with a support-tilt PRTS.
        segments: Segments to keep (those the body lacks are skipped).
        name: Data-set name for legends.

    Returns:
        ``{segment: ReferenceFrf}``, gains rad/rad, phases deg.
    """
    tilt = [item for item in prts_frfs(trial) if item.is_tilt]
    if not tilt:
        raise ParameterError("trial", trial.metadata.get("protocol"), "a support_tilt_prts trial")
    out = {}
    for seg in segments:
        if seg in tilt[0].binned:
            f = tilt[0].binned[seg]
            out[seg] = ReferenceFrf(name, seg, f.frequencies.copy(), f.gain.copy(), f.phase_deg)
    if not out:
        raise ParameterError("segments", list(segments), "segments of the trial's body")
    return out


def write_fit_report(
    result: FitResult, out_dir: str | Path, name: str | None = None
) -> dict[str, Path]:
    """Write ``<name>_fit.json`` and ``<name>_fit.png`` (Bode: reference, initial, fitted).

    Args:
        result: From :func:`fit_parameters`.
        out_dir: Output folder (created).
        name: File-name stem (default: the spec's name).

    Returns:
        ``{"json": path, "bode": path}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = name or result.spec.name
    curves: dict[str, FrequencyResponse] = {}
    for seg in result.segments:
        curves[f"{seg}, initial ({result.segment_scores_before[seg]:.3f})"] = result.frf_before[seg]
        curves[f"{seg}, fitted ({result.segment_scores_after[seg]:.3f})"] = result.frf_after[seg]
    refs = [result.reference[s] for s in result.segments]
    png = bode_plot(
        curves,
        reference=refs,
        path=out / f"{stem}_fit.png",
        title=(
            f"{stem}: {len(result.parameters)} DEC parameters fitted ({result.method})\n"
            f"human-likeness distance {result.score_before:.3f} -> {result.score_after:.3f}"
        ),
        gain_unit="deg/deg",
        show_ci=False,
    )
    path = out / f"{stem}_fit.json"
    path.write_text(json.dumps(_finite(result.as_dict()), indent=2, allow_nan=False) + "\n")
    return {"json": path, "bode": png}


def _finite(obj: Any) -> Any:
    """JSON-safe copy: NaN/inf -> None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
