"""Run the lab server: ``declab serve`` and ``python -m declab.server``."""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from declab.server.settings import Settings

__all__ = ["main", "serve", "serve_settings"]


def serve_settings(settings: Settings) -> None:
    """Start the workers and uvicorn for ``settings``; blocks until stopped."""
    import uvicorn

    from declab.server.app import create_app

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s %(message)s")
    app = create_app(settings)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="info")


def serve(host: str, port: int, data: str | None) -> None:
    """Serve on ``host:port`` with data root ``data`` (default: ``storage/``).

    Other settings come from ``DECLAB_*`` environment variables.
    """
    overrides: dict[str, Any] = {"host": host, "port": port}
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
    args = parser.parse_args(argv)
    overrides: dict[str, Any] = {"host": args.host, "port": args.port}
    if args.data:
        overrides["data_root"] = Path(args.data)
    if args.workers is not None:
        overrides["workers"] = args.workers
    if args.dask_scheduler:
        overrides["dask_scheduler"] = args.dask_scheduler
    if args.auth:
        overrides["auth"] = args.auth
    serve_settings(Settings(**overrides))
