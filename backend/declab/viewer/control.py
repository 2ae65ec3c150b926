"""The viewer's control endpoint: how the dashboard and the 3D view stay in sync.

A tiny JSON-over-HTTP server (standard library only) beside the viser port:

* ``GET /state``: what the viewer shows (runs, time, playing, speed, live job,
  a status line). The dashboard polls it to move its plot cursor while the
  viewer plays.
* ``POST /state`` with any of ``runs`` (a list of run ids: the first is drawn
  solid, the rest as ghosts), ``time`` (s), ``playing``, ``speed``,
  ``live_job`` (a job id to follow): the dashboard sets the viewer's time when
  its cursor moves, and chooses the runs.
* ``GET /health`` (no key needed).

When the lab requires API keys, ``/state`` does too: the dashboard sends its
user's key as ``Authorization: Bearer <key>`` (never in the URL: a key in the
query is refused with 400), the viewer loads runs with that key, and a state
answer lists only the runs that key may read. A missing or refused key is
401, too many refused keys from one address 429.

Answers carry ``Access-Control-Allow-Origin: *`` because the dashboard is
served from another port (another origin) than this endpoint; no cookies are
used, so another site's page gets nothing without the user's key.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import parse_qsl

from declab.server.auth import looks_like_key

__all__ = ["MAX_BODY_BYTES", "AccessDeniedError", "Caller", "ControlServer"]

#: Largest request body accepted (a state update is a few hundred bytes).
MAX_BODY_BYTES = 64 * 1024


@dataclass(frozen=True)
class Caller:
    """Who sent a control request: the bearer key it carried, and its address."""

    key: str | None
    address: str


class AccessDeniedError(Exception):
    """A control request the caller's key does not allow (401, 403, 429 or 503)."""

    def __init__(self, status: int, detail: str, retry_after: float | None = None) -> None:
        super().__init__(detail)
        self.status = status
        self.detail = detail
        self.retry_after = retry_after


GetState = Callable[[Caller], dict[str, Any]]
SetState = Callable[[dict[str, Any], Caller], dict[str, Any]]
_KEY_PARAMS = frozenset({"api_key", "apikey", "token", "access_token", "authorization", "key"})


class ControlServer:
    """Serve ``get_state`` / ``set_state`` on ``host:port`` (0: any free port) in a thread.

    Both get the :class:`Caller` (its bearer key and address). ``set_state``
    raises ``ValueError`` for a bad request (422 with ``{"detail": message}``);
    either raises :class:`AccessDeniedError` for a key that does not allow it.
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

        def _send(self, status: int, payload: Any, headers: dict[str, str] | None = None) -> None:
            body = json.dumps(payload).encode()
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            for name, value in (headers or {}).items():
                self.send_header(name, value)
            self._cors()
            self.end_headers()
            self.wfile.write(body)

        def _cors(self) -> None:
            self.send_header("Access-Control-Allow-Origin", "*")
            self.send_header("Access-Control-Allow-Methods", "GET, POST, OPTIONS")
            self.send_header("Access-Control-Allow-Headers", "Content-Type, Authorization")

        def _caller(self) -> Caller | None:
            """The request's caller, or ``None`` after answering 400 for a key in the URL."""
            query = self.path.partition("?")[2]
            for name, value in parse_qsl(query, keep_blank_values=True):
                if name.lower() in _KEY_PARAMS or looks_like_key(value):
                    self._send(
                        400,
                        {
                            "detail": f"query parameter {name!r}: API keys are not accepted in "
                            "URLs; send the header Authorization: Bearer <key>"
                        },
                    )
                    return None
            header = self.headers.get("Authorization") or ""
            scheme, _, token = header.partition(" ")
            key = token.strip() if scheme.lower() == "bearer" and token.strip() else None
            return Caller(key=key, address=str(self.client_address[0]))

        def _denied(self, exc: AccessDeniedError) -> None:
            headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else {}
            if exc.retry_after is not None:
                headers["Retry-After"] = str(max(1, int(exc.retry_after)))
            self._send(exc.status, {"detail": exc.detail}, headers)

        def do_OPTIONS(self) -> None:
            self.send_response(204)
            self._cors()
            self.send_header("Content-Length", "0")
            self.end_headers()

        def do_GET(self) -> None:
            path = self.path.partition("?")[0]
            if path == "/state":
                caller = self._caller()
                if caller is None:
                    return
                try:
                    self._send(200, get_state(caller))
                except AccessDeniedError as exc:
                    self._denied(exc)
            elif path == "/health":
                self._send(200, {"status": "ok"})
            else:
                self._send(404, {"detail": f"no such path {path}"})

        def do_POST(self) -> None:
            if self.path.partition("?")[0] != "/state":
                self._send(404, {"detail": "POST /state only"})
                return
            caller = self._caller()
            if caller is None:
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
                self._send(200, set_state(update, caller))
            except AccessDeniedError as exc:
                self._denied(exc)
            except ValueError as exc:  # includes JSONDecodeError
                self._send(422, {"detail": str(exc)})

    return Handler
