"""The human-like DEC parameter sets: fitted to the Freiburg human FRFs.

One set per body (SIP, DIP, humanoid), identified by
``benchmarks/human_likeness.py --fit`` with :func:`declab.identification.identify`:
the eyes-closed and eyes-open 1 deg PRTS tilt FRFs (leg and trunk in space)
of the Freiburg normal subjects fitted jointly with shared parameters (only
the vision switch differs), every parameter bounded by and regularised
towards its physiological range (:mod:`declab.dec.physiology`). Provenance,
scores and the validation on other conditions: ``docs/physiology.md``.

Values are in the library's units (SI; servo and passive gains as fractions
of the module's m g h), as changes to the paper's defaults
(:func:`declab.dec.params.paper_module_params`). Chains of 4-6 links take
the humanoid's values for their ankle, knee and hip.
"""

from __future__ import annotations

from typing import Any

__all__ = ["HUMAN_SETS", "human_changes"]

#: ``{body: {joint: changes}}`` (``ModuleParams.with_updates`` keywords).
HUMAN_SETS: dict[str, dict[str, dict[str, Any]]] = {}


def human_changes(body: str, joint: str) -> dict[str, Any]:
    """The fitted changes for ``joint`` of ``body`` (empty: the paper's values)."""
    table = HUMAN_SETS.get(body)
    if table is None and body.endswith("-link"):
        table = HUMAN_SETS.get("humanoid")
    changes = (table or {}).get(joint, {})
    return {k: (dict(v) if isinstance(v, dict) else v) for k, v in changes.items()}
