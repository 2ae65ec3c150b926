"""The simulated SIP against its linearised closed-loop transfer function.

Servo only (joint-angle target, every estimate off), small support tilt: the
body's dynamics about the ankle are ``J s^2 theta = m g h theta + T`` with
``T = -C(s) (theta - phi)`` and ``C(s) = (Kp + Kd s + Ki / s) e^{-s tau} + K' + D' s``
(servo behind the proprioceptive delay ``tau``, passive stiffness/damping
undelayed, eq. 3), so ``theta / phi = C / (J s^2 - m g h + C)``.
"""

from __future__ import annotations

import numpy as np
import pytest

from declab.analysis import sinusoid_response
from declab.body import sip
from declab.dec.chain import DecChain
from declab.dec.params import Target
from declab.protocols import SupportTiltSine
from declab.simulate import simulate
from declab.units import GRAVITY, deg

KP, KD, KI, KPAS, DPAS = 1.5, 0.35, 0.1, 0.15, 0.05  # normalised by m g h
OFF = {"enabled": False}
FREQUENCIES = [0.05, 0.1, 0.2, 0.5, 1.0, 2.0]


def closed_loop(f: float, mgh: float, inertia: float, delay: float) -> complex:
    s = 2j * np.pi * f
    c = (KP + KD * s + KI / s) * mgh * np.exp(-s * delay) + (KPAS + DPAS * s) * mgh
    return complex(c / (inertia * s * s - mgh + c))


@pytest.mark.parametrize("delay", [0.0, 0.06])
def test_sip_servo_matches_the_closed_loop_transfer_function(delay: float) -> None:
    body = sip()
    link = body.links[0]
    mgh = link.mass * GRAVITY * link.com
    inertia = link.inertia + link.mass * link.com**2  # about the ankle axis
    module = {
        "target": Target.JOINT,
        "kp": KP,
        "kd": KD,
        "ki": KI,
        "passive_k": KPAS,
        "passive_d": DPAS,
        "servo_delay": delay,
        "muscle_lowpass": 0.0,  # the servo alone, as the transfer function below
        "tilt": OFF,
        "gravity": OFF,
        "acceleration": OFF,
        "contact": OFF,
    }
    controller = DecChain(body, {"ankle": module})
    assert controller.mgh[0] == pytest.approx(mgh, rel=1e-12)
    for f in FREQUENCIES:
        periods = 3
        settle = 20.0
        trial = simulate(body, controller, SupportTiltSine(deg(0.5), f), settle + periods / f)
        d = trial.data
        assert trial.outcome == "completed"
        gain, phase = sinusoid_response(
            d.time.to_numpy(),
            d.support_tilt.to_numpy(),
            d.body_angle_space.to_numpy(),
            f,
            discard=settle * f,
        )
        h = closed_loop(f, mgh, inertia, delay)
        expected_phase = np.degrees(np.angle(h))
        assert gain == pytest.approx(abs(h), rel=0.02), f"gain at {f} Hz"
        dphi = (phase - expected_phase + 180.0) % 360.0 - 180.0
        assert abs(dphi) < 2.0, f"phase at {f} Hz: {phase:.2f} vs {expected_phase:.2f}"
