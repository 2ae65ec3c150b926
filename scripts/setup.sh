#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment in .venv and install DEC Lab
# with its server and development extras from this checkout's pyproject.toml, at the
# versions pinned in requirements/constraints.txt (regenerate: scripts/lock.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
stamp=.venv/.declab-installed
constraints=requirements/constraints.txt
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ "$constraints" -nt "$stamp" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -c "$constraints" -e ".[server,dev]"
  touch "$stamp"
fi
