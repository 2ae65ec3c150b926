"""The table's derived columns (one compiled pass) against independent numpy
formulas over the whole trial, and against analytic values in a static pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from declab.body import humanoid, n_link
from declab.body.anthropometry import Chain
from declab.body.kinematics import chain_kinematics
from declab.dec.chain import DecChain
from declab.derived import (
    DerivedRows,
    derive_columns,
    finish_second_derivative,
    roll_second_derivative,
)
from declab.protocols import SupportTiltSine, SupportTranslationSine
from declab.simulate import simulate
from declab.units import GRAVITY

DT = 0.001


def _layout(n: int) -> tuple[DerivedRows, int]:
    """Rows of a block: tilt, translation, joints, link angles, COM (3), COP,
    truth (4 x n)."""
    joint = np.arange(2, 2 + n)
    space = np.arange(2 + n, 2 + 2 * n)
    base = 2 + 2 * n
    truth = np.arange(base + 4, base + 4 + 4 * n).reshape(4, n)
    rows = DerivedRows(0, 1, joint, space, base, base + 1, base + 2, base + 3, truth)
    return rows, base + 4 + 4 * n


def _units(block: np.ndarray, rows: DerivedRows) -> np.ndarray:
    """sin and cos of each link's angle in space and of the tilt, (2N + 2, T),
    as the loop records them from MuJoCo's body orientations."""
    tilt = block[rows.tilt]
    angles = tilt + np.cumsum(block[rows.joint], axis=0)
    out = [f(a) for a in (*angles, tilt) for f in (np.sin, np.cos)]
    return np.array(out)


def _motion(chain: Chain, t: np.ndarray) -> np.ndarray:
    """A block with a tilt, a translation and every joint moving (rad, m)."""
    rows, size = _layout(chain.n)
    block = np.full((size, t.size), np.nan)
    block[rows.tilt] = math.radians(3) * np.sin(2 * np.pi * 0.3 * t)
    block[rows.translation] = 0.05 * np.sin(2 * np.pi * 0.2 * t + 0.4)
    for j in range(chain.n):
        block[rows.joint[j]] = math.radians(2 + j) * np.sin(2 * np.pi * (0.5 + 0.3 * j) * t + j)
    return block


@pytest.mark.parametrize("chain", [humanoid(), n_link(1), n_link(6)], ids=lambda c: c.name)
def test_derived_columns_match_the_vectorised_formulas(chain: Chain) -> None:
    t = np.arange(3000) * DT
    block = _motion(chain, t)
    rows, _ = _layout(chain.n)
    rng = np.random.default_rng(3)
    ft = np.column_stack(
        [rng.normal(0, 5, t.size), 700 + rng.normal(0, 5, t.size), rng.normal(0, 20, t.size)]
    )
    push_force = np.column_stack([np.where((t > 1) & (t < 1.5), 80.0, 0.0)])
    top = chain.n - 1
    push_height = np.array([0.5 * chain.links[top].length])
    derive_columns(
        block,
        rows,
        chain.links,
        GRAVITY,
        DT,
        _units(block, rows),
        ft,
        chain.ankle_height,
        push_force,
        push_height,
        np.array([top]),
    )
    tilt, trans = block[rows.tilt], block[rows.translation]
    q = block[rows.joint].T
    angles = tilt[:, None] + np.cumsum(q, axis=1)
    np.testing.assert_allclose(block[rows.link_space].T, angles, rtol=0, atol=1e-15)
    kin = chain_kinematics(chain, trans, angles)
    np.testing.assert_allclose(block[rows.com_x], kin.body_com_x, atol=1e-14)
    np.testing.assert_allclose(block[rows.com_z], kin.body_com_z, atol=1e-14)
    np.testing.assert_allclose(
        block[rows.com_angle], np.arctan2(kin.body_com_x, kin.body_com_z), atol=1e-14
    )
    # COP: rotate the ankle load into the support frame (by the ankle angle).
    c, s = np.cos(q[:, 0]), np.sin(q[:, 0])
    fx, fz = c * ft[:, 0] + s * ft[:, 1], -s * ft[:, 0] + c * ft[:, 1]
    np.testing.assert_allclose(
        block[rows.cop_x], -(ft[:, 2] + chain.ankle_height * fx) / fz, atol=1e-14
    )
    truth = block[rows.truth]  # (4, n, T)
    below = np.column_stack([tilt, angles[:, :-1]])
    np.testing.assert_array_equal(truth[0].T, below)
    np.testing.assert_allclose(truth[1].T, kin.m_up * GRAVITY * kin.com_x, atol=1e-12)
    ax = np.gradient(np.gradient(kin.joint_x, DT, axis=0), DT, axis=0)
    az = np.gradient(np.gradient(kin.joint_z, DT, axis=0), DT, axis=0)
    acc = -kin.m_up * (kin.com_z * ax - kin.com_x * az)
    np.testing.assert_allclose(truth[2].T, acc, rtol=1e-9, atol=1e-6)
    pz = kin.joint_z[:, top] + push_height[0] * np.cos(angles[:, top])
    contact = (pz[:, None] - kin.joint_z) * push_force
    np.testing.assert_allclose(truth[3].T, contact, atol=1e-12)
    assert np.isfinite(block).all()


