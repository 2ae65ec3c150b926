"""The ``declab`` command line: run presets, analyse trials, fit parameters, list presets,
start the lab server."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from declab.errors import ParameterError

if TYPE_CHECKING:
    from declab.fit import FitProgress
    from declab.spec import ExperimentSpec
    from declab.trial import Trial

__all__ = ["main"]

#: The environment variables through which ``declab serve`` hands the server the
#: folders DEC Lab ships (see :mod:`declab._data`), and those folders.
_SHIPPED_ENV = {
    "DECLAB_PRESETS_DIR": "experiments",
    "DECLAB_FRONTEND_DIR": "frontend",
    "DECLAB_LESSONS_DIR": "lessons",
}


class CliInputError(Exception):
    """Bad input on the command line: one message per problem, each naming its file."""

    def __init__(self, lines: list[str]) -> None:
        super().__init__("\n".join(lines))
        self.lines = lines


def _shipped(name: str) -> Path:
    from declab._data import shipped_dir

    return shipped_dir(name)


def _loc(loc: Sequence[int | str]) -> str:
    """A pydantic error location as a spec path: ``stimuli[0].amplitude_deg``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def validation_lines(source: str, exc: ValidationError) -> list[str]:
    """``SOURCE: FIELD: MESSAGE`` for every error of a validation, with the offending
    value when it is short."""
    lines = []
    for err in exc.errors(include_url=False):
        message = err["msg"]
        value = err.get("input")
        short = isinstance(value, int | float | str) and len(repr(value)) <= 40
        if err["loc"] and short and err["type"] != "missing":
            message += f" (got {value!r})"
        lines.append(f"{source}: {_loc(err['loc'])}: {message}")
    return lines


def load_preset(path: str | Path) -> ExperimentSpec:
    """A preset file read and validated (pydantic and TOML only: no simulation
    imports); raises :class:`CliInputError` naming the file and each bad field."""
    import tomllib

    from declab.spec import load_spec

    try:
        return load_spec(path)
    except FileNotFoundError:
        problem = "no such file"
    except IsADirectoryError:
        problem = "a folder, not a preset file"
    except OSError as exc:
        problem = f"cannot be read ({exc.strerror or exc})"
    except UnicodeDecodeError:
        problem = "not a text (UTF-8) file"
    except tomllib.TOMLDecodeError as exc:
        problem = f"not valid TOML: {exc}"
    except ValidationError as exc:
        raise CliInputError(validation_lines(str(path), exc)) from None
    raise CliInputError([f"{path}: {problem}"])


def _check_inputs(args: argparse.Namespace) -> None:
    """Read and validate every file named on the command line before a command
    imports the simulation stack (seconds to a minute on a busy machine), so bad
    input fails at once; ``run`` keeps the validated specs in ``args.specs``."""
    lines: list[str] = []

    def preset(path: str) -> ExperimentSpec | None:
        try:
            return load_preset(path)
        except CliInputError as exc:
            lines.extend(exc.lines)
            return None

    if args.command == "run":
        local = [p for p in args.presets if not args.server or p.endswith(".toml")]
        local += [p for p in args.presets if p not in local and Path(p).is_file()]
        specs = [preset(p) for p in local]  # with --server, other names are the server's
        if not args.server:
            args.specs = specs
    elif args.command == "fit":
        preset(args.preset)
    elif args.command == "analyze":
        lines += [f"{run}: no such trial file" for run in args.runs if not Path(run).is_file()]
    reference = getattr(args, "reference", None)
    if args.command in ("fit", "analyze") and reference and not Path(reference).is_file():
        lines.append(f"{reference}: no such reference file")
    if lines:
        raise CliInputError(lines)


