"""The 3D viewer (viser) and the dashboard's static files.

* :func:`declab.viewer.app.start_viewer`: replay runs in 3D, follow a job,
  launch a run, on its own port beside the API.
* :func:`declab.viewer.mount.mount_frontend`: serve ``frontend/`` (the
  dashboard) from the lab server's FastAPI app at ``/``.

Imports are lazy: ``import declab.viewer`` loads neither viser nor FastAPI.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fastapi import FastAPI

    from declab.viewer.app import ViewerHandle

__all__ = ["mount_frontend", "start_viewer"]


def start_viewer(port: int, api_base_url: str, **kwargs: Any) -> ViewerHandle:
    """Start the 3D viewer (see :func:`declab.viewer.app.start_viewer`)."""
    from declab.viewer.app import start_viewer as _start

    return _start(port, api_base_url, **kwargs)


def mount_frontend(app: FastAPI, **kwargs: Any) -> None:
    """Serve the dashboard at ``/`` (see :func:`declab.viewer.mount.mount_frontend`)."""
    from declab.viewer.mount import mount_frontend as _mount

    _mount(app, **kwargs)
