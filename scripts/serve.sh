#!/usr/bin/env bash
# One command: set up DEC Lab and start the lab server (SQLite + local Parquet under
# storage/, no other service). Extra arguments go to `declab serve`, e.g. --port 9000.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/declab serve "$@"
