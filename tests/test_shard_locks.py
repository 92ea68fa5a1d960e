"""Two runs on one data folder: a lock per shard, so no shard is computed twice and neither
run fails; a lock left by a dead run is taken over."""
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd

from paper_artifact.runs import experiments as ex
from paper_artifact.files import try_lock

from .test_experiments import EXP, TINY

ROOT = Path(__file__).resolve().parent.parent

# one run of EXP into argv[1], noting every shard it computes in argv[2]; each group takes
# at least 0.5 s so that the two runs overlap
RUN = '\nimport sys, time\nfrom paper_artifact.runs import experiments as ex\nfrom tests.test_experiments import EXP, TINY\nreal = ex.run_group\ndef noted(group, **kw):\n    with open(sys.argv[2], "a") as f:\n        f.write("".join(f"{s.key} {s.first}\\n" for s in group))\n    time.sleep(0.5)\n    return real(group, **kw)\nex.run_group, ex.LOCK_POLL = noted, 0.1\nex.run(EXP, TINY, data_root=sys.argv[1], progress=False).to_csv(sys.argv[3], index=False)\n'


def test_two_concurrent_runs_compute_each_shard_once(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    data, noted = tmp_path / "data", tmp_path / "computed.txt"
    procs = [subprocess.Popen([sys.executable, "-c", RUN, str(data), str(noted), str(tmp_path / f"{i}.csv")],
                              cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True) for i in range(2)]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errs
    assert "Traceback" not in "".join(errs), errs
    lines = noted.read_text().splitlines()
    assert sorted(lines) == sorted({f"{s.key} {s.first}" for s in ex.shards(EXP, TINY)})   # each once
    a, b = (pd.read_csv(tmp_path / f"{i}.csv") for i in range(2))
    pd.testing.assert_frame_equal(a, b)          # both runs return every row


def test_a_held_lock_is_waited_for_and_a_dead_runs_lock_taken_over(tmp_path, monkeypatch, capsys):
    data = tmp_path / "data"
    (first, _), later = ex.groups(ex.shards(EXP, TINY), ex.GROUP)     # two units of two shards
    second = later[0]
    # a lock file a killed run left: it names a dead pid, and no process holds it
    stale = ex.lock_path(first, data)
    stale.parent.mkdir(parents=True)
    stale.write_text("999999999\n")
    held = try_lock(ex.lock_path(second, data))  # a live run computing the second shard
    computed, real = [], ex.run_group

    def noted(group, **kw):
        computed.extend(s.key for s in group)
        return real(group, **kw)

    def wait(seconds):                           # the other run finishes while this one waits
        held.close()
        monkeypatch.setattr(ex.time, "sleep", lambda s: None)
    monkeypatch.setattr(ex, "run_group", noted)
    monkeypatch.setattr(ex.time, "sleep", wait)
    table = ex.run(EXP, TINY, data_root=data, progress=False)
    assert len(table) == len(ex.shards(EXP, TINY))
    assert sorted(computed) == sorted(s.key for s in ex.shards(EXP, TINY))       # each once
    assert computed[-2:] == [s.key for s in later]               # left for last, then computed
    assert "waiting for another run" in capsys.readouterr().err
    assert stale.read_text().strip() == str(os.getpid())         # taken over
    assert try_lock(stale) is not None                           # and released
