#!/usr/bin/env bash
# Regenerate every figure and table:
#   ./run_all.sh [--profile smoke|quick|paper] [--only NAME ...] [--workers N | --scheduler ADDRESS]
#                [--no-compute] [--allow-dirty]          (./run_all.sh --help says what each does)
# Sets up the environment from environment.lock if needed; results are cached per shard
# under data/<profile>/, so a rerun only computes what is missing.
set -uo pipefail
source "$(dirname "$0")/tools/venv.sh"
cd "$ROOT"
# ./run_all.sh --audit [--minutes M] [--seed S] [--workers N]: re-compute a seeded random
# sample of the committed paper-profile shards and compare them (python -m paper_artifact.report.audit)
if [ "${1:-}" = "--audit" ]; then
    shift
    exec "$PY" -m paper_artifact.report.audit "$@"
fi
exec "$PY" -m paper_artifact.report.run "$@"
