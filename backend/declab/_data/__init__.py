"""The files DEC Lab ships inside its package: the dashboard (``frontend/``), the
presets (``experiments/``) and the lessons (``lessons/``).

In a source checkout (an editable install included) they are the checkout's own
folders, so an edit shows at once. A built package (wheel, ``pip install .``, the
Docker image) carries copies under ``declab/_data/<name>/``, made at build time by
the project's ``setup.py``; :func:`shipped_dir` finds whichever applies.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["SHIPPED", "in_checkout", "shipped_dir"]

#: The folders of the source tree that ship inside the package.
SHIPPED = ("experiments", "frontend", "lessons")

_HERE = Path(__file__).resolve().parent
#: The repository root when this file is ``backend/declab/_data/__init__.py`` of a checkout.
_REPO_ROOT = _HERE.parents[2]


def in_checkout() -> bool:
    """Whether this package is imported from a source checkout (not an installed copy)."""
    return (_REPO_ROOT / "pyproject.toml").is_file() and (_REPO_ROOT / "backend").is_dir()


def shipped_dir(name: str) -> Path:
    """The folder ``name`` (one of :data:`SHIPPED`): the checkout's own, else the
    package's copy. The path may not exist (a broken install); callers say so."""
    if name not in SHIPPED:
        raise ValueError(f"not a shipped folder: {name!r} (one of {', '.join(SHIPPED)})")
    if in_checkout():
        return _REPO_ROOT / name
    return _HERE / name
