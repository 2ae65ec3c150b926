"""The four-bar's damping in space, swept (issue 23): the stiff contacts' three trials.

Run: ``PYTHONPATH=backend .venv/bin/python benchmarks/biped_contacts_space.py [gate]``
(fast engine; about 2-6 s of wall time per row on a quiet machine).

``gate``: instead, the step pushes (200 N and 180 N lateral, 200 N forward,
the presets' stepping, 7 s) with :data:`~declab.biped.controller.
SPACE_DAMPED_FOUR_BAR` as it is, with its damping in space switched off
while a foot carries < 20 N, and switched off for good from the first
lift-off: a feasibility run on the reference engine, its step wrapped here
(not shipped); and the shipped gate, :data:`~declab.biped.controller.
SPACE_DAMPED_STANCE` (the damping in space off once a reactive step has
begun, the legs' rates then the loaded leg's), last column.

Per row: the four-bar module (``ankle_roll``) with the servo's ``kd`` (on the
sway relative to the support) and the damping in space
(:attr:`~declab.dec.params.ModuleParams.space_kd`, ``space_delay`` late),
the tilt estimate's low-pass, ``ki`` 0.1 and ``hip_limit``, under
:data:`~declab.biped.model.STIFF_CONTACT`; the columns of
``biped_contacts_roll.py`` (12 s of 2 deg at 1 Hz roll: the soles' walk, the
share of the time the lighter foot carries < 20 N, the 1 Hz hip torque; the
200 N lateral step push, 4 s; the 150 N lateral push without stepping, 5 s:
the COM's largest excursion in the first 3 s / its largest distance from the
midline after 3 s). Figures, not thresholds: the behaviour is tested in
``tests/test_biped_contacts.py``.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from biped_contacts_roll import push_sway, step_outcome, tilt_row

import declab.biped.drive_step as drive_step
from declab.biped.body import biped
from declab.biped.controller import SPACE_DAMPED_FOUR_BAR, SPACE_DAMPED_STANCE, BipedDec
from declab.biped.model import STIFF_CONTACT, build_biped_model
from declab.biped.protocols import InPlane
from declab.biped.simulate import simulate_biped
from declab.biped.stepping import Stepping
from declab.protocols.basic import Push

#: (space_kd, tilt low-pass s, kd, space_delay s) per row.
GRID = tuple(itertools.product((0.2, 0.35, 0.5, 0.7, 1.0), (0.0, 0.5), (0.0, 0.1), (0.06, 0.1)))


def controller(space_kd: float, lowpass: float, kd: float, delay: float) -> dict[str, Any]:
    """The ``BipedDec`` keyword arguments of one row."""
    roll: dict[str, Any] = {"kd": kd, "ki": 0.1, "space_kd": space_kd, "space_delay": delay}
    if lowpass:
        roll["tilt"] = {"lowpass": lowpass}
    return {"hip_limit": True, "frontal": {"ankle_roll": roll}}


def gated_step_trial(plane: str, force: float, gate: str) -> str:
    """One step push, 7 s, reference engine; ``gate``: ``none``, ``air`` (the
    damping in space off while a foot carries < 20 N), ``after`` (off from
    the first such instant on) or ``stance`` (:data:`SPACE_DAMPED_STANCE`,
    nothing wrapped)."""
    original = drive_step.biped_step
    state = {"off": False}

    def step(*args: Any) -> Any:
        touch, pf = args[8]["touch"], args[18]
        air = min(touch[0:4].sum(), touch[4:8].sum()) < 20.0
        state["off"] = air if gate == "air" else state["off"] or (air and gate == "after")
        if gate != "stance":
            pf[0]["space_kd"] = 0.0 if state["off"] else full
        return original(*args)

    bm = build_biped_model(biped(), 0.001, STIFF_CONTACT)
    kw = SPACE_DAMPED_STANCE if gate == "stance" else {"frontal": SPACE_DAMPED_FOUR_BAR}
    ctl = BipedDec(bm.body, dt=bm.dt, **{"hip_limit": True, **kw}, fast=False)
    full = float(ctl.front.P[0]["space_kd"])
    margin = 0.1 if plane == "frontal" else 0.05
    st = Stepping(
        swing_time_s=0.35, clearance_m=0.04, margin_m=margin, lookahead_s=0.0, max_steps=2
    )
    push = InPlane(Push(force, 0.2, 1.0, "pelvis", 0.08), plane)
    drive_step.biped_step = step
    try:
        tr = simulate_biped([push], 7.0, body=bm, controller=ctl, stepping=st, engine="reference")
    finally:
        drive_step.biped_step = original
    steps = tr.metadata["biped"]["stepping"]["steps"]
    text = ", ".join(
        f"{s['leg'][0]} {s['lift_off_s']:.2f}/{s['touch_down_s'] or 0:.2f}" for s in steps
    )
    return f"{tr.outcome} {float(tr.data.time.iloc[-1]):.2f} s ({text})"


def main() -> None:
    if sys.argv[1:] == ["gate"]:
        print("| push | as is | off while a foot is in the air | off from the first lift-off "
              "| SPACE_DAMPED_STANCE |")  # fmt: skip
        print("| --- | --- | --- | --- | --- |")
        for plane, force in (("frontal", 200.0), ("frontal", 180.0), ("sagittal", 200.0)):
            cells = [gated_step_trial(plane, force, g) for g in ("none", "air", "after", "stance")]
            print(f"| {plane} {force:.0f} N | " + " | ".join(cells) + " |", flush=True)
        return
    print("| space_kd | tilt low-pass s | kd | delay ms | roll: outcome, walk, unloaded, ... "
          "| 200 N lateral step | 150 N, no step |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for sk, lp, kd, delay in GRID:
        kw = controller(sk, lp, kd, delay)
        row = tilt_row(STIFF_CONTACT, kw, 12.0)
        step, sway = step_outcome(STIFF_CONTACT, kw), push_sway(STIFF_CONTACT, kw)
        print(f"| {sk} | {lp} | {kd} | {1e3 * delay:.0f} | {row} | {step} | {sway} |", flush=True)


if __name__ == "__main__":
    main()
