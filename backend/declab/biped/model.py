"""The biped's 3D MuJoCo model, built with ``MjSpec`` (MuJoCo 4.0.1).

Kinematic tree (x forward, y left, z up; the sole on the platform at z = 0)::

    world
    ├─ platform_x     slide "platform_x" (m)
    │  └─ platform_y  slide "platform_y" (m)
    │     └─ platform hinge "platform_roll" (about +x), hinge "platform_pitch"
    │                 (about +y), both through the ankle line's midpoint
    └─ pelvis         free joint
       ├─ thigh_<s>   hinge "hip_roll_<s>" (x), "hip_pitch_<s>" (y)    s = l, r
       │  └─ shank_<s>  hinge "knee_<s>" (y)
       │     └─ foot_<s>  hinge "ankle_pitch_<s>" (y), "ankle_roll_<s>" (x);
       │                  four sole spheres (the only colliding geoms)
       └─ upper       hinge "lumbosacral_roll" (x); head (IMU site), arms
                      fixed to it

The feet stand on the platform through contacts (friction 1), so each
foot's load and COP are real: each sole sphere sits in a touch-sensor site
(its normal contact force).

Contacts that hold (:data:`CONTACT`, issue 23): MuJoCo's contacts are soft,
and with its defaults (pyramidal friction cone, ``impratio`` 1, no no-slip
pass) the loaded soles creep on a tilting platform: over 60 s of a ±4 deg,
0.08 Hz roll tilt the soles slid up to 50-62 mm relative to the platform and
the stance widened from 176 to 267-294 mm; under the same pitch tilt, 10 mm
(measured, ``benchmarks/biped_contacts.py``). Real feet at 4 deg with
friction 1 do not move. The biped uses the elliptic cone, ``impratio`` 10
(friction constraints ten times harder than the normal ones) and 10 no-slip
iterations (MuJoCo's post-solve that removes the residual slip of the soft
friction constraints): 0.16-0.20 mm (roll) and 0.07-0.08 mm (pitch) over
60 s, for a 60 s trial 1.0-1.4x as long as with the defaults on a loaded
machine (figures and the other variants in ``benchmarks/biped_contacts.md``).
Cheaper variants fail or keep little margin: the pyramidal cone with no-slip
and the elliptic cone with ``impratio`` 100 (no no-slip) fall under the pitch
tilt (the stiff friction rows destabilise the loop); the elliptic cone alone
creeps 21 mm, with ``impratio`` 10 1.6 mm, with ``impratio`` 30 0.57 mm (half
the 1 mm a test allows).

Under one leg's load (a reactive step, a push that lifts a foot) these
contacts, with MuJoCo's 20 ms contact time constant (``solref``), let a
loaded sole sink 4-10 mm and slide 1-12 mm. :data:`STIFF_CONTACT` (``solref``
2 ms, twice the time step, the stiffest MuJoCo takes; ``impratio`` 1) holds
those within 0.1-1.0 mm of penetration and 0.2-2.9 mm of slip, and lifts the
lateral push that standing survives from 150 to 170 N, but under a 2 deg,
1 Hz roll tilt, which unloads each foot every cycle, the feet then walk
13-20 cm over 12 s (the default: 8 mm): it is not the default
(``benchmarks/biped_contacts.md``, "Under one leg's load"). The foot
unloads because the COM sways 2.2 cm at 1 Hz, which asks 11-13 cm of COP
of a stance that holds 12 before a foot lifts (the hips' torque stays under
half the stance's load/unload capacity); with the four-bar servo's ``kd``
at 0 the feet stay loaded and the stiff contacts walk 9 mm, but the lateral
step then falls; ``BipedDec(hip_limit=True)`` halves the walk (65 mm)
(``benchmarks/biped_contacts_roll.py``, "Why a foot unloads"). The four-bar
without its servo's rate term (:data:`~declab.biped.controller.
LOW_RATE_FOUR_BAR` with ``hip_limit``) keeps the stiff feet loaded (2.7 mm
in 60 s) and the step pushes within 1 mm of loaded slip laterally, but
under-damps a large sway (the standing push limit 174 -> 156 N): an option
("The four-bar without its rate term").

The platform is driven like the sagittal model's support
(:class:`declab.body.model.SupportDrive`): its four
joints carry an armature of 1e6 (four orders of magnitude above the body) and
a motor whose force is the profile's discrete feed-forward acceleration plus a
stiff PD, times the mass-matrix diagonal. The semi-implicit step then follows
the sampled profile exactly, up to the body's reaction on an armature of 1e6
(under 1e-6 of the stimulus, measured in the tests); a mocap platform would
move exactly but with zero velocity for the contact solver, so a translating
platform would slide under the soles instead of carrying them.

Angles: MuJoCo's hinge angle is the child's rotation about the axis relative
to its parent. The DEC convention (eq. 4) is the upper link's space angle
minus the lower's, so for the leg joints (the child is the lower link) it is
``-qpos`` and the DEC torque is ``-ctrl``; for the lumbosacral joint (the child
is the upper link) both keep their sign (:data:`DEC_SIGN`). Pitch: positive
when the upper end moves forward (about +y); roll: about +x, positive when the
upper end moves to the right (-y).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from declab.biped.body import BODY_JOINTS, DEC_SIGN, LEGS, SOLE_RADIUS, BipedBody
from declab.body.model import SUPPORT_ARMATURE
from declab.units import GRAVITY

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "BODY_JOINTS",
    "CONTACT",
    "DEC_SIGN",
    "PLATFORM_JOINTS",
    "SEGMENTS",
    "STIFF_CONTACT",
    "BipedModel",
    "ContactSettings",
    "build_biped_model",
    "foot_points",
    "sole_centres",
    "sole_slip",
]

#: Platform joints: translation x, y (m), roll, pitch (rad).
PLATFORM_JOINTS = ("platform_x", "platform_y", "platform_roll", "platform_pitch")
#: Recorded segments (MuJoCo body names).
SEGMENTS = (
    "foot_l",
    "foot_r",
    "shank_l",
    "shank_r",
    "thigh_l",
    "thigh_r",
    "pelvis",
    "upper",
)


@dataclass(frozen=True)
class ContactSettings:
    """MuJoCo's contact options for the soles on the platform (``mjOption``
    and the colliding geoms' ``solref`` / ``solimp``).

    Attributes:
        cone: ``"elliptic"`` or ``"pyramidal"`` friction cone.
        impratio: Ratio of the friction to the normal constraints' impedance (>= 1).
        noslip_iterations: No-slip solver iterations after the main solve (0: none).
        solref: The contacts' reference ``(timeconst s, dampratio)`` (MuJoCo's
            default ``(0.02, 1)``; the time constant at least twice the time step).
        solimp: The contacts' impedance ``(dmin, dmax, width m, midpoint, power)``
            (MuJoCo's default ``(0.9, 0.95, 0.001, 0.5, 2)``).
    """

    cone: str = "elliptic"
    impratio: float = 10.0
    noslip_iterations: int = 10
    solref: tuple[float, float] = (0.02, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)

    def apply(self, model: mujoco.MjModel) -> None:
        """Set these options on a compiled model: its ``opt`` and every
        colliding geom's (the platform's and the sole spheres') ``solref`` and
        ``solimp`` (a pair mixes its two geoms' values: the same on both)."""
        cones = {
            "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC,
            "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
        }
        opt = model.opt
        opt.cone = cones[self.cone]
        opt.impratio = self.impratio
        opt.noslip_iterations = self.noslip_iterations
        colliding = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        model.geom_solref[colliding] = self.solref
        model.geom_solimp[colliding] = self.solimp


#: The biped's contact settings (see the module docstring).
CONTACT = ContactSettings()
#: The stiff contacts of the one-legged-load study (``benchmarks/biped_contacts.md``):
#: under 1 mm of penetration in the reactive steps, but the feet walk away under a
#: 2 deg, 1 Hz roll tilt; not the default.
STIFF_CONTACT = ContactSettings(impratio=1.0, solref=(0.002, 1.0))
#: MuJoCo's defaults (the biped's contacts before issue 23), for comparison.
DEFAULT_CONTACT = ContactSettings("pyramidal", 1.0, 0)


@dataclass
class BipedModel:
    """A compiled biped model and the addresses the simulation needs.

    Attributes:
        body: The segment data it was built from.
        model: The compiled ``mujoco.MjModel``.
        qpos_adr, dof_adr, ctrl: Per :data:`BODY_JOINTS`, shape (11,).
        platform_qpos, platform_dof, platform_ctrl: Per :data:`PLATFORM_JOINTS`, (4,).
        segment_ids: MuJoCo body id per :data:`SEGMENTS`, (8,).
        sensor_adr: ``sensordata`` address per sensor name.
        touch_adr: ``sensordata`` address of each sole sphere's touch sensor,
            (2, 4): per leg, per corner.
        corners: Sole sphere positions in their foot's frame, (4, 3), m.
        free_qpos: qpos address of the pelvis free joint (7 slots).
    """

    body: BipedBody
    model: mujoco.MjModel
    qpos_adr: NDArray[np.int64]
    dof_adr: NDArray[np.int64]
    ctrl: NDArray[np.int64]
    platform_qpos: NDArray[np.int64]
    platform_dof: NDArray[np.int64]
    platform_ctrl: NDArray[np.int64]
    segment_ids: NDArray[np.int64]
    sensor_adr: dict[str, int]
    touch_adr: NDArray[np.int64]
    corners: NDArray[np.float64]
    free_qpos: int

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    def initial_qpos(self, lean: float | None = None) -> NDArray[np.float64]:
        """The stance, soles flat on the level platform, shape (nq,): the
        body above the ankles tilted forward by ``lean`` rad (default: its
        :attr:`~declab.biped.body.BipedBody.stance_lean`; 0: upright) about
        the ankle line as one rigid piece (the pelvis turned about +y and
        carried along the arc, the ankle pitch joints turned back by the same
        angle so that the feet stay flat)."""
        q = np.zeros(self.model.nq)
        a, b = self.free_qpos, self.body
        lean = b.stance_lean if lean is None else lean
        reach = b.hip_height - b.ankle_height
        x, z = reach * np.sin(lean), b.ankle_height + reach * np.cos(lean)
        q[a : a + 7] = [x, 0.0, z, np.cos(0.5 * lean), 0.0, np.sin(0.5 * lean), 0.0]
        for s in LEGS:
            q[self.qpos_adr[BODY_JOINTS.index(f"ankle_pitch_{s}")]] = -lean
        return q


def _inertial(b: mujoco.MjsBody, mass: float, ipos: list[float], inertia: list[float]) -> None:
    b.mass, b.ipos, b.inertia, b.explicitinertial = mass, ipos, inertia, True


def _visual(
    b: mujoco.MjsBody, name: str, kind: mujoco.mjtGeom, rgba: list[float], **kw: object
) -> None:
    b.add_geom(name=name, type=kind, rgba=rgba, contype=0, conaffinity=0, **kw)


def _platform(spec: mujoco.MjSpec, ha: float) -> None:
    hinge, slide = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
    px = spec.worldbody.add_body(name="platform_x")
    _inertial(px, 1.0, [0, 0, 0], [1.0, 1.0, 1.0])
    px.add_joint(name="platform_x", type=slide, axis=[1, 0, 0], armature=SUPPORT_ARMATURE)
    py = px.add_body(name="platform_y")
    _inertial(py, 1.0, [0, 0, 0], [1.0, 1.0, 1.0])
    py.add_joint(name="platform_y", type=slide, axis=[0, 1, 0], armature=SUPPORT_ARMATURE)
    plat = py.add_body(name="platform")
    _inertial(plat, 1.0, [0, 0, 0], [1.0, 1.0, 1.0])
    for name, axis in (("platform_roll", [1, 0, 0]), ("platform_pitch", [0, 1, 0])):
        plat.add_joint(name=name, type=hinge, axis=axis, pos=[0, 0, ha], armature=SUPPORT_ARMATURE)
    plat.add_geom(
        name="platform",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.9, 0.9, 0.02],  # room for a reactive step (issue 23)
        pos=[0.05, 0, -0.02],
        rgba=[0.55, 0.57, 0.6, 1],
        contype=0,
        conaffinity=1,
    )


def _leg(
    spec: mujoco.MjSpec, pelvis: mujoco.MjsBody, body: BipedBody, side: str
) -> NDArray[np.float64]:
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    capsule, box, sphere = (
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_BOX,
        mujoco.mjtGeom.mjGEOM_SPHERE,
    )
    s = 1.0 if side == "l" else -1.0
    y = 0.5 * s * body.hip_width
    th, sh = body.thigh, body.shank
    # the leg splayed about x so that its foot stands at the stance width (the
    # left foot out to +y), the foot turned back level: qpos 0 is the stance
    half = 0.5 * s * body.leg_splay
    splay, level = [np.cos(half), np.sin(half), 0, 0], [np.cos(half), -np.sin(half), 0, 0]
    thigh = pelvis.add_body(name=f"thigh_{side}", pos=[0, y, 0], quat=splay)
    _inertial(
        thigh, th.mass, [0, 0, -th.length + th.com], [th.inertia, th.inertia, 0.2 * th.inertia]
    )
    thigh.add_joint(name=f"hip_roll_{side}", type=hinge, axis=[1, 0, 0])
    thigh.add_joint(name=f"hip_pitch_{side}", type=hinge, axis=[0, 1, 0])
    _visual(
        thigh,
        f"thigh_{side}",
        capsule,
        [0.35, 0.55, 0.85, 1],
        fromto=[0, 0, 0, 0, 0, -th.length],
        size=[0.065, 0, 0],
    )
    shank = thigh.add_body(name=f"shank_{side}", pos=[0, 0, -th.length])
    _inertial(
        shank, sh.mass, [0, 0, -sh.length + sh.com], [sh.inertia, sh.inertia, 0.2 * sh.inertia]
    )
    shank.add_joint(name=f"knee_{side}", type=hinge, axis=[0, 1, 0])
    _visual(
        shank,
        f"shank_{side}",
        capsule,
        [0.85, 0.55, 0.35, 1],
        fromto=[0, 0, 0, 0, 0, -sh.length],
        size=[0.05, 0, 0],
    )
    foot = shank.add_body(name=f"foot_{side}", pos=[0, 0, -sh.length], quat=level)
    fl, fb, ha, r = body.foot_length, body.foot_breadth, body.ankle_height, SOLE_RADIUS
    i_foot = body.foot_mass * (0.475 * fl) ** 2  # Winter Table 4.1 gyration
    _inertial(foot, body.foot_mass, [0.25 * fl, 0, -0.5 * ha], [0.3 * i_foot, i_foot, i_foot])
    foot.add_joint(name=f"ankle_pitch_{side}", type=hinge, axis=[0, 1, 0])
    foot.add_joint(name=f"ankle_roll_{side}", type=hinge, axis=[1, 0, 0])
    _visual(
        foot,
        f"foot_{side}",
        box,
        [0.3, 0.3, 0.35, 1],
        size=[0.5 * fl, 0.5 * fb, 0.5 * ha - 0.5 * r],
        pos=[0.25 * fl, 0, -0.5 * ha + 0.5 * r],
    )
    back, front, side_reach = body.sole_levers
    corners = np.array(
        [[x, yy, -ha + r] for x in (-back, front) for yy in (side_reach, -side_reach)]
    )
    for k, c in enumerate(corners):
        foot.add_geom(
            name=f"sole_{side}{k}",
            type=sphere,
            size=[r, 0, 0],
            pos=list(c),
            rgba=[0.2, 0.2, 0.2, 1],
            contype=1,
            conaffinity=0,
            condim=3,
        )
        foot.add_site(name=f"touch_{side}{k}", type=sphere, size=[1.6 * r, 0, 0], pos=list(c))
        spec.add_sensor(
            name=f"touch_{side}{k}",
            type=mujoco.mjtSensor.mjSENS_TOUCH,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"touch_{side}{k}",
        )
    return corners


def _upper(pelvis: mujoco.MjsBody, body: BipedBody) -> None:
    capsule, sphere = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE
    up = body.upper
    upper = pelvis.add_body(name="upper", pos=[0, 0, body.pelvis.length])
    _inertial(upper, up.mass, [0, 0, up.com], [up.inertia, up.inertia, 0.3 * up.inertia])
    upper.add_joint(name="lumbosacral_roll", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0])
    h = body.height
    shoulder = 0.818 * h - (body.hip_height + body.pelvis.length)
    _visual(
        upper,
        "torso",
        capsule,
        [0.85, 0.55, 0.35, 1],
        fromto=[0, 0, 0.05, 0, 0, shoulder - 0.05],
        size=[0.13, 0, 0],
    )
    _visual(
        upper,
        "head",
        sphere,
        [0.9, 0.75, 0.6, 1],
        size=[0.06 * h, 0, 0],
        pos=[0, 0, body.head_height - 0.01 * h],
    )
    for s in (1.0, -1.0):
        y = s * 0.13 * h
        _visual(
            upper,
            f"arm_{'l' if s > 0 else 'r'}",
            capsule,
            [0.35, 0.55, 0.85, 1],
            fromto=[0, y, shoulder, 0, y, shoulder - 0.33 * h],
            size=[0.04, 0, 0],
        )
    upper.add_site(name="head", pos=[0, 0, body.head_height], size=[0.02, 0, 0])


