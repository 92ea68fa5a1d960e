"""Shards, the result cache, resumption, provenance, Dask, and the smoke pipeline."""
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from tests._markdown import squeeze
from paper_artifact.runs import experiments as ex
from paper_artifact.claims import judge
from paper_artifact.files import atomic_write
from .rounding import frames_equal, tensors_equal

torch.set_num_threads(1)
TINY = ex.Profile("test", trials=2, budgets={"l4v": {"max_updates": 3, "train_slots": 40}})
EXP = ex.Experiment("tiny", methods=("l4v",), param="area_size", values=(3.0, 4.0),
                    world={"num_users": 2}, block=1)


def test_shards_are_paired_and_keyed():
    sh = ex.shards(EXP, TINY)
    assert len(sh) == 4                                     # 2 settings x 2 blocks of 1 trial
    assert {(s.value, s.first) for s in sh} == {(3.0, 0), (3.0, 1), (4.0, 0), (4.0, 1)}
    assert len({s.key for s in sh}) == 4
    assert all(s.world.num_users == 2 and s.world.area_size == s.value for s in sh)
    # the key changes with anything the result depends on
    other = ex.shards(ex.Experiment("tiny", methods=("l4v",), param="area_size", values=(3.0,),
                                    world={"num_users": 2}, block=1, seed=1), TINY)
    assert other[0].key != sh[0].key


def test_a_profile_may_run_fewer_settings_with_the_same_keys():
    narrow = ex.Experiment("tiny", methods=("l4v",), param="area_size", values=(3.0, 4.0),
                           world={"num_users": 2}, block=1, profile_values={"test": (4.0,)})
    assert narrow.values_in("test") == (4.0,) and narrow.values_in("paper") == (3.0, 4.0)
    sh = ex.shards(narrow, TINY)
    assert {s.value for s in sh} == {4.0}
    assert {s.key for s in sh} == {s.key for s in ex.shards(EXP, TINY) if s.value == 4.0}
    assert [v for v, _ in narrow.settings()] == [3.0, 4.0]


def test_quick_pages_say_what_they_can_show():
    from paper_artifact.areas import notebook
    assert notebook.profile_note("paper") is None
    note = notebook.profile_note("quick")
    prof, l4v = ex.PROFILES["quick"], ex.PROFILES["quick"].budget_of("l4v")["max_updates"]
    assert note.startswith("quick profile: not the paper's numbers.") and f"{prof.trials} trials per setting" in note
    assert f"L4V: {l4v} / 2000 updates" in note and "attribution at default only" in note
    assert "judged on the paper profile only" in note
    assert note.split(". ", 1)[0] in notebook.provenance_text("l4v_default", "quick", True)


def test_the_quick_profile_takes_l4vs_fast_path_and_the_paper_keeps_the_committed_one(monkeypatch):
    from paper_artifact.methods import l4v_fast
    from paper_artifact.runs.shard import FAST_ENV
    monkeypatch.delenv(FAST_ENV, raising=False)
    exp = ex.get_experiment("l4v_default")
    assert {s.budget.get("fast") for s in ex.shards(exp, "paper") if s.method == "l4v"} == {None}
    quick = {s.budget.get("fast") for s in ex.shards(exp, "quick") if s.method == "l4v"}
    assert quick == ({True} if l4v_fast.available() else {None})
    monkeypatch.setattr(l4v_fast, "available", lambda: False)     # no compiler: the default path
    assert {s.budget.get("fast") for s in ex.shards(exp, "quick") if s.method == "l4v"} == {None}
    from paper_artifact.areas.notebook import profile_note
    assert "L4V takes its fast path" in profile_note("quick")