def test_static_lean_analytic() -> None:
    """A SIP leaning 5 deg on a level support: COM, gravity torque, no
    acceleration or contact, and the COP under the COM for a static load."""
    chain = n_link(1)
    link = chain.links[0]
    t = np.arange(50) * DT
    rows, size = _layout(1)
    block = np.zeros((size, t.size))
    lean = math.radians(5)
    block[rows.joint[0]] = lean
    weight = link.mass * GRAVITY
    h = link.com
    # Feet on the shank: the support pushes up with the weight and holds the
    # gravity torque m g h sin(lean); in the shank's frame (rotated by the lean).
    fx_w, fz_w, ty = 0.0, weight, -weight * h * math.sin(lean)
    ft = np.tile(
        [
            math.cos(lean) * fx_w - math.sin(lean) * fz_w,
            math.sin(lean) * fx_w + math.cos(lean) * fz_w,
            ty,
        ],
        (t.size, 1),
    )
    derive_columns(
        block,
        rows,
        chain.links,
        GRAVITY,
        DT,
        _units(block, rows),
        ft,
        0.0,
        np.zeros((t.size, 0)),
        np.zeros(0),
        np.zeros(0, dtype=np.int64),
    )
    np.testing.assert_allclose(block[rows.com_x], h * math.sin(lean), rtol=1e-12)
    np.testing.assert_allclose(block[rows.com_z], h * math.cos(lean), rtol=1e-12)
    np.testing.assert_allclose(block[rows.com_angle], lean, rtol=1e-12)
    np.testing.assert_allclose(block[rows.truth[1, 0]], weight * h * math.sin(lean), rtol=1e-12)
    np.testing.assert_allclose(block[rows.truth[2, 0]], 0.0, atol=1e-9)
    np.testing.assert_array_equal(block[rows.truth[3, 0]], 0.0)
    np.testing.assert_allclose(block[rows.cop_x], h * math.sin(lean), rtol=1e-12)


@pytest.mark.parametrize("size", [3, 4, 20])
def test_rolling_second_derivative_is_numpys_gradient_twice(size: int) -> None:
    t = np.arange(size) * 0.01
    f = 3.0 * t**2 - t + 0.5 * np.sin(7 * t)
    h, out = np.zeros(4), np.zeros(size)
    for k in range(size):
        value = roll_second_derivative(h, k, float(f[k]), 0.01)
        if k >= 2:
            out[k - 2] = value
    out[-2], out[-1] = finish_second_derivative(h, 0.01)
    np.testing.assert_array_equal(out, np.gradient(np.gradient(f, 0.01), 0.01))
    if size > 4:  # a parabola's second derivative, inside
        p = 3.0 * t**2 - t
        h = np.zeros(4)
        inner = [roll_second_derivative(h, k, float(p[k]), 0.01) for k in range(size)][4:]
        np.testing.assert_allclose(inner, 6.0, rtol=1e-9)


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_trials_derived_columns_follow_from_its_recorded_angles(engine: str) -> None:
    """MuJoCo's body orientations (the loop's sines and cosines) are the recorded
    link angles: the trial's COM and COP agree with the vectorised formulas."""
    chain = humanoid()
    trial = simulate(
        chain,
        DecChain(chain),
        SupportTiltSine(math.radians(3), 0.4) + SupportTranslationSine(0.03, 0.5),
        2.0,
        engine=engine,  # type: ignore[arg-type]
    )
    d = trial.data
    angles = np.column_stack([d[f"{lk.name}_angle_space"] for lk in chain.links])
    kin = chain_kinematics(chain, d["support_translation"].to_numpy(), angles)
    np.testing.assert_allclose(d["com_x"], kin.body_com_x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d["com_z"], kin.body_com_z, rtol=0, atol=1e-12)
    truth = np.column_stack([d[f"{j}_true_gravity"] for j in chain.joint_names])
    np.testing.assert_allclose(truth, kin.m_up * GRAVITY * kin.com_x, rtol=0, atol=1e-9)
