"""Writing an identification: JSON, a Bode figure per condition, a text table.

``<stem>_identification.json`` holds the parameters (prior, fitted, bounds,
95 % intervals, the distance to the nearer bound and, within 2 % of one, the
reason it may sit there: :mod:`declab.identification.bounds`), the
correlations, every start, the scores per condition before and after and
the validation rows; ``<stem>_<condition>.png`` the fitted FRFs over the
human reference; :func:`summary_table` the same as plain text for the
terminal and the docs.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from declab.analysis.frf import FrequencyResponse
from declab.analysis.plots import bode_plot
from declab.identification.bounds import NEAR_BOUND, bound_lines
from declab.identification.conditions import Condition
from declab.identification.joint import Identification
from declab.identification.validate import ValidationRow

__all__ = ["identification_dict", "summary_table", "write_identification"]


def identification_dict(
    result: Identification, validation: Sequence[ValidationRow] = ()
) -> dict[str, Any]:
    """JSON-ready summary of a fit (edge units)."""
    ident = result.identifiability.as_dict()
    cis = dict(zip(ident_names(result), result.identifiability.intervals(), strict=True))
    margins = result.bound_margins()
    reasons = {r.name: r for r in result.bound_report()}
    return _finite(
        {
            "conditions": list(result.conditions),
            "condition_weights": result.condition_weights,
            "regularisation": result.regularisation,
            "n_evaluations": result.n_evaluations,
            "wall_time_s": result.wall_time_s,
            "parameters": [
                {
                    "name": p.name,
                    "unit": p.unit,
                    "lower": p.lower,
                    "upper": p.upper,
                    "prior": result.prior[p.name],
                    "fitted": result.fitted[p.name],
                    "ci95": cis[p.name],
                    "bound_margin": margins[p.name],
                    "at_bound": margins[p.name] < NEAR_BOUND,
                    "nearer_bound": reasons[p.name].side,
                    "bound_reason": reasons[p.name].reason if reasons[p.name].near else "",
                }
                for p in result.parameters
            ],
            "identifiability": ident,
            "scores_before": result.scores_before,
            "scores_after": result.scores_after,
            "objective_before": result.objective_before,
            "objective_after": result.objective_after,
            "starts": [
                {
                    "start": s.start,
                    "fitted": s.fitted,
                    "cost": s.cost,
                    "scores": s.scores,
                    "evaluations": s.evaluations,
                    "message": s.message,
                }
                for s in result.starts
            ],
            "targets_before": result.targets_before,
            "targets_after": result.targets_after,
            "target_residuals_after": result.target_residuals_after,
            "validation": [row.as_dict() for row in validation],
            "fitted_modules": {
                name: spec.controller.model_dump(mode="json", exclude_none=True)["modules"]
                for name, spec in result.specs.items()
            },
        }
    )


def ident_names(result: Identification) -> tuple[str, ...]:
    """The fitted parameters' names, in order."""
    return tuple(p.name for p in result.parameters)


def summary_table(result: Identification, validation: Sequence[ValidationRow] = ()) -> str:
    """The fit as a plain-text table (parameters, scores, validation)."""
    ident = result.identifiability
    margins = result.bound_margins()
    lines = [
        f"{'parameter':28s} {'prior':>9s} {'fitted':>9s}  95 % interval       range"
        "            to bound"
    ]
    for i, p in enumerate(result.parameters):
        lo, hi = ident.ci_low[i], ident.ci_high[i]
        ci = f"[{lo:8.3g}, {hi:8.3g}]" if math.isfinite(lo) else "[   n/a  ]"
        flags = "  AT BOUND" if margins[p.name] < NEAR_BOUND else ""
        flags += "  poorly identified" if p.name in ident.poorly_identified else ""
        bounds = f"[{p.lower:g}, {p.upper:g}]"
        lines.append(
            f"{p.name:28s} {result.prior[p.name]:9.4g} {result.fitted[p.name]:9.4g}  {ci}"
            f"  {bounds:16s} {100 * margins[p.name]:5.1f} %{flags}"
        )
    lines += bound_lines(result.bound_report())
    lines.append(
        f"intervals scaled by the residual misfit s = {ident.residual_sd:.3g} (rms data residual)"
    )
    for a, b, c in ident.confounded:
        lines.append(f"confounded: {a} ~ {b} (corr {c:+.2f})")
    lines.append("")
    lines.append(
        f"objective {result.objective_before:.4g} (before: the start set) ->"
        f" {result.objective_after:.4g} (the best evaluated point)"
    )
    lines.append(f"{'condition':12s} {'segment':8s} {'before':>8s} {'after':>8s}  weight")
    for cond in result.conditions:
        weight = result.condition_weights.get(cond, 1.0)
        for seg, after in result.scores_after[cond].items():
            before = result.scores_before[cond].get(seg, math.nan)
            lines.append(f"{cond:12s} {seg:8s} {before:8.3f} {after:8.3f}  {weight:g}")
    if result.targets_after:
        lines.append("")
        lines.append(f"{'target':16s} quantities before -> after (hinge cost after)")
        for name, measured in result.targets_after.items():
            start = result.targets_before.get(name, {})
            parts = [f"{q} {start.get(q, math.nan):.3g} -> {v:.3g}" for q, v in measured.items()]
            cost = result.target_residuals_after.get(name, math.nan)
            lines.append(f"{name:16s} {', '.join(parts) or 'fell'} ({cost:.3g})")
    if validation:
        lines.append("")
        lines.append(f"{'validation':22s} {'outcome':10s} low-frequency gain (ratio to 1 deg)")
        for row in validation:
            parts = [
                f"{s} {g:.2f}" + (f" ({row.gain_ratio[s]:.2f})" if s in row.gain_ratio else "")
                for s, g in row.low_gain.items()
            ]
            score = "".join(f"  {s}={v:.3f}" for s, v in row.scores.items())
            lines.append(f"{row.condition:22s} {row.outcome:10s} {', '.join(parts)}{score}")
    lines.append("")
    lines.append(f"{result.n_evaluations} parameter points simulated in {result.wall_time_s:.0f} s")
    return "\n".join(lines)


def write_identification(
    result: Identification,
    conditions: Sequence[Condition],
    out_dir: str | Path,
    stem: str,
    validation: Sequence[ValidationRow] = (),
) -> dict[str, Path]:
    """Write the JSON, one Bode PNG per condition and the text table.

    Returns:
        ``{"json": path, "table": path, <condition>: png path, ...}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    for c in conditions:
        curves = {
            f"{seg}, fitted ({result.scores_after[c.name].get(seg, math.nan):.3f})": (
                FrequencyResponse.from_frf(*result.frfs[c.name][seg])
            )
            for seg in c.segments
            if seg in result.frfs[c.name]
        }
        files[c.name] = bode_plot(
            curves,
            reference=[c.reference[s] for s in c.segments],
            path=out / f"{stem}_{c.name}.png",
            title=f"{stem}: {c.name}, joint fit of {len(result.parameters)} parameters",
            gain_unit="deg/deg",
            show_ci=False,
        )
    path = out / f"{stem}_identification.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(identification_dict(result, validation), indent=2) + "\n")
    tmp.replace(path)
    files["json"] = path
    table = out / f"{stem}_identification.txt"
    table.write_text(summary_table(result, validation) + "\n")
    files["table"] = table
    return files


def _finite(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
