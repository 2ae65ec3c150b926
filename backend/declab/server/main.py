"""Run the lab server: ``declab serve`` and ``python -m declab.server``."""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported when used: worker processes import this module first
    from declab.server.settings import Settings

__all__ = ["main", "serve", "serve_settings"]


def serve_settings(settings: Settings) -> None:
    """Start the workers and uvicorn for ``settings``; blocks until stopped."""
    import uvicorn

    from declab.server.app import create_app

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s %(message)s")
    viewer = None
    if settings.viewer:
        from declab.viewer.app import start_viewer

        port = settings.viewer_port if settings.viewer_port is not None else settings.port + 1
        viewer = start_viewer(
            port,
            f"http://{_client_host(settings.host)}:{settings.port}",
            host=settings.host,
            control_port=settings.viewer_control_port,
        )
        logging.getLogger(__name__).info(
            "3D viewer on port %d (sync on %d)", viewer.port, viewer.control.port
        )
    ports = (viewer.port, viewer.control.port) if viewer is not None else None
    app = create_app(settings, viewer_ports=ports)
    try:
        uvicorn.run(app, host=settings.host, port=settings.port, log_level="info")
    finally:
        if viewer is not None:
            viewer.stop()


def _client_host(host: str) -> str:
    """Where the viewer reaches the API: loopback when bound to every address."""
    return "127.0.0.1" if host in ("0.0.0.0", "::", "") else host


def serve(
    host: str, port: int, data: str | None, viewer: bool = True, viewer_port: int | None = None
) -> None:
    """Serve on ``host:port`` with data root ``data`` (default: ``storage/``), the
    3D viewer on ``viewer_port`` (default ``port + 1``) unless ``viewer`` is off.

    Other settings come from ``DECLAB_*`` environment variables.
    """
    from declab.server.settings import Settings

    overrides: dict[str, Any] = {"host": host, "port": port, "viewer": viewer}
    if viewer_port is not None:
        overrides["viewer_port"] = viewer_port
    if data is not None:
        overrides["data_root"] = Path(data)
    serve_settings(Settings(**overrides))


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m declab.server [--host H] [--port P] [--data DIR] [--workers N] ...``."""
    parser = argparse.ArgumentParser(prog="python -m declab.server", description=__doc__)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--data", help="data root (database and run files)")
    parser.add_argument("--workers", type=int, help="local worker processes")
    parser.add_argument("--dask-scheduler", help="run jobs on this Dask scheduler")
    parser.add_argument("--auth", choices=["auto", "on", "off"])
    parser.add_argument("--viewer-port", type=int, help="3D viewer port (default: port + 1)")
    parser.add_argument("--viewer-control-port", type=int, help="default: viewer port + 1")
    parser.add_argument("--no-viewer", action="store_true", help="do not start the 3D viewer")
    args = parser.parse_args(argv)
    from declab.server.settings import Settings

    overrides: dict[str, Any] = {"host": args.host, "port": args.port}
    if args.data:
        overrides["data_root"] = Path(args.data)
    if args.workers is not None:
        overrides["workers"] = args.workers
    if args.dask_scheduler:
        overrides["dask_scheduler"] = args.dask_scheduler
    if args.auth:
        overrides["auth"] = args.auth
    if args.viewer_port is not None:
        overrides["viewer_port"] = args.viewer_port
    if args.viewer_control_port is not None:
        overrides["viewer_control_port"] = args.viewer_control_port
    overrides["viewer"] = not args.no_viewer
    serve_settings(Settings(**overrides))
