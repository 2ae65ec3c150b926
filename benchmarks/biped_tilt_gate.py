"""The four-bar's tilt low-pass gated to the stepping (issue 23): the stiff default's checks.

Run: ``PYTHONPATH=backend .venv/bin/python benchmarks/biped_tilt_gate.py [VARIANT ...]``
(fast engine; every variant by default: ``stance``, :data:`~declab.biped.
controller.SPACE_DAMPED_STANCE`; ``gated``, :data:`~declab.biped.controller.
TILT_GATED_STANCE`, the same with ``tilt_lowpass="after_step"``), all under
:data:`~declab.biped.model.STIFF_CONTACT`. Per variant, one line per check:

* ``lesson 8``: the ``biped_frontal_tilt`` preset (37.5 s of ±4 deg roll at
  0.08 Hz, the experiment path) with the four-bar's tilt gain 0.75 and 1:
  the COM's roll (``com_roll_angle_ptp_rad``, :func:`~declab.analysis.sway.
  sway_metrics`) and the upper body's, over the platform's 8 deg p-p (the
  lesson: < 0.5 at gain 1);
* ``feet``: 60 s of 2 deg at 1 Hz (2 s fade-in) and of ±4 deg at 0.08 Hz,
  roll and pitch: the soles' largest travel on the platform
  (:func:`~declab.biped.model.sole_slip`), mm, and the lighter foot's
  smallest load after the fade-in, N;
* ``hip share``: ``tests/test_biped_frontal.py``'s measured share (12.5 s of
  the 0.08 Hz roll, Winter's COP decomposition) at 12/20/30/40 cm;
* ``150 N``: the lateral push without a step (5 s): the COM's largest
  excursion in the first 3 s / after 3 s, cm;
* the step pushes (the presets' stepping, 7 s): outcome, end, steps, the
  loaded contact point's / sole's slip and the penetration, mm
  (:func:`~declab.biped.foot_slip.loaded_slip`);
* ``shift``: the 7 cm voluntary weight shift: the right foot's largest load share.

Figures, not thresholds (a shared machine); the table and what it shows:
``benchmarks/biped_contacts.md``, "The tilt low-pass gated".
"""

from __future__ import annotations

import sys
import tomllib
import warnings
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from biped_contacts_width import cop_hip_share
from biped_step_pushes import PRESET

import declab.biped.experiment as biped_experiment
from declab.analysis.sway import sway_metrics
from declab.biped.body import biped
from declab.biped.controller import BipedDec
from declab.biped.foot_slip import loaded_slip, sole_points
from declab.biped.model import STIFF_CONTACT, build_biped_model, sole_slip
from declab.biped.protocols import InPlane, WeightShift
from declab.biped.simulate import com_height_above_ankles, simulate_biped
from declab.dec.params import module_changes
from declab.experiment import build_noise
from declab.protocols.basic import Push, SupportTiltSine
from declab.spec import ExperimentSpec
from declab.units import deg

warnings.filterwarnings("ignore", module="numba")
ROOT = Path(__file__).resolve().parent.parent
#: The variants' ``BipedDec`` keywords, as ``four_bar="space_damped"`` (byte for
#: byte :data:`SPACE_DAMPED_STANCE` / :data:`TILT_GATED_STANCE`,
#: ``tests/test_biped_four_bars.py``) so that a spec's ``frontal`` changes add.
STANCE = {
    "four_bar": "space_damped",
    "hip_limit": True,
    "leg_rates": "loaded_after_step",
    "space_damping": "initial",
}
VARIANTS: dict[str, dict[str, Any]] = {
    "stance": STANCE,
    "gated": {**STANCE, "tilt_lowpass": "after_step"},
}


def controller(kw: dict[str, Any], body: Any = None, **more: Any) -> BipedDec:
    return BipedDec(body or biped(), **{**kw, **more})


def lesson_8(kw: dict[str, Any]) -> str:
    """The preset through the experiment path, its model and controller the variant's."""
    original_ctl, original_model = biped_experiment.build_biped_controller, biped_experiment._model

    def ctl(spec: Any, body: Any, dt: float, fast: bool | None = None) -> BipedDec:
        changes = {
            n: module_changes(m.model_dump(exclude_none=True)) for n, m in spec.modules.items()
        }
        return BipedDec(
            body, frontal=changes, parameter_set=spec.parameter_set, dt=dt, fast=fast, **kw
        )

    def model(height: float, mass: float, dt: float, stance: float | None = None) -> Any:
        return build_biped_model(biped(height, mass, stance), dt, STIFF_CONTACT)

    raw = tomllib.loads((ROOT / "experiments" / "biped_frontal_tilt.toml").read_text())
    biped_experiment.build_biped_controller = ctl
    biped_experiment._model = model  # type: ignore[assignment]
    cells = []
    try:
        for gain in (0.75, 1.0):
            r = {**raw, "controller": {**raw["controller"]}}
            if gain != 0.75:
                r["controller"]["modules"] = {"ankle_roll": {"tilt": {"gain": gain}}}
            spec = ExperimentSpec.model_validate(r)
            tr = biped_experiment.run_biped_experiment(spec, build_noise(spec.noise), fast=True)
            m = sway_metrics(tr.data, ankle_height=biped().sagittal.ankle_height)
            plat = float(np.ptp(np.degrees(tr.data.platform_roll)))
            up = float(np.ptp(np.degrees(tr.data.upper_roll_space))) / plat
            com = float(np.degrees(m["com_roll_angle_ptp_rad"])) / plat
            cells.append(f"gain {gain}: COM {com:.3f} upper {up:.3f} ({tr.outcome})")
    finally:
        biped_experiment.build_biped_controller = original_ctl
        biped_experiment._model = original_model
    return "lesson 8: " + "; ".join(cells)


