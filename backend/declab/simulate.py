"""Closed-loop simulation: a MuJoCo body, a DEC controller, a stimulus -> a Trial.

Per physics step (``dt``):

1. ``mj_step1``: positions and velocities, position/velocity sensors.
2. The controller reads the sensors (acceleration-stage sensors, i.e. the
   head accelerometer, hold the previous step's values, as in a MuJoCo control
   callback) and computes each module's active torque at the control rate; the
   passive torque (eq. 3) is the joints' own stiffness and damping in MuJoCo.
3. The support drive and any push are applied; ``mj_step2`` integrates.

Everything is preallocated; the recorded table is built once at the end. A
fall (a link's space angle beyond ``fall_angle``) or a diverging simulation
ends the trial early with that outcome recorded - never an exception.
"""

from __future__ import annotations

import math
import platform
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from declab.body.anthropometry import Chain
from declab.body.kinematics import chain_kinematics
from declab.body.model import BodyModel, SupportDrive, build_model
from declab.dec.chain import DecChain
from declab.dec.layout import (
    NR,
    R_EST_ACCEL,
    R_EST_CONTACT,
    R_EST_GRAVITY,
    R_EST_TILT,
    STATUS_FELL,
    STATUS_OK,
    TORQUE_PARTS,
)
from declab.dec.params import ESTIMATES
from declab.errors import ParameterError, check_range
from declab.protocols.base import Stimulus, StimulusProfile
from declab.sensors import SensorNoise, SensorReader
from declab.trial import Outcome, Trial
from declab.units import deg
from declab.version import __version__

__all__ = ["simulate"]

Array = NDArray[np.float64]
Progress = Callable[[float], None]


