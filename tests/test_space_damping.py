"""The servo's optional damping in space (``ModuleParams.space_kd``, issue 23).

The term ``space_kd (sp' - (y' + alpha_0'))``, ``space_delay`` ago, run through
the DEC step's own ``_delay_and_servo`` (the reference path, plain Python; the
compiled engines run the same function) on a module whose other gains are 0:

* off by default, and then the servo's output is the paper servo's exactly;
* a step of the rate in space reaches the torque ``space_delay`` later,
  scaled by ``-space_kd m g h``;
* a support rotating under a body still in space gives no torque (the term
  damps the sway in space, not relative to the support);
* closed around a linear oscillator ``J theta'' = -K theta + tau``, the sway
  decays as ``exp(-D / (2 J) t)`` (no delay) and, to first order in ``D``,
  as ``exp(-D cos(w tau_d) / (2 J) t)`` with the delay ``tau_d`` (the delayed
  damping's in-phase part).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from declab.biped.body import DEC_SIGN, biped
from declab.biped.controller import SPACE_DAMPED_FOUR_BAR, SPACE_DAMPED_STANCE, BipedDec
from declab.biped.frontal import space_damping_gate
from declab.biped.sensors import FRONTAL_JOINTS, SENSORS, loaded_leg_rates
from declab.body.anthropometry import Link
from declab.dec.module import ControllerArrays
from declab.dec.params import EstimateParams, ModuleParams, Target
from declab.dec.records import WORK, parameter_record
from declab.dec.step import _delay_and_servo
from declab.errors import ParameterError

DT = 0.001
MGH = 100.0  # N m: the module's normalisation
OFF = EstimateParams(enabled=False)


def _module(space_kd: float, space_delay: float, **gains: float) -> ControllerArrays:
    p = ModuleParams(
        target=Target.COM_SPACE,
        kp=gains.get("kp", 0.0),
        kd=gains.get("kd", 0.0),
        ki=0.0,
        passive_k=0.0,
        passive_d=0.0,
        tilt=OFF,
        gravity=OFF,
        acceleration=OFF,
        contact=OFF,
        space_kd=space_kd,
        space_delay=space_delay,
    )
    p.validate("test")
    link = Link("body", "ankle", 70.0, 1.0, 0.9, 10.0)
    return ControllerArrays(parameter_record(p, link, 1.0, MGH, DT))


def _servo(a: ControllerArrays, k: int, y: float, yd: float, omega_sup: float) -> float:
    wpos = k & (a.B.shape[1] - 1)
    _delay_and_servo(a.P[0], a.S[0], a.B[0], a.R[0], wpos, DT, y, yd, omega_sup, 0.0, 0.0, 0.0)
    return float(a.R[0]["servo"])


def test_off_by_default_and_the_paper_servo_unchanged() -> None:
    assert ModuleParams().space_kd == 0.0
    on, off = _module(0.0, 0.06, kp=1.0, kd=0.3), _module(0.0, 0.06, kp=1.0, kd=0.3)
    rng = np.random.default_rng(1)
    for k in range(300):
        y, yd, w = rng.normal(size=3) * 0.01
        # with space_kd 0 the rate in space changes nothing
        assert _servo(on, k, y, yd, w) == _servo(off, k, y, yd, 0.0)


@pytest.mark.parametrize("delay", [0.0, 0.06, 0.1])
def test_a_step_of_the_rate_in_space_arrives_after_its_delay(delay: float) -> None:
    kd_space, rate = 0.5, 0.02  # s, rad/s
    a = _module(kd_space, delay)
    steps = round(delay / DT)
    out = [_servo(a, k, 0.0, rate if k >= 10 else 0.0, 0.0) for k in range(10 + steps + 5)]
    assert all(v == 0.0 for v in out[: 10 + steps])
    assert out[10 + steps] == pytest.approx(-kd_space * MGH * rate, rel=1e-12)


def test_a_support_rotating_under_a_body_still_in_space_gives_no_torque() -> None:
    a, rel = _module(0.5, 0.06), _module(0.0, 0.06, kd=0.5)
    c = math.radians(10.0)  # the support rolls at 10 deg/s; the body stays upright in space
    for k in range(200):
        t = k * DT
        space = _servo(a, k, -c * t, -c, c)
        relative = _servo(rel, k, -c * t, -c, c)
    assert space == 0.0
    assert relative == pytest.approx(0.5 * MGH * c, rel=1e-12)  # kd damps the relative sway


def _decay_rate(delay: float, damping: float, j: float, stiffness: float) -> float:
    """The closed loop's decay rate, 1/s, fitted to the oscillation's peaks."""
    a = _module(damping / MGH, delay)
    theta, omega = 0.01, 0.0
    peaks: list[tuple[float, float]] = []
    prev = [0.0, 0.0]
    for k in range(int(20.0 / DT)):
        tau = _servo(a, k, theta, omega, 0.0)
        omega += DT * (-stiffness * theta + tau) / j  # semi-implicit Euler
        theta += DT * omega
        if prev[0] < prev[1] > theta and k > 2:
            peaks.append(((k - 1) * DT, prev[1]))
        prev = [prev[1], theta]
    t = np.array([p[0] for p in peaks])
    x = np.log(np.array([p[1] for p in peaks]))
    return float(-np.polyfit(t, x, 1)[0])


@pytest.mark.parametrize("delay", [0.0, 0.06])
def test_the_damping_in_space_decays_a_linear_oscillator_as_predicted(delay: float) -> None:
    j, w0 = 10.0, 2.0 * math.pi  # kg m^2; a 1 Hz oscillator
    stiffness, damping = j * w0**2, 2.0  # N m/rad, N m s/rad: zeta = 0.016
    expected = damping * math.cos(w0 * delay) / (2.0 * j)
    assert _decay_rate(delay, damping, j, stiffness) == pytest.approx(expected, rel=0.03)


def test_the_loaded_legs_rates_are_the_mean_side_by_side_and_the_loaded_legs_alone() -> None:
    """``leg_rates="loaded"``: with both hip rolls turning alike (a
    parallelogram) the load-weighted rate is the legs' mean whatever the
    loads; with one foot carrying everything it is that leg's rate."""
    x = np.zeros(1, SENSORS)[0]
    nz = np.zeros(1, SENSORS)[0]
    sign = DEC_SIGN.copy()
    (al, ar), (hl, hr) = FRONTAL_JOINTS[0], FRONTAL_JOINTS[1]
    x["qd"][[al, ar]] = 0.3 * sign[[al, ar]]
    x["qd"][[hl, hr]] = -0.2 * sign[[hl, hr]]
    w = np.zeros(3, WORK)
    loaded_leg_rates(x, nz, sign, 0.8, 0.2, w)
    assert w["qd"][0] == pytest.approx(0.3) and w["qd"][1] == pytest.approx(-0.2)
    x["qd"][hr] = 0.5 * sign[hr]
    loaded_leg_rates(x, nz, sign, 0.0, 1.0, w)
    assert w["qd"][1] == pytest.approx(0.5)