def build_biped_model(
    body: BipedBody, dt: float = 0.001, contact: ContactSettings = CONTACT
) -> BipedModel:
    """Build and compile the biped's MuJoCo model, time step ``dt`` s, soles
    on the platform with ``contact``'s settings."""
    spec = mujoco.MjSpec()
    spec.modelname = "declab_biped"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = dt
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    _platform(spec, body.ankle_height)
    pelvis = spec.worldbody.add_body(name="pelvis", pos=[0, 0, body.hip_height])
    p = body.pelvis
    _inertial(pelvis, p.mass, [0, 0, p.com], [p.inertia, p.inertia, p.inertia])
    pelvis.add_freejoint(name="pelvis_free")
    _visual(
        pelvis,
        "pelvis",
        mujoco.mjtGeom.mjGEOM_BOX,
        [0.85, 0.55, 0.35, 1],
        size=[0.08, 0.5 * body.hip_width + 0.04, 0.5 * p.length],
        pos=[0, 0, 0.5 * p.length],
    )
    corners = np.zeros((4, 3))
    for side in LEGS:
        corners = _leg(spec, pelvis, body, side)
    _upper(pelvis, body)
    for name in (*PLATFORM_JOINTS, *BODY_JOINTS):
        spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT).set_to_motor()
    s, site, jnt, act = (
        mujoco.mjtSensor,
        mujoco.mjtObj.mjOBJ_SITE,
        mujoco.mjtObj.mjOBJ_JOINT,
        mujoco.mjtObj.mjOBJ_ACTUATOR,
    )
    for name, kind in (
        ("head_quat", s.mjSENS_FRAMEQUAT),
        ("head_gyro", s.mjSENS_GYRO),
        ("head_acc", s.mjSENS_ACCELEROMETER),
    ):
        spec.add_sensor(name=name, type=kind, objtype=site, objname="head")
    for suffix, kind in (("pos", s.mjSENS_JOINTPOS), ("vel", s.mjSENS_JOINTVEL)):
        for name in BODY_JOINTS:
            spec.add_sensor(name=f"{name}_{suffix}", type=kind, objtype=jnt, objname=name)
    for name in BODY_JOINTS:
        spec.add_sensor(name=f"{name}_frc", type=s.mjSENS_ACTUATORFRC, objtype=act, objname=name)
    model = spec.compile()
    contact.apply(model)
    return _index(body, model, corners)


