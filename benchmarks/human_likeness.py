"""How human-like are DEC Lab's defaults? The targets of the human-likeness work, as a table.

    python benchmarks/human_likeness.py              # score the shipped presets
    python benchmarks/human_likeness.py --fit dip    # re-identify a body's parameter set

Scores: the human-likeness distance
``d = mean_k |H_sim(f_k) - H_human(f_k)| / mean_k |H_human(f_k)|`` over the 11
lab frequencies of the binned FRFs (COMTEST-style, normalised by the mean
human gain; :func:`declab.analysis.reference.human_likeness`, the one
implementation; 0 is identical) of the leg and trunk against the Freiburg
1 deg means, eyes closed (EC) and open (EO), with
the shipped presets ``experiments/prts_tilt_{dip,humanoid}_1deg[_eo].toml``
and the default (human) parameter set. Targets: EC leg <= 0.10 (SIP 0.07),
trunk <= 0.12; EO leg <= 0.12, trunk <= 0.15. Also printed: whether every value of the
default sets lies inside its physiological range
(:mod:`declab.dec.physiology`) and the ankle's net servo stiffness, and the
amplitude table (``--amplitudes``, default on): the mean leg and trunk gains
over 0.05-0.4 Hz of the eyes-closed PRTS at 0.5, 1, 2, 4 and 8 deg p-p
relative to 1 deg (:func:`declab.identification.validate.validate`; targets
8 deg <= 0.6 and an absolute 8 deg gain below 1, 0.5 deg about 1.2, the
published summary; the lab's 0.5 deg human rows are never read).

``--fit BODY`` runs the joint EC + EO identification (:mod:`declab.identification`)
of that body's parameters and prints the changes for ``declab/dec/human.py``,
writing the report (JSON, Bode figures, table) to ``storage/fits``. It is not a
test: it takes minutes. With ``--targets`` (default ``amplitude,figures``) the
objective also holds the published behaviour
(:func:`declab.identification.conditions.published_targets`): the leg's
low-band gain ratio from short eyes-closed PRTS runs (``--target-cycles``,
default 3) at 0.5, 2, 4 and 8 deg, and, for a body with a hip, the paper's
Figs. 3 and 4 with the human set (the humanoid, which takes the body's ankle
and hip), each a weighted hinge residual (``--amplitude-weight``,
``--figure-weight``); ``--targets none`` fits the 1 deg FRFs alone.
``--eo-seeds N`` averages the eyes-open condition's objective over N noise
seeds (default 1, the preset's seed); ``--ec-weight W`` counts the
eyes-closed condition W times (0 < W <= 10, the library's
:attr:`declab.identification.Condition.weight`: its rows scaled by
``sqrt(W)``, the trial simulated once; default 1: the two conditions alike;
the SIP's targets, EC <= 0.07 against EO <= 0.12, were fitted with 2, as
``declab fit --ec-weight 2`` does). The parameter check also lists the
shipped set's values within 2 % of a bound with the reason each may sit
there (:func:`declab.identification.bounds.human_set_bounds`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "backend"))

from declab.analysis.reference import human_likeness_by_segment, load_reference  # noqa: E402
from declab.analysis.report import prts_frfs  # noqa: E402
from declab.errors import ParameterError  # noqa: E402
from declab.identification.bounds import (  # noqa: E402
    HUMAN_FIT_PARAMETERS,
    bound_lines,
    human_set_bounds,
)
from declab.identification.conditions import check_weight  # noqa: E402
from declab.spec import ExperimentSpec, load_spec  # noqa: E402

TARGETS = {("closed", "leg"): 0.10, ("closed", "trunk"): 0.12}
TARGETS |= {("open", "leg"): 0.12, ("open", "trunk"): 0.15}
#: Amplitude targets (issue 22): leg gain ratio to 1 deg at 8 deg at most, at 0.5 deg about.
AMPLITUDE_TARGETS = {8.0: 0.6, 0.5: 1.2}
#: Body-specific targets (issue 22): the SIP's eyes-closed leg.
BODY_TARGETS = {("sip", "closed", "leg"): 0.07}

#: The parameters a body's joint fit identifies, by body (one list, in
#: :mod:`declab.identification.bounds`, whose shipped-set bound report reads it).
FIT_PARAMETERS = HUMAN_FIT_PARAMETERS


def score_presets(bodies: list[str]) -> list[dict[str, object]]:
    """Score the shipped 1 deg presets of ``bodies`` (EC and EO)."""
    from declab.experiment import run_experiment

    rows = []
    for body in bodies:
        for vision, suffix in (("closed", ""), ("open", "_eo")):
            path = ROOT / "experiments" / f"prts_tilt_{body}_1deg{suffix}.toml"
            if not path.is_file():
                continue
            started = time.perf_counter()
            trial = run_experiment(load_spec(path))
            if trial.outcome != "completed":
                rows.append({"body": body, "vision": vision, "outcome": trial.outcome})
                continue
            item = next(i for i in prts_frfs(trial) if i.is_tilt)
            ref = load_reference(vision=vision)
            sims = {s: f for s, f in item.binned.items() if s in ref}
            scores = human_likeness_by_segment(sims, ref)
            rows.append(
                {
                    "body": body,
                    "vision": vision,
                    "outcome": trial.outcome,
                    "scores": scores,
                    "seconds": time.perf_counter() - started,
                }
            )
    return rows


def amplitude_table(bodies: list[str], cycles: int = 6) -> list[str]:
    """Lines of the amplitude table: low-band gain ratios to 1 deg, eyes closed."""
    from declab.identification.validate import tilt_amplitudes, validate

    amplitudes = (0.5, 1.0, 2.0, 4.0, 8.0)
    lines = [
        f"{'body':9s} {'segment':8s} "
        + " ".join(f"{a:>6g}°" for a in amplitudes)
        + "  (ratio to 1 deg; 8 deg abs gain)"
    ]
    for body in bodies:
        raw = load_spec(ROOT / "experiments" / f"prts_tilt_{body}_1deg.toml").model_dump(
            mode="json", exclude_none=True
        )
        for s in raw["stimuli"]:
            s["cycles"] = cycles
        raw["duration_s"] = 20.0 * cycles
        rows = validate(tilt_amplitudes(ExperimentSpec.model_validate(raw), amplitudes))
        if any(r.outcome != "completed" for r in rows):
            lines.append(f"{body:9s} " + ", ".join(f"{r.condition} {r.outcome}" for r in rows))
            continue
        for seg in rows[0].gain_ratio:
            ratios = " ".join(f"{r.gain_ratio[seg]:7.3f}" for r in rows)
            lines.append(f"{body:9s} {seg:8s} {ratios}  {rows[-1].low_gain[seg]:.3f}")
    lines.append(
        f"targets: leg 8 deg <= {AMPLITUDE_TARGETS[8.0]} and 8 deg gain < 1;"
        f" 0.5 deg about {AMPLITUDE_TARGETS[0.5]} (published)"
    )
    return lines


def parameter_check(bodies: list[str]) -> list[str]:
    """Lines on the default sets: ranges and the ankle's net stiffness."""
    from declab.dec.params import default_module_params
    from declab.dec.physiology import edge_values, physiological_range
    from declab.experiment import build_body
    from declab.spec import BodySpec

    lines = []
    for body in bodies:
        chain = build_body(BodySpec(chain=body))  # type: ignore[arg-type]
        outside = []
        for j, joint in enumerate(chain.joint_names):
            p = default_module_params(joint, j, chain.name)
            for name, value in edge_values(p).items():
                row = physiological_range(joint, name)
                if row is not None and not row.contains(value):
                    outside.append(f"{joint}.{name}={value:g} not in [{row.lower}, {row.upper}]")
        ankle = default_module_params("ankle", 0, chain.name)
        net = ankle.kp + ankle.passive_k
        lines.append(
            f"{body:9s} ranges: {'all inside' if not outside else '; '.join(outside)};"
            f" ankle net servo stiffness (kp + passive) = {net:.3f} m g h"
            f" ({'above' if net > 1 else 'NOT above'} m g h)"
        )
        if body in HUMAN_FIT_PARAMETERS:  # the fitted values within 2 % of a bound, and why
            lines += [f"{body:9s} {line}" for line in bound_lines(human_set_bounds(body))]
    return lines


