"""Biped contacts: each contact variant's creep on a tilting platform and its speed (issue 23).

Run: ``PYTHONPATH=backend .venv/bin/python benchmarks/biped_contacts.py [seconds] [repeats] [only]``
(default 60 s, 3 repeats, every variant; ``only``: comma-separated parts of
the variants' names to run, the MuJoCo default always as the baseline).

For each variant of :class:`~declab.biped.model.ContactSettings` (MuJoCo's
friction cone, ``impratio``, no-slip iterations, the contacts' ``solref``)
and each plane, one trial of a ±4 deg, 0.08 Hz sinusoidal platform tilt (roll: the frontal preset's
stimulus, pitch: Fig. 3's), the biped's default controller:

* ``slip``: the largest horizontal displacement of either sole's centre
  relative to the platform over the trial (:func:`~declab.biped.model.
  sole_centres`, every 5 ms), mm;
* ``width``: the stance width (the soles' centres' y distance) at the end, mm
  (176 at the start);
* ``wall``: the trial's wall time (:func:`~declab.biped.simulate.simulate_biped`,
  fast engine, compiled once before), the median over ``repeats`` repeats,
  the variants interleaved within each repeat and their order rotated from
  one repeat to the next (the machine is shared: a change of its load over
  the run falls on all variants alike).
"""

from __future__ import annotations

import statistics
import sys
import time
import warnings

from declab.biped.body import biped
from declab.biped.model import (
    CONTACT,
    DEFAULT_CONTACT,
    STIFF_CONTACT,
    ContactSettings,
    build_biped_model,
    sole_slip,
)
from declab.biped.protocols import InPlane
from declab.biped.simulate import simulate_biped
from declab.protocols.basic import SupportTiltSine
from declab.units import deg

warnings.filterwarnings("ignore", module="numba")

VARIANTS = {
    "pyramidal (MuJoCo default)": DEFAULT_CONTACT,
    "elliptic": ContactSettings("elliptic", 1.0, 0),
    "elliptic, impratio 10": ContactSettings("elliptic", 10.0, 0),
    "elliptic, impratio 30": ContactSettings("elliptic", 30.0, 0),
    "elliptic, impratio 100": ContactSettings("elliptic", 100.0, 0),
    "pyramidal, noslip 10": ContactSettings("pyramidal", 1.0, 10),
    "elliptic, noslip 10": ContactSettings("elliptic", 1.0, 10),
    "elliptic, impratio 10, noslip 10 (chosen)": CONTACT,
    "... solref 0.005 s": ContactSettings(solref=(0.005, 1.0)),
    "... solref 0.002 s": ContactSettings(solref=(0.002, 1.0)),
    "... solref 0.002 s, impratio 3": ContactSettings(impratio=3.0, solref=(0.002, 1.0)),
    "... solref 0.002 s, impratio 1 (STIFF_CONTACT)": STIFF_CONTACT,
}
PLANES = {"roll": "frontal", "pitch": "sagittal"}


def trial(contact: ContactSettings, plane: str, seconds: float) -> tuple[float, float, float, str]:
    """One tilt trial: (wall s, slip m, final stance width m, outcome)."""
    bm = build_biped_model(biped(), 0.001, contact)
    stim = InPlane(SupportTiltSine(amplitude=deg(4.0), frequency=0.08), plane)
    t0 = time.perf_counter()
    tr = simulate_biped([stim], seconds, body=bm)
    wall = time.perf_counter() - t0
    slip, soles = sole_slip(bm, tr.data)
    width = float(soles[-1, 0, 1] - soles[-1, 1, 1])
    return wall, slip, width, str(tr.metadata["outcome"])


def main(seconds: float = 60.0, repeats: int = 3, only: str = "") -> None:
    """Run the variants (``only``: those whose names contain one of its
    comma-separated parts; the first variant, the baseline, always)."""
    trial(CONTACT, "frontal", 0.5)  # compile (or load) the loop once
    walls: dict[tuple[str, str], list[float]] = {}
    rest: dict[tuple[str, str], tuple[float, float, str]] = {}
    parts = [p for p in only.split(",") if p]
    names = [n for i, n in enumerate(VARIANTS) if i == 0 or not parts or any(p in n for p in parts)]
    for r in range(repeats):
        for name in names[r % len(names) :] + names[: r % len(names)]:  # rotated each repeat
            contact = VARIANTS[name]
            for axis, plane in PLANES.items():
                wall, slip, width, outcome = trial(contact, plane, seconds)
                walls.setdefault((name, axis), []).append(wall)
                rest[name, axis] = (slip, width, outcome)
    base = {a: statistics.median(walls[next(iter(VARIANTS)), a]) for a in PLANES}
    print(f"{seconds:g} s of ±4 deg at 0.08 Hz; wall: median of {repeats} (machine shared)")
    print(
        f"{'variant':44s} {'tilt':5s} {'slip mm':>8s} {'width mm':>9s} {'wall s':>7s}"
        f" {'x def':>6s}  outcome"
    )
    for (name, axis), w in sorted(walls.items(), key=lambda kv: names.index(kv[0][0])):
        slip, width, outcome = rest[name, axis]
        med = statistics.median(w)
        print(
            f"{name:44s} {axis:5s} {slip * 1e3:8.2f} {width * 1e3:9.1f} {med:7.2f}"
            f" {med / base[axis]:6.2f}  {outcome}"
        )


if __name__ == "__main__":
    args = sys.argv[1:]
    main(
        float(args[0]) if args else 60.0,
        int(args[1]) if len(args) > 1 else 3,
        args[2] if len(args) > 2 else "",
    )