def test_run_writes_tidy_rows_with_provenance_and_resumes(tmp_path, monkeypatch):
    table = ex.run(EXP, TINY, data_root=tmp_path, progress=False)
    assert len(table) == 4 and set(table.value) == {3.0, 4.0}
    for col in ("completion_slots", "success", "git_commit", "profile", "seed", "torch", "machine",
                "shard_wall_seconds", "started_utc", "world.area_size", "budget"):
        assert col in table.columns
    assert not list(tmp_path.rglob("*.tmp"))
    # a rerun computes nothing and returns the same rows
    monkeypatch.setattr(ex, "run_shard", lambda s: (_ for _ in ()).throw(AssertionError("recomputed")))
    again = ex.run(EXP, TINY, data_root=tmp_path, progress=False)
    pd.testing.assert_frame_equal(table, again)
    # another experiment containing the same method on the same setting reuses its shards
    base = ex.Experiment("other", methods=("l4v",), world={"num_users": 2, "area_size": 3.0}, block=1)
    shared = ex.run(base, TINY, data_root=tmp_path, progress=False)
    assert shared.completion_slots.tolist() == table[table.value == 3.0].completion_slots.tolist()
    art = ex.load_artifacts(EXP, TINY, data_root=tmp_path)
    assert art[("l4v", 3.0)]["trajectories"]["positions"].shape[0] == 2   # two blocks joined


def test_interrupted_run_keeps_finished_shards_and_resumes(tmp_path, monkeypatch):
    real = ex.run_group
    calls = []

    def flaky(group, **kw):
        calls.append(group[0].key)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(group, **kw)
    monkeypatch.setattr(ex, "run_group", flaky)
    with pytest.raises(KeyboardInterrupt):      # group=1: one shard per unit of work
        ex.run(EXP, TINY, data_root=tmp_path, progress=False, group=1)
    done = sorted(tmp_path.rglob("*__trials*.csv"))
    assert len(done) == 2 and not list(tmp_path.rglob("*.tmp"))
    monkeypatch.setattr(ex, "run_group", real)
    before = {p: p.stat().st_mtime_ns for p in done}
    table = ex.run(EXP, TINY, data_root=tmp_path, progress=False)
    assert len(table) == 4
    assert all(p.stat().st_mtime_ns == t for p, t in before.items())     # not rewritten


def test_results_are_deterministic(tmp_path):
    a = ex.run(EXP, TINY, data_root=tmp_path / "a", progress=False)
    b = ex.run(EXP, TINY, data_root=tmp_path / "b", progress=False)
    cols = ["value", "scenario", "completion_slots", "delivered", "energy", "path_length"]
    pd.testing.assert_frame_equal(a[cols], b[cols])


def test_atomic_write_leaves_nothing_behind(tmp_path):
    target = tmp_path / "x" / "y.csv"

    def boom(tmp):
        Path(tmp).write_text("half")
        raise RuntimeError("disk full")
    with pytest.raises(RuntimeError):
        atomic_write(target, boom)
    assert not target.exists() and not list(tmp_path.rglob("*"))[1:]


def test_bad_names():
    with pytest.raises(ValueError, match="unknown profile 'bogus'; valid: smoke, quick, paper"):
        ex.get_profile("bogus")
    with pytest.raises(ValueError, match="unknown experiment"):
        ex.get_experiment("nope")
    with pytest.raises(ValueError, match="unknown method 'ppo'"):
        ex.shards(ex.Experiment("x", methods=("ppo",)), TINY)


def test_dask_local_cluster_gives_identical_rows(tmp_path):
    from dask.distributed import LocalCluster
    local = ex.run(EXP, TINY, data_root=tmp_path / "local", progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      processes=True) as cluster:
        dist = ex.run(EXP, TINY, data_root=tmp_path / "dask", scheduler=cluster.scheduler_address,
                      progress=False)
    own = ex.run(EXP, TINY, data_root=tmp_path / "workers", workers=2, progress=False)
    assert ex.run_many([EXP], TINY, data_root=tmp_path / "many", workers=2, progress=False) == 4
    many = ex.run(EXP, TINY, data_root=tmp_path / "many", compute=False, progress=False)
    cols = ["method", "value", "scenario", "completion_slots", "delivered", "energy", "path_length",
            "updates", "shard_key"]
    pd.testing.assert_frame_equal(local[cols], dist[cols])
    pd.testing.assert_frame_equal(local[cols], own[cols])
    pd.testing.assert_frame_equal(local[cols], many[cols])
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match=f"workers must be a positive integer, got {bad!r}"):
            ex.run(EXP, TINY, data_root=tmp_path / "bad", workers=bad)


