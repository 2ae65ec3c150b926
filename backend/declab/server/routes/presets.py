"""``/api/presets``: the experiment presets shipped in ``experiments/``."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, status

from declab.server.deps import CurrentUser, LabDep, error_responses, not_found
from declab.server.presets import PRESET_NAME_PATTERN
from declab.server.schemas import PresetError, PresetList, PresetSummary
from declab.spec import ExperimentSpec

__all__ = ["router"]

router = APIRouter(tags=["presets"], responses=error_responses(401, 404, 429))


@router.get("/presets", response_model=PresetList)
def list_presets(lab: LabDep, _principal: CurrentUser) -> PresetList:
    """Every preset; files that fail to load are listed under ``errors``."""
    items, errors = [], []
    for name in lab.presets.listing():
        try:
            spec = lab.presets.load(name)
        except Exception as exc:  # a broken file is shown, not hidden
            errors.append(PresetError(name=name, error=str(exc)))
            continue
        if spec is not None:
            items.append(
                PresetSummary(
                    name=name,
                    protocol=spec.protocol,
                    description=spec.description,
                    duration_s=spec.duration_s,
                    tags=list(spec.tags),
                )
            )
    return PresetList(items=items, errors=errors)


@router.get("/presets/{name}", response_model=ExperimentSpec)
def get_preset(
    name: Annotated[str, Path(pattern=PRESET_NAME_PATTERN)], lab: LabDep, _principal: CurrentUser
) -> dict[str, Any]:
    """A preset's full spec (ready to submit to ``POST /api/runs``)."""
    try:
        spec = lab.presets.load(name)
    except Exception as exc:
        raise HTTPException(
            status.HTTP_500_INTERNAL_SERVER_ERROR, f"preset {name!r} does not load: {exc}"
        ) from None
    if spec is None:
        raise not_found(f"preset {name!r}")
    return spec.model_dump(mode="json")
