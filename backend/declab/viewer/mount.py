"""Serve the dashboard (``frontend/``) from the lab server's FastAPI app.

``mount_frontend(app)`` adds, after the API routes:

* ``GET /ui/config.json``: where the 3D viewer and its control endpoint listen
  (ports, so the browser combines them with the host it used), or ``null``;
* ``GET /ui/body-layout``: a body's joints, links and every module's default
  parameters in spec units (the form needs the numbers that ``None`` stands
  for; the allowed ranges it reads from ``/openapi.json``, the spec's schema);
* ``GET /ui/reference-frf``: the shipped human reference FRF (gain, phase per
  segment and frequency), for the Bode plot's reference band;
* ``GET /ui/human-likeness-scale``: a yardstick for the human-likeness score,
  the score of one human condition's group mean against the other's reference
  (eyes open against eyes closed, and the reverse);
* ``POST /ui/viewer-ticket`` and ``/viewer/`` (page and WebSocket): the 3D
  viewer through this server, behind its auth
  (:mod:`declab.server.routes.viewer_proxy`);
* ``index.html`` for the dashboard's own addresses (``/runs``, ``/runs/<id>``,
  ``/compare?runs=a,b``, ``/lessons``, ``/lessons/<id>``), so a shared or
  reloaded link opens the same view (the page reads its address);
* the static files of ``frontend/`` at ``/`` (``index.html`` for ``/``).

It also adds the explanation of every spec field (:mod:`declab.field_docs`) to
``/openapi.json`` as the fields' ``description``: the form shows them on hover
and focus, ``/docs`` shows the same words.

The ``/ui`` reads are data for the dashboard's controls and plots; they
call the library's own functions, so nothing is copied into the frontend.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import FastAPI, HTTPException, Query
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from pydantic import ValidationError

from declab.viewer.defaults import body_layout

__all__ = ["FRONTEND_DIR", "VIEW_PATHS", "human_likeness_scale", "mount_frontend"]

#: ``frontend/`` of a source checkout (``backend/declab/viewer/mount.py`` -> repo root).
FRONTEND_DIR = Path(__file__).resolve().parents[3] / "frontend"

#: The dashboard's views with an address of their own (answered with ``index.html``).
VIEW_PATHS = ("/runs", "/runs/{rest:path}", "/compare", "/lessons", "/lessons/{rest:path}")


def mount_frontend(
    app: FastAPI,
    *,
    directory: Path | str | None = None,
    viewer_port: int | None = None,
    viewer_control_port: int | None = None,
) -> None:
    """Serve the dashboard at ``/`` of ``app`` (call it after the API routers).

    Args:
        app: The lab server's app.
        directory: The folder with ``index.html`` (default :data:`FRONTEND_DIR`).
        viewer_port: Port of the viser viewer, if one runs (``start_viewer``).
        viewer_control_port: Port of its control endpoint (default ``viewer_port + 1``).
    """
    root = Path(directory) if directory is not None else FRONTEND_DIR
    if not (root / "index.html").is_file():
        raise FileNotFoundError(f"no dashboard at {root} (index.html missing)")
    control = viewer_control_port
    if control is None and viewer_port is not None:
        control = viewer_port + 1
    config = {
        "viewer_port": viewer_port,
        "viewer_control_port": control,
        # the same viewer through this server (and its auth): routes/viewer_proxy.py
        "viewer_path": "/viewer/" if viewer_port is not None else None,
    }

    @app.get("/ui/config.json", include_in_schema=False)
    def ui_config() -> dict[str, Any]:
        return config

    @app.get("/ui/body-layout", include_in_schema=False)
    def ui_body_layout(
        chain: Literal["sip", "dip", "humanoid", "n_link"] = "humanoid",
        n_links: Annotated[int, Query(ge=1, le=6)] = 3,
        parameter_set: Literal["human", "paper"] = "human",
    ) -> dict[str, Any]:
        try:
            return body_layout({"chain": chain, "n_links": n_links}, parameter_set)
        except ValidationError as exc:
            raise HTTPException(422, exc.errors(include_url=False)) from None

    @app.get("/ui/reference-frf", include_in_schema=False)
    def ui_reference_frf(vision: Literal["closed", "open"] = "closed") -> dict[str, Any]:
        from declab.analysis.reference import FREIBURG_REFERENCES, load_reference

        segments = {}
        for segment, ref in load_reference(vision=vision).items():
            segments[segment] = {
                "frequency_hz": _finite_list(ref.frequencies),
                "gain": _finite_list(ref.gain),
                "phase_deg": _finite_list(ref.phase_deg),
            }
        return {"name": FREIBURG_REFERENCES[vision][1], "vision": vision, "segments": segments}

    @app.get("/ui/human-likeness-scale", include_in_schema=False)
    def ui_human_likeness_scale() -> dict[str, Any]:
        return human_likeness_scale()

    index = root / "index.html"

    def view(rest: str = "") -> FileResponse:
        # The page itself; the script reads the address and opens that view.
        return FileResponse(index, media_type="text/html", headers={"Cache-Control": "no-cache"})

    for path in VIEW_PATHS:
        app.add_api_route(path, view, methods=["GET"], include_in_schema=False)

    # /ui/viewer-ticket and the /viewer/ proxy, before the static files catch every path.
    from declab.server.routes import viewer_proxy

    app.state.viewer_port = viewer_port
    app.include_router(viewer_proxy.router)
    _describe_spec_fields(app)
    app.mount("/", StaticFiles(directory=root, html=True), name="frontend")


def _describe_spec_fields(app: FastAPI) -> None:
    """Let ``app.openapi()`` add :data:`declab.field_docs.FIELD_DOCS` to the spec's fields."""
    from declab.field_docs import apply_to_openapi

    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = apply_to_openapi(build())
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


@functools.cache
def human_likeness_scale() -> dict[str, Any]:
    """How far apart two human conditions are, in human-likeness units.

    For each vision condition (the reference a trial is scored against), the
    score the *other* condition's Freiburg group mean (1 deg PRTS) gets against
    it, per segment and as the mean of the segments: a run scoring below it is
    closer to the human mean than humans with the other vision condition are.
    """
    import numpy as np

    from declab.analysis.frf import FrequencyResponse
    from declab.analysis.reference import (
        FREIBURG_REFERENCES,
        human_likeness_by_segment,
        load_reference,
    )

    refs = {vision: load_reference(vision=vision) for vision in FREIBURG_REFERENCES}

    def as_frf(ref: Any) -> FrequencyResponse:
        n = ref.frequencies.size
        zero = np.zeros(n)
        return FrequencyResponse(
            frequencies=ref.frequencies,
            frf=ref.frf,
            coherence=np.full(n, np.nan),
            gain_ci=np.zeros((2, n)),
            phase_ci_deg=np.zeros((2, n)),
            n_cycles=0,
            input_power=zero,
            output_power=zero,
            cross_spectrum=zero.astype(complex),
            n_averages=np.zeros(n, dtype=int),
        )

    scales: dict[str, Any] = {}
    for vision, reference in refs.items():
        other = next(v for v in refs if v != vision)
        sims = {segment: as_frf(ref) for segment, ref in refs[other].items()}
        scores = human_likeness_by_segment(sims, reference)
        scales[vision] = {
            "reference": FREIBURG_REFERENCES[vision][1],
            "other": other,
            "other_reference": FREIBURG_REFERENCES[other][1],
            "segments": scores,
            "mean": float(np.mean(list(scores.values()))),
        }
    return {"scales": scales}


def _finite_list(values: Any) -> list[float | None]:
    return [float(v) if math.isfinite(float(v)) else None for v in values]