def feet(kw: dict[str, Any]) -> str:
    bm = build_biped_model(biped(), 0.001, STIFF_CONTACT)
    cells = []
    for amp, f, fade in ((2.0, 1.0, 2.0), (4.0, 0.08, 0.0)):
        for plane in ("frontal", "sagittal"):
            stim = InPlane(SupportTiltSine(amplitude=deg(amp), frequency=f, fade_in=fade), plane)
            tr = simulate_biped([stim], 60.0, body=bm, controller=controller(kw, bm.body))
            walk, _ = sole_slip(bm, tr.data)
            d = tr.data[tr.data.time > fade]
            light = float(np.minimum(d.load_l, d.load_r).min())
            name = "roll" if plane == "frontal" else "pitch"
            cells.append(
                f"{amp:g} deg {f:g} Hz {name}: {tr.outcome} {1e3 * walk:.2f} mm, >= {light:.1f} N"
            )
    return "feet: " + "; ".join(cells)


def hip_share(kw: dict[str, Any]) -> str:
    cells = []
    for w in (0.12, 0.20, 0.30, 0.40):
        body = biped(stance_width=w)
        stim = InPlane(SupportTiltSine(amplitude=deg(4.0), frequency=0.08), "frontal")
        bm = build_biped_model(body, 0.001, STIFF_CONTACT)
        tr = simulate_biped([stim], 12.5, body=bm, controller=controller(kw, bm.body))
        d = tr.data[tr.data.time > 2.5]
        cells.append(f"{cop_hip_share(d, w):.3f}" if tr.outcome == "completed" else tr.outcome)
    return "hip share 12/20/30/40 cm: " + " / ".join(cells)


def push_150(kw: dict[str, Any]) -> str:
    bm = build_biped_model(biped(), 0.001, STIFF_CONTACT)
    push = InPlane(Push(150.0, 0.2, 1.0, "pelvis", 0.08), "frontal")
    d = simulate_biped([push], 5.0, body=bm, controller=controller(kw, bm.body)).data
    out = "fell" if d.time.iloc[-1] < 4.99 else "stood"
    first = 100 * float(d.com_y[d.time < 3.0].abs().max())
    late = 100 * float(d.com_y[d.time > 3.0].abs().max())
    return f"150 N lateral, no step: {out} {first:.1f}/{late:.1f} cm"


def step_push(kw: dict[str, Any], plane: str, force: float) -> str:
    bm = build_biped_model(biped(), 0.001, STIFF_CONTACT)
    push = InPlane(Push(force, 0.2, 1.0, "pelvis", 0.08), plane)
    tr = simulate_biped(
        [push], 7.0, body=bm, controller=controller(kw, bm.body), stepping=PRESET[plane]
    )
    d, steps = tr.data, tr.metadata["biped"].get("stepping", {}).get("steps", [])
    pts = sole_points(bm, d[[c for c in d.columns if c.startswith("qpos_")]].to_numpy())
    tds = [s["touch_down_s"] for s in steps if s["touch_down_s"] is not None]
    sl = loaded_slip(bm, d, tds, points=pts)
    where = "lateral" if plane == "frontal" else "forward"
    return (
        f"{where} {force:.0f} N step: {tr.outcome} {d.time.iloc[-1]:.2f} s, {len(steps)} steps,"
        f" slip {1e3 * sl.point:.2f} / {1e3 * sl.foot:.1f} mm, penetration"
        f" {1e3 * sl.penetration:.2f} mm"
    )


def shift(kw: dict[str, Any]) -> str:
    bm = build_biped_model(biped(), 0.001, STIFF_CONTACT)
    ws = WeightShift(0.07, 2.0, start=0.5, hold=1.0, com_height=com_height_above_ankles(bm.body))
    tr = simulate_biped([ws], 7.0, body=bm, controller=controller(kw, bm.body))
    share = tr.data.load_r / (tr.data.load_l + tr.data.load_r)
    late = float(share[tr.data.time > 6.5].mean())
    return (
        f"7 cm weight shift: {tr.outcome} {100 * float(share.max()):.1f} %, back {100 * late:.1f} %"
    )


#: The step pushes checked (plane, N).
STEP_PUSHES = (("frontal", 180.0), ("frontal", 200.0), ("frontal", 220.0), ("sagittal", 200.0))


def checks(kw: dict[str, Any]) -> list[str]:
    """Every check's line for one variant's keyword arguments (printed as they come)."""
    out = []
    for check in (lesson_8, feet, hip_share, push_150):
        out.append(check(kw))
        print(out[-1], flush=True)
    for plane, force in STEP_PUSHES:
        out.append(step_push(kw, plane, force))
        print(out[-1], flush=True)
    out.append(shift(kw))
    print(out[-1], flush=True)
    return out


def main(names: list[str]) -> None:
    for name in names or list(VARIANTS):
        print(f"## {name}", flush=True)
        checks(VARIANTS[name])


if __name__ == "__main__":
    main(sys.argv[1:])