def test_run_many_computes_each_shared_shard_once_and_needs_first(tmp_path, monkeypatch):
    """Several experiments as one pool: a shard two of them share is computed once, an
    experiment another needs goes in an earlier wave, and the rows are ``run``'s."""
    shared = ex.Experiment("tiny_shared", methods=("l4v",), world={"num_users": 2, "area_size": 3.0}, block=1)
    after = ex.Experiment("tiny_after", methods=("l4v",), world={"num_users": 2, "area_size": 5.0}, block=1,
                          needs=("tiny",))
    monkeypatch.setitem(ex.EXPERIMENTS, "tiny", EXP)
    waves, real = [], ex._compute
    monkeypatch.setattr(ex, "_compute", lambda units, *a, **k: (waves.append([s.key for g in units for s in g]),
                                                                real(units, *a, **k)))
    assert ex.run_many([after, shared], TINY, data_root=tmp_path, progress=False) == 6
    keys = lambda e: [s.key for s in ex.shards(e, TINY)]                           # noqa: E731
    assert sorted(waves[0]) == sorted(keys(EXP)) and sorted(waves[1]) == sorted(keys(after))
    assert set(keys(shared)) <= set(waves[0])                   # the L = 3 blocks of "tiny": computed once
    assert ex.run_many([after, shared], TINY, data_root=tmp_path, progress=False) == 0
    cols = ["method", "value", "scenario", "completion_slots", "delivered", "energy", "path_length", "updates",
            "shard_key"]
    alone = ex.run(EXP, TINY, data_root=tmp_path / "alone", progress=False)
    pd.testing.assert_frame_equal(alone[cols], ex.run(EXP, TINY, data_root=tmp_path, compute=False,
                                                      progress=False)[cols])


def test_partial_results_without_computing(tmp_path):
    ex.run(EXP, TINY, data_root=tmp_path, progress=False)
    done = ex.shards(EXP, TINY)
    done[0].path(tmp_path).unlink()                       # as if that shard had not finished
    assert ex.missing_shards(EXP, TINY, data_root=tmp_path) == [done[0]]
    part = ex.run(EXP, TINY, data_root=tmp_path, compute=False, progress=False)
    assert len(part) == 3 and not done[0].path(tmp_path).exists()   # nothing computed
    assert (done[0].method, done[0].value) in ex.load_artifacts(EXP, TINY, data_root=tmp_path)  # other block


def test_unreachable_scheduler_fails_fast(tmp_path):
    with socket.socket() as s:                      # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.time()
    with pytest.raises(RuntimeError, match="cannot reach the Dask scheduler"):
        ex.run(EXP, TINY, data_root=tmp_path, scheduler=f"tcp://127.0.0.1:{port}", progress=False)
    assert time.time() - t0 < 30


ROOT = Path(__file__).resolve().parent.parent


def test_run_all_rejects_bad_arguments():
    for args in (["--profile", "bogus"], ["--frobnicate"], ["--only", "nope"]):
        r = subprocess.run([sys.executable, "-m", "paper_artifact.report.run", *args], cwd=ROOT,
                           capture_output=True, text=True)
        assert r.returncode != 0
        assert len(r.stderr.strip().splitlines()) == 1 and "smoke, quick, paper" in r.stderr


