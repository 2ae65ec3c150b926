"""The biped's reactive step against 0.2 s pelvis pushes (issue 23 item 5).

For each push (lateral and forward, 8 cm above the hips, at 1 s; 4 s trials
or ``--duration``) it runs the biped without stepping and with the presets'
stepping settings (``experiments/biped_step_push_*.toml``: swing 0.35 s,
clearance 4 cm, two steps, margin 10 cm lateral and 5 cm forward) and prints
a markdown table: the outcome and when it ended,
the steps (leg, lift-off, touch-down), the COM inside the final support box
(feet carrying >= 20 N), and the feet's slip and penetration while they carry
> 50 N (:func:`declab.biped.foot_slip.loaded_slip`: a touching contact
point's horizontal travel and the sole centre's, outside the 40 ms after each
touch-down; the contact points' travel within those windows; the lowest
loaded contact point below the platform).

    PYTHONPATH=backend .venv/bin/python benchmarks/biped_step_pushes.py [--engine fast] [--edge]
        [--contact default|stiff] [--controller JSON]

``--contact``: the model's contact settings (``default``:
:data:`~declab.biped.model.CONTACT`, ``stiff``: :data:`~declab.biped.model.STIFF_CONTACT`);
``--controller``: keyword arguments of :class:`~declab.biped.controller.BipedDec` as JSON
(e.g. ``'{"hip_limit": true, "frontal": {"ankle_roll": {"kd": 0}}}'``).

``--edge``: instead, lateral pushes of 150-180 N without stepping, each one's
XcoM peak against the polygon's edge, and the force at which it reaches it
(:func:`edge`).

Figures, not thresholds: behaviour is tested in tests/test_biped_step.py.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from declab.biped.body import biped
from declab.biped.controller import BipedDec
from declab.biped.foot_slip import loaded_slip, sole_points
from declab.biped.model import CONTACT, STIFF_CONTACT, build_biped_model
from declab.biped.protocols import InPlane
from declab.biped.simulate import simulate_biped
from declab.biped.stepping import Stepping
from declab.protocols.basic import Push
from declab.units import GRAVITY

PUSHES = tuple(("frontal", f) for f in (150.0, 180.0, 200.0, 220.0)) + tuple(
    ("sagittal", f) for f in (150.0, 175.0, 200.0, 220.0, 240.0)
)
#: The presets' settings per plane (the forward step's margin is 5 cm: at 10 cm
#: the feet landed 10-16 cm ahead of where the body came to rest and it fell back).
PRESET = {
    plane: Stepping(swing_time_s=0.35, clearance_m=0.04, margin_m=m, lookahead_s=0.0, max_steps=2)
    for plane, m in (("frontal", 0.10), ("sagittal", 0.05))
}


def com_inside(data: Any, pts: np.ndarray) -> bool:
    """The COM over the box of the feet carrying >= 20 N at the end."""
    end = data.iloc[-1]
    feet = [leg for leg, col in enumerate(("load_l", "load_r")) if end[col] >= 20.0]
    if not feet:
        return False
    p = np.concatenate([pts[-1, leg] for leg in feet])
    x0, x1, y0, y1 = p[:, 0].min(), p[:, 0].max(), p[:, 1].min(), p[:, 1].max()
    return bool(x0 <= end.com_x <= x1 and y0 <= end.com_y <= y1)


#: Lateral pushes without a step for ``--edge`` (N).
EDGE_FORCES = tuple(float(f) for f in range(150, 185, 5))


def edge(engine: str, duration: float, contact: Any = CONTACT, kw: Any = None) -> None:
    """Standing to the mechanical limit (issue 23 item 4): lateral pushes
    without stepping, each one's XcoM peak (Hof 2005: ``y + v sqrt(z / g)``,
    the COM's, within 0.5 s of the push's start) against the polygon's lateral
    edge (the loaded foot's outer sole contact points), and the push force at
    which the peak reaches the edge (linear between the two forces around it)."""
    body = biped()
    limit = 0.5 * body.stance_width + body.sole_levers[2]
    print(f"polygon edge {100 * limit:.1f} cm from the midline")
    print("| push | outcome | ended s | XcoM peak cm | beyond the edge, mm |")
    print("| --- | --- | --- | --- | --- |")
    peaks = []
    for force in EDGE_FORCES:
        push = InPlane(Push(force, 0.2, 1.0, "pelvis", 0.08), "frontal")
        bm = build_biped_model(body, 0.001, contact)
        ctl = BipedDec(bm.body, dt=bm.dt, **(kw or {}))
        d = simulate_biped([push], duration, body=bm, controller=ctl, engine=engine).data
        t = d.time.to_numpy()
        v = np.gradient(d.com_y.to_numpy(), t)
        xi = -(d.com_y.to_numpy() + v * np.sqrt(d.com_z.to_numpy() / GRAVITY))
        peak = float(xi[(t >= 1.0) & (t <= 1.5)].max())
        peaks.append(peak)
        outcome = "fell" if t[-1] < duration - 0.01 else "stood"
        print(f"| {force:.0f} N | {outcome} | {t[-1]:.2f} | {100 * peak:.1f} "
              f"| {1000 * (peak - limit):+.1f} |", flush=True)  # fmt: skip
    f_edge = float(np.interp(limit, peaks, EDGE_FORCES)) if peaks[-1] > limit else float("nan")
    print(f"the XcoM reaches the edge at {f_edge:.0f} N")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--engine", default="reference", choices=("fast", "reference"))
    parser.add_argument("--duration", type=float, default=4.0)
    parser.add_argument("--edge", action="store_true", help="the standing limit (no step) only")
    parser.add_argument("--contact", default="default", choices=("default", "stiff"))
    parser.add_argument("--controller", default="{}", help="BipedDec keyword arguments, JSON")
    args = parser.parse_args()
    contact = STIFF_CONTACT if args.contact == "stiff" else CONTACT
    kw = json.loads(args.controller)
    if args.edge:
        edge(args.engine, args.duration, contact, kw)
        return
    print("| push | stepping | outcome | ended s | steps (leg lift-off/touch-down s) "
          "| COM in polygon | slip point / foot, mm | touch-down slip, mm "
          "| penetration, mm |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    bm = build_biped_model(biped(), 0.001, contact)
    for plane, force in PUSHES:
        for st in (None, PRESET[plane]):
            push = InPlane(Push(force, 0.2, 1.0, "pelvis", 0.08), plane)
            ctl = BipedDec(bm.body, dt=bm.dt, **kw)
            trial = simulate_biped(
                [push], args.duration, body=bm, controller=ctl, engine=args.engine, stepping=st
            )
            d, meta = trial.data, trial.metadata
            steps = meta["biped"].get("stepping", {}).get("steps", [])
            text = ", ".join(
                f"{s['leg'][0]} {s['lift_off_s']:.2f}/"
                + ("-" if s["touch_down_s"] is None else f"{s['touch_down_s']:.2f}")
                for s in steps
            )
            pts = sole_points(bm, d[[c for c in d.columns if c.startswith("qpos_")]].to_numpy())
            tds = [s["touch_down_s"] for s in steps if s["touch_down_s"] is not None]
            sl = loaded_slip(bm, d, tds, points=pts)
            where = "lateral" if plane == "frontal" else "forward"
            print(f"| {where} {force:.0f} N | {'on' if st else 'off'} | {meta['outcome']} "
                  f"| {d.time.iloc[-1]:.2f} | {text or '-'} | {com_inside(d, pts)} "
                  f"| {1e3 * sl.point:.2f} / {1e3 * sl.foot:.1f} | {1e3 * sl.touch_down_point:.2f} "
                  f"| {1e3 * sl.penetration:.2f} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
