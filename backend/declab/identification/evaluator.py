"""The joint fit's evaluations: every condition simulated at a parameter point, and its runs.

:class:`JointEvaluator` simulates every condition at a normalised parameter
point (in a process pool; a condition of several noise seeds runs one trial
per seed, merged by :func:`merge_seeds`), caches the point, counts it
against the budget and stacks the residuals (each condition's relative FRF
errors, scaled by ``sqrt`` of its weight, then the
hinge rows of the behaviour targets, :class:`~declab.identification.conditions.Target`,
whose trials run beside the conditions', then the prior and constraint rows
of :func:`declab.identification.joint.identify`).
:func:`least_squares_start` is one trust-region-reflective run from a start;
:func:`jacobian_identifiability` the forward-difference Jacobian at the end
and its statistics (:mod:`declab.identification.uncertainty`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from declab.fit_eval import FALL_PENALTY, Evaluation, FitProgress, Task, fd_points, run_task
from declab.fit_params import FitParameter
from declab.identification.conditions import TargetEvaluation, TargetTask, run_target
from declab.identification.uncertainty import Identifiability, identifiability

__all__ = [
    "BudgetSpentError",
    "JointEvaluator",
    "jacobian_identifiability",
    "least_squares_start",
    "mean_score",
    "merge_seeds",
    "point_key",
    "run_job",
]

FloatArray = NDArray[np.float64]


class BudgetSpentError(Exception):
    """Raised when a point would exceed the evaluator's current limit."""


#: What a point's simulations give back: the conditions' evaluations, then the targets'.
Outcome = Evaluation | TargetEvaluation


def run_job(job: Task | TargetTask) -> Outcome:
    """Run one simulation of a point: a condition's (FRF) or a target's (measures)."""
    return run_target(job) if isinstance(job, TargetTask) else run_task(job)


def merge_seeds(evs: Sequence[Evaluation]) -> Evaluation:
    """One condition's evaluation from its trials under ``N`` noise seeds:
    the residual rows of every seed, each scaled by ``1 / sqrt(N)`` (so half
    their sum of squares is the mean of the single-seed objectives), the
    mean distance per segment and the mean complex FRF; fallen if any seed
    fell. One seed: that evaluation itself."""
    if len(evs) == 1:
        return evs[0]
    if any(e.fell or e.residuals is None for e in evs):
        return Evaluation(fell=True)
    scale = 1.0 / math.sqrt(len(evs))
    residuals = scale * np.concatenate([np.asarray(e.residuals) for e in evs])
    scores = {s: float(np.mean([e.scores[s] for e in evs])) for s in evs[0].scores}
    frfs = {
        s: (f.copy(), np.mean([e.frfs[s][1] for e in evs], axis=0))
        for s, (f, _) in evs[0].frfs.items()
    }
    return Evaluation(False, residuals, scores, frfs)


def _no_targets(
    _conditions: Sequence[Evaluation], _targets: Sequence[TargetEvaluation]
) -> FloatArray:
    return np.zeros(0)