def test_smoke_profile_renders_end_to_end(smoke_render):
    """``run_all.sh --profile smoke`` end to end: the real notebooks through papermill on
    the project's kernel, writing the (git-ignored) smoke data, figures and HTML.  The
    render starts with the session and runs beside the other tests (``conftest.py``)."""
    r = smoke_render
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("l4v_default_training", "l4v_default_trajectories", "l4v_default_vs_bound",
                 "l4v_default_prop2_growth", "l4v_default_descent", "fig_area_noise", "fig_density_gain",
                 "fig_area_noise_claims", "fig_density_gain_claims",
                 "fig_traj", "fig_traj_largest_gap", "fig_traj_all"):
        for ext in ("pdf", "png"):
            assert (ROOT / "figures" / "smoke" / f"{name}.{ext}").stat().st_size > 1000
    html = ROOT / "notebooks" / "executed" / "smoke" / "l4v_default.html"
    assert html.stat().st_size > 10_000
    import json
    measured = json.loads((ROOT / "data" / "smoke" / "measured" / "l4v_default.json").read_text())
    assert measured["values"]["any_trial_beats_lower_bound"] is False
    assert measured["values"]["grad_check_max_rel_ad_vs_adjoint"] < 1e-8
    for name in ("fig_area_noise", "fig_density_gain", "tab_compute", "fig_traj"):
        assert (ROOT / "notebooks" / "executed" / "smoke" / f"{name}.html").stat().st_size > 10_000
    # these claims are measured, on complete data (smoke runs every method)
    from paper_artifact.claims import registry as claims
    for cid in [f"S{k}" for k in range(1, 16)] + ["T1", "T2", "T3", "T4", "P1", "P2", "P3", "H1", "H2", "V1"]:
        m = judge.measurement(cid, "smoke")
        assert m is not None and m["complete"], (cid, m)
    for name in ("fig_alloc_energy", "fig_alloc_energy_extra"):       # Fig. 4, every panel
        assert (ROOT / "figures" / "smoke" / f"{name}.png").stat().st_size > 1000
    for cid in ("A1", "A2", "E1", "E2", "E3", "E4"):
        m = judge.measurement(cid, "smoke")
        assert m is not None and m["complete"], (cid, m)
    for name in ("fig_stress", "fig_stress_extra", "fig_stress_structural"):   # Fig. 6, every panel
        assert (ROOT / "figures" / "smoke" / f"{name}.png").stat().st_size > 1000
    for cid in ("R1", "R2", "R6"):
        m = judge.measurement(cid, "smoke")
        assert m is not None and m["complete"], (cid, m)
    report = squeeze((ROOT / "data" / "smoke" / "CLAIMS.md").read_text())
    # every claim of the paper is measured in smoke (smoke runs every experiment)
    assert report.count("| S") == 15 and "no data" not in report
    missing = [c.id for c in claims.CLAIMS if f"| {c.id} |" not in report]
    assert not missing, missing


def test_failing_notebook_names_itself_and_the_cell(tmp_path):
    import nbformat
    from paper_artifact.report import run
    nb = nbformat.v4.new_notebook()
    params = nbformat.v4.new_code_cell('profile = "smoke"')
    params.metadata["tags"] = ["parameters"]
    nb.cells = [params, nbformat.v4.new_code_cell("x = 1"), nbformat.v4.new_code_cell("1 / 0")]
    nb.metadata["kernelspec"] = {"name": run.KERNEL, "display_name": "L4V artifact", "language": "python"}
    nbformat.write(nb, tmp_path / "broken.ipynb")
    with pytest.raises(RuntimeError, match=r"notebook broken failed in cell 4 \(ZeroDivisionError"):
        run.render("broken", "smoke", notebooks_dir=tmp_path)
    assert not (tmp_path / "executed" / "smoke" / "broken.ipynb").exists()


def test_committed_executed_notebooks_name_no_machine_path():
    """The executed copies are read on other machines: outputs must not show this
    checkout's absolute location (papermill metadata is sanitised by run.render)."""
    executed = sorted((ROOT / "notebooks" / "executed" / "paper").glob("*.ipynb"))
    if not executed:
        pytest.skip("no committed paper-profile notebooks")
    for nb in executed:
        text = nb.read_text()
        assert str(ROOT) not in text and "PosixPath('/" not in text, nb.name


