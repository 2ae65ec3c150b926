"""Serve the dashboard (``frontend/``) from the lab server's FastAPI app.

``mount_frontend(app)`` adds, after the API routes:

* ``GET /ui/config.json``: where the 3D viewer and its control endpoint listen
  (ports, so the browser combines them with the host it used), or ``null``;
* ``GET /ui/body-layout``: a body's joints, links and every module's default
  parameters in spec units (the form needs the numbers that ``None`` stands
  for; the allowed ranges it reads from ``/openapi.json``, the spec's schema);
* ``GET /ui/reference-frf``: the shipped human reference FRF (gain, phase per
  segment and frequency), for the Bode plot's reference band;
* ``index.html`` for the dashboard's own addresses (``/runs``, ``/runs/<id>``,
  ``/compare?runs=a,b``, ``/lessons``, ``/lessons/<id>``), so a shared or
  reloaded link opens the same view (the page reads its address);
* the static files of ``frontend/`` at ``/`` (``index.html`` for ``/``).

It also adds the explanation of every spec field (:mod:`declab.field_docs`) to
``/openapi.json`` as the fields' ``description``: the form shows them on hover
and focus, ``/docs`` shows the same words.

The three ``/ui`` reads are data for the dashboard's controls and plots; they
call the library's own functions, so nothing is copied into the frontend.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import FastAPI, HTTPException, Query
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from pydantic import ValidationError

from declab.viewer.defaults import body_layout

__all__ = ["FRONTEND_DIR", "VIEW_PATHS", "mount_frontend"]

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
    config = {"viewer_port": viewer_port, "viewer_control_port": control}

    @app.get("/ui/config.json", include_in_schema=False)
    def ui_config() -> dict[str, Any]:
        return config

    @app.get("/ui/body-layout", include_in_schema=False)
    def ui_body_layout(
        chain: Literal["sip", "dip", "humanoid", "n_link"] = "humanoid",
        n_links: Annotated[int, Query(ge=1, le=6)] = 3,
    ) -> dict[str, Any]:
        try:
            return body_layout({"chain": chain, "n_links": n_links})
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

    index = root / "index.html"

    def view(rest: str = "") -> FileResponse:
        # The page itself; the script reads the address and opens that view.
        return FileResponse(index, media_type="text/html", headers={"Cache-Control": "no-cache"})

    for path in VIEW_PATHS:
        app.add_api_route(path, view, methods=["GET"], include_in_schema=False)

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


def _finite_list(values: Any) -> list[float | None]:
    return [float(v) if math.isfinite(float(v)) else None for v in values]
