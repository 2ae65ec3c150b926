"""The four-bar module's named variants (``declab.biped.four_bars``, issue 23).

``BipedDec(four_bar=...)`` picks the four-bar's values before a ``frontal``
override: the default (``"rate"``, the servo's rate term) is
:data:`RATE_FOUR_BAR`'s, and ``"space_damped"`` with the three gate keywords
gives :data:`SPACE_DAMPED_STANCE`'s parameter records byte for byte, in both
parameter sets, so a switch of the biped's default four-bar is one place.
Apart from one short reference-engine trial (the tilt gate without a step),
no trial runs here (the records decide the trial: one shared step).
"""

from __future__ import annotations

from typing import Any

import pandas as pd
import pytest

from declab.biped.body import biped
from declab.biped.controller import (
    FOUR_BARS,
    RATE_FOUR_BAR,
    SPACE_DAMPED_STANCE,
    TILT_GATED_STANCE,
    BipedDec,
)
from declab.biped.frontal import tilt_lowpass_gate
from declab.biped.model import STIFF_CONTACT, build_biped_model
from declab.biped.protocols import InPlane
from declab.biped.simulate import simulate_biped
from declab.dec.kernels import lowpass_coefficient
from declab.errors import ParameterError
from declab.protocols.basic import SupportTiltSine
from declab.units import deg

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


def test_the_tilt_gated_stance_is_the_space_damped_one_with_the_gate() -> None:
    """:data:`TILT_GATED_STANCE` is :data:`SPACE_DAMPED_STANCE`'s records with
    the tilt gate's two ``feet`` slots (its low-pass coefficient, 1.0 for on);
    the default leaves the gate off."""
    gated = BipedDec(biped(), fast=False, **TILT_GATED_STANCE)
    stance = BipedDec(biped(), fast=False, **SPACE_DAMPED_STANCE)
    assert gated.front.P.tobytes() == stance.front.P.tobytes()
    assert gated.feet[:8].tobytes() == stance.feet[:8].tobytes()
    assert gated.feet[7] == pytest.approx(lowpass_coefficient(0.5, 0.001))
    assert (gated.feet[8], stance.feet[8], BipedDec(biped(), fast=False).feet[8]) == (1.0, 0, 0)


@pytest.mark.parametrize("steps", [0.0, 1.0, 2.0])
def test_the_tilt_gate_filters_only_once_a_step_has_begun(steps: float) -> None:
    """The gate writes the four-bar's low-pass coefficient for the step: 1.0
    (no filter, the paper's estimate) before a step, the module's after; at
    the first step (the coefficient still 1.0) the filtered velocity starts
    from rest and the estimate's angle stays; with the gate off it writes
    nothing."""
    c = BipedDec(biped(), fast=False, **TILT_GATED_STANCE)
    P, S = c.front.P.copy(), c.front.S.copy()
    S[0]["tilt_v"], S[0]["tilt_x"] = 0.1, 0.02
    P[0]["tilt_lowpass"] = 1.0  # as the initial stance's steps left it
    tilt_lowpass_gate(c.feet, steps, P, S)
    assert P[0]["tilt_lowpass"] == (c.feet[7] if steps else 1.0)
    assert (S[0]["tilt_v"], S[0]["tilt_x"]) == (0.0 if steps else 0.1, 0.02)
    S[0]["tilt_v"] = 0.1
    tilt_lowpass_gate(c.feet, steps, P, S)  # the next step: the state runs on
    assert S[0]["tilt_v"] == 0.1
    off = BipedDec(biped(), fast=False, **SPACE_DAMPED_STANCE)
    P, S = off.front.P.copy(), off.front.S.copy()
    tilt_lowpass_gate(off.feet, steps, P, S)
    assert P.tobytes() == off.front.P.tobytes() and S.tobytes() == off.front.S.tobytes()


def test_without_a_step_the_gated_tilt_is_the_unfiltered_one_to_the_bit() -> None:
    """No stepping: the gated option's trial is the space-damped stance with
    no tilt low-pass (``tilt.lowpass`` 0), every recorded value equal
    (reference engine, a 0.3 s roll tilt)."""
    bm = build_biped_model(biped(), 0.001, STIFF_CONTACT)
    stim = InPlane(SupportTiltSine(amplitude=deg(2.0), frequency=1.0), "frontal")
    unfiltered = {"ankle_roll": {"tilt": {"lowpass": 0.0}}}
    tables = [
        simulate_biped(
            [stim],
            0.3,
            body=bm,
            engine="reference",
            controller=BipedDec(bm.body, dt=bm.dt, fast=False, **GATED, **kw),
        ).data
        for kw in ({"tilt_lowpass": "after_step"}, {"frontal": unfiltered})
    ]
    pd.testing.assert_frame_equal(tables[0], tables[1], check_exact=True)


def test_an_unknown_tilt_lowpass_is_refused_naming_the_field() -> None:
    with pytest.raises(ParameterError, match=r"controller\.tilt_lowpass"):
        BipedDec(biped(), fast=False, tilt_lowpass="always")
