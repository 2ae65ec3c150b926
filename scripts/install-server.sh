#!/usr/bin/env bash
# The lab server's install step, exactly as the Dockerfile runs it (and CI proves it):
# a plain, non-editable install of DEC Lab with the server extra (at the versions pinned
# in requirements/constraints.txt; regenerate: scripts/lock.sh), a smoke check, and
# the compiled controller built now (`declab prepare`: numba's disk cache, under
# $NUMBA_CACHE_DIR when set, as in the image) so that no job waits for a compile.
# Usage: scripts/install-server.sh [PYTHON]   (default: python3 on PATH)
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-python3}"
"$PY" -m pip install --progress-bar off -c requirements/constraints.txt ".[server]"
"$PY" -c "import declab.server, declab.simulate, mujoco; print('declab server install ok, mujoco', mujoco.__version__)"
# Compile from a neutral folder: the installed package, not this checkout's sources.
(cd / && "$PY" -m declab.cli prepare)
if [ -n "${NUMBA_CACHE_DIR:-}" ] && [ -d "$NUMBA_CACHE_DIR" ]; then
  # The image builds as root and serves as another user, who must read (and, for
  # numba to accept the folder, be able to write) the cache.
  chmod -R a+rwX "$NUMBA_CACHE_DIR"
fi
