"""The MuJoCo model of a sagittal chain, built programmatically with ``MjSpec``.

Kinematic tree (all hinges about +y, so positive angles lean forward, eq. 4)::

    world
    └─ support_base      slide  "support_translation" (x, m)
       └─ support        hinge  "support_tilt" (about the ankle axis, rad; toes down +)
          └─ feet        fixed to the support (no joint)
             └─ link 0   hinge  joint 0 (e.g. "ankle")
                └─ link 1  hinge joint 1 (e.g. "knee") ... top link carries the "head" site

The support follows its commanded profile as if prescribed: its two joints
carry a very large armature, and :class:`SupportDrive` computes the force from
the discrete-time feed-forward acceleration plus a stiff PD on the tracking
error, scaled by the current diagonal of the mass matrix. Body joints are
driven by pure torque motors (``ctrl`` in N m). Contacts are off: the feet are
fixed to the support, so no contact is needed.

Sensors (``sensordata`` layout in :class:`BodyModel`): head orientation
(quaternion), head gyro (rad/s, head frame), head accelerometer (m/s^2,
specific force, head frame), joint positions and velocities, actuator forces,
and the ankle force/torque (for the COP). This module is the only place that
knows MuJoCo's layout; the controller never imports mujoco.

``mjData.userdata`` reserves :data:`USERDATA_SIZE` slots for the fast closed
loop (:mod:`declab.fastloop`): a magic word and the address of the trial's
context block.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from declab.body.anthropometry import Chain
from declab.dec.kernels import jitable
from declab.units import GRAVITY

__all__ = ["USERDATA_SIZE", "BodyModel", "SupportDrive", "build_model", "support_force"]

#: Armature of the support joints (kg for the slide, kg m^2 for the tilt): four
#: orders of magnitude above the body, so the body's reaction barely moves it.
SUPPORT_ARMATURE = 1.0e6
#: Bandwidth of the support's tracking loop, rad/s (well inside 2/dt).
SUPPORT_BANDWIDTH = 2 * np.pi * 40.0
#: ``mjData.userdata`` slots reserved for :mod:`declab.fastloop` (magic word,
#: context-block address).
USERDATA_SIZE = 2


@dataclass
class BodyModel:
    """A compiled MuJoCo model plus the index maps the simulation needs.

    Attributes:
        chain: The chain this model was built from.
        model: The compiled ``mujoco.MjModel``.
        body_ids: MuJoCo body id of each moving link, shape (N,).
        qpos_adr, dof_adr: qpos / dof address of each body joint, shape (N,).
        support_qpos: qpos address of (translation, tilt), shape (2,).
        support_dof: dof address of (translation, tilt), shape (2,).
        support_ctrl: ctrl index of (translation, tilt) drives, shape (2,).
        joint_ctrl: ctrl index of each body-joint motor, shape (N,).
        sensor slices: addresses into ``sensordata`` (see ``sensor_adr``).
    """

    chain: Chain
    model: mujoco.MjModel
    body_ids: NDArray[np.int64]
    qpos_adr: NDArray[np.int64]
    dof_adr: NDArray[np.int64]
    support_qpos: NDArray[np.int64]
    support_dof: NDArray[np.int64]
    support_ctrl: NDArray[np.int64]
    joint_ctrl: NDArray[np.int64]
    sensor_adr: dict[str, int]
    head_site: int
    ankle_site: int
    m_diag_adr: NDArray[np.int64]

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)


def build_model(chain: Chain, dt: float = 0.001) -> BodyModel:
    """Build and compile the MuJoCo model of ``chain`` with time step ``dt`` (s)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"declab_{chain.name}"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = dt
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    spec.nuserdata = USERDATA_SIZE

    hinge, slide = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
    capsule, box = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX
    ha, fl = chain.ankle_height, chain.foot_length

    base = spec.worldbody.add_body(name="support_base")
    _inertial(base, 1.0, [0, 0, 0], [1.0, 1.0, 1.0])
    base.add_joint(
        name="support_translation", type=slide, axis=[1, 0, 0], armature=SUPPORT_ARMATURE
    )
    support = base.add_body(name="support")
    _inertial(support, 1.0, [0, 0, -ha], [1.0, 1.0, 1.0])
    support.add_joint(name="support_tilt", type=hinge, axis=[0, 1, 0], armature=SUPPORT_ARMATURE)
    support.add_geom(
        name="platform",
        type=box,
        size=[0.6, 0.35, 0.02],
        pos=[0.05, 0, -ha - 0.02],
        rgba=[0.55, 0.57, 0.6, 1],
        contype=0,
        conaffinity=0,
    )

    feet = support.add_body(name="feet")
    _inertial(feet, chain.foot_mass, [0.25 * fl, 0, -0.5 * ha], [0.01, 0.01, 0.01])
    feet.add_geom(
        name="feet",
        type=box,
        size=[0.5 * fl, 0.09, 0.5 * ha],
        pos=[0.25 * fl, 0, -0.5 * ha],
        rgba=[0.3, 0.3, 0.35, 1],
        contype=0,
        conaffinity=0,
    )

    parent = feet
    pos = [0.0, 0.0, 0.0]
    link_bodies = []
    for i, link in enumerate(chain.links):
        body = parent.add_body(name=link.name, pos=pos)
        _inertial(
            body, link.mass, [0, 0, link.com], [link.inertia, link.inertia, 0.1 * link.inertia]
        )
        body.add_joint(name=link.joint, type=hinge, axis=[0, 1, 0])
        color = [0.85, 0.55, 0.35, 1] if i % 2 == 0 else [0.35, 0.55, 0.85, 1]
        body.add_geom(
            name=f"{link.name}_geom",
            type=capsule,
            fromto=[0, 0, 0, 0, 0, link.length],
            size=[link.width, 0, 0],
            rgba=color,
            contype=0,
            conaffinity=0,
        )
        body.add_site(name=f"{link.name}_com", pos=[0, 0, link.com], size=[0.02, 0, 0])
        if i == 0:
            body.add_site(name="ankle_ft", pos=[0, 0, 0], size=[0.01, 0, 0])
        link_bodies.append(body)
        parent, pos = body, [0.0, 0.0, link.length]
    parent.add_site(name="head", pos=[0, 0, chain.head_height], size=[0.03, 0, 0])

    for name in ("support_translation", "support_tilt", *chain.joint_names):
        act = spec.add_actuator(
            name=f"{name}_motor", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        act.set_to_motor()

    site, joint, actuator = (
        mujoco.mjtObj.mjOBJ_SITE,
        mujoco.mjtObj.mjOBJ_JOINT,
        mujoco.mjtObj.mjOBJ_ACTUATOR,
    )
    s = mujoco.mjtSensor
    _sensor(spec, "head_quat", s.mjSENS_FRAMEQUAT, site, "head")
    _sensor(spec, "head_gyro", s.mjSENS_GYRO, site, "head")
    _sensor(spec, "head_acc", s.mjSENS_ACCELEROMETER, site, "head")
    for name in ("support_translation", "support_tilt"):
        _sensor(spec, f"{name}_pos", s.mjSENS_JOINTPOS, joint, name)
    for name in chain.joint_names:
        _sensor(spec, f"{name}_pos", s.mjSENS_JOINTPOS, joint, name)
    for name in chain.joint_names:
        _sensor(spec, f"{name}_vel", s.mjSENS_JOINTVEL, joint, name)
    for name in chain.joint_names:
        _sensor(spec, f"{name}_frc", s.mjSENS_ACTUATORFRC, actuator, f"{name}_motor")
    _sensor(spec, "ankle_force", s.mjSENS_FORCE, site, "ankle_ft")
    _sensor(spec, "ankle_torque", s.mjSENS_TORQUE, site, "ankle_ft")

    model = spec.compile()
    j = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)  # noqa: E731
    a = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)  # noqa: E731
    sensor_adr = {model.sensor(k).name: int(model.sensor_adr[k]) for k in range(model.nsensor)}
    joint_ids = [j(n) for n in chain.joint_names]
    support_ids = [j("support_translation"), j("support_tilt")]
    return BodyModel(
        chain=chain,
        model=model,
        body_ids=np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ln) for ln in chain.link_names],
            dtype=np.int64,
        ),
        qpos_adr=np.array([model.jnt_qposadr[i] for i in joint_ids], dtype=np.int64),
        dof_adr=np.array([model.jnt_dofadr[i] for i in joint_ids], dtype=np.int64),
        support_qpos=np.array([model.jnt_qposadr[i] for i in support_ids], dtype=np.int64),
        support_dof=np.array([model.jnt_dofadr[i] for i in support_ids], dtype=np.int64),
        support_ctrl=np.array(
            [a("support_translation_motor"), a("support_tilt_motor")], dtype=np.int64
        ),
        joint_ctrl=np.array([a(f"{n}_motor") for n in chain.joint_names], dtype=np.int64),
        sensor_adr=sensor_adr,
        head_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "head"),
        ankle_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ankle_ft"),
        m_diag_adr=_mass_diagonal_addresses(model),
    )


