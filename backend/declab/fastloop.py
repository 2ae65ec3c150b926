"""The fast closed loop: the DEC controller as MuJoCo's own control callback.

Why: sweeps multiply the cost of one trial, so a trial should cost little more
than MuJoCo's stepping itself. A Python loop around ``mj_step1``/``mj_step2``
pays the interpreter on every physics step; here the whole per-step work (read
the sensors, run the controller, drive the support, apply pushes, record) is
one numba ``cfunc`` that MuJoCo calls inside ``mj_step`` (``mjcb_control``),
and Python only calls ``mj_step(m, d, nstep)`` once per chunk (1 % of the
trial, at least :data:`PROGRESS_MIN_STEPS` steps: for the progress callback
and to stop early after a fall).

One source for the math. The callback runs the very functions the reference
loop runs: the controller's :func:`~declab.dec.step.chain_step` and
:func:`~declab.dec.step.finish_step`, and this module's :func:`apply_pushes`
and :func:`~declab.body.model.support_force` (which
:meth:`~declab.body.model.SupportDrive.force` applies to both support
joints); compiled here, interpreted there. MuJoCo calls the control callback at the point where the
reference loop runs its controller (after the position and velocity stages,
before actuation), so the two loops agree to rounding; the tests hold them to
1e-9 in every recorded column.

Where the trial's state lives. Everything the callback touches lives in numpy
arrays owned by the Python caller for the whole trial: the controller's
arrays, the sensor-noise generator (:class:`~declab.sensors.NoiseGenerator`:
each control step's noise is drawn inside the step, the very rows the
reference loop takes from its table), the stimulus tables, mjData's own
arrays and the record. The record is the trial table's own (columns, T)
block (:class:`Recording`): each step writes one row of a small staging
block, and every :data:`STAGE` steps that block is copied into the table's
rows, so the table needs no copy afterwards and the step writes one memory
stream, not forty. Their addresses and sizes go into a small int64 *context
block* (layout: the ``X_*`` and ``A_*`` constants below); the block's address
goes into ``mjData.userdata[1]`` next to a magic word in ``userdata[0]`` (the
body model reserves :data:`~declab.body.model.USERDATA_SIZE` slots). A context block per
mjData, not a process-global registry, because the callback is
process-global and may see any mjData: the block names the one it belongs to.
The ankle force/torque (acceleration stage) is computed by MuJoCo after the
callback, so the callback records the previous step's and Python the last
one after each chunk; Python also copies the last, partial staging block.

Finding ``userdata`` from a raw ``mjData*``. The callback receives bare
struct pointers. At start-up (once per process) :func:`layout` finds the byte
offset of the ``userdata`` pointer inside ``struct mjData`` by comparing the
struct's 8-byte words with the addresses of the arrays the Python binding
exposes (each must match exactly one word), and the offset of
``mjModel.nuserdata`` by comparing words with two distinctive ``nuserdata``
values; both on two differently sized probe models, which must agree. Every
trial re-checks the words of its own mjData and mjModel. The offsets are
baked into the compiled callback as constants (numba's disk cache keys on
them, so a MuJoCo upgrade that moves a field recompiles, it never misreads;
likewise on a hash of the controller's and the noise generator's sources,
:func:`~declab.dec.kernels.sources_tag`, which numba would not notice). The
first compilation takes some seconds; later processes load it. If any
check fails, :func:`unavailable_reason` says why and
:func:`declab.simulate.simulate` falls back to the Python loop with a warning.

Safety. The callback acts only when the model reserves the userdata slots,
``userdata[0]`` holds the magic word and the context block names this very
mjData; anything else (another model stepped by another thread, the
``mj_forward`` inside MuJoCo's divergence reset, which zeroes userdata)
passes through untouched. Installing is reference-counted under a lock, so
trials may run concurrently from threads; the last one out uninstalls it in a
``finally`` block. A control callback installed by someone else is never
replaced (the trial then runs the Python loop).
"""

from __future__ import annotations

import ctypes
import functools
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from declab.body.model import USERDATA_SIZE, BodyModel, SupportDrive, support_force
from declab.dec.chain import DecChain
from declab.dec.kernels import HAVE_NUMBA, compiled, jitable, jitable_inline, sources_tag
from declab.dec.layout import NCH, NP, NR, NS, NW, STATUS_OK
from declab.dec.step import chain_step, finish_step
from declab.sensors import NoiseGenerator, noise_step
from declab.streaming import stream_fence, stream_store

