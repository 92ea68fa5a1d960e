"""Planted faults: each must fail loudly, naming the file and what differs.

Shards (``manifest.py``): a CSV cut mid-row, a deleted row, an edited value, an unlisted
shard, a missing artifact.  Measurements (``claims.records``): a stray file, bad JSON, an
edited value.  The claims guard (``guard.py``): a planted change fails the suite.  The
kernel (``run.render``): a foreign checkout first on the path.  Provenance: a dirty tree.
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import torch

from paper_artifact.areas.l4v_default import claims as area_l4v_default
from paper_artifact.claims import registry as claims, guard, judge
from paper_artifact import files
from paper_artifact.runs import manifest, provenance
from paper_artifact.report import tables as report, run
from paper_artifact.runs import experiments as ex

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parent.parent
TINY = ex.Profile("test", trials=2, budgets={"l4v": {"max_updates": 2, "train_slots": 20}})
EXP = ex.Experiment("tiny", methods=("l4v",), param="area_size", values=(3.0, 4.0), world={"num_users": 2})


@pytest.fixture(scope="module")
def computed(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    ex.run(EXP, TINY, data_root=root, progress=False)
    return root


@pytest.fixture
def data(computed, tmp_path):
    """A fresh copy of a finished tiny run (2 shards of 2 rows each)."""
    shutil.copytree(computed, tmp_path / "data")
    return tmp_path / "data"


def _csv(data):
    return ex.shards(EXP, TINY)[0].path(data)


def test_a_finished_run_verifies_and_lists_every_shard(data):
    listed = manifest.entries(data, "test")
    assert len(listed) == 2 and all(int(e["rows"]) == 2 for e in listed.values())
    for s in ex.shards(EXP, TINY):
        assert manifest.check(s, data) == "finished"
    assert len(ex.run(EXP, TINY, data_root=data, compute=False, progress=False)) == 4


def _damaged(data, match, compute=False):
    with pytest.raises(manifest.ShardError, match=match) as err:
        ex.run(EXP, TINY, data_root=data, compute=compute, progress=False)
    assert _csv(data).name in str(err.value)            # names the file
    return str(err.value)


def test_a_shard_cut_mid_row_is_refused(data):
    raw = _csv(data).read_bytes()
    _csv(data).write_bytes(raw[: len(raw) - 40])
    _damaged(data, "damaged|unreadable")
    _damaged(data, "damaged|unreadable", compute=True)   # never silently recomputed over


def test_a_deleted_row_is_refused(data):
    lines = _csv(data).read_text().splitlines(keepends=True)
    _csv(data).write_text("".join(lines[:-1]))
    msg = _damaged(data, "1 rows, its shard has 2")
    assert "the manifest lists 2" in msg and "scenario indices" in msg


def test_an_edited_value_is_refused(data):
    t = pd.read_csv(_csv(data))
    t.loc[0, "completion_slots"] += 1
    t.to_csv(_csv(data), index=False)
    _damaged(data, "content checksum")


def test_an_unlisted_shard_is_refused_until_adopted(data, monkeypatch):
    monkeypatch.setitem(ex.PROFILES, "test", TINY)
    path = manifest.manifest_path(data, "test")
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(ln for ln in lines if _csv(data).name not in ln))
    _damaged(data, "no entry in .*--add-missing")
    # the tiny experiment is not one of the code's, so --add-missing refuses to adopt it ...
    added, refused = manifest.add_missing("test", data)
    assert added == [] and "no experiment of this code" in refused[0]


def test_add_missing_adopts_a_verified_shard_of_the_code(tmp_path, monkeypatch):
    monkeypatch.setitem(ex.EXPERIMENTS, "tiny", EXP)
    monkeypatch.setitem(ex.PROFILES, "test", TINY)
    ex.run(EXP, TINY, data_root=tmp_path, progress=False)
    path = manifest.manifest_path(tmp_path, "test")
    before = path.read_text()
    path.unlink()                                          # shards as older code left them
    bad = ex.shards(EXP, TINY)[1].path(tmp_path)
    bad.with_suffix(".pt").write_bytes(b"cut")             # ... one with a broken artifact
    added, refused = manifest.add_missing("test", tmp_path)
    assert len(added) == 1 and len(refused) == 1 and "artifact unreadable" in refused[0]
    assert path.read_text().splitlines()[1] in before.splitlines()   # the same entry as when written


def test_a_missing_or_bad_artifact_is_not_finished(data):
    s = ex.shards(EXP, TINY)[0]
    pt = s.path(data).with_suffix(".pt")
    pt.unlink()
    assert manifest.check(s, data) == "unfinished" and ex.missing_shards(EXP, TINY, data_root=data) == [s]
    _damaged(data, "artifact .* is missing")                 # rendering without computing refuses it
    with pytest.raises(manifest.ShardError, match="artifact"):
        ex.load_artifacts(EXP, TINY, data_root=data)
    with pytest.warns(UserWarning, match="recomputing"):
        ex.run(EXP, TINY, data_root=data, progress=False)  # a run repairs it
    assert manifest.check(s, data) == "finished"
    pt.write_bytes(pt.read_bytes()[:-10])                  # cut: unreadable
    assert manifest.check(s, data) == "unfinished"


def test_report_writes_nothing_from_a_damaged_shard(data, tmp_path, monkeypatch):
    monkeypatch.setitem(ex.PROFILES, "test", TINY)
    monkeypatch.setattr(report, "SWEEP_TITLES", {})
    monkeypatch.setattr(ex, "get_experiment", lambda name: EXP)   # the default table reads EXP
    readme = tmp_path / "README.md"
    readme.write_text("".join(f"<!-- {b}:start -->\nold\n<!-- {b}:end -->\n" for b in report.BLOCKS))
    _csv(data).write_text(_csv(data).read_text().replace("l4v", "L4V", 1))
    before = readme.read_text()
    with pytest.raises(manifest.ShardError, match="damaged"):
        report.write_readme("test", readme, data_root=data)
    assert readme.read_text() == before


def test_the_committed_paper_shards_match_their_manifest():
    """Every committed shard, as committed (checksums of CSV and artifact), its rows agreeing
    with its saved trajectories and those with the world model (``consistency``)."""
    assert manifest.verify_all("paper") == []
    assert len(manifest.entries(ROOT / "data", "paper")) >= 144


def test_concurrent_manifest_writers_lose_no_entry(tmp_path):
    """Processes adding entries at once: every one is listed (the lock and atomic rewrite)."""
    code = ("import sys; from paper_artifact.runs import manifest as m; from pathlib import Path\n"
            "key = f'{int(sys.argv[2]):012x}'\n"
            "for i in range(20): m._add(Path(sys.argv[1]), 'test', [dict(file=f'x/{key}__trials{i}-{i}.csv', "
            "key=key, first=i, rows=1, csv_sha256='0' * 64, pt_sha256='0' * 64, "
            "**{c: '' for c in ('experiment', 'method', 'setting', 'commit', 'wall_seconds')})])")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path), str(k)], cwd=ROOT) for k in range(3)]
    assert all(p.wait(timeout=120) == 0 for p in procs)
    assert len(manifest.entries(tmp_path, "test")) == 60


# --- measurements and the claims guard -------------------------------------------------

@pytest.fixture
def measured(tmp_path):
    dst = tmp_path / "paper" / "measured"
    shutil.copytree(ROOT / "data" / "paper" / "measured", dst)
    shutil.copy(guard.baseline_path(), tmp_path / "paper" / "claims-baseline.json")
    return tmp_path


def test_a_stray_measured_file_is_an_error(measured):
    stray = measured / "paper" / "measured" / "aaa.json"    # sorts first
    rec = json.loads((measured / "paper" / "measured" / "l4v_default.json").read_text())
    rec["values"]["claims"]["S15"]["value"] = 99.0
    stray.write_text(json.dumps(rec))
    with pytest.raises(ValueError, match="aaa.json: not a notebook's record"):
        claims.records("paper", data_root=measured)


def test_bad_json_names_its_file(measured):
    (measured / "paper" / "measured" / "tab_compute.json").write_text('{"notebook": ')
    with pytest.raises(ValueError, match="tab_compute.json: not valid JSON"):
        guard.stale("paper", data_root=measured)


def test_a_hand_edited_value_is_an_error(measured):
    path = measured / "paper" / "measured" / "l4v_default.json"
    path.write_text(path.read_text().replace('"value": 48.0', '"value": 70.0'))
    with pytest.raises(ValueError, match="l4v_default.json: its values do not match the digest"):
        claims.records("paper", data_root=measured)


def test_the_guard_names_a_moved_value_and_a_changed_verdict(tmp_path, monkeypatch):
    base = tmp_path / "baseline.json"
    shutil.copy(guard.baseline_path(), base)
    real = area_l4v_default.default_median

    def plant(value):
        monkeypatch.setattr(area_l4v_default, "default_median", lambda t: {**real(t), "value": value})
        judge._CACHE.clear()
    assert guard.problems("paper", path=base) == []
    plant(48.5)                                                  # still reproduced, value moved
    assert guard.problems("paper", path=base) == [
        "S15: value moved from 48.0 to 48.5 (tolerance 1e-09 relative; if intended: "
        "python -m paper_artifact.claims --profile paper --update-baseline)"]
    plant(70.0)                                                  # out of its band
    (p,) = guard.problems("paper", path=base)
    assert p.startswith("S15: verdict changed from reproduced to not reproduced (value 48.0 -> 70.0")
    guard.update_baseline("paper", path=base)                    # accepted: the guard passes again
    assert guard.problems("paper", path=base) == []
    judge._CACHE.clear()


def test_a_claim_that_gets_data_fails_until_the_baseline_is_updated(tmp_path):
    # H3 as it would stand before its shards existed ("no data" in the baseline)
    path = tmp_path / "baseline.json"
    base = json.loads(guard.baseline_path().read_text())
    base["claims"]["H3"] = {"summary": None, "value": None, "verdict": "no data"}
    path.write_text(json.dumps(base))
    (p,) = guard.problems("paper", path=path)
    assert p.startswith('H3: verdict changed from no data to reproduced (value null -> {"complete %": 100.0}')
    guard.update_baseline("paper", path=path)
    assert guard.problems("paper", path=path) == []


def test_a_planted_change_fails_the_suite(tmp_path):
    """A re-timed execution record (T1 out of its band), in a copy of the data the claims tests
    read: the suite fails naming the claims."""
    data = tmp_path / "data"
    shutil.copytree(ROOT / "data", data, copy_function=os.symlink, ignore=shutil.ignore_patterns("smoke", "quick"))
    (tmp_path / "benchmarks").symlink_to(ROOT / "benchmarks")
    rec_path = data / "paper" / "records" / "execution.json"
    rec = json.loads(rec_path.read_text())
    for row in rec["values"]["execution"]:
        row["exec_single_seconds"] *= 100 if row["method"] == "l4v" else 1
    rec_path.unlink()
    rec_path.write_text(json.dumps(rec))
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        "tests/test_claims.py::test_claim"], cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "L4V_TEST_DATA_ROOT": str(data)}, timeout=900)
    assert r.returncode == 1, r.stdout[-2000:]
    assert "T1: verdict changed from reproduced to not reproduced" in r.stdout
    assert "H2: verdict changed from reproduced to not reproduced" in r.stdout


def test_a_carried_over_measurement_keeps_its_provenance(tmp_path):
    # tab_compute --no-compute re-records the timings it did not re-take: their time,
    # commit and machine stay the timed render's; this render's are beside them
    old = {"recorded_utc": "2026-01-01T00:00:00+00:00", "git_commit": "a" * 40, "machine": "timed machine",
           "torch_threads": 1}
    path = ex.record_measurements("tab_compute", "paper", {"claims": {}}, data_root=tmp_path, provenance_of=old)
    rec = json.loads(path.read_text())
    assert {k: rec[k] for k in old} == old
    assert rec["rendered_commit"] == ex.provenance()["git_commit"] and rec["rendered_utc"] > old["recorded_utc"]
    assert "inputs" in rec


def test_every_committed_record_was_rendered_from_the_committed_shards():
    # a shard adopted after a notebook's render (e.g. the released-faithful GA at the
    # default, whose X1 / X2 verdicts stood "incomplete" until re-rendered) makes it stale
    assert guard.stale("paper") == []


def test_a_record_is_stale_when_its_inputs_change(tmp_path):
    root = tmp_path / "data"
    (root / "paper" / "shards" / "tsp").mkdir(parents=True)
    committed = manifest.entries(ROOT / "data", "paper")
    rel = next(r for r in committed if r.startswith("tsp/"))
    shutil.copy(ROOT / "data" / "paper" / "manifest.csv", root / "paper" / "manifest.csv")
    gone = "tsp/000000000000__trials0-9.csv"          # looked for, not there
    inputs = {f"paper/{rel}": committed[rel]["csv_sha256"], f"paper/{gone}": None}
    saved = dict(manifest.INPUTS)
    manifest.INPUTS.clear()
    manifest.INPUTS.update(inputs)
    try:
        ex.record_measurements("l4v_default", "paper", {"claims": {}}, data_root=root)
    finally:
        manifest.INPUTS.clear()
        manifest.INPUTS.update(saved)
    assert json.loads((root / "paper" / "measured" / "l4v_default.json").read_text())["inputs"] == inputs
    # its read shard is gone from disk: stale, named
    (line,) = guard.stale("paper", data_root=root)
    assert line.startswith(f"l4v_default: rendered from other shards than the committed ones: {rel}: "
                           "read then, missing now") and "--only l4v_default --no-compute" in line
    shutil.copy(ROOT / "data" / "paper" / "shards" / rel, root / "paper" / "shards" / rel)
    assert guard.stale("paper", data_root=root) == []
    # a shard that was missing at the render and is finished now
    rows = pd.read_csv(root / "paper" / "manifest.csv")
    extra = rows[rows.file == rel].assign(file=gone)
    pd.concat([rows, extra]).to_csv(root / "paper" / "manifest.csv", index=False)
    manifest._CACHE.clear()
    shutil.copy(ROOT / "data" / "paper" / "shards" / rel, root / "paper" / "shards" / gone)
    (line,) = guard.stale("paper", data_root=root)
    assert f"{gone}: missing then, finished now" in line
    # a result file beside the shards (the pretraining benchmark's), by checksum
    rows.to_csv(root / "paper" / "manifest.csv", index=False)
    manifest._CACHE.clear()
    (root / "paper" / "shards" / gone).unlink()
    bench = "benchmarks/results/bench_pretrain.json"
    assert manifest.changed_inputs({f"paper/file:{bench}": None}, "paper", root) == []
    (tmp_path / bench).parent.mkdir(parents=True)
    (tmp_path / bench).write_text("{}")
    assert manifest.changed_inputs({f"paper/file:{bench}": None}, "paper", root) == [f"{bench}: absent then, present now"]


# --- provenance, the kernel's checkout, stale temporary files --------------------------

def test_paper_shards_refuse_a_dirty_tree_before_any_work(tmp_path, monkeypatch):
    paper = ex.Profile("paper", trials=1, budgets=TINY.budgets)
    exp = ex.Experiment("tiny", methods=("l4v",), world={"num_users": 2, "area_size": 3.0})
    monkeypatch.setattr(provenance, "DIRTY", True)
    monkeypatch.setattr(ex, "run_group", lambda *a, **k: (_ for _ in ()).throw(AssertionError("computed")))
    with pytest.raises(RuntimeError, match="dirty tree .* --allow-dirty"):
        ex.run(exp, paper, data_root=tmp_path, progress=False)
    monkeypatch.undo()
    monkeypatch.setattr(provenance, "DIRTY", True)
    table = ex.run(exp, paper, data_root=tmp_path, progress=False, allow_dirty=True)
    assert table.git_commit.str.endswith("-dirty").all()       # the row records it
    assert manifest.entries(tmp_path, "paper").popitem()[1]["commit"].endswith("-dirty")


def test_the_commit_is_the_one_loaded_not_the_one_at_writing(tmp_path):
    """Captured at import: a commit made while a run computes is not credited with it."""
    code = ("import subprocess, paper_artifact.runs.provenance as p\n"
            "before = p.git_commit()\n"
            "subprocess.run(['git', 'commit', '-q', '--allow-empty', '-m', 'later'], check=True)\n"
            "print(before == p.git_commit() and p.COMMIT != subprocess.run(['git', 'rev-parse', 'HEAD'], "
            "capture_output=True, text=True).stdout.strip())")
    repo = tmp_path / "repo"
    shutil.copytree(ROOT / "paper_artifact", repo / "paper_artifact", ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
           "GIT_COMMITTER_EMAIL": "t@t", "PYTHONPATH": str(repo)}
    for cmd in (["git", "init", "-q"], ["git", "add", "."], ["git", "commit", "-q", "-m", "first"]):
        subprocess.run(cmd, cwd=repo, check=True, env=env)
    r = subprocess.run([sys.executable, "-c", code], cwd=repo, env=env, capture_output=True, text=True)
    assert r.stdout.strip() == "True", r.stderr[-1000:]
    (repo / "untracked.txt").write_text("x")                   # untracked files are not dirty
    r = subprocess.run([sys.executable, "-c", "import paper_artifact.runs.provenance as p; print(p.DIRTY)"],
                       cwd=repo, env=env, capture_output=True, text=True)
    assert r.stdout.strip() == "False"


def test_the_kernel_imports_this_checkout_not_a_foreign_one(tmp_path, monkeypatch):
    """A virtual environment installed from another checkout: simulated by a foreign
    ``paper_artifact`` first on the kernel's path.  The runner still makes the kernel
    import this checkout's package."""
    import nbformat
    foreign = tmp_path / "foreign" / "paper_artifact"
    foreign.mkdir(parents=True)
    (foreign / "__init__.py").write_text("FOREIGN = True\n")
    monkeypatch.setenv("PYTHONPATH", str(foreign.parent))
    nb = nbformat.v4.new_notebook()
    params = nbformat.v4.new_code_cell('profile = "smoke"')
    params.metadata["tags"] = ["parameters"]
    nb.cells = [params, nbformat.v4.new_code_cell(
        "import paper_artifact, pathlib\n"
        "pathlib.Path('where.txt').write_text(paper_artifact.__file__)")]
    nb.metadata["kernelspec"] = {"name": run.KERNEL, "display_name": "L4V artifact", "language": "python"}
    nbformat.write(nb, tmp_path / "where.ipynb")
    run.render("where", "smoke", notebooks_dir=tmp_path)
    assert Path((tmp_path / "where.txt").read_text()) == ROOT / "paper_artifact" / "__init__.py"
    assert os.environ["PYTHONPATH"] == str(foreign.parent)     # this process's environment is restored


