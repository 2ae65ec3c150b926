"""Vectorised sagittal kinematics of a chain over a whole trial (post-processing).

Given the support translation and every link's space angle over time, compute
joint positions, link COMs and the body COM, with the same formulas the
controller uses (eq. 9), element-wise on arrays of shape (T,): the readable,
vectorised form. A trial's table gets the same quantities from one compiled
pass (:mod:`declab.derived`); the tests hold the two together.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from declab.body.anthropometry import Chain
from declab.dec.kernels import com_above as _com_above

__all__ = ["ChainKinematics", "chain_kinematics"]

Array = NDArray[np.float64]
#: The controller's eq. (9) kernel, applied element-wise to arrays of shape (T,).
com_above: Any = _com_above


@dataclass
class ChainKinematics:
    """Kinematics over T samples, positions relative to the ankle axis at rest.

    Attributes:
        joint_x, joint_z: Joint positions in world, m, shape (T, N).
        m_up: Mass above each joint, kg, (N,).
        com_x, com_z: COM of everything above each joint, relative to that
            joint, m, (T, N).
        body_com_x, body_com_z: Body COM relative to the ankle axis, m, (T,).
    """

    joint_x: Array
    joint_z: Array
    m_up: Array
    com_x: Array
    com_z: Array

    @property
    def body_com_x(self) -> Array:
        return self.com_x[:, 0]

    @property
    def body_com_z(self) -> Array:
        return self.com_z[:, 0]


def chain_kinematics(chain: Chain, support_x: Array, angles: Array) -> ChainKinematics:
    """Kinematics of ``chain`` for support position ``support_x`` (T,) and link
    space angles ``angles`` (T, N), rad. The ankle lies on the tilt axis, so
    it moves only with the support translation."""
    t, n = angles.shape
    jx, jz = np.zeros((t, n)), np.zeros((t, n))
    x, z = np.asarray(support_x, dtype=float).copy(), np.zeros(t)
    for j, link in enumerate(chain.links):
        jx[:, j], jz[:, j] = x, z
        x = x + link.length * np.sin(angles[:, j])
        z = z + link.length * np.cos(angles[:, j])
    cx, cz = np.zeros((t, n)), np.zeros((t, n))
    m_up = np.zeros(n)
    mu: Any = 0.0
    px, pz, zero = np.zeros(t), np.zeros(t), np.zeros(t)
    for j in range(n - 1, -1, -1):
        link = chain.links[j]
        mu, px, pz, _, _ = com_above(
            link.mass, link.length, link.com, angles[:, j], zero, mu, px, pz, zero, zero
        )
        m_up[j], cx[:, j], cz[:, j] = mu, px, pz
    return ChainKinematics(jx, jz, m_up, cx, cz)
