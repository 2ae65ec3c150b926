"""The trial table's derived columns, in one compiled pass over the samples.

After the loop has recorded the support pose and the joint angles, this fills
what follows from them: every link's angle in space, the body COM and its
angle, the centre of pressure and the *true* value of each module's four
disturbance estimates. With the controller's own kernels (eqs. 8, 9, 13), so
the truth is computed with the formulas the estimates approximate; the only
difference is the input: the true joint angles instead of delayed, noisy
sensor signals.

Why one pass: computed column by column with numpy, this took about a tenth
of MuJoCo's own stepping time for the trial (every link's sine and cosine
twice, a dozen temporary (T, N) arrays). Here each sample's links are visited
once, sine and cosine once per link, and the only temporaries are the joint
positions and COMs, (N, T) each, which the acceleration truth differentiates
twice in time.

Positions are relative to the ankle axis at rest (x forward, z up, m); the
ankle lies on the tilt axis, so it moves only with the support translation.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from declab.dec.kernels import (
    HAVE_NUMBA,
    com_above_unit,
    gravity_torque,
    inertial_torque,
    jitable,
    sources_tag,
)
from declab.dec.params import ESTIMATES

__all__ = ["DerivedRows", "derive_columns", "second_derivative"]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Rows of the per-module truth block ``DerivedRows.truth`` (4, N), in the
# estimates' order.
#: Samples per chunk of the pass (see :func:`_derive`).
CHUNK = 128
T_TILT, T_GRAVITY, T_ACCEL, T_CONTACT = (
    ESTIMATES.index(name) for name in ("tilt", "gravity", "acceleration", "contact")
)


@dataclass(frozen=True)
class DerivedRows:
    """Where the inputs and outputs lie in the table's (columns, T) block.

    Attributes:
        tilt, translation: Rows of the support's tilt (rad) and translation (m).
        joint: Row of each joint angle, (N,) (recorded by the loop).
        link_space: Row of each link's angle in space, (N,) (written).
        com_x, com_z, com_angle, cop_x: Rows of the body COM relative to the
            ankle axis (m), its angle (rad) and the centre of pressure (m).
        truth: Row of each module's true tilt, gravity, acceleration and
            contact value, (4, N) (written).
    """

    tilt: int
    translation: int
    joint: IntArray
    link_space: IntArray
    com_x: int
    com_z: int
    com_angle: int
    cop_x: int
    truth: IntArray


@jitable
def _gradient_at(f: Array, i: int, dt: float) -> float:
    """``np.gradient(f, dt)[i]``: central difference inside, one-sided at the ends."""
    t = f.shape[0]
    if i == 0:
        return (f[1] - f[0]) / dt
    if i == t - 1:
        return (f[t - 1] - f[t - 2]) / dt
    return (f[i + 1] - f[i - 1]) / (2.0 * dt)


@jitable
def second_derivative(f: Array, dt: float, out: Array) -> None:
    """``out = d^2 f / dt^2`` as ``np.gradient`` applied twice, in one pass
    (the first derivative at i - 1, i, i + 1 rolls along), ``f.size >= 3``."""
    t = f.shape[0]
    prev, cur = 0.0, _gradient_at(f, 0, dt)
    for i in range(t):
        nxt = _gradient_at(f, i + 1, dt) if i + 1 < t else 0.0
        if i == 0:
            out[i] = (nxt - cur) / dt
        elif i == t - 1:
            out[i] = (cur - prev) / dt
        else:
            out[i] = (nxt - prev) / (2.0 * dt)
        prev, cur = cur, nxt


@jitable
def _derive(
    block: Array,
    tilt_row: int,
    trans_row: int,
    joint_rows: IntArray,
    space_rows: IntArray,
    com_rows: IntArray,
    truth_rows: IntArray,
    mass: Array,
    length: Array,
    com: Array,
    g: float,
    dt: float,
    ft: Array,
    ankle_height: float,
    push_force: Array,
    push_height: Array,
    push_link: IntArray,
    kin: Array,
) -> None:
    """The compiled pass behind :func:`derive_columns` (same arguments, with
    the rows unpacked; ``com_rows`` = com_x, com_z, com_angle, cop_x;
    ``kin`` (4, N, T) scratch: joint x, z and COM-above x, z)."""
    n, t = mass.shape[0], block.shape[1]
    jx, jz, cx, cz = kin[0], kin[1], kin[2], kin[3]
    # Samples are processed in chunks of CHUNK: each chunk's rows are copied
    # into the small array ``loc`` (local row r is block row ``rows[r]``),
    # worked on there and copied back, so that memory is only ever read and
    # written row-wise. (Sample by sample, the forty-odd rows of the block are
    # as many memory streams: more than the hardware prefetcher follows.)
    # Local rows: 0 tilt, 1 translation, 2 .. joints, then the outputs.
    j0, s0 = 2, 2 + n
    c0 = s0 + n
    t0 = c0 + 4
    nloc = t0 + 4 * n
    rows = np.empty(nloc, dtype=np.int64)
    rows[0], rows[1] = tilt_row, trans_row
    for j in range(n):
        rows[j0 + j], rows[s0 + j] = joint_rows[j], space_rows[j]
        for e in range(4):
            rows[t0 + 4 * j + e] = truth_rows[e, j]
    for c in range(4):
        rows[c0 + c] = com_rows[c]
    loc = np.empty((nloc, CHUNK))
    lk = np.empty((4, n, CHUNK))
    sin, cos = np.zeros(n), np.zeros(n)
    m_up = np.zeros(n)
    for first in range(0, t, CHUNK):
        size = min(CHUNK, t - first)
        for r in range(s0):
            for i in range(size):
                loc[r, i] = block[rows[r], first + i]
        for i in range(size):
            tilt = loc[0, i]
            running = 0.0
            x, z = loc[1, i], 0.0
            for j in range(n):  # link angles in space (eq. 4), joint positions
                running += loc[j0 + j, i]
                angle = tilt + running
                loc[s0 + j, i] = angle
                sin[j], cos[j] = np.sin(angle), np.cos(angle)
                lk[0, j, i], lk[1, j, i] = x, z
                x += length[j] * sin[j]
                z += length[j] * cos[j]
            mu, px, pz = 0.0, 0.0, 0.0
            for j in range(n - 1, -1, -1):  # COM above each joint (eq. 9), top down
                mu, px, pz, _, _ = com_above_unit(
                    mass[j], length[j], com[j], sin[j], cos[j], 0.0, mu, px, pz, 0.0, 0.0
                )
                m_up[j], lk[2, j, i], lk[3, j, i] = mu, px, pz
            loc[c0, i], loc[c0 + 1, i] = px, pz
            loc[c0 + 2, i] = np.arctan2(px, pz)
            # Centre of pressure: the ankle force/torque (lowest link's frame)
            # rotated into the support frame; the ground reaction balances it
            # about the ankle, x_c = -(T_y + d F_x) / F_z (foot mass neglected).
            q0 = loc[j0, i]
            c, s = np.cos(q0), np.sin(q0)
            k = first + i
            fx = c * ft[k, 0] + s * ft[k, 1]
            fz = -s * ft[k, 0] + c * ft[k, 1]
            cop = np.nan
            if abs(fz) > 1e-9:
                cop = -(ft[k, 2] + ankle_height * fx) / fz
            loc[c0 + 3, i] = cop
            for j in range(n):
                base = t0 + 4 * j
                loc[base + T_TILT, i] = tilt if j == 0 else loc[s0 + j - 1, i]
                loc[base + T_GRAVITY, i] = gravity_torque(m_up[j], lk[2, j, i], g)  # eq. (8)
                loc[base + T_ACCEL, i] = 0.0  # below, from the whole trial
                loc[base + T_CONTACT, i] = 0.0
            for p in range(push_link.shape[0]):
                # A horizontal force F_x at height z has the moment
                # (z - z_joint) F_x about every joint below its point.
                li, f = push_link[p], push_force[k, p]
                point_z = lk[1, li, i] + push_height[p] * cos[li]
                for j in range(li + 1):
                    loc[t0 + 4 * j + T_CONTACT, i] += (point_z - lk[1, j, i]) * f
        for r in range(s0, nloc):
            for i in range(size):
                block[rows[r], first + i] = loc[r, i]
        for a in range(4):
            for j in range(n):
                for i in range(size):
                    kin[a, j, first + i] = lk[a, j, i]
    # The joints' own linear acceleration, as torque on the mass above (eq. 13).
    acc = truth_rows[T_ACCEL]
    if t < 3:
        return
    ax, az = np.empty(t), np.empty(t)
    for j in range(n):
        second_derivative(jx[j], dt, ax)
        second_derivative(jz[j], dt, az)
        for i in range(t):
            block[acc[j], i] = inertial_torque(m_up[j], cx[j, i], cz[j, i], ax[i], az[i])


_COMPILED: Callable[..., None] | None = None


def _compiled() -> Callable[..., None]:
    """:func:`_derive`, compiled once (cached on disk, keyed on the sources)."""
    global _COMPILED
    if _COMPILED is None:
        if HAVE_NUMBA:
            import declab.dec.kernels

            _COMPILED = _make_compiled(sources_tag(declab.dec.kernels, sys.modules[__name__]))
        else:  # pragma: no cover - numba is a dependency
            _COMPILED = _derive
    return _COMPILED


def _make_compiled(tag: int) -> Callable[..., None]:
    from numba import njit

    @njit(cache=True, error_model="numpy")
    def derive(*args: Any) -> None:  # pragma: no cover - runs compiled
        if tag == 0:  # never true; ties the cache entry to the sources
            return
        _derive(*args)

    out: Callable[..., None] = derive
    return out


def derive_columns(
    block: Array,
    rows: DerivedRows,
    links: Any,
    g: float,
    dt: float,
    ft: Array,
    ankle_height: float,
    push_force: Array,
    push_height: Array,
    push_link: IntArray,
) -> None:
    """Fill the derived rows of a trial's (columns, T) ``block`` in place.

    Args:
        rows: Where each input and output lies.
        links: The chain's links (mass kg, length m, com m), bottom up.
        g: Gravitational acceleration, m/s^2; dt: sample period, s.
        ft: Ankle force x, z (N) and torque y (N m) in the lowest link's
            frame, per sample, (T, 3).
        ankle_height: Ankle axis above the sole, m.
        push_force: Each push's force along x, N, (T, P); push_height: its
            point's distance from its link's joint, m, (P,); push_link: its
            link's index in the chain, (P,).
    """
    n, t = len(links), block.shape[1]
    _compiled()(
        block,
        rows.tilt,
        rows.translation,
        np.ascontiguousarray(rows.joint, dtype=np.int64),
        np.ascontiguousarray(rows.link_space, dtype=np.int64),
        np.array([rows.com_x, rows.com_z, rows.com_angle, rows.cop_x], dtype=np.int64),
        np.ascontiguousarray(rows.truth, dtype=np.int64),
        np.array([lk.mass for lk in links], dtype=np.float64),
        np.array([lk.length for lk in links], dtype=np.float64),
        np.array([lk.com for lk in links], dtype=np.float64),
        float(g),
        float(dt),
        np.ascontiguousarray(ft, dtype=np.float64),
        float(ankle_height),
        np.ascontiguousarray(push_force, dtype=np.float64),
        np.ascontiguousarray(push_height, dtype=np.float64),
        np.ascontiguousarray(push_link, dtype=np.int64),
        np.empty((4, n, t)),
    )