def test_rl_shards_of_one_world_shape_are_grouped_with_the_same_rows(tmp_path):
    prof = ex.Profile("test", trials=2, budgets={"dqn": {"max_episodes": 2, "max_slots": 30}})
    sweep = ex.Experiment("g", methods=("dqn", "l4v"), param="sigma2", values=(0.1, 0.2, 0.3),
                          world={"num_users": 2, "area_size": 4.0})
    todo = ex.shards(sweep, prof)
    units = ex.groups(todo, 2)
    assert [[s.method for s in g] for g in units] == [["dqn", "dqn"], ["dqn"], ["l4v"], ["l4v"], ["l4v"]]
    assert ex.groups(todo, 1) == [[s] for s in todo]
    density = ex.shards(ex.Experiment("k", methods=("dqn",), param="num_users", values=(2, 3)), prof)
    assert ex.groups(density, 4) == [[s] for s in density]          # other K: other networks
    for bad in (0, 2.0, True):
        with pytest.raises(ValueError, match=f"group size must be a positive integer, got {bad!r}"):
            ex.groups(todo, bad)
    only = dict(methods=("dqn",), progress=False)
    grouped = ex.run(sweep, prof, data_root=tmp_path / "grouped", group=3, **only)
    alone = ex.run(sweep, prof, data_root=tmp_path / "alone", group=1, **only)
    cols = [c for c in alone.columns if c not in ("train_seconds", "exec_seconds", "shard_wall_seconds",
                                                  "started_utc")]
    pd.testing.assert_frame_equal(grouped[cols], alone[cols], check_exact=True)
    art = torch.load(todo[1].path(tmp_path / "grouped").with_suffix(".pt"), weights_only=True)
    assert art["group"] == [s.key for s in todo[:3]]
    assert "group" not in torch.load(todo[1].path(tmp_path / "alone").with_suffix(".pt"), weights_only=True)


def test_l4v_blocks_of_trials_train_together_with_the_same_rows(tmp_path):
    """Blocks of one setting train as one batch (``l4v.solve_blocks``): every row, weight,
    training history and trajectory equals the block trained alone, bit for bit."""
    prof = ex.Profile("test", trials=6, budgets={"l4v": {"max_updates": 12, "train_slots": 60}})
    fading = {"num_users": 3, "area_size": 4.0, "kappa": 0.15, "rician_k": 6.0}
    exp = ex.Experiment("b", methods=("l4v",), world=fading, block=2, arms={
        "learned": {"l4v": {"learn_allocation": True}}, "equal": {"l4v": {}}},
        options={"l4v": {"train_noise": "resample", "eval_rollouts": 2}})
    todo = ex.shards(exp, prof)
    assert [len(g) for g in ex.groups(todo, 4)] == [3, 3]                  # one group per arm
    assert {s.arm for s in ex.groups(todo, 4)[0]} == {"learned"}
    long = ex.shards(ex.Experiment("c", methods=("l4v",), block=9), ex.Profile("t", trials=18))
    assert ex.groups(long, 4) == [[s] for s in long]      # a block of 9 alone may drop rows: never grouped
    grouped = ex.run(exp, prof, data_root=tmp_path / "grouped", group=4, progress=False)
    alone = ex.run(exp, prof, data_root=tmp_path / "alone", group=1, progress=False)
    cols = [c for c in alone.columns if c not in ("train_seconds", "exec_seconds", "shard_wall_seconds",
                                                  "started_utc")]
    frames_equal(grouped[cols], alone[cols])          # bit for bit on AVX-512 (tests/rounding.py)
    assert len(alone) == 6 * 2 * 2 and alone.completion_slots.lt(500).any()
    for s in todo:
        g, a = (torch.load(s.path(tmp_path / d).with_suffix(".pt"), weights_only=True) for d in ("grouped", "alone"))
        assert len(g["group"]) == 3 and "group" not in a
        for part in ("policy_state", "history", "trajectories"):
            assert g[part].keys() == a[part].keys()
            assert all(tensors_equal(g[part][k], a[part][k]) for k in a[part]), (s.key, part)


