# Sourced by run_all.sh and run_tests.sh: make sure the project's virtual environment
# exists and matches environment.lock; (re)create it from the lock when it does not.
# Sets $PY to the environment's python.  The lock's torch (the +cpu build) is not on PyPI:
# it comes from a local wheel folder pip already knows (PIP_FIND_LINKS or pip's config)
# when one holds it, else from PyTorch's CPU index, added as an extra index (torch_source.sh).
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${L4V_VENV:-$ROOT/.venv}"
PY="$VENV/bin/python"
source "$ROOT/tools/torch_source.sh"

if [ ! -x "$PY" ] || ! cmp -s "$ROOT/environment.lock" "$VENV/.installed-lock"; then
    echo "setting up the virtual environment in $VENV from environment.lock ..." >&2
    BASE_PY="$(command -v python3.11 || command -v python3)"
    "$BASE_PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' \
        || { echo "error: Python 3.11 is required (found $("$BASE_PY" --version))" >&2; exit 1; }
    "$BASE_PY" -m venv "$VENV" || exit 1
    torch_source
    "$PY" -m pip install -q --upgrade-strategy only-if-needed "${TORCH_ARGS[@]}" -r "$ROOT/environment.lock" || exit 1
    "$PY" -m pip install -q --no-deps --no-build-isolation -e "$ROOT" || exit 1
    # papermill runs every notebook on this kernel, i.e. on this environment.
    "$PY" -m ipykernel install --sys-prefix --name l4v-artifact --display-name "L4V artifact" >/dev/null || exit 1
    cp "$ROOT/environment.lock" "$VENV/.installed-lock"
fi
export PYTHONHASHSEED=0
# torch's CPU kernels and MKL's code path pinned to AVX2, which every x86-64 reviewer
# machine has, so that a result's bits do not depend on whether its machine has AVX-512
# (override by setting them)
export ATEN_CPU_CAPABILITY="${ATEN_CPU_CAPABILITY:-avx2}" MKL_CBWR="${MKL_CBWR:-AVX2}"