def _index(body: BipedBody, model: mujoco.MjModel, corners: NDArray[np.float64]) -> BipedModel:
    obj = mujoco.mjtObj
    jid = [mujoco.mj_name2id(model, obj.mjOBJ_JOINT, n) for n in BODY_JOINTS]
    pid = [mujoco.mj_name2id(model, obj.mjOBJ_JOINT, n) for n in PLATFORM_JOINTS]
    aid = lambda n: mujoco.mj_name2id(model, obj.mjOBJ_ACTUATOR, n)  # noqa: E731
    sensor_adr = {model.sensor(k).name: int(model.sensor_adr[k]) for k in range(model.nsensor)}
    free = mujoco.mj_name2id(model, obj.mjOBJ_JOINT, "pelvis_free")
    i64 = np.int64
    return BipedModel(
        body=body,
        model=model,
        qpos_adr=np.array([model.jnt_qposadr[i] for i in jid], dtype=i64),
        dof_adr=np.array([model.jnt_dofadr[i] for i in jid], dtype=i64),
        ctrl=np.array([aid(n) for n in BODY_JOINTS], dtype=i64),
        platform_qpos=np.array([model.jnt_qposadr[i] for i in pid], dtype=i64),
        platform_dof=np.array([model.jnt_dofadr[i] for i in pid], dtype=i64),
        platform_ctrl=np.array([aid(n) for n in PLATFORM_JOINTS], dtype=i64),
        segment_ids=np.array(
            [mujoco.mj_name2id(model, obj.mjOBJ_BODY, n) for n in SEGMENTS], dtype=i64
        ),
        sensor_adr=sensor_adr,
        touch_adr=np.array(
            [[sensor_adr[f"touch_{s}{k}"] for k in range(4)] for s in LEGS], dtype=i64
        ),
        corners=corners,
        free_qpos=int(model.jnt_qposadr[free]),
    )