def test_a_foreign_package_refuses_to_import_for_this_checkout(tmp_path):
    env = {**os.environ, "L4V_ROOT": str(tmp_path)}
    r = subprocess.run([sys.executable, "-c", "import paper_artifact"], cwd=ROOT, env=env,
                       capture_output=True, text=True)
    assert r.returncode != 0 and f"this run is for the checkout {tmp_path}" in r.stderr


def test_stale_temporary_files_are_removed_at_the_next_start(tmp_path):
    dead = 2 ** 22 + 12345                                      # above the kernel's pid_max default
    stale = [tmp_path / f"a.csv.{dead}.x1y2.tmp", tmp_path / "sub" / f".nb.{dead}.partial.ipynb"]
    mine = tmp_path / f"b.csv.{os.getpid()}.abc.tmp"           # a live writer's: kept
    for p in [*stale, mine]:
        p.parent.mkdir(exist_ok=True)
        p.write_text("half")
    assert sorted(files.clean_stale(tmp_path)) == sorted(stale)
    assert mine.exists() and not any(p.exists() for p in stale)


def test_only_the_sources_make_the_tree_dirty(tmp_path):
    """A run's own outputs (tracked shards, records, figures) do not mark the next import
    dirty; a change to the package does."""
    repo = tmp_path / "repo"
    shutil.copytree(ROOT / "paper_artifact", repo / "paper_artifact", ignore=shutil.ignore_patterns("__pycache__"))
    (repo / "data").mkdir()
    (repo / "data" / "record.json").write_text("{}")
    env = {**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
           "GIT_COMMITTER_EMAIL": "t@t", "PYTHONPATH": str(repo)}
    for cmd in (["git", "init", "-q"], ["git", "add", "."], ["git", "commit", "-q", "-m", "first"]):
        subprocess.run(cmd, cwd=repo, check=True, env=env)

    def dirty():
        r = subprocess.run([sys.executable, "-c", "import paper_artifact.runs.provenance as p; print(p.DIRTY)"],
                           cwd=repo, env=env, capture_output=True, text=True)
        return r.stdout.strip()
    (repo / "data" / "record.json").write_text('{"rendered": 1}')     # an output, tracked
    assert dirty() == "False"
    with open(repo / "paper_artifact" / "world" / "model.py", "a") as f:          # the code
        f.write("\n# changed\n")
    assert dirty() == "True"