def test_the_space_damping_gate_holds_in_the_initial_stance_and_stops_at_a_step() -> None:
    """``space_damping="initial"``: the four-bar's ``space_kd`` is its own
    before the first reactive step, 0 from it on; ``"any"`` writes nothing;
    a bad value is a clear error naming the field."""
    body = biped()
    ctl = BipedDec(body, fast=False, **SPACE_DAMPED_STANCE)
    kd = float(ctl.front.P[0]["space_kd"])
    assert kd > 0.0
    space_damping_gate(ctl.feet, 1.0, ctl.front.P)
    assert ctl.front.P[0]["space_kd"] == 0.0
    space_damping_gate(ctl.feet, 0.0, ctl.front.P)  # a new trial, no step yet
    assert ctl.front.P[0]["space_kd"] == kd
    plain = BipedDec(body, fast=False, frontal=SPACE_DAMPED_FOUR_BAR)
    space_damping_gate(plain.feet, 1.0, plain.front.P)
    assert plain.front.P[0]["space_kd"] == kd
    with pytest.raises(ParameterError, match=r"controller\.space_damping"):
        BipedDec(body, fast=False, space_damping="never")
    with pytest.raises(ParameterError, match=r"controller\.leg_rates"):
        BipedDec(body, fast=False, leg_rates="left")