def foot_points(
    bm: BipedModel, qpos: NDArray[np.float64], local: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Points fixed in each foot (``local``, (P, 3), m, in the foot's frame) in
    the platform's frame, per recorded frame: ``qpos`` (T, nq) -> (T, 2, P, 3),
    m (left, right; x forward, y left, z up on the platform); one forward
    kinematics per frame."""
    m = bm.model
    d = mujoco.MjData(m)
    plat = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "platform")
    feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"foot_{s}") for s in LEGS]
    out = np.zeros((qpos.shape[0], 2, local.shape[0], 3))
    for t in range(qpos.shape[0]):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        rp = d.xmat[plat].reshape(3, 3)
        for i, f in enumerate(feet):
            world = d.xpos[f] + local @ d.xmat[f].reshape(3, 3).T
            out[t, i] = (world - d.xpos[plat]) @ rp
    return out


def sole_centres(bm: BipedModel, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each sole's centre (the mean of its four contact spheres) in the
    platform's frame, per recorded frame: ``qpos`` (T, nq) -> (T, 2, 3), m
    (:func:`foot_points`). A foot that holds keeps its x and y: their change
    over a trial is the feet's slip (creep)."""
    return foot_points(bm, qpos, bm.corners.mean(axis=0)[None])[:, :, 0]


def sole_slip(bm: BipedModel, table: pd.DataFrame) -> tuple[float, NDArray[np.float64]]:
    """The feet's slip over a recorded trial: the largest horizontal
    displacement of either sole's centre relative to the platform from the
    first frame (m), and the soles' centres (:func:`sole_centres`, (T, 2, 3),
    m) read from ``table``'s ``qpos_*`` columns."""
    cols = [c for c in table.columns if c.startswith("qpos_")]
    soles = sole_centres(bm, table[cols].to_numpy())
    moved = np.linalg.norm((soles - soles[0])[..., :2], axis=-1)
    return float(moved.max()), soles
