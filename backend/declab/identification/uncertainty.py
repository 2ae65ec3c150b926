"""How well the data pin each fitted parameter: Jacobian-based statistics.

At the optimum ``x`` (normalised units) with residuals ``r`` (m,) and
Jacobian ``J`` (m, n), the Gauss-Newton covariance of the estimate is
``C = s^2 (J^T J)^-1`` with ``s^2 = r_d^T r_d / (m_d - n)`` from the ``m_d``
data residuals (Bates & Watts, *Nonlinear Regression Analysis*, 1988, ch. 2):
the intervals are scaled by the residual misfit, so a fit that misses the
human FRFs by a distance of 0.3 gets intervals about three times as wide as
one that misses by 0.1 (the misfit is mostly model error, not noise: the
intervals say how far the parameters could move at that misfit, and
:attr:`Identifiability.residual_sd` is reported beside them).
With the prior rows in ``J`` this is the posterior covariance: the 95 %
intervals ``x +- 1.96 sqrt(C_ii)`` (Wald, converted to edge units by the
parameter's range) and the correlations ``C_ij / sqrt(C_ii C_jj)`` come from
it. Whether the *data* pin a parameter is judged without the priors (which
would pin every parameter): a parameter is flagged **poorly identified**
when its data-only interval (``J_d^T J_d`` with a tiny ridge, so a direction
the data do not see gets an infinite interval) is wider than half its
physiological range, and a pair as **confounded** when ``|corr| > 0.9``.
A weighted condition (rows scaled by ``sqrt(w)``) is weighted least squares:
``r_d`` and ``J`` hold its scaled rows, ``m_d`` counts them once (as a
condition's noise seeds' rows are counted once).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from declab.fit_params import FitParameter

__all__ = ["Identifiability", "identifiability"]

FloatArray = NDArray[np.float64]

#: Two parameters whose estimates correlate beyond this are reported as confounded.
CONFOUNDED = 0.9


@dataclass(frozen=True)
class Identifiability:
    """Confidence intervals and correlations of the fitted parameters.

    Attributes:
        names: Parameter names, (n,).
        values: Fitted values, edge units, (n,).
        ci_low, ci_high: 95 % Wald intervals, edge units (clipped to the
            bounds), (n,); NaN where the Jacobian is singular.
        correlation: (n, n) correlation matrix of the estimates.
        poorly_identified: Names whose interval spans more than half the range.
        confounded: ``(name_a, name_b, corr)`` with ``|corr| > 0.9``.
        residual_sd: ``s``, the residuals' standard deviation.
    """

    names: tuple[str, ...]
    values: FloatArray
    ci_low: FloatArray
    ci_high: FloatArray
    correlation: FloatArray
    poorly_identified: tuple[str, ...]
    confounded: tuple[tuple[str, str, float], ...]
    residual_sd: float

    def intervals(self) -> list[list[float | None]]:
        """The 95 % intervals as ``[low, high]`` pairs (None where unknown)."""
        return [[_num(lo), _num(hi)] for lo, hi in zip(self.ci_low, self.ci_high, strict=True)]

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {
            "parameters": [
                {"name": n, "value": float(v), "ci95": [_num(lo), _num(hi)]}
                for n, v, lo, hi in zip(
                    self.names, self.values, self.ci_low, self.ci_high, strict=True
                )
            ],
            "correlation": [[_num(c) for c in row] for row in self.correlation],
            "poorly_identified": list(self.poorly_identified),
            "confounded": [list(c) for c in self.confounded],
            "residual_sd": self.residual_sd,
        }


def _num(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def identifiability(
    params: Sequence[FitParameter],
    x: FloatArray,
    jac: FloatArray,
    residuals: FloatArray,
    n_data: int | None = None,
    n_independent: int | None = None,
) -> Identifiability:
    """Statistics of the estimate ``x`` (normalised, (n,)) from the Jacobian
    ``jac`` (m, n) and residuals (m,) at ``x`` (module docstring); the first
    ``n_data`` rows are the data's (default: all), the rest priors.
    ``n_independent``: the data rows counted for the misfit's degrees of
    freedom (default ``n_data``; fewer where rows repeat a condition under
    other noise seeds, scaled by ``1 / sqrt(N)``; a weighted condition's
    rows, scaled by ``sqrt(w)``, count once)."""
    m, n = jac.shape
    m_d = m if n_data is None else int(n_data)
    dof = m_d if n_independent is None else int(n_independent)
    names = tuple(p.name for p in params)
    span = np.array([p.upper - p.lower for p in params])
    values = np.array([p.denormalise(float(xi)) for p, xi in zip(params, x, strict=True)])
    r_d = residuals[:m_d]
    s2 = float(r_d @ r_d) / max(1, dof - n)
    nan = np.full(n, np.nan)
    if not np.all(np.isfinite(jac)):
        singular = np.full((n, n), np.nan)
        return Identifiability(names, values, nan, nan.copy(), singular, names, (), s2**0.5)
    cov = s2 * np.linalg.pinv(jac.T @ jac)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(sd, sd)
    half = 1.96 * sd * span
    lo = np.maximum(values - half, [p.lower for p in params])
    hi = np.minimum(values + half, [p.upper for p in params])
    info = jac[:m_d].T @ jac[:m_d]
    ridge = 1e-12 * max(float(np.trace(info)), 1e-300)
    sd_data = np.sqrt(s2 * np.clip(np.diag(np.linalg.inv(info + ridge * np.eye(n))), 0, None))
    half_data = 1.96 * sd_data * span
    poorly = tuple(
        name
        for name, h, width in zip(names, half_data, span, strict=True)
        if not np.isfinite(h) or 2.0 * h > 0.5 * width
    )
    confounded = tuple(
        (names[i], names[j], float(corr[i, j]))
        for i in range(n)
        for j in range(i + 1, n)
        if np.isfinite(corr[i, j]) and abs(corr[i, j]) > CONFOUNDED
    )
    return Identifiability(names, values, lo, hi, corr, poorly, confounded, float(np.sqrt(s2)))