class JointEvaluator:
    """Simulates every condition at a parameter point (in a pool), caches, counts."""

    def __init__(
        self,
        tasks: Callable[[FloatArray], list[Task | TargetTask]],
        n_conditions: int,
        pool: Executor | None,
        progress: Callable[[FitProgress], None] | None,
        budget: int,
        extra: Callable[[FloatArray], FloatArray],
        targets: Callable[[Sequence[Evaluation], Sequence[TargetEvaluation]], FloatArray] = (
            _no_targets
        ),
        n_targets: int = 0,
        seeds: Sequence[int] | None = None,
        weights: Sequence[float] | None = None,
    ) -> None:
        """``tasks(x)``: the point's jobs, ``seeds[c]`` tasks of each of the
        ``n_conditions`` conditions (default one each; merged by
        :func:`merge_seeds`) then ``n_targets`` target tasks; ``weights[c]``:
        how many times the objective counts condition ``c`` (default 1
        each; :attr:`~declab.identification.conditions.Condition.weight`);
        ``targets(conditions, targets)``: the targets' residual rows from
        those evaluations; ``extra(x)``: the prior and constraint rows."""
        self.tasks, self.n_conditions, self.pool = tasks, n_conditions, pool
        self.seeds = list(seeds) if seeds is not None else [1] * n_conditions
        self.weights = list(weights) if weights is not None else [1.0] * n_conditions
        self._row_scale = [math.sqrt(w) for w in self.weights]
        self.extra, self.targets, self.n_targets = extra, targets, n_targets
        self.progress, self.budget = progress, budget
        self.cache: dict[tuple[float, ...], list[Any]] = {}
        self.count = 0
        self.limit = budget
        self.sizes: list[int] = [0] * n_conditions
        #: The evaluated point with the lowest objective (half the sum of
        #: squared stacked residuals), its objective and mean distance: what
        #: the fit returns and what its progress shows.
        self.best_x: FloatArray | None = None
        self.best_objective = math.inf
        self.best_score = math.inf

    def many(self, xs: Sequence[FloatArray]) -> list[list[Any]]:
        """Every job's outcome at each point (conditions', then targets'), cached."""
        keys = [tuple(np.round(np.asarray(x, dtype=float), 12).tolist()) for x in xs]
        todo = list(dict.fromkeys(k for k in keys if k not in self.cache))
        spent = self.count + len(todo) > self.limit
        if spent:
            todo = todo[: max(0, self.limit - self.count)]
        jobs = [t for k in todo for t in self.tasks(np.array(k))]
        if self.pool is None or len(jobs) < 2:
            results: list[Any] = [run_job(t) for t in jobs]
        else:
            results = list(self.pool.map(run_job, jobs))
        m = sum(self.seeds) + self.n_targets
        for i, k in enumerate(todo):
            evs = self._merged(results[i * m : (i + 1) * m])
            self.cache[k] = evs
            self.count += 1
            for c, ev in enumerate(evs[: self.n_conditions]):
                if ev.residuals is not None and not self.sizes[c]:
                    self.sizes[c] = ev.residuals.size
            score = mean_score(evs[: self.n_conditions])
            objective = self.objective(np.array(k), evs)
            if objective < self.best_objective:
                self.best_x, self.best_objective, self.best_score = np.array(k), objective, score
            if self.progress is not None:
                fell = any(ev.fell for ev in evs)
                self.progress(
                    FitProgress(
                        self.count,
                        self.budget,
                        score,
                        self.best_score,
                        fell,
                        objective,
                        self.best_objective,
                    )
                )
        if spent:
            raise BudgetSpentError
        return [self.cache[k] for k in keys]

    def _merged(self, outcomes: Sequence[Any]) -> list[Any]:
        """One point's job outcomes with each condition's seeds merged."""
        out: list[Any] = []
        at = 0
        for n in self.seeds:
            out.append(merge_seeds(outcomes[at : at + n]))
            at += n
        return out + list(outcomes[at:])

    @property
    def independent_rows(self) -> int:
        """The conditions' data rows counting each condition's once, not once
        per seed (the seeds' misfits are mostly the same model error, not
        independent noise) nor ``weight`` times (a weight is emphasis, not
        more data: as in weighted least squares, the misfit sums the
        weighted squares over the rows measured): the intervals' degrees of
        freedom."""
        return sum(size // n for size, n in zip(self.sizes, self.seeds, strict=True))

    def stacked(self, x: FloatArray, evs: list[Any]) -> FloatArray:
        """All residuals at ``x``: every condition's (:meth:`residuals` of its
        simulations ``evs``), the targets' hinge rows, then the priors and
        the constraint."""
        n = self.n_conditions
        return np.concatenate([self.residuals(evs), self.targets(evs[:n], evs[n:]), self.extra(x)])

    def objective(self, x: FloatArray, evs: list[Any]) -> float:
        """What the fit minimises at ``x``: half the sum of squared :meth:`stacked`
        residuals (a fallen condition counts :data:`FALL_PENALTY` per residual;
        inf while no standing simulation of that condition has sized them)."""
        if any(ev.fell and not self.sizes[c] for c, ev in enumerate(evs[: self.n_conditions])):
            return math.inf
        r = self.stacked(x, evs)
        return 0.5 * float(r @ r)

    def residuals(self, evs: list[Any]) -> FloatArray:
        """The conditions' data residuals (a fallen one: :data:`FALL_PENALTY`
        each), each condition's scaled by ``sqrt`` of its weight (so its
        squares count ``weight`` times, as if listed that many times)."""
        parts = []
        for c, ev in enumerate(evs[: self.n_conditions]):
            if ev.residuals is None:
                rows = np.full(max(self.sizes[c], 1), FALL_PENALTY)
            else:
                rows = np.asarray(ev.residuals, dtype=float)
            scale = self._row_scale[c]
            parts.append(rows if scale == 1.0 else scale * rows)
        return np.concatenate(parts)


def mean_score(evs: Sequence[Evaluation]) -> float:
    """Mean human-likeness distance of a point's simulations."""
    return float(np.mean([ev.score for ev in evs]))


def point_key(x: FloatArray) -> tuple[float, ...]:
    """The cache key of a point (rounded to 1e-12)."""
    return tuple(np.round(np.asarray(x, dtype=float), 12).tolist())


def least_squares_start(
    ev: JointEvaluator, x0: FloatArray, fd_step: float
) -> tuple[FloatArray, str]:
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
    except BudgetSpentError:
        message = "this start's share of the evaluation budget spent; best point so far"
    if not seen:
        return x0, message
    return min(seen, key=lambda item: item[0])[1], message


def jacobian_identifiability(
    ev: JointEvaluator, params: Sequence[FitParameter], x: FloatArray, fd_step: float
) -> Identifiability:
    """Jacobian at ``x`` (forward differences, :func:`declab.fit.fd_points`)
    and its statistics; columns the budget left unsimulated are NaN."""
    f0 = ev.stacked(x, ev.many([x])[0])
    steps, points = fd_points(x, fd_step)
    try:
        evs = ev.many(points)
    except BudgetSpentError:
        evs = [ev.cache.get(point_key(p), []) for p in points]
    cols = [
        (ev.stacked(p, e) - f0) / h if e else np.full(f0.size, np.nan)
        for p, e, h in zip(points, evs, steps, strict=True)
    ]
    n_data = sum(ev.sizes)  # the conditions' rows (not the targets', priors', constraint's)
    return identifiability(
        params, x, np.column_stack(cols), f0, n_data, n_independent=ev.independent_rows
    )
