# Sourced by tools/venv.sh (needs $ROOT and $PY): torch_source.
TORCH_INDEX="https://download.pytorch.org/whl/cpu"

# pip's setting of option $1 as pip itself resolves it: a PIP_ variable over the install
# section over the global one, from every configuration file pip reads ("" if unset).
pip_setting() {
    "$PY" - "$1" 2>/dev/null <<'PYTHON'
import sys
from pip._internal.configuration import Configuration
config = Configuration(isolated=False)
config.load()
items = dict(config.items())
print(next((items[k] for k in (f":env:.{sys.argv[1]}", f"install.{sys.argv[1]}", f"global.{sys.argv[1]}")
            if k in items), ""))
PYTHON
}

# Where pip will find the locked torch; sets TORCH_ARGS (extra pip arguments) and prints
# which source it picked.  A command-line --extra-index-url replaces the extra indexes pip
# is configured with, so those are passed on beside PyTorch's.
torch_source() {
    local pin version dir url
    pin="$(grep -m1 '^torch==' "$ROOT/environment.lock")"
    version="${pin#torch==}"
    TORCH_ARGS=()
    for dir in $(pip_setting find-links); do
        dir="${dir#file://}"
        if compgen -G "$dir/torch-${version}-*.whl" >/dev/null; then
            echo "torch $version: from the local wheel folder $dir" >&2
            return
        fi
    done
    for url in $(pip_setting extra-index-url); do
        TORCH_ARGS+=(--extra-index-url "$url")
    done
    TORCH_ARGS+=(--extra-index-url "$TORCH_INDEX")
    echo "torch $version: from PyTorch's CPU index $TORCH_INDEX (no local wheel folder holds it)" >&2
}
