"""``declab fit``: identify DEC parameters so the simulated PRTS FRFs match a
reference (one preset), or jointly over vision conditions (``--vision``),
optionally holding the published behaviour (``--targets``), averaging the
eyes-open condition over noise seeds (``--eo-seeds``) and weighting the
eyes-closed one (``--ec-weight``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from declab.errors import ParameterError

if TYPE_CHECKING:
    from declab.fit import FitProgress
    from declab.spec import ExperimentSpec


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``fit`` subcommand's arguments."""
    fit = sub.add_parser(
        "fit", help="identify DEC parameters so the simulated PRTS FRFs match a reference"
    )
    fit.add_argument("preset", help="a preset TOML with a support_tilt_prts stimulus")
    fit.add_argument(
        "--param",
        action="append",
        required=True,
        metavar="JOINT.[ESTIMATE.]FIELD[=LO:HI]",
        help="a parameter to fit, e.g. ankle.kp_mgh, '*.tilt.gain=0.2:1.2',"
        " hip.servo_delay_ms (repeat for several)",
    )
    fit.add_argument("--reference", default=None, help="reference FRF table (default: Freiburg)")
    fit.add_argument("--segments", default=None, help="comma-separated, e.g. leg,trunk")
    fit.add_argument("--cycles", type=int, default=4, help="PRTS cycles per simulation (default 4)")
    fit.add_argument("--max-evals", type=int, default=150, help="simulation budget")
    fit.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="parallel simulation processes",
    )
    fit.add_argument(
        "--method", choices=("least_squares", "differential_evolution"), default="least_squares"
    )
    fit.add_argument(
        "--vision",
        default=None,
        metavar="closed,open",
        help="joint identification against the Freiburg 1 deg references of these vision"
        " conditions (shared parameters, physiological bounds and priors, several starts,"
        " confidence intervals); a parameter without =LO:HI gets its physiological range",
    )
    fit.add_argument("--starts", type=int, default=3, help="with --vision: optimiser starts")
    fit.add_argument(
        "--regularisation",
        type=float,
        default=0.05,
        help="with --vision: weight of the physiological priors (0: none)",
    )
    fit.add_argument(
        "--targets",
        default="none",
        metavar="amplitude,figures",
        help="with --vision: published behaviour held in the objective (hinge residuals):"
        " 'amplitude' (leg gain ratios at 0.5, 2, 4, 8 deg; needs --vision closed),"
        " 'figures' (the paper's Figs. 3 and 4 with the human set; a body with a hip),"
        " comma-separated, or 'none' (default)",
    )
    fit.add_argument(
        "--target-cycles",
        type=int,
        default=3,
        help="with --targets: PRTS cycles of an amplitude trial (2-20, default 3)",
    )
    fit.add_argument(
        "--amplitude-weight",
        type=float,
        default=1.0,
        help="with --targets amplitude: weight of its residuals (default 1)",
    )
    fit.add_argument(
        "--figure-weight",
        type=float,
        default=1.0,
        help="with --targets figures: weight of its residuals (default 1)",
    )
    fit.add_argument(
        "--eo-seeds",
        type=int,
        default=1,
        help="with --vision open: noise seeds of the eyes-open condition (1-10), its"
        " objective their mean (the preset's seed, +1, ...; default 1: the preset's alone)",
    )
    fit.add_argument(
        "--ec-weight",
        type=float,
        default=1.0,
        help="with --vision closed: how many times the objective counts the eyes-closed"
        " condition (0 < w <= 10; its rows scaled by sqrt(w), simulated once; default 1)",
    )
    fit.add_argument(
        "--validate",
        action="store_true",
        help="with --vision: also run the fit on other amplitudes and a translation",
    )
    fit.add_argument("--out", default="storage/fits", help="output folder")
    fit.add_argument("--name", default=None, help="report file stem (default: the preset's)")
    fit.set_defaults(func=cmd_fit)


def _fit_progress() -> Callable[[FitProgress], None]:
    """A text progress bar on stderr, updated after every evaluation."""
    tty = sys.stderr.isatty()

    def show(p: FitProgress) -> None:
        frac = min(1.0, p.evaluation / p.budget)
        score = "fell" if p.fell else f"{p.score:.4f}"
        bar = (
            f"fit [{'#' * int(frac * 25):<25}] {p.evaluation:4d}/{p.budget} evals"
            f"  objective {p.objective:.4g} distance {score:>6}"
            f"  (best: objective {p.best_objective:.4g}, distance {p.best_score:.4f})"
        )
        sys.stderr.write(f"\r{bar}" if tty else f"{bar}\n")
        sys.stderr.flush()

    return show


