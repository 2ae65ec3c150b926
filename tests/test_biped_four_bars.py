"""The four-bar module's named variants (``declab.biped.four_bars``, issue 23).

``BipedDec(four_bar=...)`` picks the four-bar's values before a ``frontal``
override: the default (``"rate"``, the servo's rate term) is
:data:`RATE_FOUR_BAR`'s, and ``"space_damped"`` with the three gate keywords
gives :data:`SPACE_DAMPED_STANCE`'s parameter records byte for byte, in both
parameter sets, so a switch of the biped's default four-bar is one place.
No trial runs here (the records decide the trial: one shared step).
"""

from __future__ import annotations

from typing import Any

import pytest

from declab.biped.body import biped
from declab.biped.controller import (
    FOUR_BARS,
    RATE_FOUR_BAR,
    SPACE_DAMPED_STANCE,
    BipedDec,
)
from declab.errors import ParameterError

#: ``four_bar="space_damped"`` with the keywords of the gated option.
GATED: dict[str, Any] = {
    "four_bar": "space_damped",
    "hip_limit": True,
    "leg_rates": "loaded_after_step",
    "space_damping": "initial",
}


def _records(**kw: Any) -> tuple[bytes, bytes, bytes]:
    c = BipedDec(biped(), fast=False, **kw)
    return c.front.P.tobytes(), c.sag.P.tobytes(), c.feet.tobytes()


@pytest.mark.parametrize("parameter_set", ["paper", "human"])
def test_the_named_four_bars_are_their_options_to_the_byte(parameter_set: str) -> None:
    assert _records(parameter_set=parameter_set) == _records(
        parameter_set=parameter_set, **RATE_FOUR_BAR
    )
    assert _records(parameter_set=parameter_set, **GATED) == _records(
        parameter_set=parameter_set, **SPACE_DAMPED_STANCE
    )
    assert _records(parameter_set=parameter_set) != _records(parameter_set=parameter_set, **GATED)


def test_a_frontal_override_changes_the_chosen_four_bar() -> None:
    """A spec's ``ankle_roll`` change lands on the chosen four-bar's values:
    the damping in space stays, the changed gain is the spec's."""
    c = BipedDec(biped(), fast=False, frontal={"ankle_roll": {"kp": 1.1}}, **GATED)
    p = c.frontal_params["ankle_roll"]
    assert p.kp == 1.1
    assert p.space_kd == FOUR_BARS["space_damped"]["space_kd"] > 0.0
    assert BipedDec(biped(), fast=False).frontal_params["ankle_roll"].space_kd == 0.0


def test_an_unknown_four_bar_is_refused_naming_the_field() -> None:
    with pytest.raises(ParameterError, match=r"controller\.four_bar"):
        BipedDec(biped(), fast=False, four_bar="stiff")
