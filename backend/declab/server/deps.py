"""FastAPI dependencies: the lab, the calling user, and HTTP-shaped errors."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from declab.server.auth import Principal
from declab.server.lab import Lab

__all__ = [
    "CurrentUser",
    "LabDep",
    "RawBody",
    "error_responses",
    "forbid_unless_owner",
    "get_lab",
    "get_principal",
    "invalid",
    "not_found",
    "raw_body",
]

LOCAL_USER = "local"

_bearer = HTTPBearer(auto_error=False, description="an API key: `Authorization: Bearer dl_...`")


def get_lab(request: Request) -> Lab:
    """The lab this app serves."""
    lab: Lab = request.app.state.lab
    return lab


LabDep = Annotated[Lab, Depends(get_lab)]


def get_principal(
    lab: LabDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> Principal:
    """Who is calling. With auth off, everyone is the local (admin) user."""
    if not lab.settings.auth_enabled:
        return Principal(LOCAL_USER, admin=True)
    if credentials is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "an API key is required (Authorization: Bearer <key>)",
            headers={"WWW-Authenticate": "Bearer"},
        )
    user = lab.keys.verify(credentials.credentials)
    if user is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "invalid or revoked API key",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return Principal(user)


CurrentUser = Annotated[Principal, Depends(get_principal)]


def forbid_unless_owner(principal: Principal, owner: str, what: str) -> None:
    """403 unless the caller owns the thing (or is an admin)."""
    if not principal.may_modify(owner):
        raise HTTPException(
            status.HTTP_403_FORBIDDEN, f"{what} belongs to {owner!r}, not to {principal.user!r}"
        )


def not_found(what: str) -> HTTPException:
    """A 404 naming what is missing."""
    return HTTPException(status.HTTP_404_NOT_FOUND, f"{what} not found")


def invalid(
    loc: Sequence[str | int], message: str, value: Any = None, allowed: str | None = None
) -> RequestValidationError:
    """A 422 in FastAPI's usual shape, naming the field (and what it allows)."""
    error: dict[str, Any] = {"type": "value_error", "loc": tuple(loc), "msg": message}
    error["input"] = value
    if allowed is not None:
        error["allowed"] = allowed
    return RequestValidationError([error])


async def raw_body(request: Request) -> bytes:
    """The request body as sent (cached by Starlette, so FastAPI parses the same bytes)."""
    return await request.body()


#: The raw JSON body, for strict re-validation beside FastAPI's own parsing.
RawBody = Annotated[bytes, Depends(raw_body)]

_ERROR_TEXT = {
    400: "the request cannot be read (not UTF-8, a bad header)",
    401: "an API key is missing or invalid",
    403: "the caller does not own the resource",
    404: "the resource does not exist",
    409: "the resource is in a state that does not allow this",
    413: "the request body is larger than max_request_bytes",
    429: "too many failed authentications from this address; retry later",
    500: "a stored run is damaged (the answer names the run)",
    507: "the server's disk is full; nothing was queued or written",
}


def error_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` documenting the error answers of a route
    (``{"detail": "..."}``; 422 is FastAPI's own validation error shape)."""
    from declab.server.schemas import ErrorMessage

    return {
        code: {"model": ErrorMessage, "description": _ERROR_TEXT[code]}
        for code in codes
        if code != 422
    }
