"""``/api/compare``: several runs' traces on one time grid, and how their parameters differ."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, status

from declab.server.deps import CurrentUser, LabDep, error_responses, invalid, not_found
from declab.server.schemas import CompareRequest, CompareResponse, ParameterDiff
from declab.server.traces import common_grid, diff_parameters, json_values, resample, unknown
from declab.store.runs import DamagedRunError, StoreError

__all__ = ["router"]

router = APIRouter(tags=["runs"], responses=error_responses(400, 401, 404, 413, 429, 500))


@router.post("/compare", response_model=CompareResponse)
def compare_runs(body: CompareRequest, lab: LabDep, _principal: CurrentUser) -> CompareResponse:
    """Resample the chosen columns of every run onto a common grid (linear
    interpolation over the span all runs cover) and diff their flattened specs."""
    values = body.max_points * len(body.columns) * len(body.run_ids)
    if values > lab.settings.max_trace_points:
        raise invalid(
            ("body", "max_points"),
            f"{values} values requested (max_points x columns x runs); this server's limit "
            f"max_trace_points is {lab.settings.max_trace_points}",
            body.max_points,
        )
    records = lab.catalog.get_many(body.run_ids)
    missing = [r for r in body.run_ids if r not in records]
    if missing:
        raise not_found(f"runs {missing}")
    columns = [c for c in dict.fromkeys(body.columns) if c != "time"]
    if not columns:
        raise invalid(("body", "columns"), "name at least one column besides time")
    frames = {}
    for run_id in body.run_ids:
        path = records[run_id].path
        try:
            absent = unknown(columns, lab.store.columns(path))
            if absent:
                raise invalid(("body", "columns"), f"run {run_id} has no columns {absent}")
            frames[run_id] = lab.store.read_frame(
                path, ["time", *columns], checksum=records[run_id].checksum
            )
        except DamagedRunError:
            raise
        except StoreError as exc:
            raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
    empty = [r for r, f in frames.items() if f.empty]
    if empty:
        raise invalid(("body", "run_ids"), f"runs {empty} have no samples")
    grid = common_grid([f["time"].to_numpy() for f in frames.values()], body.max_points)
    runs = {
        run_id: {
            c: json_values(resample(f["time"].to_numpy(), f[c].to_numpy(), grid)) for c in columns
        }
        for run_id, f in frames.items()
    }
    differing, n_common = diff_parameters({r: records[r].params for r in body.run_ids})
    return CompareResponse(
        time=grid.tolist(),
        columns=columns,
        runs=runs,
        outcomes={r: records[r].outcome for r in body.run_ids},
        parameters=ParameterDiff(differing=differing, n_common=n_common),
    )