def fit(
    body: str,
    budget: int,
    workers: int,
    starts: int,
    initial: str | None,
    cycles: int = 6,
    names: list[str] | None = None,
    targets: str = "amplitude,figures",
    target_cycles: int = 3,
    weights: tuple[float, float] = (1.0, 1.0),
    eo_seeds: int = 1,
    ec_weight: float = 1.0,
) -> None:
    """Joint EC + EO identification of ``body``'s parameters (and the published
    behaviour ``targets``, module docstring); prints the result."""
    from declab.fit_eval import FitProgress
    from declab.fit_params import parse_parameter
    from declab.identification import freiburg_conditions, identify, validate
    from declab.identification.behaviour import behaviour_targets
    from declab.identification.report import summary_table, write_identification
    from declab.identification.validate import tilt_amplitudes, translation

    spec = load_spec(ROOT / "experiments" / f"prts_tilt_{body}_1deg.toml")
    conditions = freiburg_conditions(spec, eo_seeds=eo_seeds, ec_weight=ec_weight)
    behaviour = behaviour_targets(
        spec,
        targets,
        cycles=target_cycles,
        amplitude_weight=weights[0],
        figure_weight=weights[1],
    )

    def progress(p: FitProgress) -> None:
        n, total = p.evaluation, p.budget
        if n % 10 == 0 or n == total:
            print(
                f"  {n:4d}/{total} points, best objective {p.best_objective:.4f}"
                f" (its mean distance {p.best_score:.3f})",
                flush=True,
            )

    # The fit starts at the body's current defaults (identify's default; its
    # "before"), or at a saved fit.
    start = json.loads(Path(initial).read_text()) if initial else None
    # A name with bounds (``ankle.gravity.gain=0.2:1``) is a user bound, not
    # the physiology table's (its report then gives no reason at that bound).
    chosen = [parse_parameter(n) if "=" in n else n for n in names or FIT_PARAMETERS[body]]
    result = identify(
        conditions,
        chosen,
        max_evaluations=budget,
        workers=workers,
        starts=starts,
        cycles=cycles,
        initial=start,
        progress=progress,
        targets=behaviour,
    )
    ec = result.specs["ec_1deg"]
    checks = {**tilt_amplitudes(ec), **translation(ec)}
    rows = validate(checks, {"tilt_1deg_ec": conditions[0].reference})
    files = write_identification(
        result, conditions, ROOT / "storage" / "fits", f"human_{body}", rows
    )
    print(summary_table(result, rows))
    modules = result.specs["ec_1deg"].controller.model_dump(mode="json", exclude_none=True)
    print(json.dumps(modules["modules"], indent=1))
    print("report:", files["json"])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--bodies", default="sip,dip,humanoid", help="comma-separated")
    parser.add_argument(
        "--no-amplitudes", action="store_true", help="skip the amplitude table (5 trials a body)"
    )
    parser.add_argument("--fit", default=None, metavar="BODY", help="identify this body's set")
    parser.add_argument("--budget", type=int, default=900, help="fit: parameter points")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--starts", type=int, default=3)
    parser.add_argument("--initial", default=None, help="fit: JSON {parameter: value} to start at")
    parser.add_argument("--cycles", type=int, default=6, help="fit: PRTS cycles per simulation")
    parser.add_argument(
        "--params",
        default=None,
        help="fit: comma-separated subset (default: the body's list); NAME=LO:HI: a user bound",
    )
    parser.add_argument(
        "--targets",
        default="amplitude,figures",
        help="fit: published behaviour in the objective: amplitude, figures, or none",
    )
    parser.add_argument("--target-cycles", type=int, default=3, help="fit: PRTS cycles of a target")
    parser.add_argument("--amplitude-weight", type=float, default=1.0)
    parser.add_argument("--figure-weight", type=float, default=1.0)
    parser.add_argument(
        "--eo-seeds", type=int, default=1, help="fit: noise seeds of the eyes-open condition"
    )
    parser.add_argument(
        "--ec-weight",
        type=float,
        default=1.0,
        help="fit: how many times the objective counts the eyes-closed condition (0 < W <= 10)",
    )
    args = parser.parse_args()
    try:
        check_weight("--ec-weight", args.ec_weight)
    except ParameterError as exc:
        parser.error(str(exc))
    if args.fit:
        started = time.perf_counter()
        names = args.params.split(",") if args.params else None
        fit(
            args.fit,
            args.budget,
            args.workers,
            args.starts,
            args.initial,
            args.cycles,
            names,
            args.targets,
            args.target_cycles,
            (args.amplitude_weight, args.figure_weight),
            args.eo_seeds,
            args.ec_weight,
        )
        print(f"fit wall time {time.perf_counter() - started:.0f} s")
        return 0
    bodies = args.bodies.split(",")
    print(f"{'body':9s} {'vision':7s} {'segment':8s} {'score':>7s} {'target':>7s}  met")
    for row in score_presets(bodies):
        if "scores" not in row:
            print(f"{row['body']:9s} {row['vision']:7s} {row['outcome']}")
            continue
        for seg, value in row["scores"].items():  # type: ignore[attr-defined]
            key = (str(row["vision"]), seg)
            target = BODY_TARGETS.get((str(row["body"]), *key), TARGETS[key])
            met = "yes" if value <= target else "no"
            print(f"{row['body']:9s} {row['vision']:7s} {seg:8s} {value:7.3f} {target:7.2f}  {met}")
    for line in parameter_check(bodies):
        print(line)
    if not args.no_amplitudes:
        for line in amplitude_table(bodies):
            print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
