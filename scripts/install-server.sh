#!/usr/bin/env bash
# The lab server's install step, exactly as the Dockerfile runs it (and CI proves it):
# a plain, non-editable install of DEC Lab with the server extra, at the versions pinned
# in requirements/constraints.txt (regenerate: scripts/lock.sh), then a smoke check.
# Usage: scripts/install-server.sh [PYTHON]   (default: python3 on PATH)
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-python3}"
"$PY" -m pip install --quiet -c requirements/constraints.txt ".[server]"
"$PY" -c "import declab.server, declab.simulate, mujoco; print('declab server install ok, mujoco', mujoco.__version__)"