def simulate(
    body: Chain | BodyModel,
    controller: DecChain,
    stimulus: Stimulus | None,
    duration: float,
    dt: float = 0.001,
    seed: int = 0,
    noise: SensorNoise | None = None,
    fall_angle: float = deg(45.0),
    progress: Progress | None = None,
    metadata: dict[str, Any] | None = None,
) -> Trial:
    """Simulate one trial.

    Args:
        body: The chain (a model is built for it) or an already built model.
        controller: The DEC controller for the same chain.
        stimulus: What happens (``None``: quiet stance).
        duration: Trial length, s.
        dt: Physics time step, s (the controller's period must be a whole
            multiple of it).
        seed: Seed of the sensor-noise generator (same seed, same trial).
        noise: Sensor noise (default: none).
        fall_angle: A link's space angle beyond this ends the trial as
            ``fell``, rad.
        progress: Called with the completed fraction about every 1 %;
            exceptions it raises (e.g. a cancellation) propagate.
        metadata: Extra entries for the trial's metadata (e.g. the spec).

    Returns:
        The :class:`Trial` (table + metadata, outcome included).
    """
    check_range("duration", duration, 0.0, 7200.0, lo_open=True)
    check_range("dt", dt, 1e-5, 0.05)
    check_range("fall_angle", fall_angle, 0.0, math.pi, lo_open=True)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError("seed", seed, "an integer >= 0")
    model = body if isinstance(body, BodyModel) else build_model(body, dt)
    chain = model.chain
    if abs(model.dt - dt) > 1e-12:
        raise ParameterError("dt", dt, f"the model's time step {model.dt}")
    if controller.chain is not chain and controller.chain != chain:
        raise ParameterError("controller", "chain", "a controller built for the same body")
    ratio = controller.dt / dt
    every = round(ratio)
    if every < 1 or abs(ratio - every) > 1e-9:
        raise ParameterError("controller.dt", controller.dt, f"a whole multiple of dt = {dt}")
    noise = noise or SensorNoise()
    n = chain.n
    steps = round(duration / dt)
    time = np.arange(steps, dtype=np.float64) * dt
    profile = stimulus.sample(time) if stimulus is not None else StimulusProfile.zeros(time)
    set_point, set_rate = _set_points(profile, chain, dt)
    support = np.column_stack([profile.support_translation, profile.support_tilt])
    drive = SupportDrive(support, dt)
    push_force, push_point, push_body = _pushes(profile, chain, model)
    rng = np.random.default_rng(seed)
    noise_table = noise.sample(rng, (steps + every - 1) // every, n)

    m = model.model
    _install_passive(model, controller)
    d = mujoco.MjData(m)
    sq, sd = model.support_qpos, model.support_dof
    d.qpos[sq] = support[0]
    mujoco.mj_forward(m, d)
    controller.reset()
    reader = SensorReader(model)
    sens = np.zeros(reader.size)
    q, qd, tau = np.zeros(n), np.zeros(n), np.zeros(n)
    qadr, vadr, cadr = model.qpos_adr, model.dof_adr, model.joint_ctrl
    diag = model.m_diag_adr[sd]

    rec_qpos = np.zeros((steps, m.nq))
    rec_qvel = np.zeros((steps, m.nv))
    rec_R = np.zeros((steps, n, NR))
    rec_tau = np.zeros((steps, n))
    rec_ft = np.zeros((steps, 3))
    status, last = STATUS_OK, steps
    report = max(1, steps // 100)
    R = controller.arrays.R

    for k in range(steps):
        mujoco.mj_step1(m, d)
        if k % every == 0:
            reader.read(d.sensordata, sens)
            kc = k // every
            controller.step(kc, sens, noise_table[kc], set_point[k], set_rate[k])
        np.take(d.qpos, qadr, out=q)
        np.take(d.qvel, vadr, out=qd)
        status = controller.finish(q, qd, float(d.qpos[sq[1]]), fall_angle, tau)
        d.ctrl[cadr] = tau
        d.ctrl[model.support_ctrl] = drive.force(k, d.qpos[sq], d.qvel[sd], d.M[diag])
        if push_body.size:
            _apply_pushes(d, k, push_force, push_point, push_body)
        rec_qpos[k] = d.qpos
        rec_qvel[k] = d.qvel
        rec_R[k] = R
        rec_tau[k] = tau
        mujoco.mj_step2(m, d)
        rec_ft[k] = d.sensordata[reader.ankle_ft]
        if status != STATUS_OK or d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            last = k + 1
            break
        if progress is not None and (k + 1) % report == 0:
            progress((k + 1) / steps)

    outcome: Outcome = "completed"
    fall_time: float | None = None
    if last < steps:
        outcome = "fell" if status == STATUS_FELL else "unstable"
        fall_time = float(time[last - 1])
    elif progress is not None:
        progress(1.0)

    data = _table(
        model,
        profile,
        time[:last],
        rec_qpos[:last],
        rec_qvel[:last],
        rec_R[:last],
        rec_tau[:last],
        rec_ft[:last],
        set_point[:last],
        push_force[:last],
        push_point,
        push_body,
    )
    meta: dict[str, Any] = {
        "declab_version": __version__,
        "mujoco_version": mujoco.__version__,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "body": _describe_chain(chain),
        "controller": controller.describe(),
        "stimulus": stimulus.describe() if stimulus is not None else {"kind": "quiet_stance"},
        "noise": dict(vars(noise)),
        "duration": float(duration),
        "dt": float(dt),
        "seed": int(seed),
        "fall_angle": float(fall_angle),
        "outcome": outcome,
        "fall_time": fall_time,
        "steps": int(last),
    }
    meta.update(metadata or {})
    return Trial(data=data, metadata=meta)


# ---------------------------------------------------------------- helpers
def _install_passive(model: BodyModel, controller: DecChain) -> None:
    """Give the body's joints the modules' passive stiffness and damping (eq. 3).

    Passive torques are the musculoskeletal system's own, with no delay; as
    MuJoCo joint stiffness (spring reference 0) and damping they are
    integrated implicitly, which keeps short, light links stable at 1 ms.
    """
    k, c = controller.passive_coefficients()
    m = model.model
    joint_ids = [m.dof_jntid[v] for v in model.dof_adr]
    m.jnt_stiffness[joint_ids] = k
    m.dof_damping[model.dof_adr] = c
    m.qpos_spring[model.qpos_adr] = 0.0


def _set_points(profile: StimulusProfile, chain: Chain, dt: float) -> tuple[Array, Array]:
    """Set points and their rates per module, (T, N) each."""
    t = profile.time.size
    sp = np.zeros((t, chain.n))
    for joint, values in profile.set_points.items():
        sp[:, chain.joint_index(joint)] += values
    rate = np.asarray(np.gradient(sp, dt, axis=0), dtype=np.float64) if t > 1 else sp * 0.0
    return sp, rate


def _pushes(
    profile: StimulusProfile, chain: Chain, model: BodyModel
) -> tuple[Array, Array, NDArray[np.int64]]:
    """Push forces (T, P), application heights (P,), MuJoCo body ids (P,)."""
    if not profile.pushes:
        return np.zeros((profile.time.size, 0)), np.zeros(0), np.zeros(0, dtype=np.int64)
    force = np.column_stack([p.force for p in profile.pushes])
    for p in profile.pushes:
        link = chain.links[chain.link_index(p.link)]
        check_range(f"push.height (link {p.link!r})", p.height, 0.0, link.length)
    height = np.array([p.height for p in profile.pushes])
    ids = np.array(
        [model.body_ids[chain.link_index(p.link)] for p in profile.pushes], dtype=np.int64
    )
    return force, height, ids


def _apply_pushes(
    d: mujoco.MjData, k: int, force: Array, height: Array, bodies: NDArray[np.int64]
) -> None:
    """Horizontal forces at points along links, as COM wrenches in ``xfrc_applied``."""
    d.xfrc_applied[bodies] = 0.0
    for i, b in enumerate(bodies):
        f = force[k, i]
        if f == 0.0:
            continue
        # Point on the link: its joint (body origin) + height along its z axis.
        point = d.xpos[b] + height[i] * d.xmat[b].reshape(3, 3)[:, 2]
        r = point - d.xipos[b]
        d.xfrc_applied[b, 0] += f
        d.xfrc_applied[b, 4] += r[2] * f  # torque about y: r_z F_x - r_x F_z


def _table(
    model: BodyModel,
    profile: StimulusProfile,
    time: Array,
    qpos: Array,
    qvel: Array,
    R: Array,
    tau: Array,
    ft: Array,
    set_point: Array,
    push_force: Array,
    push_height: Array,
    push_body: NDArray[np.int64],
) -> pd.DataFrame:
    """The trial's table, built once (column names are a public interface)."""
    chain = model.chain
    t = time.size
    sq = model.support_qpos
    tilt, trans = qpos[:, sq[1]], qpos[:, sq[0]]
    q = qpos[:, model.qpos_adr]
    qd = qvel[:, model.dof_adr]
    angles = tilt[:, None] + np.cumsum(q, axis=1)
    kin = chain_kinematics(chain, trans, angles)
    cols: dict[str, Array] = {
        "time": time,
        "support_tilt": tilt,
        "support_translation": trans,
        "support_tilt_command": profile.support_tilt[:t],
        "support_translation_command": profile.support_translation[:t],
    }
    for j, link in enumerate(chain.links):
        cols[f"{link.name}_angle_space"] = angles[:, j]
    for j, joint in enumerate(chain.joint_names):
        cols[f"{joint}_angle"] = q[:, j]
        cols[f"{joint}_velocity"] = qd[:, j]
        cols[f"{joint}_torque"] = tau[:, j]
        for p, part in enumerate(TORQUE_PARTS):
            cols[f"{joint}_torque_{part}"] = R[:, j, p]
    com_x = kin.body_com_x - trans
    cols["com_x"], cols["com_z"] = com_x, kin.body_com_z
    cols["com_angle"] = np.arctan2(com_x, kin.body_com_z)
    cols["cop_x"] = _cop(ft, q[:, 0], chain.ankle_height)
    # Estimates beside their true values.
    truth = _true_disturbances(model, time, tilt, angles, kin, push_force, push_height, push_body)
    est_cols = (R_EST_TILT, R_EST_GRAVITY, R_EST_ACCEL, R_EST_CONTACT)
    for j, joint in enumerate(chain.joint_names):
        for e, name in enumerate(ESTIMATES):
            cols[f"{joint}_est_{name}"] = R[:, j, est_cols[e]]
            cols[f"{joint}_true_{name}"] = truth[name][:, j]
    for j, joint in enumerate(chain.joint_names):
        if joint in profile.set_points:
            cols[f"{joint}_set_point"] = set_point[:, j]
    if push_force.shape[1]:
        cols["push_force"] = push_force.sum(axis=1)
    return pd.DataFrame(cols)


def _cop(ft: Array, ankle: Array, ankle_height: float) -> Array:
    """Centre of pressure along the support, from the ankle force/torque, m.

    ``ft`` holds the force (x, z) and torque (y) the feet exert on the lowest
    link, in that link's frame. Rotated into the support frame, the ground
    reaction balances them about the ankle: ``x_c = -(T_y + d F_x) / F_z``,
    with ``d`` the ankle height above the sole (foot mass neglected).
    """
    c, s = np.cos(ankle), np.sin(ankle)
    fx = c * ft[:, 0] + s * ft[:, 1]
    fz = -s * ft[:, 0] + c * ft[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cop = -(ft[:, 2] + ankle_height * fx) / fz
    out: Array = np.where(np.abs(fz) > 1e-9, cop, np.nan)
    return out


def _true_disturbances(
    model: BodyModel,
    time: Array,
    tilt: Array,
    angles: Array,
    kin: Any,
    push_force: Array,
    push_height: Array,
    push_body: NDArray[np.int64],
) -> dict[str, Array]:
    """True value of each estimate per module, (T, N), from the true kinematics.

    tilt: the supporting link's space angle (rad); gravity: ``m^UP g CoM_x``;
    acceleration: the torque of the joint's own linear acceleration (eq. 13);
    contact: the torque of the push forces about the joint (N m).
    """
    from declab.dec import kernels
    from declab.units import GRAVITY

    # The controller's kernels (eqs. 8, 13), applied element-wise to (T, N) arrays.
    gravity_torque: Any = kernels.gravity_torque
    inertial_torque: Any = kernels.inertial_torque

    t, n = angles.shape
    support_angle = np.column_stack([tilt, angles[:, :-1]]) if n > 1 else tilt[:, None]
    grav = gravity_torque(kin.m_up[None, :], kin.com_x, GRAVITY)
    if t >= 3:
        dt = float(time[1] - time[0])
        ax = np.gradient(np.gradient(kin.joint_x, dt, axis=0), dt, axis=0)
        az = np.gradient(np.gradient(kin.joint_z, dt, axis=0), dt, axis=0)
    else:
        ax = az = np.zeros((t, n))
    acc = inertial_torque(kin.m_up[None, :], kin.com_x, kin.com_z, ax, az)
    contact = np.zeros((t, n))
    link_of_body = {int(b): i for i, b in enumerate(model.body_ids)}
    for p, b in enumerate(push_body):
        li = link_of_body[int(b)]
        # A horizontal force F_x at height z has the moment (z - z_joint) F_x.
        pz = kin.joint_z[:, li] + push_height[p] * np.cos(angles[:, li])
        for j in range(li + 1):
            contact[:, j] += (pz - kin.joint_z[:, j]) * push_force[:, p]
    return {"tilt": support_angle, "gravity": grav, "acceleration": acc, "contact": contact}


def _describe_chain(chain: Chain) -> dict[str, Any]:
    return {
        "name": chain.name,
        "height": chain.height,
        "mass": chain.mass,
        "head_height": chain.head_height,
        "ankle_height": chain.ankle_height,
        "links": [
            {
                "name": lk.name,
                "joint": lk.joint,
                "mass": lk.mass,
                "length": lk.length,
                "com": lk.com,
                "inertia": lk.inertia,
            }
            for lk in chain.links
        ],
    }
