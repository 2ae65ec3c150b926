"""The REST API's routers, one module per resource, all under ``/api``.

Routes validate, enqueue and read; they never simulate.
"""

from fastapi import APIRouter

from declab.server.routes import (
    compare,
    health,
    jobs,
    lessons,
    live,
    presets,
    preview,
    runs,
    sweeps,
)

__all__ = ["api_router"]

api_router = APIRouter(prefix="/api")
for module in (runs, preview, jobs, sweeps, compare, presets, lessons, health, live):
    api_router.include_router(module.router)
