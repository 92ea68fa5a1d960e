#!/usr/bin/env bash
# The test command: sets up the environment from environment.lock if needed, then runs
# pytest (extra arguments are passed on, e.g. ./run_tests.sh -m slow).
set -uo pipefail
source "$(dirname "$0")/tools/venv.sh"
cd "$ROOT"
"$PY" -m pytest -q "$@"
rc=$?
# pytest exits 5 when it collected no test: that is a broken suite, not a pass.
[ $rc -eq 5 ] && echo "error: no tests were collected" >&2
exit $rc
