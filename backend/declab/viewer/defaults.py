"""What the controls show before anyone touches them: a body's joints and each
DEC module's defaults, in the spec's edge units.

The spec leaves a module parameter ``None`` to mean "the library default"; a
form needs the number itself. This reads it from :mod:`declab.dec.params`
(the one place the defaults live) and converts it with :mod:`declab.units`.
(The allowed ranges the form reads from the spec's schema, ``/openapi.json``.)
"""

from __future__ import annotations

from typing import Any

from declab.dec.params import ESTIMATES, EstimateParams, default_module_params
from declab.spec import BodySpec
from declab.units import to_deg

__all__ = ["body_layout", "module_defaults"]

_N_LINKS = {"sip": 1, "dip": 2, "humanoid": 3}


def body_layout(body: BodySpec | dict[str, Any], parameter_set: str = "human") -> dict[str, Any]:
    """Joints, links and module defaults of a body spec (no model is compiled)."""
    spec = body if isinstance(body, BodySpec) else BodySpec.model_validate(body)
    if spec.chain == "custom":
        assert spec.links is not None
        joints = [lk.joint for lk in spec.links]
        links = [lk.name for lk in spec.links]
        name = "custom"
    else:
        from declab.body.anthropometry import n_link

        chain = n_link(_N_LINKS.get(spec.chain, spec.n_links), spec.height_m, spec.mass_kg)
        joints, links, name = list(chain.joint_names), list(chain.link_names), chain.name
    return {
        "joints": joints,
        "links": links,
        "modules": {j: module_defaults(j, i, name, parameter_set) for i, j in enumerate(joints)},
    }


def module_defaults(
    joint: str, index: int, body: str | None = None, parameter_set: str = "human"
) -> dict[str, Any]:
    """The defaults of one module of ``body`` (a chain name) as
    :class:`~declab.spec.ModuleSpec` fields."""
    p = default_module_params(joint, index, body, parameter_set)
    out: dict[str, Any] = {
        "target": p.target.name.lower(),
        "kp_mgh": p.kp,
        "kd_mgh": p.kd,
        "ki_mgh": p.ki,
        "passive_k_mgh": p.passive_k,
        "passive_d_mgh": p.passive_d,
        "servo_delay_ms": _round(p.servo_delay * 1e3),
        "muscle_lowpass_ms": _round(p.muscle_lowpass * 1e3),
    }
    for name in ESTIMATES:
        out[name] = _estimate(p.estimate(name))
    out["vision"] = _estimate(p.vision)
    return out


def _estimate(e: EstimateParams) -> dict[str, Any]:
    return {
        "enabled": e.enabled,
        "gain": e.gain,
        "threshold": _round(float(to_deg(e.threshold))),
        "lowpass_ms": _round(e.lowpass * 1e3),
        "delay_ms": _round(e.delay * 1e3),
    }


def _round(x: float) -> float:
    """Drop float noise from unit conversions (0.18000000000000002 -> 0.18)."""
    return round(x, 9)