def _progress_bar(label: str) -> Callable[[float], None]:
    """A text progress bar on stderr: redrawn in place on a terminal, one line
    per 10 % in a log."""
    last = [-1]
    tty = sys.stderr.isatty()
    step = 1 if tty else 10

    def show(fraction: float) -> None:
        pct = min(100, int(fraction * 100)) // step * step
        if pct == last[0]:
            return
        last[0] = pct
        bar = f"{label} [{'#' * (pct // 4):<25}] {pct:3d}%"
        sys.stderr.write(f"\r{bar}" if tty else f"{bar}\n")
        if tty and pct == 100:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def _cmd_run(args: argparse.Namespace) -> int:
    if args.server:
        return _run_on_server(args)
    from declab.experiment import run_experiment
    from declab.spec import load_spec

    out = Path(args.out)
    specs = getattr(args, "specs", None) or [load_spec(p) for p in args.presets]
    for spec in specs:
        fast = None if args.path == "auto" else args.path == "fast"
        trial = run_experiment(spec, progress=_progress_bar(spec.name), fast=fast)
        print(json.dumps(_write_run_outputs(spec, trial, out)))
    return 0


def _write_run_outputs(spec: ExperimentSpec, trial: Trial, out: Path) -> dict[str, Any]:
    """Write a preset's trial (Parquet), its figure (PNG) and, for a PRTS, its lab
    report under ``out``; answers the one-line summary ``declab run`` prints."""
    from declab.analysis.report import write_report
    from declab.figures import paper_fig3, paper_fig4, trace_figure
    from declab.trial_io import write_trial

    parquet = write_trial(trial, out / f"{spec.name}.parquet")
    draw = {"paper_fig3": paper_fig3, "paper_fig4": paper_fig4}.get(spec.figure, trace_figure)
    png = draw(trial, out / f"{spec.name}.png")
    summary: dict[str, Any] = {
        "preset": spec.name,
        "outcome": trial.outcome,
        "fall_time": trial.fall_time,
        "parquet": str(parquet),
        "figure": str(png),
    }
    if any(s.protocol.endswith("_prts") for s in spec.stimuli):
        summary.update(_report_summary(write_report(trial, out, traces=False)))
    return summary


def _run_on_server(args: argparse.Namespace) -> int:
    """``declab run --server URL``: queue every preset on the lab server first (so
    they run side by side), then wait for each with a progress bar, download its
    trial and write the same files as a local run. A preset is a local TOML
    path, or the name of a preset on the server. The API key comes from
    ``$DECLAB_API_KEY``. Exit status 1 if any job failed or was cancelled."""
    from declab.client import JobCancelledError, JobFailedError, Lab, LabError
    from declab.spec import ExperimentSpec

    out = Path(args.out)
    status = 0
    try:
        with Lab(args.server) as lab:
            specs = [ExperimentSpec.model_validate(lab.spec_json(p)) for p in args.presets]
            handles = [lab.run(spec, wait=False) for spec in specs]
            for spec, handle in zip(specs, handles, strict=True):
                where = {"server": lab.url, "job_id": handle.job_id, "run_id": handle.run_id}
                if args.no_wait:
                    print(json.dumps({"preset": spec.name, **where}))
                    continue
                handle.wait(progress=True)
                try:
                    trial = handle.trial()
                except (JobFailedError, JobCancelledError) as exc:
                    print(f"declab: error: {spec.name}: {exc}", file=sys.stderr)
                    status = 1
                    continue
                print(json.dumps({**_write_run_outputs(spec, trial, out), **where}))
    except LabError as exc:
        print(f"declab: error: {exc}", file=sys.stderr)
        return 2
    return status


def _report_summary(report: dict[str, Any]) -> dict[str, Any]:
    """The one-line summary of a lab report: files and the human-likeness score."""
    files = report["files"]
    score = report["human_likeness"]
    out: dict[str, Any] = {"analysis": files["analysis"]}
    out.update({k: v for k, v in files.items() if k.startswith("bode")})
    out["human_likeness"] = {
        "scores": score["scores"],
        "mean": score["mean"],
        "note": score.get("note"),
    }
    return out


