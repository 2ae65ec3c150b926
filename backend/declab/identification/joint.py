"""The joint fit: several conditions, shared parameters, priors, several starts.

Parameters are named as for :func:`declab.fit.parse_parameter`
(``ankle.kp_mgh``, ``*.tilt.gain``, ``ankle.*.delay_ms``, ``hip.vision.gain``)
and work in normalised units ``x = (value - lower) / (upper - lower)``; their
bounds default to the physiological ranges of :mod:`declab.dec.physiology`.

**Residuals** (minimised in the least-squares sense, scipy's trust-region
reflective ``least_squares``):

* per condition and fitted segment, the real and imaginary parts of the
  relative complex FRF errors ``(H_sim - H_ref) / |H_ref|`` at the reference
  frequencies (the human-likeness distance, squared);
* ``regularisation * (x - x_prior) / sigma`` per parameter, with ``x_prior``
  the physiological typical value and ``sigma = prior_width`` (a Gaussian
  prior; MAP estimation);
* ``CONSTRAINT_WEIGHT * sum_j max(0, 1 + margin - (kp_j + passive_k_j))``:
  every joint's net servo stiffness must exceed its m g h (a human ankle holds
  the body without the DEC loop's help, Peterka 2002; so does the hip the
  trunk, or a voluntary lean overshoots).

A condition whose body falls scores :data:`declab.fit.FALL_PENALTY` per
residual. Each start's optimisation has its own share of the evaluation
budget; the best start wins.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import optimize
from scipy.stats import qmc

from declab.dec.physiology import physiological_range
from declab.errors import ParameterError, check_range
from declab.fit import (
    FALL_PENALTY,
    FitParameter,
    FitProgress,
    _apply,
    _current,
    _Evaluation,
    _run_task,
    _Task,
    _with_cycles,
    fd_points,
    parse_parameter,
)
from declab.identification.conditions import Condition
from declab.identification.uncertainty import Identifiability, identifiability
from declab.spec import ExperimentSpec

__all__ = [
    "CONSTRAINT_WEIGHT",
    "Identification",
    "StartResult",
    "identify",
    "physiological_parameter",
]

FloatArray = NDArray[np.float64]

#: Residual weight of a violated net-stiffness constraint, per unit of m g h.
CONSTRAINT_WEIGHT = 20.0


def physiological_parameter(name: str) -> FitParameter:
    """A :class:`FitParameter` bounded by its physiological range (``name`` as
    for :func:`declab.fit.parse_parameter`, without bounds)."""
    p = parse_parameter(name)
    joint = "ankle" if p.joint == "*" else p.joint
    est = p.estimate
    row = physiological_range(joint, p.field if est is None else f"{est}.{p.field}")
    if row is None:
        raise ParameterError(f"parameter {name!r}", name, "a parameter of the physiology table")
    return parse_parameter(name, (row.lower, row.upper))


@dataclass(frozen=True)
class StartResult:
    """One start of the multi-start fit: where it began and ended (edge units)."""

    start: dict[str, float]
    fitted: dict[str, float]
    cost: float
    scores: dict[str, dict[str, float]]
    evaluations: int
    message: str


@dataclass
class Identification:
    """The outcome of :func:`identify`.

    Attributes:
        parameters: The fitted parameters (bounds = physiological ranges).
        prior: ``{name: typical value}`` (edge units).
        fitted: ``{name: value}`` (edge units) of the best start.
        scores_before, scores_after: ``{condition: {segment: distance}}`` at
            the first start (``initial``, else the prior centres) and at the fit.
        starts: Every start's result.
        identifiability: Confidence intervals and correlations at the fit.
        n_evaluations: Parameter points simulated (each runs every condition).
        wall_time_s: Elapsed time, s.
        conditions: The condition names.
        specs: ``{condition: spec with the fitted values}``.
        frfs: ``{condition: {segment: (frequencies, complex FRF)}}`` at the fit.
        regularisation: The prior weight used.
    """

    parameters: tuple[FitParameter, ...]
    prior: dict[str, float]
    fitted: dict[str, float]
    scores_before: dict[str, dict[str, float]]
    scores_after: dict[str, dict[str, float]]
    starts: list[StartResult]
    identifiability: Identifiability
    n_evaluations: int
    wall_time_s: float
    conditions: tuple[str, ...]
    specs: dict[str, ExperimentSpec]
    frfs: dict[str, dict[str, tuple[FloatArray, NDArray[np.complex128]]]]
    regularisation: float
    extra: dict[str, Any] = field(default_factory=dict)


class _BudgetSpentError(Exception):
    pass


class _JointEvaluator:
    """Simulates every condition at a parameter point (in a pool), caches, counts."""

    def __init__(
        self,
        tasks: Callable[[FloatArray], list[_Task]],
        n_conditions: int,
        pool: Executor | None,
        progress: Callable[[FitProgress], None] | None,
        budget: int,
        extra: Callable[[FloatArray], FloatArray],
    ) -> None:
        self.tasks, self.n_conditions, self.pool = tasks, n_conditions, pool
        self.extra = extra
        self.progress, self.budget = progress, budget
        self.cache: dict[tuple[float, ...], list[_Evaluation]] = {}
        self.count = 0
        self.limit = budget
        self.sizes: list[int] = [0] * n_conditions
        self.best_score = math.inf

    def many(self, xs: Sequence[FloatArray]) -> list[list[_Evaluation]]:
        keys = [tuple(np.round(np.asarray(x, dtype=float), 12).tolist()) for x in xs]
        todo = list(dict.fromkeys(k for k in keys if k not in self.cache))
        spent = self.count + len(todo) > self.limit
        if spent:
            todo = todo[: max(0, self.limit - self.count)]
        jobs = [t for k in todo for t in self.tasks(np.array(k))]
        if self.pool is None or len(jobs) < 2:
            results = [_run_task(t) for t in jobs]
        else:
            results = list(self.pool.map(_run_task, jobs))
        m = self.n_conditions
        for i, k in enumerate(todo):
            evs = results[i * m : (i + 1) * m]
            self.cache[k] = evs
            self.count += 1
            for c, ev in enumerate(evs):
                if ev.residuals is not None and not self.sizes[c]:
                    self.sizes[c] = ev.residuals.size
            score = _mean_score(evs)
            self.best_score = min(self.best_score, score)
            if self.progress is not None:
                fell = any(ev.fell for ev in evs)
                self.progress(FitProgress(self.count, self.budget, score, self.best_score, fell))
        if spent:
            raise _BudgetSpentError
        return [self.cache[k] for k in keys]

    def stacked(self, x: FloatArray, evs: list[_Evaluation]) -> FloatArray:
        """All residuals at ``x``: every condition's (:meth:`residuals` of its
        simulations ``evs``), then the priors and the constraint."""
        return np.concatenate([self.residuals(evs), self.extra(x)])

    def residuals(self, evs: list[_Evaluation]) -> FloatArray:
        parts = []
        for c, ev in enumerate(evs):
            if ev.residuals is None:
                parts.append(np.full(max(self.sizes[c], 1), FALL_PENALTY))
            else:
                parts.append(ev.residuals)
        return np.concatenate(parts)


def _mean_score(evs: Sequence[_Evaluation]) -> float:
    return float(np.mean([ev.score for ev in evs]))


def identify(
    conditions: Sequence[Condition],
    parameters: Sequence[FitParameter | str],
    *,
    regularisation: float = 0.05,
    prior_width: float = 0.25,
    starts: int = 3,
    max_evaluations: int = 900,
    cycles: int | None = 4,
    workers: int = 1,
    fd_step: float = 0.02,
    stiffness_margin: float = 0.02,
    seed: int = 0,
    initial: Mapping[str, float] | None = None,
    progress: Callable[[FitProgress], None] | None = None,
) -> Identification:
    """Fit shared DEC parameters to several conditions at once.

    Args:
        conditions: What to match (the same body in every condition).
        parameters: :class:`FitParameter` or names (bounded by their
            physiological range, :func:`physiological_parameter`).
        regularisation: Weight of the prior residuals (0: none).
        prior_width: The prior's standard deviation, normalised units (0-1].
        starts: Optimiser starts (the first at the prior centres).
        max_evaluations: Parameter points simulated in all (each runs every
            condition), shared among the starts and the final Jacobian.
        cycles: PRTS cycles per simulation (first discarded), or ``None``
            for the specs' own.
        workers: Parallel simulation processes (1: in this process).
        fd_step: Forward-difference step, normalised units.
        stiffness_margin: Every joint's kp + passive_k must exceed 1 + this.
        seed: Seed of the Latin-hypercube starts.
        initial: ``{name: value}`` (edge units) for the first start instead
            of the prior centres (e.g. an earlier fit); missing names start
            at their prior centre. The priors stay centred on the typical
            values.
        progress: Called after every simulated point.

    Raises:
        ParameterError: No condition, bodies that differ, an unknown
            parameter, bad options.
    """
    started = time.perf_counter()
    if not conditions:
        raise ParameterError("conditions", [], "at least one condition")
    bodies = {c.spec.body.model_dump_json() for c in conditions}
    if len(bodies) != 1:
        raise ParameterError("conditions", "different bodies", "one body for every condition")
    params = tuple(
        p if isinstance(p, FitParameter) else physiological_parameter(p) for p in parameters
    )
    names = [p.name for p in params]
    if not params or len(set(names)) != len(names):
        raise ParameterError("parameters", names, "at least one, all distinct")
    check_range("regularisation", regularisation, 0.0, 100.0)
    check_range("prior_width", prior_width, 0.0, 1.0, lo_open=True)
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
        raise ParameterError("starts", starts, "an integer >= 1")
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int):
        raise ParameterError("max_evaluations", max_evaluations, "an integer >= 2")
    check_range("max_evaluations", max_evaluations, 2)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError("workers", workers, "an integer >= 1")
    from declab.experiment import build_body

    joints = build_body(conditions[0].spec.body).joint_names
    for p in params:
        if p.joint != "*" and p.joint not in joints:
            raise ParameterError(
                f"parameter {p.name!r}.joint", p.joint, "'*' or one of " + ", ".join(joints)
            )
    raws = []
    for c in conditions:
        raw = c.spec.model_dump(mode="json")
        raws.append(_with_cycles(raw, cycles) if cycles is not None else raw)

    prior = {}
    for p in params:
        joint = "ankle" if p.joint == "*" else p.joint
        row = physiological_range(
            joint, p.field if p.estimate is None else f"{p.estimate}.{p.field}"
        )
        typical = row.typical if row is not None else _current(raws[0], joints, p)
        prior[p.name] = min(max(typical, p.lower), p.upper)
    mu = np.array([p.normalise(prior[p.name]) for p in params])
    stiffness = _stiffness_terms(params, raws[0], joints)

    def tasks(x: FloatArray) -> list[_Task]:
        return [
            _Task(_apply(raw, joints, params, x), c.segments, dict(c.reference))
            for raw, c in zip(raws, conditions, strict=True)
        ]

    def extra_residuals(x: FloatArray) -> FloatArray:
        reg = regularisation * (np.clip(x, 0.0, 1.0) - mu) / prior_width
        shortfall = np.maximum(0.0, 1.0 + stiffness_margin - stiffness(np.clip(x, 0.0, 1.0)))
        return np.concatenate([reg, [CONSTRAINT_WEIGHT * float(np.sum(shortfall))]])

    pool: ProcessPoolExecutor | None = None
    if workers > 1:
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
    ev = _JointEvaluator(tasks, len(conditions), pool, progress, max_evaluations, extra_residuals)
    n = len(params)
    try:
        x_first = mu.copy()
        for i, p in enumerate(params):
            if initial and p.name in initial:
                x_first[i] = np.clip(p.normalise(float(initial[p.name])), 0.0, 1.0)
        # "Before" is the first start: the initial values, else the prior centres.
        first = ev.many([x_first])[0]
        if all(e.fell for e in first):
            start = _values(params, x_first)
            raise ParameterError("initial", start, "a first start whose body stands")
        points = [x_first, *_lhs_starts(n, starts - 1, seed)]
        # Each start gets an equal share of the budget, keeping one Jacobian's worth.
        reserve = n + 1
        share = max(n + 2, (max_evaluations - ev.count - reserve) // max(1, len(points)))
        results: list[StartResult] = []
        best_x, best_cost = mu.copy(), math.inf
        for x0 in points:
            ev.limit = min(max_evaluations - reserve, ev.count + share)
            x_end, message = _least_squares(ev, x0, fd_step)
            ev.limit = max_evaluations  # the end point is simulated, whatever the share
            evs = ev.many([x_end])[0]
            r_end = ev.stacked(x_end, evs)
            cost = 0.5 * float(r_end @ r_end)
            results.append(
                StartResult(
                    start=_values(params, x0),
                    fitted=_values(params, x_end),
                    cost=cost,
                    scores=_scores(conditions, evs),
                    evaluations=ev.count,
                    message=message,
                )
            )
            if cost < best_cost:
                best_x, best_cost = x_end, cost
        ev.limit = max_evaluations
        ident = _identifiability(ev, params, best_x, fd_step)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    best = ev.cache[_key(best_x)]
    return Identification(
        parameters=params,
        prior=prior,
        fitted=_values(params, best_x),
        scores_before=_scores(conditions, first),
        scores_after=_scores(conditions, best),
        starts=results,
        identifiability=ident,
        n_evaluations=ev.count,
        wall_time_s=time.perf_counter() - started,
        conditions=tuple(c.name for c in conditions),
        specs={
            c.name: ExperimentSpec.model_validate(
                _apply(c.spec.model_dump(mode="json"), joints, params, best_x)
            )
            for c in conditions
        },
        frfs={c.name: dict(e.frfs) for c, e in zip(conditions, best, strict=True)},
        regularisation=regularisation,
    )


def _key(x: FloatArray) -> tuple[float, ...]:
    return tuple(np.round(np.asarray(x, dtype=float), 12).tolist())


def _values(params: Sequence[FitParameter], x: FloatArray) -> dict[str, float]:
    return {
        p.name: p.denormalise(float(np.clip(xi, 0.0, 1.0))) for p, xi in zip(params, x, strict=True)
    }


def _scores(
    conditions: Sequence[Condition], evs: Sequence[_Evaluation]
) -> dict[str, dict[str, float]]:
    return {
        c.name: (dict(e.scores) if not e.fell else {s: math.inf for s in c.segments})
        for c, e in zip(conditions, evs, strict=True)
    }


def _lhs_starts(n: int, count: int, seed: int) -> list[FloatArray]:
    """``count`` Latin-hypercube points in the inner 80 % of the unit box."""
    if count <= 0:
        return []
    sample = qmc.LatinHypercube(d=n, seed=seed).random(count)
    return [0.1 + 0.8 * row for row in sample]


def _stiffness_terms(
    params: Sequence[FitParameter], raw: Mapping[str, Any], joints: Sequence[str]
) -> Callable[[FloatArray], FloatArray]:
    """``x -> kp + passive_k`` of every joint, fitted or not, (N,): each
    joint's servo must hold the mass above it (the ankle's: Peterka 2002)."""
    fields = ("kp_mgh", "passive_k_mgh")
    fixed = {
        (j, f): _current(raw, joints, parse_parameter(f"{j}.{f}")) for j in joints for f in fields
    }
    index = {
        (j, p.field): i
        for i, p in enumerate(params)
        if p.estimate is None and p.field in fields
        for j in (joints if p.joint == "*" else [p.joint])
    }

    def net(x: FloatArray) -> FloatArray:
        out = np.zeros(len(joints))
        for k, j in enumerate(joints):
            for f in fields:
                i = index.get((j, f))
                value = fixed[(j, f)] if i is None else params[i].denormalise(float(x[i]))
                out[k] += value
        return out

    return net


def _least_squares(ev: _JointEvaluator, x0: FloatArray, fd_step: float) -> tuple[FloatArray, str]:
    """One trust-region-reflective run from ``x0`` until converged or its share
    of the budget is spent; returns the best point it saw and its message."""
    n = x0.size
    seen: list[tuple[float, FloatArray]] = []

    def fun(x: FloatArray) -> FloatArray:
        r = ev.stacked(x, ev.many([x])[0])
        seen.append((0.5 * float(r @ r), np.array(x)))
        return r

    def jac(x: FloatArray, *_: Any) -> FloatArray:
        f0 = fun(x)
        steps, points = fd_points(x, fd_step)
        cols = [
            (ev.stacked(p, e) - f0) / h
            for p, e, h in zip(points, ev.many(points), steps, strict=True)
        ]
        return np.column_stack(cols)

    message = "converged"
    try:
        res = optimize.least_squares(
            fun,
            np.clip(x0, 1e-9, 1 - 1e-9),
            jac=jac,
            bounds=(np.zeros(n), np.ones(n)),
            method="trf",
            x_scale=1.0,
            ftol=1e-4,
            xtol=1e-4,
            gtol=1e-6,
        )
        message = str(res.message)
    except _BudgetSpentError:
        message = "this start's share of the evaluation budget spent; best point so far"
    if not seen:
        return x0, message
    return min(seen, key=lambda item: item[0])[1], message


def _identifiability(
    ev: _JointEvaluator, params: Sequence[FitParameter], x: FloatArray, fd_step: float
) -> Identifiability:
    """Jacobian at ``x`` (forward differences, :func:`declab.fit.fd_points`)
    and its statistics; columns the budget left unsimulated are NaN."""
    n = x.size
    f0 = ev.stacked(x, ev.many([x])[0])
    steps, points = fd_points(x, fd_step)
    try:
        evs = ev.many(points)
    except _BudgetSpentError:
        evs = [ev.cache.get(_key(p), []) for p in points]
    cols = [
        (ev.stacked(p, e) - f0) / h if e else np.full(f0.size, np.nan)
        for p, e, h in zip(points, evs, steps, strict=True)
    ]
    n_data = f0.size - (n + 1)  # the extra rows: one prior per parameter, the constraint
    return identifiability(params, x, np.column_stack(cols), f0, n_data)
