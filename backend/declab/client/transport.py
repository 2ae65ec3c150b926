"""HTTP to the lab server: the API key, timeouts, retries with back-off, error mapping.

Retries: a request that could not reach the server (connection refused or
reset, a timeout) or that got 502/503/504 is sent again after 0.25 s, 0.5 s,
1 s, ... (at most 5 s apart, or the server's ``Retry-After``) until
``retry_s`` seconds have passed, so a client waiting on a job rides out a
server restart. Requests that create something (``POST /api/runs``,
``/api/sweeps``) are only re-sent when they provably never arrived (the
connection was not made) or were refused with 503, so a retry never queues a
run twice.

The API key lives in an :class:`ApiKey`, whose ``repr`` and ``str`` hide it,
and is added to each request by an ``httpx.Auth`` hook, so it is in no
client default headers, error message or log line.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Generator, Mapping
from typing import Any

import httpx

from declab.client.errors import (
    LabAuthError,
    LabConnectionError,
    LabHTTPError,
    LabNotFoundError,
    LabValidationError,
)

__all__ = ["ApiKey", "Transport"]

log = logging.getLogger("declab.client")

#: Statuses that mean "not now": the request is sent again after a pause.
RETRY_STATUSES = frozenset({502, 503, 504})
#: First and longest pause between retries, s.
BACKOFF_FIRST_S = 0.25
BACKOFF_MAX_S = 5.0


class ApiKey:
    """An API key that never shows itself (``repr``/``str`` print ``ApiKey(***)``)."""

    __slots__ = ("_value",)

    def __init__(self, value: str) -> None:
        self._value = value

    def reveal(self) -> str:
        """The key itself, for the ``Authorization`` header only."""
        return self._value

    def __repr__(self) -> str:
        return "ApiKey(***)"

    __str__ = __repr__

    def __reduce__(self) -> Any:
        raise TypeError("an API key is not pickled; pass it again in the other process")


class _Bearer(httpx.Auth):
    """Adds ``Authorization: Bearer <key>`` to every request."""

    def __init__(self, key: ApiKey) -> None:
        self._key = key

    def auth_flow(self, request: httpx.Request) -> Generator[httpx.Request, httpx.Response, None]:
        request.headers["Authorization"] = f"Bearer {self._key.reveal()}"
        yield request


def display_url(url: str) -> str:
    """``url`` without user name or password (safe to print)."""
    return str(httpx.URL(url).copy_with(username=None, password=None))


class Transport:
    """One ``httpx.Client`` to one server, with retries and typed errors.

    Args:
        url: The server's base URL (``http://host:8000``; a trailing ``/api``
            is tolerated).
        api_key: The key, or ``None`` for a server without auth.
        timeout: Seconds for each read/write of one request (connecting: at
            most 5 s).
        retry_s: How long one request keeps being retried, s.
        transport: An ``httpx`` transport to use instead of the network (tests).
    """

    def __init__(
        self,
        url: str,
        api_key: ApiKey | None,
        *,
        timeout: float = 30.0,
        retry_s: float = 60.0,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        base = url.rstrip("/")
        base = base.removesuffix("/api")
        self.url = display_url(base)
        self.retry_s = retry_s
        self._client = httpx.Client(
            base_url=base,
            auth=_Bearer(api_key) if api_key is not None else None,
            timeout=httpx.Timeout(timeout, connect=min(timeout, 5.0)),
            transport=transport,
            headers={"User-Agent": "declab-client"},
        )

    def close(self) -> None:
        """Close the connection pool."""
        self._client.close()

    def request(
        self,
        method: str,
        path: str,
        *,
        params: Mapping[str, Any] | list[tuple[str, Any]] | None = None,
        json: Any = None,
        creates: bool = False,
    ) -> httpx.Response:
        """Send one request; return the 2xx response.

        Args:
            method: ``GET``, ``POST``, ``DELETE``.
            path: The API path (``/api/runs``).
            params: Query parameters.
            json: The JSON body.
            creates: The request creates something (a run, a sweep): re-send
                it only when it cannot have arrived.

        Raises:
            LabConnectionError: Still unreachable after ``retry_s`` seconds.
            LabValidationError: 422, with the fields the server named.
            LabAuthError: 401 or 403.
            LabNotFoundError: 404.
            LabHTTPError: Any other error status.
        """
        started = time.monotonic()
        pause = BACKOFF_FIRST_S
        attempt = 0
        while True:
            attempt += 1
            try:
                response = self._client.request(method, path, params=params, json=json)
            except httpx.TransportError as exc:
                never_arrived = isinstance(exc, httpx.ConnectError | httpx.ConnectTimeout)
                reason = f"{type(exc).__name__}: {exc}"
                if creates and not never_arrived:
                    raise LabConnectionError(
                        f"{method} {path}: the connection to {self.url} broke after the "
                        f"request was sent ({reason}); not re-sent, so that nothing is "
                        "queued twice: check the server's jobs"
                    ) from None
            else:
                status = response.status_code
                if status < 400:
                    return response
                if status not in RETRY_STATUSES or (creates and status != 503):
                    raise error_for(response, method, path)
                reason = f"HTTP {status}"
                pause = max(pause, _retry_after(response))
            waited = time.monotonic() - started
            if waited + pause > self.retry_s:
                raise LabConnectionError(
                    f"{method} {path}: no answer from {self.url} after {attempt} attempts "
                    f"in {waited:.1f} s ({reason})"
                )
            log.warning(
                "%s %s: %s; retrying in %.2f s (attempt %d)", method, path, reason, pause, attempt
            )
            time.sleep(pause)
            pause = min(pause * 2, BACKOFF_MAX_S)


def _retry_after(response: httpx.Response) -> float:
    """The server's ``Retry-After`` in seconds (0 if absent; at most the longest pause)."""
    try:
        return min(float(response.headers.get("retry-after", 0)), BACKOFF_MAX_S)
    except ValueError:
        return 0.0


def error_for(response: httpx.Response, method: str, path: str) -> LabHTTPError:
    """The typed exception for an error response (the server's ``detail`` inside)."""
    try:
        body = response.json()
        detail = body.get("detail", body) if isinstance(body, dict) else body
    except ValueError:
        detail = response.text[:2000] or response.reason_phrase
    status = response.status_code
    cls: type[LabHTTPError] = LabHTTPError
    if status == 422:
        cls = LabValidationError
    elif status in (401, 403):
        cls = LabAuthError
    elif status == 404:
        cls = LabNotFoundError
    return cls(status, detail, method, path)