def _mass_diagonal_addresses(model: mujoco.MjModel) -> NDArray[np.int64]:
    """Address of each dof's diagonal entry in the sparse ``mjData.M``, shape (nv,).

    MuJoCo stores the lower triangle row by row (``M_rowadr``, ``M_rownnz``,
    ``M_colind``); the diagonal is the last entry of its row. Checked here at
    start-up, so a layout change in a future MuJoCo fails loudly, not silently.
    """
    adr = np.asarray(model.M_rowadr + model.M_rownnz - 1, dtype=np.int64)
    if not np.array_equal(np.asarray(model.M_colind)[adr], np.arange(model.nv)):
        raise RuntimeError("unexpected sparse mass-matrix layout in this MuJoCo version")
    return adr


class SupportDrive:
    """Makes the support follow a commanded (translation, tilt) profile.

    For a sampled profile ``p_k`` the semi-implicit Euler step of MuJoCo
    (``v += dt a; q += dt v``) tracks it exactly with the feed-forward
    acceleration ``(p_{k+1} - 2 p_k + p_{k-1}) / dt^2``; a PD loop at
    :data:`SUPPORT_BANDWIDTH` removes what the body's reaction adds. The force
    is the acceleration times the current diagonal of the mass matrix, which the
    armature dominates.

    Args:
        position: Commanded profile, shape (T, 2): (translation m, tilt rad).
        dt: Time step, s.
    """

    def __init__(self, position: NDArray[np.float64], dt: float) -> None:
        p = np.asarray(position, dtype=float)
        padded = np.vstack([p[:1], p, p[-1:]])
        self.position = p
        self.velocity = (padded[1:-1] - padded[:-2]) / dt
        self.acceleration = (padded[2:] - 2 * padded[1:-1] + padded[:-2]) / dt**2
        w = SUPPORT_BANDWIDTH
        self.kp, self.kd = w * w, 2.0 * w

    def force(
        self, k: int, q: NDArray[np.float64], v: NDArray[np.float64], mass: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Generalised force (N, N m) at step ``k`` for support state ``q``, ``v`` (2,)."""
        out: NDArray[np.float64] = support_force(
            self.acceleration[k], self.position[k], self.velocity[k], self.kp, self.kd, q, v, mass
        )
        return out


@jitable
def support_force(
    acc: Any, pos: Any, vel: Any, kp: float, kd: float, q: Any, v: Any, mass: Any
) -> Any:
    """Generalised force on a support joint (N or N m): the commanded
    feed-forward acceleration ``acc`` plus a PD on the tracking error of
    position ``pos`` and velocity ``vel``, times the mass-matrix diagonal.
    Scalars (the fast loop's callback) or arrays (:meth:`SupportDrive.force`)."""
    return mass * (acc + kp * (pos - q) + kd * (vel - v))


def _inertial(body: mujoco.MjsBody, mass: float, ipos: list[float], inertia: list[float]) -> None:
    body.mass = mass
    body.ipos = ipos
    body.inertia = inertia
    body.explicitinertial = True


def _sensor(
    spec: mujoco.MjSpec, name: str, kind: mujoco.mjtSensor, objtype: mujoco.mjtObj, objname: str
) -> None:
    spec.add_sensor(name=name, type=kind, objtype=objtype, objname=objname)
