"""The client's exceptions: one base class, one subclass per thing a caller handles.

Messages carry what the server said (for a 422, every field it named and why),
never the API key: requests are described by method and path only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = [
    "FieldError",
    "JobCancelledError",
    "JobFailedError",
    "LabAuthError",
    "LabConnectionError",
    "LabError",
    "LabHTTPError",
    "LabNotFoundError",
    "LabValidationError",
    "WaitTimeoutError",
]


class LabError(Exception):
    """Anything the lab client raises."""


class LabConnectionError(LabError):
    """The server could not be reached (after the client's retries with back-off)."""


class LabHTTPError(LabError):
    """The server answered with an error status.

    Attributes:
        status_code: The HTTP status.
        detail: The server's ``detail`` (a text, or FastAPI's list of field errors).
        method: The request method.
        path: The request path (no query, no headers).
    """

    def __init__(self, status_code: int, detail: Any, method: str, path: str) -> None:
        self.status_code = status_code
        self.detail = detail
        self.method = method
        self.path = path
        super().__init__(f"{method} {path}: HTTP {status_code}: {self._describe()}")

    def _describe(self) -> str:
        return str(self.detail)


class LabAuthError(LabHTTPError):
    """401 (no, wrong or revoked API key) or 403 (someone else's run, job or sweep)."""


class LabNotFoundError(LabHTTPError):
    """404: no such run, job, sweep or preset."""


class FieldError:
    """One field-level error of a 422: where (``loc``), why (``msg``) and, where
    the server says, what the field allows (``allowed``)."""

    __slots__ = ("allowed", "loc", "msg")

    def __init__(self, loc: Sequence[str | int], msg: str, allowed: str | None = None) -> None:
        self.loc = tuple(loc)
        self.msg = msg
        self.allowed = allowed

    @property
    def field(self) -> str:
        """The dotted field path (``body.``, ``query.`` prefixes kept:
        ``body.stimuli.0.amplitude_deg``)."""
        return ".".join(str(p) for p in self.loc)

    def __repr__(self) -> str:
        return f"FieldError({self.field!r}, {self.msg!r})"

    def __str__(self) -> str:
        allowed = f" (allowed: {self.allowed})" if self.allowed else ""
        return f"{self.field}: {self.msg}{allowed}"


class LabValidationError(LabHTTPError):
    """422: the server refused a spec, sweep or query; :attr:`errors` names each field.

    ``str(exc)`` lists every ``field: message`` (the echoed input is left out:
    a whole spec is noise in a traceback).
    """

    def __init__(self, status_code: int, detail: Any, method: str, path: str) -> None:
        self.errors = _field_errors(detail)
        super().__init__(status_code, detail, method, path)

    @property
    def fields(self) -> list[str]:
        """The dotted paths of the fields the server named."""
        return [e.field for e in self.errors]

    def _describe(self) -> str:
        if not self.errors:
            return str(self.detail)
        return "; ".join(str(e) for e in self.errors)


class JobFailedError(LabError):
    """The job ended ``failed`` on the server; :attr:`error` is the server's error text."""

    def __init__(self, job_id: str, error: str | None) -> None:
        self.job_id = job_id
        self.error = error or ""
        first = self.error.strip().splitlines()[0] if self.error.strip() else "no error text"
        super().__init__(f"job {job_id} failed on the server: {first}")


class JobCancelledError(LabError):
    """The job was cancelled, so it has no trial."""

    def __init__(self, job_id: str) -> None:
        self.job_id = job_id
        super().__init__(f"job {job_id} was cancelled")


class WaitTimeoutError(LabError, TimeoutError):
    """``wait(timeout=...)`` ran out before the job or sweep ended (it keeps running)."""


def _field_errors(detail: Any) -> list[FieldError]:
    """FastAPI's ``[{"loc": [...], "msg": ...}, ...]`` as :class:`FieldError` s."""
    if not isinstance(detail, list):
        return []
    out = []
    for item in detail:
        if isinstance(item, Mapping):
            loc = item.get("loc") or ()
            allowed = item.get("allowed")
            out.append(
                FieldError(
                    [p if isinstance(p, int) else str(p) for p in loc],
                    str(item.get("msg", "")),
                    None if allowed is None else str(allowed),
                )
            )
    return out