def test_a_key_that_looks_like_a_number_is_read_as_text():
    # a hex key such as "1009353624e2" parses as 1.0e11 unless it is read as text
    from paper_artifact.runs.manifest import _parse
    t = _parse(b"scenario,shard_key,git_commit\n0,1009353624e2,1234e5\n", "x.csv")
    assert t.shard_key.tolist() == ["1009353624e2"] and t.git_commit.tolist() == ["1234e5"]


def test_a_stochastic_shard_has_one_row_per_trial_and_rollout():
    import pandas as pd
    from paper_artifact.runs.manifest import _problems
    shard = next(s for s in ex.shards(ex.get_experiment("alloc_paired"), "smoke"))
    R = shard.options["eval_rollouts"]
    good = pd.DataFrame({"scenario": [i for i in range(shard.n) for _ in range(R)],
                         "rollout": list(range(R)) * shard.n, "shard_key": shard.key})
    assert _problems(shard, good) == []
    assert _problems(shard, good.iloc[:-1]) and _problems(shard, good.assign(rollout=0))


def test_the_speed_probe_measures_the_three_kinds_of_work():
    import torch
    threads = torch.get_num_threads()
    p = provenance.speed_probe()
    assert set(p) == {"python_loop_ns", "torch_small_op_us", "matmul_512_gflops"}
    assert all(v > 0 and v == v for v in p.values()) and torch.get_num_threads() == threads
