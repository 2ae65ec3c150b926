"""Chains of 1 to 6 links stand quietly and survive a support tilt."""

from __future__ import annotations

import numpy as np
import pytest

from declab.body import n_link
from declab.dec.chain import DecChain
from declab.protocols import QuietStance, SupportTiltSine
from declab.sensors import SensorNoise
from declab.simulate import simulate
from declab.units import deg

NOISE = SensorNoise(
    vestibular_angle=deg(0.05),
    vestibular_velocity=deg(0.1),
    vestibular_acceleration=0.02,
    joint_angle=deg(0.01),
    joint_velocity=deg(0.05),
    joint_torque=0.5,
)


@pytest.mark.parametrize("n", range(1, 7))
def test_quiet_stance_for_30_seconds(n: int) -> None:
    chain = n_link(n)
    trial = simulate(chain, DecChain(chain), QuietStance(), 30.0, noise=NOISE, seed=n)
    assert trial.outcome == "completed"
    d = trial.data
    assert d.time.iloc[-1] == pytest.approx(30.0 - 0.001)
    # Quiet: sway driven by sensor noise stays small (body COM within 2 cm).
    assert np.max(np.abs(d.com_x)) < 0.02
    for link in chain.link_names:
        assert np.max(np.abs(d[f"{link}_angle_space"])) < deg(2.0), link


@pytest.mark.parametrize("parameter_set", ["human", "paper"])
@pytest.mark.parametrize("n", range(1, 7))
def test_survives_a_2_degree_support_tilt(n: int, parameter_set: str) -> None:
    chain = n_link(n)
    ctl = DecChain(chain, parameter_set=parameter_set)
    trial = simulate(chain, ctl, SupportTiltSine(deg(2), 0.2), 20.0, noise=NOISE)
    assert trial.outcome == "completed"
    d = trial.data
    # The paper's set under-compensates: never beyond the platform's own
    # excursion. The human-like set sways more than the platform, as the
    # Freiburg subjects do at small tilts (leg gains up to 2.5 at 0.15-0.4 Hz,
    # 1 deg p-p), but stays bounded.
    bound = deg(2.5) if parameter_set == "paper" else deg(6.0)
    for link in chain.link_names:
        assert np.max(np.abs(d[f"{link}_angle_space"])) < bound, link
