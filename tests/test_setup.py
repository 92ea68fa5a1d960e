"""The set-up finds the lock's torch with no variable set: in a local wheel folder pip knows
(``PIP_FIND_LINKS``, or pip's configured find-links) when one holds the wheel, else on
PyTorch's CPU index, added beside the extra indexes pip would use; it says which."""
import os
import subprocess
import sys

import pytest

from paper_artifact.files import ROOT

TORCH = next(l for l in (ROOT / "environment.lock").read_text().splitlines() if l.startswith("torch=="))
VERSION = TORCH.removeprefix("torch==")
INDEX = "https://download.pytorch.org/whl/cpu"


def _source(tmp_path, **env):
    """``torch_source`` run in bash: its message and the pip arguments it chose."""
    config = tmp_path / "pip.conf"
    config.write_text(env.pop("config", ""))
    script = (f'ROOT="{ROOT}"; PY="{sys.executable}"; source "{ROOT}/tools/torch_source.sh"; torch_source; '
              'printf "%s\\n" "${TORCH_ARGS[@]}"')
    base = {k: v for k, v in os.environ.items() if not k.startswith("PIP_")}
    r = subprocess.run(["bash", "-c", script], env={**base, "PIP_CONFIG_FILE": str(config), **env},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stderr.strip(), [a for a in r.stdout.splitlines() if a]


@pytest.fixture
def wheels(tmp_path):
    folder = tmp_path / "wheels"
    folder.mkdir()
    (folder / f"torch-{VERSION}-cp311-cp311-manylinux_2_28_x86_64.whl").write_bytes(b"")
    return folder


def test_a_local_wheel_folder_holding_torch_is_used_as_given(tmp_path, wheels):
    said, args = _source(tmp_path, PIP_FIND_LINKS=str(wheels))
    assert said == f"torch {VERSION}: from the local wheel folder {wheels}" and args == []


def test_pips_configured_find_links_count_too(tmp_path, wheels):
    said, args = _source(tmp_path, config=f"[global]\nfind-links = file://{wheels}\n")
    assert said == f"torch {VERSION}: from the local wheel folder {wheels}" and args == []


def test_without_a_local_wheel_pytorchs_index_is_added_beside_pips_own(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    said, args = _source(tmp_path, PIP_FIND_LINKS=str(empty))
    assert said.startswith(f"torch {VERSION}: from PyTorch's CPU index {INDEX}") and args == ["--extra-index-url", INDEX]
    _, args = _source(tmp_path, config="[global]\nextra-index-url = file:///a file:///b\n")
    assert args == ["--extra-index-url", "file:///a", "--extra-index-url", "file:///b", "--extra-index-url", INDEX]
    _, args = _source(tmp_path, PIP_EXTRA_INDEX_URL="file:///c", config="[global]\nextra-index-url = file:///a\n")
    assert args == ["--extra-index-url", "file:///c", "--extra-index-url", INDEX]     # the variable replaces pip's