def cmd_fit(args: argparse.Namespace) -> int:
    """``declab fit``: one fit of a preset against a reference, or ``--vision``'s
    joint identification; prints a one-line summary."""
    from declab.spec import load_spec

    spec = load_spec(args.preset)
    if args.vision:
        return _joint_fit(args, spec)
    joint_only = {
        "--targets": args.targets not in ("none", ""),
        "--eo-seeds": args.eo_seeds != 1,
        "--ec-weight": args.ec_weight != 1.0,
    }
    for option, given in joint_only.items():
        if given:
            raise ParameterError(
                option, getattr(args, option[2:].replace("-", "_")), "with --vision"
            )
    from declab.analysis.reference import load_reference
    from declab.fit import fit_parameters, parse_parameter, write_fit_report

    params = [parse_parameter(p) for p in args.param]
    reference = load_reference(args.reference) if args.reference else None
    segments = args.segments.split(",") if args.segments else None
    result = fit_parameters(
        spec,
        params,
        reference,
        segments=segments,
        cycles=args.cycles,
        method=args.method,
        max_evaluations=args.max_evals,
        workers=args.workers,
        progress=_fit_progress(),
    )
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    files = write_fit_report(result, args.out, args.name or f"{spec.name}")
    summary = {
        "preset": spec.name,
        "fitted": result.fitted,
        "initial": result.initial,
        "score_before": result.score_before,
        "score_after": result.score_after,
        "bound_margins": result.bound_margins(),
        "n_evaluations": result.n_evaluations,
        "wall_time_s": round(result.wall_time_s, 1),
        "message": result.message,
        "json": str(files["json"]),
        "bode": str(files["bode"]),
    }
    print(json.dumps(summary))
    return 0


def _joint_fit(args: argparse.Namespace, spec: ExperimentSpec) -> int:
    """``declab fit --vision closed,open``: the joint identification of
    :mod:`declab.identification` (physiological bounds and priors, several
    starts, confidence intervals, validation on other conditions)."""
    from declab.fit import parse_parameter
    from declab.identification import freiburg_conditions, identify, validate
    from declab.identification.behaviour import behaviour_targets
    from declab.identification.conditions import check_weight
    from declab.identification.joint import physiological_parameter
    from declab.identification.report import summary_table, write_identification
    from declab.identification.validate import tilt_amplitudes, translation

    visions = [v.strip() for v in args.vision.split(",") if v.strip()]
    for v in visions:
        if v not in ("closed", "open"):
            raise ParameterError("--vision", v, "closed, open or closed,open")
    if args.eo_seeds != 1 and "open" not in visions:
        raise ParameterError("--eo-seeds", args.eo_seeds, "1 unless --vision includes open")
    if args.ec_weight != 1.0 and "closed" not in visions:
        raise ParameterError("--ec-weight", args.ec_weight, "1 unless --vision includes closed")
    check_weight("--ec-weight", args.ec_weight)
    conditions = freiburg_conditions(
        spec, visions, eo_seeds=args.eo_seeds, ec_weight=args.ec_weight
    )
    kinds = _target_kinds(args.targets, visions, spec)
    targets = behaviour_targets(
        spec,
        kinds,
        cycles=args.target_cycles,
        amplitude_weight=args.amplitude_weight,
        figure_weight=args.figure_weight,
    )
    params = [parse_parameter(p) if "=" in p else physiological_parameter(p) for p in args.param]
    result = identify(
        conditions,
        params,
        regularisation=args.regularisation,
        starts=args.starts,
        max_evaluations=args.max_evals,
        cycles=args.cycles,
        workers=args.workers,
        progress=_fit_progress(),
        targets=targets,
    )
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    rows = []
    if args.validate:
        first = result.specs[conditions[0].name]
        checks = {**tilt_amplitudes(first), **translation(first)}
        label = "tilt_1deg_" + ("ec" if first.vision == "closed" else "eo")
        rows = validate(checks, {label: conditions[0].reference})
    files = write_identification(result, conditions, args.out, args.name or spec.name, rows)
    sys.stderr.write(summary_table(result, rows) + "\n")
    summary = {
        "preset": spec.name,
        "conditions": list(result.conditions),
        "fitted": result.fitted,
        "prior": result.prior,
        "scores_before": result.scores_before,
        "scores_after": result.scores_after,
        "objective_before": result.objective_before,
        "objective_after": result.objective_after,
        "near_bounds": list(result.near_bounds()),
        "bound_reasons": result.bound_reasons(),
        "targets": sorted(kinds),
        "targets_after": result.targets_after,
        "target_residuals_after": result.target_residuals_after,
        "eo_seeds": args.eo_seeds,
        "ec_weight": args.ec_weight,
        "condition_weights": result.condition_weights,
        "poorly_identified": list(result.identifiability.poorly_identified),
        "n_evaluations": result.n_evaluations,
        "wall_time_s": round(result.wall_time_s, 1),
        "json": str(files["json"]),
    }
    print(json.dumps(summary))
    return 0


def _target_kinds(text: str, visions: list[str], spec: ExperimentSpec) -> frozenset[str]:
    """``--targets`` parsed and checked against the conditions and the body.

    Raises:
        ParameterError: An unknown kind (the known ones listed), ``amplitude``
            without the eyes-closed condition, ``figures`` on a body without a hip.
    """
    from declab.identification.behaviour import parse_target_kinds

    kinds = parse_target_kinds(text, "--targets")
    if "amplitude" in kinds and "closed" not in visions:
        raise ParameterError(
            "--targets",
            text,
            "'amplitude' only with --vision closed (its ratios divide by"
            " the eyes-closed 1 deg gain); 'figures' or 'none' otherwise",
        )
    if "figures" in kinds and spec.body.chain == "sip":
        raise ParameterError(
            "--targets", text, "'amplitude' or 'none' for the SIP (the paper's figures need a hip)"
        )
    return kinds
