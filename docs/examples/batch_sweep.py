"""Batch experiments on a DEC Lab server: ankle stiffness x support-tilt amplitude.

A sweep of the ankle module's servo stiffness (``kp_mgh``, a fraction of the
body's m*g*h) against the amplitude of a 0.5 Hz support-tilt sinusoid, run on
the lab server; then the RMS sway of the body's COM angle (deg) against the
stiffness, one line per amplitude. ``docs/batch.md`` walks through it; the test
suite runs it against a real server (``tests/server/test_client.py``).

Usage::

    declab serve --no-viewer &                                  # or a shared server
    python docs/examples/batch_sweep.py --server http://127.0.0.1:8000 --out sweep.png

The API key, if the server wants one, comes from ``$DECLAB_API_KEY``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")  # a file, no window: also on a headless machine

import matplotlib.pyplot as plt
import numpy as np

from declab.client import Lab
from declab.spec import ExperimentSpec

KP = "controller.modules.ankle.kp_mgh"
AMPLITUDE = "stimuli.0.amplitude_deg"
METRIC = "com_angle_rms_rad"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sweep, print the results table, save the plot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default=os.environ.get("DECLAB_URL", "http://127.0.0.1:8000"))
    parser.add_argument("--out", default="batch_sweep.png", help="the plot (PNG)")
    parser.add_argument("--duration", type=float, default=20.0, help="trial length, s")
    parser.add_argument("--quick", action="store_true", help="a 2 x 2 grid (CI)")
    args = parser.parse_args(argv)

    # 1. The base experiment: the default humanoid on a tilting platform.
    base = ExperimentSpec.model_validate(
        {
            "name": "ankle-stiffness-sweep",
            "duration_s": args.duration,
            "seed": 1,
            "stimuli": [
                {"protocol": "support_tilt_sine", "amplitude_deg": 1.0, "frequency_hz": 0.5}
            ],
            "tags": ["batch-example"],
        }
    )
    # 2. The grid: every stiffness with every amplitude, one run per point.
    stiffness = [0.8, 1.5] if args.quick else [0.6, 0.8, 1.0, 1.2, 1.5, 2.0]
    amplitude = [0.5, 2.0] if args.quick else [0.5, 1.0, 2.0]

    with Lab(args.server) as lab:
        sweep = lab.sweep(base, grid={KP: stiffness, AMPLITUDE: amplitude})  # progress bar
        results = sweep.results()  # one row per point: parameters, outcome, metrics

    # 3. A table and a plot of the metric against the swept values.
    results["com_sway_rms_deg"] = np.degrees(results[METRIC])
    print(results[[KP, AMPLITUDE, "outcome", "com_sway_rms_deg"]].to_string(index=False))
    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    for amp, group in results.groupby(AMPLITUDE):
        group = group.sort_values(KP)
        ax.plot(group[KP], group["com_sway_rms_deg"], marker="o", label=f"tilt ±{amp:g}°")
        fell = group[group["outcome"] != "completed"]
        ax.plot(fell[KP], fell["com_sway_rms_deg"], "kx", markersize=10)
    ax.set_xlabel("ankle servo stiffness kp (× m g h)")
    ax.set_ylabel("RMS COM sway angle (deg)")
    ax.set_title(f"0.5 Hz support tilt, {args.duration:g} s trials")
    ax.legend()
    fig.savefig(args.out, dpi=120)
    print(f"plot: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
