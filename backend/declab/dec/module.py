"""``DecModule``: one DEC module for one joint, usable alone or in a chain.

A module knows its own link (mass, lengths, inertia), its parameters and its
neighbours' ports, nothing of MuJoCo. Its state lives in rows of shared
arrays (see :mod:`declab.dec.layout`) so a :class:`~declab.dec.chain.DecChain`
can run all modules in one compiled loop; used alone, a module owns one-row
arrays. Either way the math is :func:`~declab.dec.step.module_down` and
:func:`~declab.dec.step.module_up`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from declab.body.anthropometry import Link
from declab.dec.kernels import lowpass_coefficient, passive_torque
from declab.dec.layout import (
    NCH,
    NP,
    NR,
    NS,
    NW,
    P_DEL,
    P_DERIV_A,
    P_DPAS,
    P_DSERVO,
    P_EN,
    P_GAIN,
    P_H,
    P_I,
    P_KD,
    P_KI,
    P_KP,
    P_KPAS,
    P_L,
    P_LPA,
    P_M,
    P_MGH,
    P_MUSCLE,
    P_TARGET,
    P_THR,
    P_VDEL,
    P_VEN,
    P_VLPA,
    P_VTHR,
    P_VW,
    R_ACCEL,
    R_CONTACT,
    R_GRAVITY,
    R_PASSIVE,
    R_SERVO,
    R_TILT,
    W_Q,
    W_QD,
    W_TAU,
)
from declab.dec.params import ESTIMATES, ModuleParams
from declab.dec.ports import DownPort, ModuleTorques, Proprioception, UpPort
from declab.dec.step import module_down, module_up
from declab.units import GRAVITY

__all__ = ["ControllerArrays", "DecModule", "parameter_row"]

Array = NDArray[np.float64]


def _steps(delay: float, dt: float) -> int:
    return round(delay / dt)


def parameter_row(
    params: ModuleParams, link: Link, length: float, mgh: float, dt: float, vision: bool = False
) -> Array:
    """One row of the parameter array ``P`` (absolute SI values), shape (NP,).

    Args:
        length: Distance from this joint to the next joint up (for the top
            link: to the head sensors), m.
        mgh: The module's normalisation ``m^UP g h`` upright, N m.
        dt: Control period, s (delays become whole steps, filters exact).
        vision: Eyes open: the visual space reference is used (with the
            module's ``vision`` parameters, unless they disable it).
    """
    row = np.zeros(NP)
    row[P_M], row[P_L], row[P_H], row[P_I] = link.mass, length, link.com, link.inertia
    row[P_MGH] = mgh
    row[P_TARGET] = int(params.target)
    row[P_KP], row[P_KD], row[P_KI] = params.kp * mgh, params.kd * mgh, params.ki * mgh
    row[P_KPAS], row[P_DPAS] = params.passive_k * mgh, params.passive_d * mgh
    row[P_DSERVO] = _steps(params.servo_delay, dt)
    row[P_DERIV_A] = lowpass_coefficient(params.derivative_lowpass, dt)
    for e, name in enumerate(ESTIMATES):
        est = params.estimate(name)
        row[P_EN + e] = 1.0 if est.enabled else 0.0
        row[P_GAIN + e] = est.gain
        row[P_THR + e] = est.threshold
        row[P_LPA + e] = lowpass_coefficient(est.lowpass, dt)
        row[P_DEL + e] = _steps(est.delay, dt)
    row[P_MUSCLE] = lowpass_coefficient(params.muscle_lowpass, dt)
    vis = params.vision
    row[P_VEN] = 1.0 if (vision and vis.enabled) else 0.0
    row[P_VW], row[P_VTHR] = vis.gain, vis.threshold
    row[P_VLPA], row[P_VDEL] = lowpass_coefficient(vis.lowpass, dt), _steps(vis.delay, dt)
    return row


class ControllerArrays:
    """The preallocated arrays of N modules (layout in :mod:`declab.dec.layout`)."""

    def __init__(self, P: Array) -> None:
        self.P = P
        n = P.shape[0]
        longest = int(max(P[:, P_DSERVO].max(), P[:, P_DEL : P_DEL + 4].max(), P[:, P_VDEL].max()))
        self.S = np.zeros((n, NS))
        # Ring buffers longer than the longest delay, a power of two long so
        # that the ring index is a bit mask, not an integer division.
        self.B = np.zeros((n, 1 << longest.bit_length(), NCH))
        self.W = np.zeros((n, NW))
        self.R = np.zeros((n, NR))

    def reset(self) -> None:
        """Zero every state, buffer and output (upright, at rest)."""
        for a in (self.S, self.B, self.W, self.R):
            a.fill(0.0)


class DecModule:
    """One DEC module (servo + passive + four estimates) for one joint.

    A module owns one-row arrays; a chain stacks its modules' rows into
    shared arrays and hands each module its row (:meth:`attach`).

    Args:
        link: The link above the joint (the module controls it and, through the
            ports, everything above it).
        params: The module's parameters (gains normalised by ``mgh``).
        mgh: ``m^UP g h`` of everything above the joint, upright, N m.
        length: Joint-to-next-joint length (top link: joint to head), m.
        dt: Control period, s.
        vision: Eyes open (the visual space reference is used).
    """

    def __init__(
        self,
        link: Link,
        params: ModuleParams,
        mgh: float,
        length: float,
        dt: float,
        g: float = GRAVITY,
        vision: bool = False,
    ) -> None:
        params.validate(f"modules.{link.joint}")
        self.link, self.params, self.dt, self.g = link, params, dt, g
        self.vision = vision
        row = parameter_row(params, link, length, mgh, dt, vision)
        self.arrays = ControllerArrays(row[None, :])
        self.index = 0
        self.k = 0

    def attach(self, arrays: ControllerArrays, index: int) -> None:
        """Work on row ``index`` of a chain's shared ``arrays`` from now on
        (that row's parameters must be this module's: ``arrays.P[index]``)."""
        if not np.array_equal(arrays.P[index], self.arrays.P[self.index]):
            raise ValueError(f"row {index} of the arrays holds another module's parameters")
        self.arrays, self.index = arrays, index

    @property
    def joint(self) -> str:
        return self.link.joint

    def down(self, proprioception: Proprioception, port: DownPort) -> DownPort:
        """The pass down: take the module above's port, return the one for below."""
        a, j = self.arrays, self.index
        a.W[j, W_Q], a.W[j, W_QD], a.W[j, W_TAU] = (
            proprioception.angle,
            proprioception.rate,
            proprioception.torque,
        )
        out = module_down(
            j,
            self.k,
            1.0 / self.dt,
            a.P,
            a.S,
            a.W,
            port.alpha_space,
            float(np.sin(port.alpha_space)),
            float(np.cos(port.alpha_space)),
            port.omega_space,
            port.m_up,
            port.com_x,
            port.com_z,
            port.com_vx,
            port.com_vz,
            port.j_up_com,
            port.self_acc_x,
            port.self_acc_z,
        )
        return DownPort(*out, head_acc_x=port.head_acc_x, head_acc_z=port.head_acc_z)

    def up(
        self,
        port: UpPort,
        head_acc: tuple[float, float],
        set_point: float = 0.0,
        set_point_rate: float = 0.0,
    ) -> UpPort:
        """The pass up: estimates and servo; returns the port for the module above.

        Call after :meth:`down` for the same step; then read :meth:`torques`.
        """
        a, j = self.arrays, self.index
        q_sum, qd_sum = module_up(
            j,
            self.k,
            self.k & (a.B.shape[1] - 1),
            self.dt,
            1.0 / self.dt,
            self.g,
            a.P,
            a.S,
            a.B,
            a.W,
            port.support_angle,
            port.support_rate,
            port.joint_sum,
            port.joint_rate_sum,
            head_acc[0],
            head_acc[1],
            set_point,
            set_point_rate,
            a.R,
        )
        self.k += 1
        return UpPort(port.support_angle, port.support_rate, q_sum, qd_sum)

    def torques(self, angle: float, rate: float) -> ModuleTorques:
        """The torque parts of the last step, with the passive torque (eq. 3)
        of the true joint state ``angle`` (rad), ``rate`` (rad/s)."""
        a, j = self.arrays, self.index
        a.R[j, R_PASSIVE] = passive_torque(a.P[j, P_KPAS], a.P[j, P_DPAS], angle, rate)
        r = a.R[j]
        return ModuleTorques(
            servo=float(r[R_SERVO]),
            passive=float(r[R_PASSIVE]),
            tilt=float(r[R_TILT]),
            gravity=float(r[R_GRAVITY]),
            acceleration=float(r[R_ACCEL]),
            contact=float(r[R_CONTACT]),
        )
