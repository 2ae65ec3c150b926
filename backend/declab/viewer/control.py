"""The viewer's control endpoint: how the dashboard and the 3D view stay in sync.

A tiny JSON-over-HTTP server (standard library only) beside the viser port:

* ``GET /state``: what the viewer shows (runs, time, playing, speed, live job,
  a status line). The dashboard polls it to move its plot cursor while the
  viewer plays.
* ``POST /state`` with any of ``runs`` (a list of run ids: the first is drawn
  solid, the rest as ghosts), ``time`` (s), ``playing``, ``speed``,
  ``live_job`` (a job id to follow): the dashboard sets the viewer's time when
  its cursor moves, and chooses the runs.
* ``GET /health``.

Answers carry ``Access-Control-Allow-Origin: *`` because the dashboard is
served from another port (another origin) than this endpoint; it only steers
a view, it reads and writes no data.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

__all__ = ["MAX_BODY_BYTES", "ControlServer"]

#: Largest request body accepted (a state update is a few hundred bytes).
MAX_BODY_BYTES = 64 * 1024

GetState = Callable[[], dict[str, Any]]
SetState = Callable[[dict[str, Any]], dict[str, Any]]


class ControlServer:
    """Serve ``get_state`` / ``set_state`` on ``host:port`` (0: any free port) in a thread.

    ``set_state`` raises ``ValueError`` for a bad request; that becomes a 422
    with ``{"detail": message}``.
    """

    def __init__(self, host: str, port: int, get_state: GetState, set_state: SetState) -> None:
        handler = _handler(get_state, set_state)
        self.httpd = ThreadingHTTPServer((host, port), handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(
            target=self.httpd.serve_forever, name="declab-viewer-control", daemon=True
        )

    @property
    def port(self) -> int:
        """The bound port."""
        return int(self.httpd.server_address[1])

    def start(self) -> None:
        """Start serving in a daemon thread."""
        self.thread.start()

    def stop(self) -> None:
        """Stop serving and close the socket."""
        self.httpd.shutdown()
        self.httpd.server_close()


def _handler(get_state: GetState, set_state: SetState) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        server_version = "declab-viewer"

        def log_message(self, format: str, *args: Any) -> None:
            pass  # a poll every 250 ms would flood the log

        def _send(self, status: int, payload: Any) -> None:
            body = json.dumps(payload).encode()
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self._cors()
            self.end_headers()
            self.wfile.write(body)

        def _cors(self) -> None:
            self.send_header("Access-Control-Allow-Origin", "*")
            self.send_header("Access-Control-Allow-Methods", "GET, POST, OPTIONS")
            self.send_header("Access-Control-Allow-Headers", "Content-Type")

        def do_OPTIONS(self) -> None:
            self.send_response(204)
            self._cors()
            self.send_header("Content-Length", "0")
            self.end_headers()

        def do_GET(self) -> None:
            path = self.path.partition("?")[0]
            if path == "/state":
                self._send(200, get_state())
            elif path == "/health":
                self._send(200, {"status": "ok"})
            else:
                self._send(404, {"detail": f"no such path {path}"})

        def do_POST(self) -> None:
            if self.path.partition("?")[0] != "/state":
                self._send(404, {"detail": "POST /state only"})
                return
            try:
                length = int(self.headers.get("Content-Length") or 0)
            except ValueError:
                self._send(400, {"detail": "invalid Content-Length"})
                return
            if length > MAX_BODY_BYTES:
                self._send(413, {"detail": f"at most {MAX_BODY_BYTES} bytes"})
                return
            try:
                update = json.loads(self.rfile.read(length) or b"{}")
                if not isinstance(update, dict):
                    raise ValueError("the body must be a JSON object")
                self._send(200, set_state(update))
            except ValueError as exc:  # includes JSONDecodeError
                self._send(422, {"detail": str(exc)})

    return Handler
