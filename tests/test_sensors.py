"""Sensor noise: seeded, with the requested standard deviations and correlation."""

from __future__ import annotations

import numpy as np
import pytest

from declab.dec.layout import NNOISE0
from declab.errors import ParameterError
from declab.sensors import SensorNoise


def test_white_noise_has_the_requested_std_per_channel() -> None:
    noise = SensorNoise(vestibular_angle=0.01, joint_velocity=0.2, joint_torque=3.0)
    x = noise.sample(1, 100_000, 2)
    assert x.shape == (100_000, NNOISE0 + 6)
    np.testing.assert_allclose(x.std(axis=0), noise.std_vector(2), rtol=0.02)
    lag1 = np.corrcoef(x[:-1, 0], x[1:, 0])[0, 1]
    assert abs(lag1) < 0.02  # white: independent from step to step


def test_correlated_noise_is_first_order_gauss_markov() -> None:
    tau, dt = 0.05, 0.001
    noise = SensorNoise(joint_angle=0.01, correlation_time=tau)
    x = noise.sample(2, 400_000, 1, dt=dt)[:, NNOISE0]
    assert x.std() == pytest.approx(0.01, rel=0.05)  # same std as white noise
    lag = round(tau / dt)
    assert np.corrcoef(x[:-lag], x[lag:])[0, 1] == pytest.approx(np.exp(-1.0), abs=0.03)


def test_same_seed_same_noise_and_dt_required_when_correlated() -> None:
    noise = SensorNoise(vestibular_velocity=0.1)
    a = noise.sample(5, 100, 3)
    b = noise.sample(5, 100, 3)
    assert np.array_equal(a, b)
    with pytest.raises(ParameterError, match=r"noise\.dt"):
        SensorNoise(joint_angle=0.1, correlation_time=0.02).sample(0, 10, 1)
    assert SensorNoise().is_silent and not noise.is_silent