def test_l4v_arms_that_differ_in_loss_weights_train_together_with_the_same_rows(tmp_path):
    """Arms that differ only in the smoothness or energy weight (0 among them: a term left
    out alone, multiplied by 0 together) train as one batch, each exactly as alone."""
    prof = ex.Profile("test", trials=2, budgets={"l4v": {"max_updates": 15, "train_slots": 60}})
    exp = ex.Experiment("w", methods=("l4v",), world={"num_users": 3, "area_size": 4.0}, block=2, arms={
        "beta=0": {"l4v": {"smooth_beta": 0.0}}, "beta=0.04": {"l4v": {"smooth_beta": 0.04}},
        "nominal": {"l4v": {}}, "gamma=1e-3": {"l4v": {"energy_gamma": 1e-3}},
        "other loss": {"l4v": {"position_penalty": 0.0}}})
    todo = ex.shards(exp, prof)
    assert sorted(len(g) for g in ex.groups(todo, 4)) == [1, 4]     # another loss term: another group
    grouped = ex.run(exp, prof, data_root=tmp_path / "grouped", group=4, progress=False)
    alone = ex.run(exp, prof, data_root=tmp_path / "alone", group=1, progress=False)
    cols = [c for c in alone.columns if c not in ("train_seconds", "exec_seconds", "shard_wall_seconds",
                                                  "started_utc")]
    frames_equal(grouped[cols], alone[cols])
    assert alone.groupby("arm").completion_slots.apply(tuple).nunique() > 1      # the weights matter
    for s in todo:
        g, a = (torch.load(s.path(tmp_path / d).with_suffix(".pt"), weights_only=True) for d in ("grouped", "alone"))
        assert all(tensors_equal(g["policy_state"][k], a["policy_state"][k]) for k in a["policy_state"]), s.arm
        assert all(tensors_equal(g["history"][k], a["history"][k]) for k in a["history"]), s.arm
    with pytest.raises(ValueError, match="row_weights may hold energy_gamma, smooth_beta, got 'lr'"):
        from paper_artifact.methods import l4v
        from paper_artifact.world.model import WorldConfig, sample_scenarios
        l4v.solve(sample_scenarios(WorldConfig(), 1, 0), WorldConfig(), seed=0, row_weights={"lr": [1.0]})


def test_a_group_killed_mid_training_resumes_from_its_checkpoint(tmp_path, monkeypatch):
    from paper_artifact.methods.rl.checkpoint import Checkpoint
    prof = ex.Profile("test", trials=2, budgets={"dqn": {"max_episodes": 6, "max_slots": 30,
                                                         "buffer_size": 200}})
    sweep = ex.Experiment("g", methods=("dqn",), param="sigma2", values=(0.1, 0.2),
                          world={"num_users": 2, "area_size": 4.0})
    straight = ex.run(sweep, prof, data_root=tmp_path / "straight", progress=False)
    calls, real_save = [0], Checkpoint.save

    def due(self):
        calls[0] += 1
        return calls[0] % 50 == 0

    def save_then_die(self, state):
        real_save(self, state)
        if calls[0] == 100:
            raise KeyboardInterrupt
    monkeypatch.setattr(Checkpoint, "due", due)
    monkeypatch.setattr(Checkpoint, "save", save_then_die)
    root = tmp_path / "killed"
    with pytest.raises(KeyboardInterrupt):
        ex.run(sweep, prof, data_root=root, progress=False)
    group = ex.shards(sweep, prof)
    assert not list(root.rglob("*.csv")) and ex.checkpoint_path(group, root).exists()
    resumed = ex.run(sweep, prof, data_root=root, progress=False)
    assert not list(root.rglob("*.ckpt")) and not list(root.rglob("*.tmp"))
    cols = [c for c in straight.columns if c not in ("train_seconds", "exec_seconds", "shard_wall_seconds",
                                                     "started_utc")]
    pd.testing.assert_frame_equal(resumed[cols], straight[cols], check_exact=True)
    # the resumed group's wall time counts the training time its checkpoint carried
    assert (resumed.shard_wall_seconds >= resumed.train_seconds * len(resumed) / len(group) * 0.999).all()
    for s in group:
        assert torch.load(s.path(root).with_suffix(".pt"), weights_only=True)["resumed"] == 1
        assert torch.load(s.path(tmp_path / "straight").with_suffix(".pt"), weights_only=True)["resumed"] == 0


