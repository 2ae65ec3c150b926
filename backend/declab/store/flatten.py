"""Flatten a nested spec into dotted keys (``controller.modules.ankle.kp_mgh``).

The catalog stores every run's parameters flat so that they can be filtered by
range and diffed between runs; sweeps address spec fields by the same paths.
List items are addressed by index (``stimuli.0.amplitude_deg``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["Scalar", "flatten"]

Scalar = str | int | float | bool | None


def flatten(tree: Mapping[str, Any], *, keep_none: bool = False) -> dict[str, Scalar]:
    """Flatten nested dicts and lists of JSON values into ``{dotted.key: scalar}``.

    ``None`` leaves (unset overrides) are dropped unless ``keep_none``; empty
    containers vanish, since they carry no parameter.
    """
    out: dict[str, Scalar] = {}
    _walk(tree, "", out, keep_none)
    return out


def _walk(node: Any, prefix: str, out: dict[str, Scalar], keep_none: bool) -> None:
    if isinstance(node, Mapping):
        for key, value in node.items():
            _walk(value, f"{prefix}{key}.", out, keep_none)
        return
    if isinstance(node, list | tuple):
        for i, value in enumerate(node):
            _walk(value, f"{prefix}{i}.", out, keep_none)
        return
    key = prefix[:-1]
    if node is None and not keep_none:
        return
    if not isinstance(node, str | int | float | bool) and node is not None:
        raise TypeError(f"{key}: cannot flatten a value of type {type(node).__name__}")
    out[key] = node
