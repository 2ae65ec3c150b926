"""The FastAPI application: the API routers, the body size limit, and the lab's
lifecycle (recover and start workers at start-up, stop them at shutdown)."""

from __future__ import annotations

import sqlite3
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError

from declab.server.lab import Lab
from declab.server.limits import BodySizeLimit
from declab.server.routes import api_router
from declab.server.settings import Settings
from declab.server.validation import (
    JsonGuard,
    damaged_run_handler,
    disk_full_handler,
    store_error_handler,
    validation_error_handler,
)
from declab.store.catalog import DamagedRowError
from declab.store.runs import DamagedRunError, StoreError
from declab.version import __version__

__all__ = ["create_app"]

DESCRIPTION = """\
The DEC Lab server: queue posture-control trials and sweeps, follow their
progress, and search, read and compare the recorded runs.

Every run is a Parquet file in the run store and a row in the catalog.
"""


def create_app(
    settings: Settings | None = None,
    *,
    lab: Lab | None = None,
    viewer_ports: tuple[int, int] | None = None,
) -> FastAPI:
    """Build the app for ``settings`` (default: ``Settings()`` from the environment).

    ``lab`` injects a prepared :class:`Lab` (tests: another job function or
    backend). The workers start when the app starts (its lifespan) and stop
    with it. The dashboard is served at ``/`` when ``settings.frontend_dir``
    holds it; ``viewer_ports`` (viewer, its sync endpoint) tell it where the
    3D viewer listens.
    """
    settings = settings or (lab.settings if lab is not None else Settings())
    the_lab = lab or Lab.open(settings)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        the_lab.start()
        try:
            yield
        finally:
            the_lab.stop()

    app = FastAPI(
        title="DEC Lab",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        docs_url="/docs",
        openapi_url="/openapi.json",
    )
    app.state.lab = the_lab
    app.include_router(api_router)
    app.add_exception_handler(RequestValidationError, validation_error_handler)
    app.add_exception_handler(DamagedRunError, damaged_run_handler)
    app.add_exception_handler(DamagedRowError, damaged_run_handler)
    app.add_exception_handler(StoreError, store_error_handler)
    app.add_exception_handler(OSError, disk_full_handler)
    app.add_exception_handler(sqlite3.OperationalError, disk_full_handler)
    # Starlette runs the last added middleware first: the size limit, then the JSON guard.
    app.add_middleware(JsonGuard)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_request_bytes)
    if (settings.frontend_dir / "index.html").is_file():
        from declab.viewer.mount import mount_frontend

        viewer, control = viewer_ports or (None, None)
        mount_frontend(
            app, directory=settings.frontend_dir, viewer_port=viewer, viewer_control_port=control
        )
    return app