__all__ = [
    "PROGRESS_MIN_STEPS",
    "FastLoopUnavailableError",
    "LoopSetup",
    "Recording",
    "StructLayout",
    "apply_pushes",
    "layout",
    "progress_interval",
    "run_fast",
    "unavailable_reason",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
Progress = Callable[[float], None]

#: ``userdata[0]`` of an mjData driven by this loop, and word 0 of its context
#: block ("DECLAB" + version 1, as int64 bits).
MAGIC = 0x4445434C41420001

# ------------------------------------------------ context block (int64 words)
# scalars
X_MAGIC, X_DATA, X_K, X_STEPS, X_EVERY, X_N, X_NQ, X_NV, X_NU = range(9)
X_NSENS, X_NNOISE, X_NPUSH, X_LB, X_NBODY, X_NSENSORDATA, X_NM = range(9, 16)
X_STATUS, X_STOP, X_PENDING, X_NCOLS, X_NREC, X_NOISE_ON, X_SP_STRIDE, X_NUNITS = range(16, 24)
# addresses: mjData arrays
A_QPOS, A_QVEL, A_CTRL, A_SENSORDATA, A_XFRC, A_M, A_XPOS, A_XMAT, A_XIPOS = range(24, 33)
# addresses: controller arrays and scratch
A_P, A_S, A_B, A_W, A_R, A_SENS, A_Q, A_QD, A_TAU = range(33, 42)
# addresses: index maps (int64)
A_SENS_INDEX, A_FT_INDEX, A_QADR, A_VADR, A_CADR = range(42, 47)
A_SQ, A_SD, A_SCTRL, A_DIAG, A_PUSH_BODY = range(47, 52)
# addresses: inputs over time and constants
A_SP, A_SPD, A_DRV_POS, A_DRV_VEL, A_DRV_ACC, A_PUSH_F, A_PUSH_H, A_FLOAT = range(52, 60)
# addresses: the record (the table's block, the staging block and its rows,
# the ankle force/torque)
A_TABLE, A_STAGE, A_STAGE_ROWS, A_REC_FT, A_UNITS, A_UNIT_INDEX = range(60, 66)
# addresses: the sensor noise generator (sensors.NoiseGenerator) and its row
A_N_STATE, A_N_STD, A_N_COEF, A_N_VALUE, A_N_WHITE, A_N_ROW = range(66, 72)
NCTX = 72
#: Steps per staging block: the callback records each step as one row of a
#: small (STAGE, channels) block that stays in cache and copies it into the
#: table's rows every STAGE steps. Written straight into the (columns, T)
#: table, the forty-odd channels of a step land in as many memory streams,
#: more than the hardware prefetcher follows: that alone cost 10-15 % of
#: mj_step; a (channels, STAGE) block still touched forty cache lines per
#: step (5 % more than one row).
STAGE = 256
# float constants (A_FLOAT)
F_DT, F_G, F_FALL, F_KP, F_KD = 0, 1, 2, 3, 4
NFLOAT = 5

#: mjData pointer fields whose offsets are found and checked. The callback
#: reads only ``userdata`` through the struct (and every other mjData array
#: through the address the binding gives); the others confirm that those
#: addresses are the very arrays MuJoCo computes with. A field of a zero-size
#: array points where the next array starts, so each of these follows an array
#: that is never empty in the probe models (``qpos``, ``ctrl`` and ``xpos``
#: follow ``buffer``, plugin arrays that can be empty, so they are not here).
DATA_FIELDS = ("qvel", "xfrc_applied", "userdata", "sensordata", "xmat", "xipos", "M")
_SCAN_CHUNK = 64  # words per read; at least this many pointer fields follow M
_SCAN_LIMIT = 1 << 22  # bytes: give up beyond (mjData is ~0.2 MB in MuJoCo 4)


#: The fewest physics steps between two progress reports (see
#: :func:`progress_interval`).
PROGRESS_MIN_STEPS = 1000


def progress_interval(steps: int) -> int:
    """Physics steps between progress reports of a ``steps``-step trial: 1 %
    of the trial, but at least :data:`PROGRESS_MIN_STEPS` (the fast loop
    returns to Python at each report, about 5 us each time: at 1 % of a 10 s
    trial that was 3 % of MuJoCo's stepping time)."""
    return max(1, min(steps, max(steps // 100, PROGRESS_MIN_STEPS)))


class FastLoopUnavailableError(RuntimeError):
    """The fast loop cannot run here (reason in the message)."""


# ------------------------------------------------ kernels shared by both loops
@jitable_inline
def apply_pushes(
    force: Array,
    height: Array,
    bodies: IntArray,
    xfrc: Array,
    xpos: Array,
    xmat: Array,
    xipos: Array,
) -> None:
    """Horizontal push forces at points along links, as COM wrenches.

    Args:
        force: Each push's force along world x at this step, N, (P,).
        height: Each push's point: distance from the link's joint along the
            link, m, (P,).
        bodies: MuJoCo body id of each push's link, (P,).
        xfrc: ``mjData.xfrc_applied`` (nbody, 6), written.
        xpos, xmat, xipos: ``mjData.xpos`` (nbody, 3), ``xmat`` (nbody, 9),
            ``xipos`` (nbody, 3): body frames and COMs.

    The point is the link's frame origin (its joint) plus ``height`` along the
    link's z axis; only the z offset of the point from the COM gives a moment
    about y (``r_z F_x``), as the force is along x.
    """
    for i in range(bodies.shape[0]):
        for c in range(6):
            xfrc[bodies[i], c] = 0.0
    for i in range(bodies.shape[0]):
        f = force[i]
        if f == 0.0:
            continue
        b = bodies[i]
        point_z = xpos[b, 2] + height[i] * xmat[b, 8]
        r_z = point_z - xipos[b, 2]
        xfrc[b, 0] += f
        xfrc[b, 4] += r_z * f  # torque about y: r_z F_x - r_x F_z


@jitable
def flush_stage(
    stage: Array, rows: IntArray, table: Array, units: Array, start: int, count: int
) -> None:
    """Copy the first ``count`` steps of the staging block ``stage`` (STAGE,
    channels) into columns ``start .. start + count`` of their rows ``rows``
    (channels,): rows below ``table.shape[0]`` are the table's (columns, T),
    the rest ``units``' (row - columns), with streaming stores (nothing reads
    them during the trial)."""
    ncols = table.shape[0]
    for c in range(rows.shape[0]):
        r = rows[c]
        row = table[r] if r < ncols else units[r - ncols]
        for i in range(count):
            stream_store(row, start + i, stage[i, c])
    stream_fence()


def staged_rows(rec: Recording) -> IntArray:
    """The row of each staged channel, in the callback's order: every ``qpos``
    entry, then per joint its velocity, active torque and the controller's
    outputs ``R[j, :]`` (table rows), then the rows of ``units`` (numbered
    after the table's, see :func:`flush_stage`)."""
    parts = [rec.qpos_rows]
    for j in range(rec.qvel_rows.size):
        parts += [rec.qvel_rows[j : j + 1], rec.tau_rows[j : j + 1], rec.out_rows[j]]
    parts.append(rec.table.shape[0] + np.arange(rec.units.shape[0]))
    return np.ascontiguousarray(np.concatenate(parts), dtype=np.int64)


# ------------------------------------------------------------ struct layout
@dataclass(frozen=True)
class StructLayout:
    """Byte offsets inside MuJoCo's structs, found at start-up.

    Attributes:
        data: Offset of each :data:`DATA_FIELDS` pointer inside ``mjData``.
        nuserdata: Offset of the int64 ``nuserdata`` inside ``mjModel``.
    """

    data: dict[str, int]
    nuserdata: int

    @property
    def userdata(self) -> int:
        return self.data["userdata"]


def _words(address: int, start: int, count: int) -> NDArray[np.uint64]:
    """A view of ``count`` 8-byte words at ``address + 8 * start`` (no copy)."""
    buf = (ctypes.c_uint64 * count).from_address(address + 8 * start)
    out: NDArray[np.uint64] = np.ctypeslib.as_array(buf)
    return out


def _scan(address: int, targets: dict[str, int]) -> dict[str, list[int]]:
    """Word offsets (bytes) at which each target value occurs, reading the
    struct at ``address`` in chunks from its start and stopping at the first
    chunk after which every target has been seen (so every word read lies
    before a field of the struct, or at most one chunk beyond it)."""
    found: dict[str, list[int]] = {name: [] for name in targets}
    for start in range(0, _SCAN_LIMIT // 8, _SCAN_CHUNK):
        chunk = _words(address, start, _SCAN_CHUNK)
        for name, value in targets.items():
            hits = np.flatnonzero(chunk == np.uint64(value))
            found[name].extend(int(8 * (start + h)) for h in hits)
        if all(found.values()):
            return found
    return found


def _probe_model(links: int, nuserdata: int) -> mujoco.MjModel:
    """A small hinge chain with motors (integrator dynamics, so ``act_dot``
    before ``userdata`` is not empty) and sensors, sized by ``links``."""
    spec = mujoco.MjSpec()
    spec.nuserdata = nuserdata
    parent = spec.worldbody
    for i in range(links):
        body = parent.add_body(name=f"b{i}", pos=[0, 0, 0.5])
        body.add_joint(name=f"j{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05, 0, 0], pos=[0, 0, 0.5])
        act = spec.add_actuator(name=f"a{i}", target=f"j{i}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        act.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
        spec.add_sensor(
            name=f"s{i}",
            type=mujoco.mjtSensor.mjSENS_JOINTPOS,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            objname=f"j{i}",
        )
        parent = body
    return spec.compile()


def _data_targets(d: mujoco.MjData) -> dict[str, int]:
    return {name: int(getattr(d, name).ctypes.data) for name in DATA_FIELDS}


def _find_layout() -> StructLayout:
    """Find and cross-check the offsets on two differently sized probe models."""
    results = []
    for links, nuserdata in ((2, 5003), (5, 7919)):
        m = _probe_model(links, nuserdata)
        d = mujoco.MjData(m)
        found = _scan(d._address, _data_targets(d))
        bad = {name: hits for name, hits in found.items() if len(hits) != 1}
        if bad:
            raise FastLoopUnavailableError(f"mjData pointer fields not found exactly once: {bad}")
        # mjModel: its size fields precede its buffer pointers (the first of
        # which, ``buffer``, holds the address of qpos0, the buffer's first array).
        first_pointer = _scan(m._address, {"qpos0": int(m.qpos0.ctypes.data)})["qpos0"]
        if not first_pointer:
            raise FastLoopUnavailableError("mjModel buffer pointers not found")
        words = _words(m._address, 0, min(first_pointer) // 8)
        hits = [int(8 * h) for h in np.flatnonzero(words == np.uint64(nuserdata))]
        if len(hits) != 1:
            raise FastLoopUnavailableError(f"mjModel.nuserdata not found exactly once: {hits}")
        results.append(StructLayout({n: h[0] for n, h in found.items()}, hits[0]))
    if results[0] != results[1]:
        raise FastLoopUnavailableError("struct offsets differ between probe models")
    return results[0]


@functools.cache
def _layout_or_reason() -> StructLayout | str:
    if not HAVE_NUMBA:
        return "numba is not installed"
    try:
        return _find_layout()
    except FastLoopUnavailableError as exc:
        return str(exc)


def layout() -> StructLayout:
    """The struct offsets (found once per process).

    Raises:
        FastLoopUnavailableError: They could not be found unambiguously.
    """
    found = _layout_or_reason()
    if isinstance(found, str):
        raise FastLoopUnavailableError(found)
    return found


def _check_trial_structs(m: mujoco.MjModel, d: mujoco.MjData, lay: StructLayout) -> str | None:
    """Re-check the offsets on this trial's own mjModel and mjData."""
    for name, address in _data_targets(d).items():
        if int(_words(d._address, lay.data[name] // 8, 1)[0]) != address:
            return f"mjData.{name} is not at the offset found at start-up"
    if int(_words(m._address, lay.nuserdata // 8, 1)[0]) != int(m.nuserdata):
        return "mjModel.nuserdata is not at the offset found at start-up"
    return None


def unavailable_reason(model: BodyModel) -> str | None:
    """Why the fast loop cannot run ``model`` in this process, or ``None``."""
    found = _layout_or_reason()
    if isinstance(found, str):
        return found
    m = model.model
    if m.nuserdata < USERDATA_SIZE:
        return f"the model reserves {m.nuserdata} userdata slots, the loop needs {USERDATA_SIZE}"
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        return "RK4 calls the control callback four times per step"
    current = mujoco.get_mjcb_control()
    if current is not None and current is not _CALLBACK_POINTER:
        return "another MuJoCo control callback is installed"
    return None


# ----------------------------------------------------- the compiled callback
if HAVE_NUMBA:
    from numba import carray, cfunc, njit, types
    from numba.core import cgutils
    from numba.extending import intrinsic, register_jitable

    def _ptr_typer(typingctx: Any, address: Any) -> Any:
        """int64 address -> ``void*`` (for :func:`numba.carray`)."""

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.inttoptr(args[0], cgutils.voidptr_t)

        return types.voidptr(types.int64), codegen

    def _address_typer(typingctx: Any, pointer: Any) -> Any:
        """``void*`` -> int64 address."""

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.ptrtoint(args[0], cgutils.intp_t)

        return types.int64(types.voidptr), codegen

    _ptr: Any = intrinsic(_ptr_typer)
    _address: Any = intrinsic(_address_typer)

    @register_jitable
    def _f64(ctx: Any, slot: int, offset: int, shape: Any) -> Any:
        """The float64 array at ``ctx[slot]`` (+ ``offset`` elements)."""
        return carray(_ptr(ctx[slot] + 8 * offset), shape, np.float64)

    @register_jitable
    def _i64(ctx: Any, slot: int, shape: Any) -> Any:
        """The int64 array at ``ctx[slot]``."""
        return carray(_ptr(ctx[slot]), shape, np.int64)

    @njit(error_model="numpy", inline="always")
    def _physics_step(ctx: Any) -> None:  # pragma: no cover - runs compiled only
        """Everything the reference loop does between ``mj_step1`` and ``mj_step2``.

        Inlined into the callback, as everything it calls per step is
        (:func:`~declab.dec.kernels.jitable_inline`): a call would count
        references to ``ctx`` each step.
        """
        k = ctx[X_K]
        steps = ctx[X_STEPS]
        sensordata = _f64(ctx, A_SENSORDATA, 0, (ctx[X_NSENSORDATA],))
        # The ankle force/torque of the previous step (acceleration stage:
        # computed after the previous callback, still in sensordata now).
        pending = ctx[X_PENDING]
        if pending >= 0:
            ft_index = _i64(ctx, A_FT_INDEX, (3,))
            ft = _f64(ctx, A_REC_FT, 3 * pending, (3,))
            for i in range(3):
                ft[i] = sensordata[ft_index[i]]
            ctx[X_PENDING] = -1
        nu = ctx[X_NU]
        ctrl = _f64(ctx, A_CTRL, 0, (nu,))
        if ctx[X_STOP] != 0 or k >= steps:
            ctx[X_STOP] = 1
            for i in range(nu):  # the trial is over: let the rest of the chunk coast
                ctrl[i] = 0.0
            return
        n, nq, nv = ctx[X_N], ctx[X_NQ], ctx[X_NV]
        qpos = _f64(ctx, A_QPOS, 0, (nq,))
        qvel = _f64(ctx, A_QVEL, 0, (nv,))
        fl = _f64(ctx, A_FLOAT, 0, (NFLOAT,))
        P = _f64(ctx, A_P, 0, (n, NP))
        R = _f64(ctx, A_R, 0, (n, NR))
        every = ctx[X_EVERY]
        if every == 1 or k % every == 0:
            nsens, nnoise = ctx[X_NSENS], ctx[X_NNOISE]
            sens = _f64(ctx, A_SENS, 0, (nsens,))
            sens_index = _i64(ctx, A_SENS_INDEX, (nsens,))
            for i in range(nsens):
                sens[i] = sensordata[sens_index[i]]
            kc = k if every == 1 else k // every
            nrow = _f64(ctx, A_N_ROW, 0, (nnoise,))
            if ctx[X_NOISE_ON] != 0:
                noise_step(
                    carray(_ptr(ctx[A_N_STATE]), (4,), np.uint64),
                    _f64(ctx, A_N_STD, 0, (nnoise,)),
                    _f64(ctx, A_N_COEF, 0, (2,)),
                    _f64(ctx, A_N_VALUE, 0, (nnoise,)),
                    _f64(ctx, A_N_WHITE, 0, (nnoise,)),
                    kc == 0,
                    nrow,
                )
            chain_step(
                kc,
                fl[F_DT],
                fl[F_G],
                P,
                _f64(ctx, A_S, 0, (n, NS)),
                _f64(ctx, A_B, 0, (n, ctx[X_LB], NCH)),
                _f64(ctx, A_W, 0, (n, NW)),
                sens,
                nrow,
                _f64(ctx, A_SP, k * ctx[X_SP_STRIDE], (n,)),
                _f64(ctx, A_SPD, k * ctx[X_SP_STRIDE], (n,)),
                R,
            )
        q = _f64(ctx, A_Q, 0, (n,))
        qd = _f64(ctx, A_QD, 0, (n,))
        tau = _f64(ctx, A_TAU, 0, (n,))
        qadr = _i64(ctx, A_QADR, (n,))
        vadr = _i64(ctx, A_VADR, (n,))
        cadr = _i64(ctx, A_CADR, (n,))
        for j in range(n):
            q[j] = qpos[qadr[j]]
            qd[j] = qvel[vadr[j]]
        sq = _i64(ctx, A_SQ, (2,))
        status = finish_step(P, R, q, qd, qpos[sq[1]], fl[F_FALL], tau)
        for j in range(n):
            ctrl[cadr[j]] = tau[j]
        # The support follows its commanded profile (SupportDrive.force).
        sd = _i64(ctx, A_SD, (2,))
        sctrl = _i64(ctx, A_SCTRL, (2,))
        diag = _i64(ctx, A_DIAG, (2,))
        mass = _f64(ctx, A_M, 0, (ctx[X_NM],))
        pos = _f64(ctx, A_DRV_POS, 2 * k, (2,))
        vel = _f64(ctx, A_DRV_VEL, 2 * k, (2,))
        acc = _f64(ctx, A_DRV_ACC, 2 * k, (2,))
        for i in range(2):
            ctrl[sctrl[i]] = support_force(
                acc[i], pos[i], vel[i], fl[F_KP], fl[F_KD], qpos[sq[i]], qvel[sd[i]], mass[diag[i]]
            )
        npush = ctx[X_NPUSH]
        if npush > 0:
            nbody = ctx[X_NBODY]
            apply_pushes(
                _f64(ctx, A_PUSH_F, k * npush, (npush,)),
                _f64(ctx, A_PUSH_H, 0, (npush,)),
                _i64(ctx, A_PUSH_BODY, (npush,)),
                _f64(ctx, A_XFRC, 0, (nbody, 6)),
                _f64(ctx, A_XPOS, 0, (nbody, 3)),
                _f64(ctx, A_XMAT, 0, (nbody, 9)),
                _f64(ctx, A_XIPOS, 0, (nbody, 3)),
            )
        # Record this step (the state the controller acted on) into the
        # staging block, in the order of :func:`staged_rows`; a full block
        # goes into the table's rows.
        nrec = ctx[X_NREC]
        slot = k % STAGE
        stage = _f64(ctx, A_STAGE, slot * nrec, (nrec,))  # this step's row
        for i in range(nq):
            stage[i] = qpos[i]
        c = nq
        for j in range(n):
            stage[c] = qd[j]
            stage[c + 1] = tau[j]
            for r in range(NR):
                stage[c + 2 + r] = R[j, r]
            c += 2 + NR
        nunits = ctx[X_NUNITS]
        xmat = _f64(ctx, A_XMAT, 0, (9 * ctx[X_NBODY],))
        unit_index = _i64(ctx, A_UNIT_INDEX, (nunits,))
        for u in range(nunits):
            stage[c + u] = xmat[unit_index[u]]
        if slot == STAGE - 1:
            flush_stage(
                _f64(ctx, A_STAGE, 0, (STAGE, nrec)),
                _i64(ctx, A_STAGE_ROWS, (nrec,)),
                _f64(ctx, A_TABLE, 0, (ctx[X_NCOLS], steps)),
                _f64(ctx, A_UNITS, 0, (nunits, steps)),
                k + 1 - STAGE,
                STAGE,
            )
        ctx[X_PENDING] = k
        ctx[X_K] = k + 1
        if status != STATUS_OK:
            ctx[X_STATUS] = status
            ctx[X_STOP] = 1

    def _make_callback(userdata_word: int, nuserdata_word: int, source_tag: int) -> Any:
        """The ``mjcb_control`` cfunc with the struct offsets (in words) baked in.

        Numba keys a cached function on its own bytecode and closure values
        only, not on the functions it calls from other files; ``source_tag``
        (a hash of those files) is a closure value, so editing the controller
        recompiles the callback instead of loading stale code.
        """

        @cfunc(types.void(types.voidptr, types.voidptr), cache=True, error_model="numpy")
        def control(m: Any, d: Any) -> None:  # pragma: no cover - called by MuJoCo
            if source_tag == 0:  # never true; ties the cache entry to the sources
                return
            if carray(m, (nuserdata_word + 1,), np.int64)[nuserdata_word] < USERDATA_SIZE:
                return
            userdata = carray(
                _ptr(carray(d, (userdata_word + 1,), np.int64)[userdata_word]),
                (USERDATA_SIZE,),
                np.int64,
            )
            if userdata[0] != MAGIC:
                return
            ctx = carray(_ptr(userdata[1]), (NCTX,), np.int64)
            if ctx[X_MAGIC] != MAGIC or ctx[X_DATA] != _address(d):
                return
            _physics_step(ctx)

        return control


_CALLBACK: Any = None  # the cfunc
_CALLBACK_POINTER: Any = None  # its ctypes function pointer, as installed
_COMPILE_LOCK = threading.Lock()
_INSTALL_LOCK = threading.Lock()
_USERS = 0


def _source_tag() -> int:
    """The tag of the sources compiled into the callback (see
    :func:`~declab.dec.kernels.sources_tag`)."""
    import declab.body.model
    import declab.dec.kernels
    import declab.dec.layout
    import declab.dec.step
    import declab.rng
    import declab.sensors
    import declab.streaming

    return sources_tag(
        declab.dec.kernels,
        declab.dec.layout,
        declab.dec.step,
        declab.body.model,
        declab.rng,
        declab.sensors,
        declab.streaming,
        declab.fastloop,
    )


def _callback() -> Any:
    """The compiled callback (compiled or loaded from numba's cache once)."""
    global _CALLBACK, _CALLBACK_POINTER
    with _COMPILE_LOCK:
        if _CALLBACK is None:
            lay = layout()
            _CALLBACK = _make_callback(lay.userdata // 8, lay.nuserdata // 8, _source_tag())
            _CALLBACK_POINTER = _CALLBACK.ctypes
    return _CALLBACK_POINTER


@contextmanager
def _installed() -> Iterator[None]:
    """Install the callback for the duration of a trial (reference-counted)."""
    global _USERS
    cb = _callback()
    with _INSTALL_LOCK:
        if _USERS == 0:
            if mujoco.get_mjcb_control() is not None:
                raise FastLoopUnavailableError("another MuJoCo control callback is installed")
            mujoco.set_mjcb_control(cb)
        _USERS += 1
    try:
        yield
    finally:
        with _INSTALL_LOCK:
            _USERS -= 1
            if _USERS == 0:
                mujoco.set_mjcb_control(None)


# ------------------------------------------------------------------ a trial
@dataclass
class Recording:
    """Where a trial is recorded: straight into its table's columns.

    Attributes:
        table: The table's block, (columns, T) (row r is column r of the
            trial's DataFrame); the loop writes the recorded rows, the table
            builder the rest.
        qpos_rows: Row of each ``qpos`` entry, (nq,).
        qvel_rows, tau_rows: Row of each joint velocity and active torque, (N,).
        out_rows: Row of each controller output ``R[j, c]`` (torque parts,
            estimates), (N, NR).
        ft: Ankle force x, z (N) and torque y (N m) per step, (T, 3) (not a
            column: the centre of pressure is computed from it).
        units: Sine and cosine of every link's angle in space and of the
            support's tilt, from MuJoCo's body orientations, per step,
            (2N + 2, T) (not columns: the derived columns use them instead of
            evaluating sin and cos again).
        unit_index: Where each row of ``units`` lies in ``mjData.xmat``
            flattened, (2N + 2,).
    """

    table: Array
    qpos_rows: IntArray
    qvel_rows: IntArray
    tau_rows: IntArray
    out_rows: IntArray
    ft: Array
    units: Array
    unit_index: IntArray


@dataclass
class LoopSetup:
    """Everything one trial's loop needs, prepared by :func:`declab.simulate.simulate`.

    Shapes: T = steps, N joints, P pushes. All arrays C-contiguous.

    Attributes:
        model, data: The body model and its fresh, forwarded ``MjData``.
        controller: The DEC controller (its arrays hold the state).
        steps: Physics steps T; every: physics steps per control step.
        fall_angle: rad.
        sensor_index: ``sensordata`` indices of the controller's sensor vector.
        ft_index: ``sensordata`` indices of the ankle force (x, z), torque (y).
        noise: The trial's sensor noise (fresh; drawn per control step).
        set_point, set_rate: Voluntary set points (rad) and rates, (T, N),
            or one row of zeros, (1, N), for a trial without voluntary movement.
        drive: The support's commanded profile.
        push_force: (T, P) N; push_height: (P,) m; push_body: (P,) body ids.
        rec: Where each step is recorded (written in place).
    """

    model: BodyModel
    data: mujoco.MjData
    controller: DecChain
    steps: int
    every: int
    fall_angle: float
    sensor_index: IntArray
    ft_index: IntArray
    noise: NoiseGenerator
    set_point: Array
    set_rate: Array
    drive: SupportDrive
    push_force: Array
    push_height: Array
    push_body: IntArray
    rec: Recording


def _context(s: LoopSetup) -> tuple[IntArray, list[Any], Array, IntArray]:
    """The context block for ``s``, the arrays it points to (keep them alive),
    the staging block and its channels' rows (:func:`staged_rows`)."""
    keep: list[Any] = []
    ctx = np.zeros(NCTX, dtype=np.int64)

    def put(slot: int, a: Any, dtype: type, in_place: bool = False) -> None:
        arr: NDArray[Any] = np.ascontiguousarray(a, dtype=dtype)
        if in_place and arr is not a:
            raise ValueError(f"context slot {slot}: an array written in place must be C-contiguous")
        keep.append(arr)
        ctx[slot] = arr.ctypes.data

    m, d, n = s.model.model, s.data, s.controller.n
    a = s.controller.arrays
    ctx[X_MAGIC], ctx[X_DATA] = MAGIC, d._address
    ctx[X_STEPS], ctx[X_EVERY], ctx[X_N] = s.steps, s.every, n
    ctx[X_NQ], ctx[X_NV], ctx[X_NU] = m.nq, m.nv, m.nu
    ctx[X_NSENS], ctx[X_NNOISE] = s.sensor_index.size, s.noise.size
    ctx[X_NOISE_ON] = 0 if s.noise.silent else 1
    if not s.noise.fresh:
        raise ValueError("the trial's noise generator has drawn already")
    ctx[X_NPUSH], ctx[X_LB], ctx[X_NBODY] = s.push_body.size, a.B.shape[1], m.nbody
    ctx[X_NSENSORDATA], ctx[X_NM] = m.nsensordata, d.M.size
    ctx[X_STATUS], ctx[X_STOP], ctx[X_PENDING] = STATUS_OK, 0, -1
    ctx[X_NCOLS] = s.rec.table.shape[0]
    if s.set_point.shape != s.set_rate.shape or s.set_point.shape[0] not in (1, s.steps):
        raise ValueError("set points need one row per step, or a single row")
    ctx[X_SP_STRIDE] = 0 if s.set_point.shape[0] == 1 else n
    if s.rec.table.shape[1] != s.steps:
        raise ValueError("the record's table must have one column per step")
    for slot, arr in (
        (A_QPOS, d.qpos),
        (A_QVEL, d.qvel),
        (A_CTRL, d.ctrl),
        (A_SENSORDATA, d.sensordata),
        (A_XFRC, d.xfrc_applied),
        (A_M, d.M),
        (A_XPOS, d.xpos),
        (A_XMAT, d.xmat),
        (A_XIPOS, d.xipos),
        (A_P, a.P),
        (A_S, a.S),
        (A_B, a.B),
        (A_W, a.W),
        (A_R, a.R),
        (A_TABLE, s.rec.table),
        (A_REC_FT, s.rec.ft),
        (A_UNITS, s.rec.units),
    ):
        put(slot, arr, np.float64, in_place=True)
    for slot, arr in ((A_SENS, s.sensor_index.size), (A_Q, n), (A_QD, n), (A_TAU, n)):
        put(slot, np.zeros(arr), np.float64)
    bm = s.model
    for slot, idx in (
        (A_SENS_INDEX, s.sensor_index),
        (A_FT_INDEX, s.ft_index),
        (A_QADR, bm.qpos_adr),
        (A_VADR, bm.dof_adr),
        (A_CADR, bm.joint_ctrl),
        (A_SQ, bm.support_qpos),
        (A_SD, bm.support_dof),
        (A_SCTRL, bm.support_ctrl),
        (A_DIAG, bm.m_diag_adr[bm.support_dof]),
        (A_PUSH_BODY, s.push_body),
        (A_UNIT_INDEX, s.rec.unit_index),
    ):
        put(slot, idx, np.int64)
    if (
        s.rec.units.shape != (s.rec.unit_index.size, s.steps)
        or not ((s.rec.unit_index >= 0) & (s.rec.unit_index < d.xmat.size)).all()
    ):
        raise ValueError("the record's units do not match their xmat indices")
    ctx[X_NUNITS] = s.rec.unit_index.size
    rows = staged_rows(s.rec)
    if not ((rows >= 0) & (rows < s.rec.table.shape[0] + s.rec.units.shape[0])).all():
        raise ValueError("a staged channel's row lies outside the record's table")
    stage = np.zeros((STAGE, rows.size))
    ctx[X_NREC] = rows.size
    put(A_STAGE_ROWS, rows, np.int64)
    put(A_STAGE, stage, np.float64, in_place=True)
    gen = s.noise
    put(A_N_STATE, gen.state, np.uint64, in_place=True)
    for slot, arr in (
        (A_N_STD, gen.std),
        (A_N_COEF, gen.coef),
        (A_N_VALUE, gen.value),
        (A_N_WHITE, gen.white),
        (A_N_ROW, np.zeros(gen.size)),
    ):
        put(slot, arr, np.float64, in_place=True)
    for slot, arr in (
        (A_SP, s.set_point),
        (A_SPD, s.set_rate),
        (A_DRV_POS, s.drive.position),
        (A_DRV_VEL, s.drive.velocity),
        (A_DRV_ACC, s.drive.acceleration),
        (A_PUSH_F, s.push_force),
        (A_PUSH_H, s.push_height),
    ):
        put(slot, arr, np.float64)
    floats = np.zeros(NFLOAT)
    floats[F_DT], floats[F_G] = s.controller.dt, s.controller.g
    floats[F_FALL], floats[F_KP], floats[F_KD] = s.fall_angle, s.drive.kp, s.drive.kd
    put(A_FLOAT, floats, np.float64)
    return ctx, keep, stage, rows


_DIVERGED = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


def run_fast(s: LoopSetup, progress: Progress | None = None) -> tuple[int, int]:
    """Run the trial ``s`` with the compiled callback.

    Returns:
        ``(status, last)``: the controller's status code of the last step and
        the number of recorded steps. A trial MuJoCo found diverging (it then
        resets the data) ends as the reference loop ends it: after a bad
        acceleration, with that step; after bad positions or velocities at the
        start of a step, without that step and the one before it.

    Raises:
        FastLoopUnavailableError: The checks on this trial's structs failed, or
            another control callback is installed (nothing was simulated).
    """
    m, d = s.model.model, s.data
    reason = unavailable_reason(s.model) or _check_trial_structs(m, d, layout())
    if reason is not None:
        raise FastLoopUnavailableError(reason)
    ctx, keep, stage, rows = _context(s)
    userdata = d.userdata.view(np.int64)
    report = progress_interval(s.steps)
    done = 0
    ft_index = s.ft_index
    warning_stats = [(int(w), d.warning[w]) for w in _DIVERGED]  # live views
    with _installed():  # may raise FastLoopUnavailableError: nothing drawn yet
        s.noise.fresh = False  # its arrays advance from the first step on
        userdata[0], userdata[1] = MAGIC, ctx.ctypes.data
        try:
            while done < s.steps:
                mujoco.mj_step(m, d, min(report, s.steps - done))
                done += min(report, s.steps - done)
                diverged = [w for w, stat in warning_stats if stat.number]
                if diverged:
                    _end_diverged(s, ctx, diverged)
                    break
                pending = int(ctx[X_PENDING])
                if pending >= 0:  # the chunk's last step: its sensors are in place now
                    np.take(d.sensordata, ft_index, out=s.rec.ft[pending])
                    ctx[X_PENDING] = -1
                if ctx[X_STOP]:
                    break
                if progress is not None and done % report == 0:
                    progress(done / s.steps)
        finally:
            userdata[:] = 0
            # The steps after the last full staging block, as the callback copies a full one.
            last = int(ctx[X_K])
            _flush()(stage, rows, s.rec.table, s.rec.units, last - last % STAGE, last % STAGE)
            del keep
    return int(ctx[X_STATUS]), int(ctx[X_K])


def _flush() -> Callable[..., None]:
    """:func:`flush_stage`, compiled once (cached on disk with its sources)."""
    import declab.streaming

    flush: Callable[..., None] = compiled(flush_stage, declab.streaming)
    return flush


def _end_diverged(s: LoopSetup, ctx: IntArray, warnings: list[int]) -> None:
    """MuJoCo reset the data during the last chunk (which zeroes ``userdata``,
    so the callback did nothing after it); end the trial as the reference loop
    does (see :func:`run_fast`)."""
    pending = int(ctx[X_PENDING])
    if int(mujoco.mjtWarning.mjWARN_BADQACC) in warnings and pending >= 0:
        # Reset at the end of the step that recorded the last row; the
        # reference reads that row's force/torque after MuJoCo's reset and
        # forward (reproduced on fresh data, which keeps this data's warnings).
        m = s.model.model
        fresh = mujoco.MjData(m)
        mujoco.mj_forward(m, fresh)
        np.take(fresh.sensordata, s.ft_index, out=s.rec.ft[pending])
    elif not ctx[X_STOP]:
        # Reset at the start of step K, before the callback; step K - 1's
        # force/torque was lost with it, so that row goes too. (After a stop
        # the trial was already over.)
        ctx[X_K] = max(int(ctx[X_K]) - 1, 0)
    ctx[X_PENDING] = -1
    ctx[X_STOP] = 1
