"""Sensors: vestibular, proprioceptive and joint-torque signals, with noise.

The MuJoCo model (:mod:`declab.body.model`) carries the physical sensors; this
module gathers the channels the DEC controller reads into one vector (layout
in :mod:`declab.dec.layout`) and draws each channel's Gaussian noise from a
seeded generator up front, so the same seed gives the same trial bit for bit
and the step loop allocates nothing.

Channels: head tilt to the gravitational vertical (from the head orientation),
head angular velocity in space (gyro), head linear acceleration (accelerometer,
specific force in the head frame), joint angles and velocities, joint torques.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from declab.body.model import BodyModel
from declab.dec.layout import NNOISE0
from declab.errors import ParameterError, check_range

__all__ = ["SensorNoise", "SensorReader"]


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white Gaussian sensor noise (SI; 0 = none).

    Attributes:
        vestibular_angle: Head tilt, rad.
        vestibular_velocity: Head angular velocity, rad/s.
        vestibular_acceleration: Head linear acceleration, each axis, m/s^2.
        joint_angle: rad; joint_velocity: rad/s; joint_torque: N m.
        correlation_time: Time constant of the noise, s. 0: white noise, a new
            independent value every control step; > 0: first-order low-pass
            (Gauss-Markov) noise with the same standard deviations, whose
            power lies below ``1 / (2 pi correlation_time)`` Hz. White noise at
            1 kHz makes torques and the COP jitter far faster than human sway.
    """

    vestibular_angle: float = 0.0
    vestibular_velocity: float = 0.0
    vestibular_acceleration: float = 0.0
    joint_angle: float = 0.0
    joint_velocity: float = 0.0
    joint_torque: float = 0.0
    correlation_time: float = 0.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            check_range(f"noise.{name}", value, 0.0, 100.0)

    @property
    def is_silent(self) -> bool:
        return not self.std_vector(0).any()

    def std_vector(self, n: int) -> NDArray[np.float64]:
        """Per-channel standard deviation in the noise-vector layout, (NNOISE0 + 3n,)."""
        v = np.empty(NNOISE0 + 3 * n)
        v[0], v[1] = self.vestibular_angle, self.vestibular_velocity
        v[2] = v[3] = self.vestibular_acceleration
        v[NNOISE0 : NNOISE0 + n] = self.joint_angle
        v[NNOISE0 + n : NNOISE0 + 2 * n] = self.joint_velocity
        v[NNOISE0 + 2 * n :] = self.joint_torque
        return v

    def sample(
        self, rng: np.random.Generator, steps: int, n: int, dt: float | None = None
    ) -> NDArray[np.float64]:
        """Noise for ``steps`` control steps (period ``dt`` s) of an ``n``-joint chain.

        Returns shape (steps, NNOISE0 + 3n). Correlated noise is the exact
        discretisation of a first-order Gauss-Markov process,
        ``x_k = a x_{k-1} + sqrt(1 - a^2) sigma w_k`` with ``a = exp(-dt / tau)``,
        started from its stationary distribution.
        """
        std = self.std_vector(n)
        if not std.any():
            return np.zeros((steps, std.size))
        white: NDArray[np.float64] = rng.standard_normal((steps, std.size))
        if self.correlation_time > 0.0:
            if dt is None or dt <= 0.0:
                raise ParameterError("noise.dt", dt, "the control period (> 0 s)")
            from scipy.signal import lfilter

            a = float(np.exp(-dt / self.correlation_time))
            scale = np.sqrt(1.0 - a * a)
            white[1:] *= scale  # white[0] keeps unit variance: the stationary start
            white = np.asarray(lfilter([1.0], [1.0, -a], white, axis=0, zi=None), dtype=float)
        out: NDArray[np.float64] = white * std
        return out


class SensorReader:
    """Gathers the controller's sensor vector from ``mjData.sensordata``.

    Layout (see :mod:`declab.dec.layout`): head quaternion (4), head gyro about
    y, head accelerometer x and z (head frame), joint angles (N), joint
    velocities (N), joint actuator torques (N).
    """

    def __init__(self, body: BodyModel) -> None:
        adr = body.sensor_adr
        names = body.chain.joint_names
        index = [adr["head_quat"] + i for i in range(4)]
        index += [adr["head_gyro"] + 1, adr["head_acc"] + 0, adr["head_acc"] + 2]
        index += [adr[f"{n}_pos"] for n in names]
        index += [adr[f"{n}_vel"] for n in names]
        index += [adr[f"{n}_frc"] for n in names]
        self.index = np.asarray(index, dtype=np.int64)
        f, t = adr["ankle_force"], adr["ankle_torque"]
        #: sensordata indices of the ankle force (x, z) and torque (y), for the COP.
        self.ankle_ft = np.asarray([f, f + 2, t + 1], dtype=np.int64)

    @property
    def size(self) -> int:
        return int(self.index.size)

    def read(self, sensordata: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        """Copy the controller's channels into ``out`` (no allocation)."""
        np.take(sensordata, self.index, out=out)