def test_values_option_picks_settings_by_number(monkeypatch, capsys):
    seen = []

    def fake_run(exp, profile, **kw):
        seen.append(exp.values)
        return pd.DataFrame({"method": [], "arm": [], "value": [], "completion_slots": []})
    monkeypatch.setattr(ex, "run", fake_run)
    assert ex.main(["sweep_area", "--values", "5", "25.0"]) == 0
    assert seen == [(5.0, 25.0)]
    for bad in ("7", "big"):
        with pytest.raises(SystemExit):
            ex.main(["sweep_area", "--values", bad])
        assert re.search(rf"--values \['{bad}'\] are not values of sweep_area", capsys.readouterr().err)
    # named settings (the attribution study's) are picked by name
    assert ex.main(["attribution", "--profile", "smoke", "--values", "default", "L=25"]) == 0
    assert seen[-1] == ("default", "L=25")
    with pytest.raises(SystemExit):
        ex.main(["attribution", "--profile", "smoke", "--values", "L=7"])
    assert "--values ['L=7'] are not values of attribution" in capsys.readouterr().err
    # and the narrowed values are the settings that get shards (named worlds included)
    import dataclasses
    from paper_artifact.runs import shard
    narrowed = dataclasses.replace(ex.get_experiment("attribution"), values=("L=25",))
    assert {(s.value, s.world.area_size) for s in shard.shards(narrowed, "smoke")} == {("L=25", 25.0)}


def test_arms_option_keeps_only_the_named_arms(monkeypatch, capsys):
    seen = []

    def fake_run(exp, profile, **kw):
        seen.append(tuple(exp.arms))
        return pd.DataFrame({"method": [], "arm": [], "value": [], "completion_slots": []})
    monkeypatch.setattr(ex, "run", fake_run)
    assert ex.main(["energy_gamma", "--profile", "smoke", "--arms", "gamma=0.001", "gamma=0"]) == 0
    assert seen == [("gamma=0.001", "gamma=0")]
    with pytest.raises(SystemExit):
        ex.main(["energy_gamma", "--profile", "smoke", "--arms", "gamma=7"])
    assert "--arms ['gamma=7'] are not arms of energy_gamma" in capsys.readouterr().err


def test_released_ga_sweeps_are_the_broad_sweep_with_released_ga():
    # the same 17 settings as the broad sweep, GA only, with the released options in the
    # shard's key (so they never collide with the artifact's GA shards)
    for name in ex.SWEEPS:
        sweep, rel = ex.get_experiment(name), ex.get_experiment(f"released_ga_{name[6:]}")
        assert rel.methods == ("ga",) and (rel.param, rel.values) == (sweep.param, sweep.values)
        ga_sweep = {s.setting: s for s in ex.shards(sweep, "paper") if s.method == "ga"}
        for s in ex.shards(rel, "paper"):
            assert s.options == {"fidelity": "released", "released_scoring": True}
            assert s.key != ga_sweep[s.setting].key and s.world == ga_sweep[s.setting].world