def _cmd_analyze(args: argparse.Namespace) -> int:
    from declab.analysis.reference import load_reference
    from declab.analysis.report import write_report
    from declab.trial_io import read_trial

    reference = load_reference(args.reference) if args.reference else None
    for run in args.runs:
        path = Path(run)
        if not path.is_file():
            raise FileNotFoundError(f"no such trial file: {run}")
        try:
            trial = read_trial(path)
        except (OSError, ValueError) as exc:
            raise ParameterError(
                "RUN", run, f"a trial Parquet file written by declab ({exc})"
            ) from None
        name = str(trial.metadata.get("name") or path.stem)
        report = write_report(trial, args.out, reference, name=name)
        summary = {"trial": str(path), "name": name, "protocol": report["protocol"]}
        summary.update(_report_summary(report))
        summary["traces"] = report["files"].get("traces")
        print(json.dumps(summary))
    return 0


def _fit_progress() -> Callable[[FitProgress], None]:
    """A text progress bar on stderr, updated after every evaluation."""
    tty = sys.stderr.isatty()

    def show(p: FitProgress) -> None:
        frac = min(1.0, p.evaluation / p.budget)
        score = "fell" if p.fell else f"{p.score:.4f}"
        bar = (
            f"fit [{'#' * int(frac * 25):<25}] {p.evaluation:4d}/{p.budget} evals"
            f"  score {score:>8}  (best fit {p.best_score:.4f})"
        )
        sys.stderr.write(f"\r{bar}" if tty else f"{bar}\n")
        sys.stderr.flush()

    return show


def _cmd_fit(args: argparse.Namespace) -> int:
    from declab.spec import load_spec

    spec = load_spec(args.preset)
    if args.vision:
        return _joint_fit(args, spec)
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
        "n_evaluations": result.n_evaluations,
        "wall_time_s": round(result.wall_time_s, 1),
        "message": result.message,
        "json": str(files["json"]),
        "bode": str(files["bode"]),
    }
    print(json.dumps(summary))
    return 0


def _joint_fit(args: argparse.Namespace, spec: Any) -> int:
    """``declab fit --vision closed,open``: the joint identification of
    :mod:`declab.identification` (physiological bounds and priors, several
    starts, confidence intervals, validation on other conditions)."""
    from declab.fit import parse_parameter
    from declab.identification import freiburg_conditions, identify, validate
    from declab.identification.joint import physiological_parameter
    from declab.identification.report import summary_table, write_identification
    from declab.identification.validate import tilt_amplitudes, translation

    visions = [v.strip() for v in args.vision.split(",") if v.strip()]
    for v in visions:
        if v not in ("closed", "open"):
            raise ParameterError("--vision", v, "closed, open or closed,open")
    conditions = freiburg_conditions(spec, visions)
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
        "poorly_identified": list(result.identifiability.poorly_identified),
        "n_evaluations": result.n_evaluations,
        "wall_time_s": round(result.wall_time_s, 1),
        "json": str(files["json"]),
    }
    print(json.dumps(summary))
    return 0


def _cmd_presets(args: argparse.Namespace) -> int:
    """List the presets of ``--dir`` (default: the presets DEC Lab ships); a preset
    that does not load is named on stderr and makes the exit status 1."""
    folder = Path(args.dir) if args.dir else _shipped("experiments")
    if not folder.is_dir():
        raise CliInputError([f"{folder}: no such presets folder"])
    paths = sorted(folder.glob("*.toml"))
    if not paths:
        raise CliInputError([f"{folder}: no preset files (*.toml) in this folder"])
    status = 0
    for path in paths:
        try:
            spec = load_preset(path)
        except CliInputError as exc:
            for line in exc.lines:
                print(f"declab: error: {line}", file=sys.stderr)
            status = 1
            continue
        print(f"{spec.name:32s} {spec.protocol:28s} {spec.description}")
    return status


def _cmd_serve(args: argparse.Namespace) -> int:
    # The dashboard, presets and lessons DEC Lab ships (the checkout's own folders in a
    # checkout, the package's copies when installed), unless the environment names others.
    for variable, name in _SHIPPED_ENV.items():
        os.environ.setdefault(variable, str(_shipped(name)))
    from declab.server import serve

    serve(args.host, args.port, args.data, viewer=not args.no_viewer, viewer_port=args.viewer_port)
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    """``declab check``: the lab server's integrity check (``declab.server.admin check``)."""
    from declab.server.admin import check_command

    return check_command(args.data, quarantine=args.quarantine)


