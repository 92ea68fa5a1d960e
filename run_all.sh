#!/usr/bin/env bash
# Regenerate every figure and table:
#   ./run_all.sh [--profile smoke|quick|paper] [--only NAME ...] [--workers N | --scheduler ADDRESS]
#                [--no-compute] [--allow-dirty]          (./run_all.sh --help says what each does)
# Sets up the environment from environment.lock if needed; results are cached per shard
# under data/<profile>/, so a rerun only computes what is missing.
set -uo pipefail
source "$(dirname "$0")/tools/venv.sh"
cd "$ROOT"
exec "$PY" -m paper_artifact.run "$@"
