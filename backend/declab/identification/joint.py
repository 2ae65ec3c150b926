"""The joint fit: several conditions, shared parameters, priors, several starts.

Parameters are named as for :func:`declab.fit.parse_parameter`
(``ankle.kp_mgh``, ``*.tilt.gain``, ``ankle.*.delay_ms``, ``hip.vision.gain``)
and work in normalised units ``x = (value - lower) / (upper - lower)``; their
bounds default to the physiological ranges of :mod:`declab.dec.physiology`.

**Residuals** (minimised in the least-squares sense, scipy's trust-region
reflective ``least_squares``):

* per condition and fitted segment, the real and imaginary parts of the
  human-likeness distance terms ``(H_sim(f_k) - H_ref(f_k)) / mean_k
  |H_ref(f_k)|`` at the reference frequencies
  (:func:`declab.analysis.reference.relative_errors`; the distance, squared);
* per behaviour target (``targets``, :class:`~declab.identification.conditions.Target`:
  e.g. the published amplitude behaviour from short PRTS runs at other
  amplitudes, the paper's Figs. 3 and 4,
  :func:`~declab.identification.conditions.published_targets`),
  one weighted hinge row per bounded quantity, zero inside its band;
* ``regularisation * (x - x_prior) / sigma`` per parameter, with ``x_prior``
  the physiological typical value and ``sigma = prior_width`` (a Gaussian
  prior; MAP estimation);
* ``CONSTRAINT_WEIGHT * sum_j max(0, 1 + margin - (kp_j + passive_k_j))``:
  every joint's net servo stiffness must exceed its m g h (a human ankle holds
  the body without the DEC loop's help, Peterka 2002; so does the hip the
  trunk, or a voluntary lean overshoots).

A condition of several noise seeds (:attr:`Condition.seeds`) stacks every
seed's rows scaled by ``1 / sqrt(N)``: its objective is the mean of the
single-seed ones. A condition of weight ``w`` (:attr:`Condition.weight`)
has its rows scaled by ``sqrt(w)``: the objective counts it ``w`` times,
the trial simulated once; the intervals count its rows once (weighted least
squares: the misfit is the weighted sum of squares over the rows measured),
and the scores and the progress' mean distance stay unweighted (each
condition's own distance). A condition whose body falls (under any of its seeds)
scores :data:`declab.fit.FALL_PENALTY` per residual. Each start's
optimisation has its own share of the evaluation budget. The fit starts
from the spec's own values (the shipped set, unless ``initial`` says
otherwise), which are also its "before"; it returns the best point it
evaluated (lowest objective, over every start and the Jacobian's points),
reports each value's distance to its bounds
(:meth:`Identification.bound_margins`) with the reason a value within
:data:`NEAR_BOUND` of one may sit there (:meth:`Identification.bound_reasons`,
:mod:`declab.identification.bounds`) and the 95 % intervals there, scaled
by the residual misfit (:mod:`declab.identification.uncertainty`).
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import qmc

from declab.dec.physiology import physiological_range
from declab.errors import ParameterError, check_range
from declab.fit_eval import Evaluation, FitProgress
from declab.fit_params import (
    FitParameter,
    apply_values,
    current_value,
    stiffness_terms,
    with_cycles,
)
from declab.identification.bounds import (
    NEAR_BOUND,
    BoundRow,
    bound_margin,
    bound_rows,
    physiological_parameter,
)
from declab.identification.conditions import (
    Condition,
    Target,
    check_targets,
    condition_tasks,
    target_costs,
    target_residuals,
    target_values,
)
from declab.identification.evaluator import (
    JointEvaluator,
    jacobian_identifiability,
    least_squares_start,
    point_key,
)
from declab.identification.uncertainty import Identifiability
from declab.spec import ExperimentSpec

__all__ = [
    "CONSTRAINT_WEIGHT",
    "NEAR_BOUND",
    "Identification",
    "StartResult",
    "bound_margin",
    "identify",
    "physiological_parameter",
]

FloatArray = NDArray[np.float64]
_SPAWN = multiprocessing.get_context("spawn")

#: Residual weight of a violated net-stiffness constraint, per unit of m g h.
CONSTRAINT_WEIGHT = 20.0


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
        fitted: ``{name: value}`` (edge units): the evaluated point with the
            lowest objective (data, priors and constraint), over every start,
            Jacobian and interval point.
        scores_before, scores_after: ``{condition: {segment: distance}}`` at
            the first start (``initial``, else the spec's own values: the set
            the fit starts from) and at the fit.
        objective_before, objective_after: The objective there.
        starts: Every start's result.
        identifiability: Confidence intervals and correlations at the fit.
        n_evaluations: Parameter points simulated (each runs every condition).
        wall_time_s: Elapsed time, s.
        conditions: The condition names.
        specs: ``{condition: spec with the fitted values}``.
        frfs: ``{condition: {segment: (frequencies, complex FRF)}}`` at the fit.
        regularisation: The prior weight used.
        targets_before, targets_after: ``{target: {quantity: value}}`` (the
            measures of :class:`~declab.identification.conditions.Target`,
            empty where its trial fell) at the start and at the fit.
        target_residuals_after: ``{target: its weighted hinge rows' sum of
            squares}`` at the fit (0: inside every band).
        condition_weights: ``{condition: weight}`` (:attr:`Condition.weight`).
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
    objective_before: float = math.nan
    objective_after: float = math.nan
    extra: dict[str, Any] = field(default_factory=dict)
    targets_before: dict[str, dict[str, float]] = field(default_factory=dict)
    targets_after: dict[str, dict[str, float]] = field(default_factory=dict)
    target_residuals_after: dict[str, float] = field(default_factory=dict)
    condition_weights: dict[str, float] = field(default_factory=dict)

    def bound_margins(self) -> dict[str, float]:
        """Each fitted value's distance to its nearer bound, as a fraction of
        its range (0: on a bound, 0.5: mid-range)."""
        return {p.name: bound_margin(p, self.fitted[p.name]) for p in self.parameters}

    def near_bounds(self, within: float = NEAR_BOUND) -> tuple[str, ...]:
        """The parameters within ``within`` (fraction of the range) of a bound."""
        return tuple(n for n, m in self.bound_margins().items() if m < within)

    def bound_report(self) -> list[BoundRow]:
        """Every fitted value's distance to its bounds, with the reason it may
        sit at the nearer one (:mod:`declab.identification.bounds`)."""
        return bound_rows(self.parameters, self.fitted)

    def bound_reasons(self) -> dict[str, str]:
        """``{name: reason}`` of the values within :data:`NEAR_BOUND` of a bound
        (``""``: none recorded, the bound is not a physical or measured one)."""
        return {r.name: r.reason for r in self.bound_report() if r.near}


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
    targets: Sequence[Target] = (),
) -> Identification:
    """Fit shared DEC parameters to several conditions at once.

    Args:
        conditions: What to match (the same body in every condition).
        parameters: :class:`FitParameter` or names (bounded by their
            physiological range, :func:`physiological_parameter`).
        regularisation: Weight of the prior residuals (0: none).
        prior_width: The prior's standard deviation, normalised units (0-1].
        starts: Optimiser starts (the first at ``initial``, else at the
            spec's own values; the others Latin-hypercube points).
        max_evaluations: Parameter points simulated in all (each runs every
            condition), shared among the starts and the final Jacobian.
        cycles: PRTS cycles per simulation (first discarded), or ``None``
            for the specs' own.
        workers: Parallel simulation processes (1: in this process).
        fd_step: Forward-difference step, normalised units.
        stiffness_margin: Every joint's kp + passive_k must exceed 1 + this.
        seed: Seed of the Latin-hypercube starts.
        initial: ``{name: value}`` (edge units) for the first start (e.g.
            an earlier fit); missing names start at the first condition's
            spec value (the shipped set, unless the spec overrides it), the
            "before" of the report. The priors stay centred on the typical
            values.
        progress: Called after every simulated point.
        targets: Behaviour targets, each a further trial per point (with the
            fitted values written into its modules of the fitted body's
            joints; its own cycles) whose hinge rows join the residuals.

    Raises:
        ParameterError: No condition, bodies that differ, an unknown
            parameter, bad options, a target's baseline that is no condition.
    """
    started = time.perf_counter()
    params = _checked(
        conditions, parameters, regularisation, prior_width, starts, max_evaluations, workers
    )
    check_targets(conditions, targets)
    joints, raws = _condition_specs(conditions, params, cycles)
    prior = _prior(params, raws, joints)
    mu = np.array([p.normalise(prior[p.name]) for p in params])
    extra = _prior_and_constraint(
        params, raws[0], joints, mu, (regularisation, prior_width), stiffness_margin
    )
    tasks = condition_tasks(conditions, raws, joints, params, targets)
    pool = ProcessPoolExecutor(workers, mp_context=_SPAWN) if workers > 1 else None
    rows = target_residuals(conditions, targets)
    n = len(conditions)
    seeds = [max(1, len(c.seeds)) for c in conditions]
    weights = [c.weight for c in conditions]
    ev = JointEvaluator(
        tasks, n, pool, progress, max_evaluations, extra, rows, len(targets), seeds, weights
    )
    try:
        x_first, first = _first_start(ev, raws[0], joints, params, initial)
        points = [x_first, *_lhs_starts(len(params), starts - 1, seed)]
        results = _run_starts(ev, points, conditions, params, fd_step)
        best_x, ident = _best_and_intervals(ev, params, fd_step)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    best = ev.cache[point_key(best_x)]
    return Identification(
        parameters=params,
        prior=prior,
        fitted=_values(params, best_x),
        scores_before=_scores(conditions, first[:n]),
        scores_after=_scores(conditions, best[:n]),
        starts=results,
        identifiability=ident,
        n_evaluations=ev.count,
        wall_time_s=time.perf_counter() - started,
        conditions=tuple(c.name for c in conditions),
        specs=_fitted_specs(conditions, joints, params, best_x),
        frfs={c.name: dict(e.frfs) for c, e in zip(conditions, best[:n], strict=True)},
        regularisation=regularisation,
        objective_before=ev.objective(x_first, first),
        objective_after=ev.best_objective,
        targets_before=target_values(conditions, targets, first),
        targets_after=target_values(conditions, targets, best),
        target_residuals_after=target_costs(conditions, targets, best),
        condition_weights={c.name: c.weight for c in conditions},
    )


def _best_and_intervals(
    ev: JointEvaluator, params: Sequence[FitParameter], fd_step: float
) -> tuple[FloatArray, Identifiability]:
    """The best evaluated point (lowest objective) and the intervals there. The
    Jacobian's points are evaluated too; if one of them is better it becomes
    the answer, and the Jacobian is taken again there when the budget still
    holds its points (else the intervals stay those of the point before,
    one forward-difference step away)."""
    assert ev.best_x is not None
    x = ev.best_x.copy()
    ident = jacobian_identifiability(ev, params, x, fd_step)
    moved = point_key(ev.best_x) != point_key(x)
    if moved and ev.limit - ev.count >= len(params):
        x = ev.best_x.copy()
        ident = jacobian_identifiability(ev, params, x, fd_step)
    return ev.best_x.copy(), ident


def _prior_and_constraint(
    params: Sequence[FitParameter],
    raw: Mapping[str, Any],
    joints: Sequence[str],
    mu: FloatArray,
    prior: tuple[float, float],
    stiffness_margin: float,
) -> Callable[[FloatArray], FloatArray]:
    """``x ->`` the residual rows after the data: one prior row per parameter,
    ``regularisation (x - mu) / prior_width`` (``prior``: those two),
    then the net-stiffness constraint (every joint's kp + passive_k above
    ``1 + stiffness_margin``, weighted by :data:`CONSTRAINT_WEIGHT`)."""
    stiffness = stiffness_terms(params, raw, joints)
    regularisation, prior_width = prior

    def extra_residuals(x: FloatArray) -> FloatArray:
        reg = regularisation * (np.clip(x, 0.0, 1.0) - mu) / prior_width
        shortfall = np.maximum(0.0, 1.0 + stiffness_margin - stiffness(np.clip(x, 0.0, 1.0)))
        return np.concatenate([reg, [CONSTRAINT_WEIGHT * float(np.sum(shortfall))]])

    return extra_residuals


def _fitted_specs(
    conditions: Sequence[Condition],
    joints: Sequence[str],
    params: Sequence[FitParameter],
    x: FloatArray,
) -> dict[str, ExperimentSpec]:
    """Every condition's spec with the values of the normalised point ``x``."""
    return {
        c.name: ExperimentSpec.model_validate(
            apply_values(c.spec.model_dump(mode="json"), joints, params, x)
        )
        for c in conditions
    }


def _checked(
    conditions: Sequence[Condition],
    parameters: Sequence[FitParameter | str],
    regularisation: float,
    prior_width: float,
    starts: int,
    max_evaluations: int,
    workers: int,
) -> tuple[FitParameter, ...]:
    """Check the conditions (one body), the options; the parameters, parsed."""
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
    return params


def _condition_specs(
    conditions: Sequence[Condition], params: Sequence[FitParameter], cycles: int | None
) -> tuple[tuple[str, ...], list[dict[str, Any]]]:
    """The body's joints (every parameter's joint checked against them) and each
    condition's spec as JSON, with ``cycles`` PRTS cycles."""
    from declab.experiment import build_body

    joints = tuple(build_body(conditions[0].spec.body).joint_names)
    for p in params:
        if p.joint != "*" and p.joint not in joints:
            raise ParameterError(
                f"parameter {p.name!r}.joint", p.joint, "'*' or one of " + ", ".join(joints)
            )
    raws = []
    for c in conditions:
        raw = c.spec.model_dump(mode="json")
        raws.append(with_cycles(raw, cycles) if cycles is not None else raw)
    return joints, raws


def _prior(
    params: Sequence[FitParameter], raws: Sequence[Mapping[str, Any]], joints: Sequence[str]
) -> dict[str, float]:
    """The prior centres: each parameter's typical physiological value (else the
    first spec's value), clipped into its bounds; edge units."""
    prior = {}
    for p in params:
        joint = "ankle" if p.joint == "*" else p.joint
        row = physiological_range(
            joint, p.field if p.estimate is None else f"{p.estimate}.{p.field}"
        )
        typical = row.typical if row is not None else current_value(raws[0], joints, p)
        prior[p.name] = min(max(typical, p.lower), p.upper)
    return prior


def _first_start(
    ev: JointEvaluator,
    raw: Mapping[str, Any],
    joints: Sequence[str],
    params: Sequence[FitParameter],
    initial: Mapping[str, float] | None,
) -> tuple[FloatArray, list[Any]]:
    """The first start, normalised, and its simulations ("before"): the initial
    values where given, else the spec's own (:func:`declab.fit_params.current_value`,
    the set the fit starts from), clipped into the bounds.

    Raises:
        ParameterError: The body falls in every condition there.
    """
    x_first = np.empty(len(params))
    for i, p in enumerate(params):
        v = float(initial[p.name]) if initial and p.name in initial else None
        if v is None:
            v = current_value(raw, joints, p)
        x_first[i] = np.clip(p.normalise(v), 0.0, 1.0)
    first = ev.many([x_first])[0]
    if all(e.fell for e in first[: ev.n_conditions]):
        start = _values(params, x_first)
        raise ParameterError("initial", start, "a first start whose body stands")
    return x_first, first


def _run_starts(
    ev: JointEvaluator,
    points: Sequence[FloatArray],
    conditions: Sequence[Condition],
    params: Sequence[FitParameter],
    fd_step: float,
) -> list[StartResult]:
    """A least-squares run from each start point; returns every start's result
    (the answer is the evaluator's best point over all of them). Each start
    gets an equal share of the budget, keeping one Jacobian's worth for the end."""
    budget = ev.limit
    reserve = len(params) + 1
    share = max(len(params) + 2, (budget - ev.count - reserve) // max(1, len(points)))
    results: list[StartResult] = []
    for x0 in points:
        ev.limit = min(budget - reserve, ev.count + share)
        x_end, message = least_squares_start(ev, x0, fd_step)
        ev.limit = budget  # the end point is simulated, whatever the share
        evs = ev.many([x_end])[0]
        results.append(
            StartResult(
                start=_values(params, x0),
                fitted=_values(params, x_end),
                cost=ev.objective(x_end, evs),
                scores=_scores(conditions, evs[: len(conditions)]),
                evaluations=ev.count,
                message=message,
            )
        )
    ev.limit = budget
    return results


def _values(params: Sequence[FitParameter], x: FloatArray) -> dict[str, float]:
    return {
        p.name: p.denormalise(float(np.clip(xi, 0.0, 1.0))) for p, xi in zip(params, x, strict=True)
    }


def _scores(
    conditions: Sequence[Condition], evs: Sequence[Evaluation]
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