def _cmd_prepare(args: argparse.Namespace) -> int:
    """``declab prepare``: compile the controller and the fast loop now (numba's
    disk cache), so no run waits for it; set-up scripts and the image run it."""
    from declab.prepare import prepare

    report = prepare(lambda text: print(text, flush=True))
    print(report.describe(), flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``declab`` command."""
    parser = argparse.ArgumentParser(prog="declab", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser(
        "run", help="run preset TOML files (here or on a lab server); write Parquet + PNG"
    )
    run.add_argument("presets", nargs="+", help="experiments/<name>.toml files")
    run.add_argument("--out", default="storage/results", help="output folder")
    run.add_argument(
        "--path",
        choices=("auto", "fast", "reference"),
        default="auto",
        help="controller execution path (default: compiled when available; local runs only)",
    )
    run.add_argument(
        "--server",
        metavar="URL",
        default=None,
        help="send the presets to this lab server instead of running them here (a preset"
        " may then also be a preset name on the server); API key: $DECLAB_API_KEY",
    )
    run.add_argument(
        "--no-wait",
        action="store_true",
        help="with --server: print the job and run ids and return without waiting",
    )
    run.set_defaults(func=_cmd_run)
    ana = sub.add_parser(
        "analyze",
        help="lab report of trials: FRFs, human likeness, sway/transient metrics; JSON + PNG",
    )
    ana.add_argument("runs", nargs="+", metavar="RUN", help="trial Parquet files")
    ana.add_argument("--out", default="storage/analysis", help="output folder")
    ana.add_argument(
        "--reference",
        default=None,
        help="reference FRF table (CSV/Parquet: frequency_hz, gain, phase_deg, segment);"
        " default: the shipped Freiburg data",
    )
    ana.set_defaults(func=_cmd_analyze)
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
        "--validate",
        action="store_true",
        help="with --vision: also run the fit on other amplitudes and a translation",
    )
    fit.add_argument("--out", default="storage/fits", help="output folder")
    fit.add_argument("--name", default=None, help="report file stem (default: the preset's)")
    fit.set_defaults(func=_cmd_fit)
    pre = sub.add_parser("presets", help="list the presets in a folder")
    pre.add_argument(
        "--dir", default=None, help="a folder of preset TOML files (default: the shipped presets)"
    )
    pre.set_defaults(func=_cmd_presets)
    srv = sub.add_parser("serve", help="start the lab server (SQLite + local Parquet)")
    srv.add_argument("--host", default="127.0.0.1")
    srv.add_argument("--port", type=int, default=8000)
    srv.add_argument("--data", default=None, help="data root (default: storage/)")
    srv.add_argument("--viewer-port", type=int, default=None, help="3D viewer (default: port+1)")
    srv.add_argument("--no-viewer", action="store_true", help="do not start the 3D viewer")
    srv.set_defaults(func=_cmd_serve)
    chk = sub.add_parser("check", help="verify the lab server's runs; report/quarantine damage")
    chk.add_argument("--data", default=None, help="data root (default: storage/)")
    chk.add_argument("--quarantine", action="store_true", help="move damaged runs aside")
    chk.set_defaults(func=_cmd_check)
    prep = sub.add_parser(
        "prepare", help="compile the controller and the fast loop now (cached on disk)"
    )
    prep.set_defaults(func=_cmd_prepare)
    args = parser.parse_args(argv)
    try:
        _check_inputs(args)
        code: int = args.func(args)
    except CliInputError as exc:
        for line in exc.lines:
            print(f"declab: error: {line}", file=sys.stderr)
        return 2
    except ValidationError as exc:
        for line in validation_lines(exc.title, exc):
            print(f"declab: error: {line}", file=sys.stderr)
        return 2
    except (ParameterError, FileNotFoundError) as exc:
        print(f"declab: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`declab presets | head`)
        sys.stderr.close()
        return 0
    return code


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
