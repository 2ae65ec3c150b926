"""Finding fields inside MuJoCo's C structs from the Python binding.

Why: the fast loop's control callback (:mod:`declab.fastloop`) receives bare
``mjModel*`` / ``mjData*`` pointers and must reach ``mjData.userdata`` (where
a trial leaves the address of its context block) and ``mjModel.nuserdata``
(to leave foreign models alone). The binding exposes neither offset, so they
are found here once per process, by comparing the structs' 8-byte words with
values the binding does expose:

* ``mjData``: the address of every array in :data:`DATA_FIELDS` (each must
  occur as exactly one word of the struct);
* ``mjModel``: two distinctive ``nuserdata`` values, searched among the size
  fields that precede the model's buffer pointers;

both on two differently sized probe models, which must agree. Every trial
re-checks the offsets on its own structs (:func:`check_trial_structs`). No
numba here: the offsets are baked into the compiled callback as closure
values, which numba's disk cache keys on, so a MuJoCo upgrade that moves a
field recompiles it, it never misreads.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DATA_FIELDS",
    "StructLayout",
    "StructLayoutError",
    "check_trial_structs",
    "find_layout",
    "probe_model",
    "scan",
    "words",
]

#: mjData pointer fields whose offsets are found and checked. The callback
#: reads only ``userdata`` through the struct (and every other mjData array
#: through the address the binding gives); the others confirm that those
#: addresses are the very arrays MuJoCo computes with. A field of a zero-size
#: array points where the next array starts, so each of these follows an array
#: that is never empty in the probe models (``qpos``, ``ctrl`` and ``xpos``
#: follow ``buffer``, plugin arrays that can be empty, so they are not here).
DATA_FIELDS = ("qvel", "xfrc_applied", "userdata", "sensordata", "xmat", "xipos", "M")
SCAN_CHUNK = 64  #: words per read; at least this many pointer fields follow M
SCAN_LIMIT = 1 << 22  #: bytes: give up beyond (mjData is ~0.2 MB in MuJoCo 4)
#: (links, nuserdata) of the two probe models; the nuserdata values are primes
#: unlikely to equal any other size field.
PROBES = ((2, 5003), (5, 7919))


class StructLayoutError(RuntimeError):
    """An offset could not be found unambiguously (reason in the message)."""


@dataclass(frozen=True)
class StructLayout:
    """Byte offsets inside MuJoCo's structs, found at start-up.

    Attributes:
        data: Offset (bytes) of each :data:`DATA_FIELDS` pointer inside ``mjData``.
        nuserdata: Offset (bytes) of the int64 ``nuserdata`` inside ``mjModel``.
    """

    data: dict[str, int]
    nuserdata: int

    @property
    def userdata(self) -> int:
        """Offset (bytes) of the ``userdata`` pointer inside ``mjData``."""
        return self.data["userdata"]


def words(address: int, start: int, count: int) -> NDArray[np.uint64]:
    """A view of ``count`` 8-byte words at ``address + 8 * start`` (no copy), (count,)."""
    buf = (ctypes.c_uint64 * count).from_address(address + 8 * start)
    out: NDArray[np.uint64] = np.ctypeslib.as_array(buf)
    return out


def scan(address: int, targets: dict[str, int]) -> dict[str, list[int]]:
    """Byte offsets at which each target value occurs as a word of the struct
    at ``address``, read in chunks of :data:`SCAN_CHUNK` words from its start,
    stopping at the first chunk after which every target has been seen (so
    every word read lies before a field of the struct, or at most one chunk
    beyond it) or at :data:`SCAN_LIMIT` bytes."""
    found: dict[str, list[int]] = {name: [] for name in targets}
    for start in range(0, SCAN_LIMIT // 8, SCAN_CHUNK):
        chunk = words(address, start, SCAN_CHUNK)
        for name, value in targets.items():
            hits = np.flatnonzero(chunk == np.uint64(value))
            found[name].extend(int(8 * (start + h)) for h in hits)
        if all(found.values()):
            return found
    return found


def probe_model(links: int, nuserdata: int) -> mujoco.MjModel:
    """A small hinge chain of ``links`` bodies with motors (integrator
    dynamics, so ``act_dot`` before ``userdata`` is not empty), one joint
    position sensor per joint, and ``nuserdata`` userdata slots."""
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


def data_targets(d: mujoco.MjData) -> dict[str, int]:
    """The address of each :data:`DATA_FIELDS` array of ``d``."""
    return {name: int(getattr(d, name).ctypes.data) for name in DATA_FIELDS}


def layout_of(m: mujoco.MjModel, d: mujoco.MjData) -> StructLayout:
    """The offsets found on one model and its data.

    Raises:
        StructLayoutError: A field was found not exactly once.
    """
    found = scan(d._address, data_targets(d))
    bad = {name: hits for name, hits in found.items() if len(hits) != 1}
    if bad:
        raise StructLayoutError(f"mjData pointer fields not found exactly once: {bad}")
    # mjModel: its size fields precede its buffer pointers (the first of
    # which, ``buffer``, holds the address of qpos0, the buffer's first array).
    first_pointer = scan(m._address, {"qpos0": int(m.qpos0.ctypes.data)})["qpos0"]
    if not first_pointer:
        raise StructLayoutError("mjModel buffer pointers not found")
    sizes = words(m._address, 0, min(first_pointer) // 8)
    hits = [int(8 * h) for h in np.flatnonzero(sizes == np.uint64(m.nuserdata))]
    if len(hits) != 1:
        raise StructLayoutError(f"mjModel.nuserdata not found exactly once: {hits}")
    return StructLayout({n: h[0] for n, h in found.items()}, hits[0])


def find_layout() -> StructLayout:
    """Find the offsets on the :data:`PROBES` models and cross-check them.

    Raises:
        StructLayoutError: Not found unambiguously, or the probes disagree.
    """
    results = []
    for links, nuserdata in PROBES:
        m = probe_model(links, nuserdata)
        results.append(layout_of(m, mujoco.MjData(m)))
    if results[0] != results[1]:
        raise StructLayoutError("struct offsets differ between probe models")
    return results[0]


def check_trial_structs(m: mujoco.MjModel, d: mujoco.MjData, lay: StructLayout) -> str | None:
    """Why ``lay`` does not hold for this trial's own ``m`` and ``d``, or ``None``."""
    for name, address in data_targets(d).items():
        if int(words(d._address, lay.data[name] // 8, 1)[0]) != address:
            return f"mjData.{name} is not at the offset found at start-up"
    if int(words(m._address, lay.nuserdata // 8, 1)[0]) != int(m.nuserdata):
        return "mjModel.nuserdata is not at the offset found at start-up"
    return None
