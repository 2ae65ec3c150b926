"""The ``declab`` command line: run presets, list them, start the lab server."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from pydantic import ValidationError

from declab.errors import ParameterError

__all__ = ["main"]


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
    from declab.experiment import run_experiment
    from declab.figures import paper_fig3, paper_fig4, trace_figure
    from declab.spec import load_spec
    from declab.trial_io import write_trial

    out = Path(args.out)
    for preset in args.presets:
        spec = load_spec(preset)
        fast = None if args.path == "auto" else args.path == "fast"
        trial = run_experiment(spec, progress=_progress_bar(spec.name), fast=fast)
        parquet = write_trial(trial, out / f"{spec.name}.parquet")
        draw = {"paper_fig3": paper_fig3, "paper_fig4": paper_fig4}.get(spec.figure, trace_figure)
        png = draw(trial, out / f"{spec.name}.png")
        summary = {
            "preset": spec.name,
            "outcome": trial.outcome,
            "fall_time": trial.fall_time,
            "parquet": str(parquet),
            "figure": str(png),
        }
        print(json.dumps(summary))
    return 0


def _cmd_presets(args: argparse.Namespace) -> int:
    from declab.spec import load_spec

    for path in sorted(Path(args.dir).glob("*.toml")):
        spec = load_spec(path)
        print(f"{spec.name:32s} {spec.protocol:28s} {spec.description}")
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    from declab.server import serve

    serve(args.host, args.port, args.data)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``declab`` command."""
    parser = argparse.ArgumentParser(prog="declab", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run preset TOML files; write Parquet + PNG")
    run.add_argument("presets", nargs="+", help="experiments/<name>.toml files")
    run.add_argument("--out", default="storage/results", help="output folder")
    run.add_argument(
        "--path",
        choices=("auto", "fast", "reference"),
        default="auto",
        help="controller execution path (default: compiled when available)",
    )
    run.set_defaults(func=_cmd_run)
    pre = sub.add_parser("presets", help="list the presets in a folder")
    pre.add_argument("--dir", default="experiments")
    pre.set_defaults(func=_cmd_presets)
    srv = sub.add_parser("serve", help="start the lab server (SQLite + local Parquet)")
    srv.add_argument("--host", default="127.0.0.1")
    srv.add_argument("--port", type=int, default=8000)
    srv.add_argument("--data", default=None, help="data root (default: storage/)")
    srv.set_defaults(func=_cmd_serve)
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except (ValidationError, ParameterError, FileNotFoundError) as exc:
        print(f"declab: error: {exc}", file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
