"""Test-session scheduling.

The end-to-end smoke render (``test_experiments.py::test_smoke_profile_renders_end_to_end``)
is most of the suite's wall time, yet it leaves a core idle much of it (notebook cells run
one at a time; a pool with fewer shards than workers), while the rest of the suite runs on
one core.  So when the test is selected its render is started in the background as the
session starts, the test itself is moved to the end, and it waits for the render and checks
what it wrote.  Nothing else in the suite writes the smoke outputs it checks
(``data/smoke``, ``figures/smoke``, ``notebooks/executed/smoke``): the other tests use
temporary data roots.
"""
import os
import subprocess
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
E2E = "tests/test_experiments.py::test_smoke_profile_renders_end_to_end"
TIMEOUT = 3600
_render = {}


@pytest.hookimpl(trylast=True)         # after -m / -k / --deselect have removed what they remove
def pytest_collection_modifyitems(session, config, items):
    hit = [i for i in items if i.nodeid == E2E]
    if not hit:
        return
    items.remove(hit[0])
    items.append(hit[0])
    if not config.option.collectonly:
        out, err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
        proc = subprocess.Popen([str(ROOT / "run_all.sh"), "--profile", "smoke", "--workers", "2"], cwd=ROOT,
                                env={**os.environ, "OMP_NUM_THREADS": "1"}, stdout=out, stderr=err, text=True)
        _render.update(proc=proc, out=out, err=err)


def pytest_sessionfinish(session, exitstatus):
    proc = _render.get("proc")
    if proc is not None and proc.poll() is None:     # interrupted: leave no render behind
        proc.terminate()
        proc.wait(timeout=60)


@pytest.fixture
def smoke_render():
    """``run_all.sh --profile smoke --workers 2`` as started at the session's start, waited
    for: a ``CompletedProcess``."""
    if "proc" not in _render:
        pytest.fail(f"the smoke render was not started: run the test by its node id {E2E}")
    proc = _render["proc"]
    try:
        proc.wait(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    out, err = _render["out"], _render["err"]
    out.seek(0), err.seek(0)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out.read(), err.read())
