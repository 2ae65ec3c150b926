#!/usr/bin/env bash
# One command: set up DEC Lab, then lint (ruff), type-check (mypy) and run the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check backend tests benchmarks
.venv/bin/ruff format --check backend tests benchmarks
.venv/bin/mypy
.venv/bin/python -m pytest "$@"
