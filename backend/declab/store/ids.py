"""Run identifiers: one pattern, checked before an id goes anywhere near a path.

A run id is ``run_`` plus 32 lowercase hex digits. Because every id that reaches
the store has matched this pattern, a run id can never smuggle ``..`` or ``/``
into a file path.
"""

from __future__ import annotations

import re

__all__ = ["RUN_ID_PATTERN", "InvalidIdError", "validate_run_id"]

#: The only shape a run id may have (also used in the REST API's path parameters).
RUN_ID_PATTERN = r"^run_[0-9a-f]{32}$"

_RUN_ID = re.compile(RUN_ID_PATTERN)


class InvalidIdError(ValueError):
    """An identifier does not match its pattern."""


def validate_run_id(run_id: str) -> str:
    """Return ``run_id`` if it matches :data:`RUN_ID_PATTERN`, else raise InvalidIdError."""
    if not isinstance(run_id, str) or not _RUN_ID.fullmatch(run_id):
        raise InvalidIdError(f"run_id = {run_id!r} is invalid: must match {RUN_ID_PATTERN}")
    return run_id
