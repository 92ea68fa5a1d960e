"""The schedule simulation of measured shard times (benchmarks/schedule.py), the README's
schedule block made from its record, and the floor benchmark's arithmetic counts
(benchmarks/bench_floor.py), on hand-checkable inputs."""
import csv
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest
import torch

from paper_artifact.runs import experiments as ex, manifest, runlog
from paper_artifact.world.model import WorldConfig
from ._benchmarks import load as _load

ROOT = Path(__file__).resolve().parents[1]




schedule = _load("schedule")


def test_lpt_and_given_order_schedules_by_hand():
    assert schedule.simulate([4, 3, 3, 2], 2) == 6          # {4, 2} and {3, 3}
    assert schedule.simulate([1, 1, 2], 2, "given") == 3    # the 2 waits for a free worker
    assert schedule.simulate([1, 1, 2], 2) == 2             # longest first: {2} and {1, 1}
    assert schedule.simulate([4, 3, 3, 2], 1) == 12
    assert schedule.simulate([5, 1], 64) == 5               # never below the longest unit
    assert schedule.simulate([], 3) == 0


@pytest.mark.parametrize("kwargs, match", [
    (dict(times=[1.0], workers=0), "workers must be a positive integer, got 0"),
    (dict(times=[1.0], workers=True), "workers must be a positive integer, got True"),
    (dict(times=[1.0, -2.0], workers=2), r"non-negative, got -2.0 at position 1"),
    (dict(times=[float("nan")], workers=2), "finite"),
    (dict(times=["x"], workers=2), "numbers, got 'x' at position 0"),
    (dict(times=[1.0], workers=2, order="fifo"), "order must be 'lpt' or 'given', got 'fifo'"),
])
def test_simulate_refuses_bad_input_naming_it(kwargs, match):
    with pytest.raises(ValueError, match=match):
        schedule.simulate(**kwargs)


def _manifest(root: Path, rows):
    path = manifest.manifest_path(root, "test")
    path.parent.mkdir(parents=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=manifest.COLUMNS)
        w.writeheader()
        for file, key, method, setting, wall in rows:
            w.writerow(dict(file=file, key=key, experiment="exp", method=method, setting=setting, first=0,
                            rows=10, csv_sha256="", pt_sha256="", commit="c", wall_seconds=wall))


def test_units_from_the_manifest_join_a_group_and_sum_its_shares(tmp_path):
    _manifest(tmp_path, [("tsp/a__trials0-9.csv", "a", "tsp", "base", 2.0),
                         ("dqn/b__trials0-9.csv", "b", "dqn", "eta=0.5", 1000.0),
                         ("dqn/c__trials0-9.csv", "c", "dqn", "eta=1.5", 1000.0),
                         ("dqn/d__trials0-9.csv", "d", "dqn", "base", 700.0)])
    shards = tmp_path / "test" / "shards" / "dqn"
    shards.mkdir(parents=True)
    for key in "bc":        # trained with e (recomputed elsewhere since); d alone (no group named)
        torch.save({"group": ["b", "c", "e"]}, shards / f"{key}__trials0-9.pt")
    torch.save({}, shards / "d__trials0-9.pt")
    t = schedule.units(tmp_path, "test")
    assert t[["unit", "shards", "seconds"]].values.tolist() == [["b", 2, 2000.0], ["d", 1, 700.0], ["a", 1, 2.0]]
    assert t.settings[0] == "eta=0.5 eta=1.5" and t.as_run_seconds.tolist() == [3000.0, 700.0, 2.0]
    rep = schedule.report(t, workers=(1, 2), split_seconds=1800)
    assert rep["core_hours"] == pytest.approx(2702 / 3600)
    assert rep["critical_path_seconds"] == 2000 and rep["critical_path"]["unit"] == "b"
    assert rep["longest_unit_as_run_seconds"] == 3000
    assert rep["simulated"]["2"]["lpt_seconds"] == 2000 and rep["simulated"]["1"]["lpt_seconds"] == 2702
    assert [r["unit"] for r in rep["longer_than_split"]] == ["b"]


def test_schedule_block_states_the_records_numbers(tmp_path, monkeypatch):
    """The README's schedule block is generated from ``benchmarks/schedule.py``'s record of
    the manifest (and the cluster record), so its core-hours, critical path, long units and
    simulated wall times move with them."""
    import json

    from paper_artifact.report import tables as report
    _manifest(tmp_path, [("tsp/a__trials0-9.csv", "a", "tsp", "base", 2.0),
                         ("dqn/d__trials0-9.csv", "d", "dqn", "base", 7200.0)])
    monkeypatch.setattr(schedule, "unmeasured", lambda root, profile: {"sweep_gain": 3})
    monkeypatch.setattr(schedule, "projected", lambda root, profile: pd.DataFrame(dict(
        unit=["x", "x", "y"], basis=[schedule.BASES[0][0]] * 2 + ["none"], seconds=[1800.0, 1800.0, float("nan")],
        unit_seconds=[3600.0, 3600.0, float("nan")])))
    monkeypatch.setattr(schedule._exp, "inputs_digest", lambda profile, root: {"manifest_sha256": "m"})
    rec = tmp_path / "schedule.json"
    rec.write_text(json.dumps(schedule.record(tmp_path, "test")))
    cluster = tmp_path / "cluster.json"
    text = report.schedule_summary("test", rec, cluster)
    assert "2 shards in 2 units" in text and "**2.0 core-hours**" in text
    assert "DQN of `exp` (base), **2.0 h**; 1 units exceed 30 minutes on one core (DQN 1)" in text
    assert "**2.0 h on 2 cores**, **2.0 h on 16 cores**" in text and "from 2 workers on, the critical path" in text
    assert "3 shards of the test profile are not computed yet (sweep_gain 3)" in text
    assert "2 from another block of the same setting and options, 1.0 core-hours" in text
    assert "the whole profile about **3.0 core-hours**, simulated at 2.0 h on 2 cores" in text
    assert "1 shards have no committed shard of their method" in text
    assert text.endswith("_`benchmarks/bench_schedule.py` has not been run yet._")
    assert report.schedule_summary("paper", rec, cluster).startswith("_`schedule.json` is of the test profile")
    cluster.write_text(json.dumps(dict(
        simulated={"given_order_seconds": 30.0}, shard_slowdown_in_parallel=1.5, workers=2, units=8,
        profile="quick", experiment="sweep_gain", parallel_wall_seconds=50.0, serial_wall_seconds=60.0,
        machine="m", load_average_before=[1.0], load_average_after=[2.0], git_commit="abc", recorded_utc="t")))
    text = report.schedule_summary("test", rec, cluster)
    assert "took **50.0 s** against 30.0 s simulated" in text and "which accounts for 45.0 s" in text


def test_the_committed_schedule_record_is_of_the_committed_shards_and_experiments(tmp_path):
    """The README's schedule block is as current as ``benchmarks/results/schedule.json``: its
    digests are those of the committed manifest and of the paper profile's shard keys, and
    they change with either (a new shard, another experiment)."""
    import json

    from paper_artifact.report import tables as report
    rec = json.loads((ROOT / "benchmarks" / "results" / "schedule.json").read_text())
    now = ex.inputs_digest("paper")
    assert {k: rec[k] for k in now} == now, "benchmarks/results/schedule.json is stale: run python benchmarks/schedule.py"
    assert rec["profile"] == "paper" and rec["shards"] == len(manifest.entries(ROOT / "data", "paper"))
    (tmp_path / "paper").mkdir()
    lines = (ROOT / "data" / "paper" / "manifest.csv").read_text().splitlines(keepends=True)
    (tmp_path / "paper" / "manifest.csv").write_text("".join(lines[:-1]))     # one shard fewer
    assert ex.inputs_digest("paper", tmp_path)["manifest_sha256"] != now["manifest_sha256"]
    narrow = {"l4v_default": ex.EXPERIMENTS["l4v_default"]}
    assert ex.inputs_digest.__globals__["EXPERIMENTS"] is ex.EXPERIMENTS
    saved = dict(ex.EXPERIMENTS)
    try:
        ex.EXPERIMENTS.clear()
        ex.EXPERIMENTS.update(narrow)
        assert ex.inputs_digest("paper")["shard_keys_digest"] != now["shard_keys_digest"]
    finally:
        ex.EXPERIMENTS.clear()
        ex.EXPERIMENTS.update(saved)
    assert any("schedule.json: made from other shards" in p
               for p in report.input_problems("paper", data_root=tmp_path, root=ROOT))


def test_a_bad_manifest_time_names_the_field_and_value(tmp_path):
    _manifest(tmp_path, [("tsp/a__trials0-9.csv", "a", "tsp", "base", "soon")])
    with pytest.raises(ValueError, match=r"tsp/a__trials0-9.csv: wall_seconds must be a number, got 'soon'"):
        schedule.units(tmp_path, "test")
    with pytest.raises(FileNotFoundError, match="no manifest of profile 'other'"):
        schedule.units(tmp_path, "other")


def _shard(key, setting="base"):
    return SimpleNamespace(experiment="exp", method="tsp", setting=setting, first=0, n=10, key=key)


def test_units_from_a_run_log_keep_each_shards_last_end(tmp_path):
    log = tmp_path / "run.log"
    runlog.write(log, "start", [_shard("a"), _shard("b")])
    runlog.write(log, "end", [_shard("a")], wall=5.0, done=1, total=2)
    runlog.write(log, "end", [_shard("b")], wall=3.0, done=2, total=2)
    runlog.write(log, "end", [_shard("a")], wall=7.0, done=2, total=2)    # a rerun of a
    t = schedule.units_from_runlog(log)
    assert t[["unit", "seconds"]].values.tolist() == [["a", 7.0], ["b", 3.0]]
    with open(log, "a") as f:
        f.write("\t".join(["2026-01-01T00:00:00+00:00", "end", "exp", "tsp", "base", "0-9", "c", "x", "3/3"]) + "\n")
    with pytest.raises(ValueError, match=r"wall_s must be a number, got 'x' \(shard c\)"):
        schedule.units_from_runlog(log)


def test_report_needs_seconds():
    with pytest.raises(ValueError, match="needs a 'seconds' column"):
        schedule.report(pd.DataFrame({"wall": [1.0]}))


bench_floor = _load("bench_floor")


def test_mac_counts_of_a_two_layer_mlp_by_hand():
    dims = (3, 4, 2)                      # 3 -> 4 -> 2: 12 + 8 multiply-adds per input
    f = bench_floor.forward(dims, 1)
    assert f == [(1, 1, 3, 4), (1, 1, 4, 2)] and bench_floor.macs(f) == 20
    assert bench_floor.macs(bench_floor.forward(dims, 5, batch=2)) == 2 * 5 * 20
    # backward: both weight gradients (20) and the input gradient of the second layer (8)
    assert bench_floor.macs(bench_floor.backward(dims, 1)) == 28
    assert bench_floor.macs(bench_floor.backward(dims, 1, input_grad=True)) == 40
    assert bench_floor.macs(bench_floor.backward(dims, 1, weights=False, input_grad=True)) == 20
    assert bench_floor.params(dims) == 3 * 4 + 4 + 4 * 2 + 2


def test_one_dqn_update_counted_by_hand():
    world = WorldConfig()                 # 4 users: observation 14; 256 headings; minibatch 64
    F = 14 * 64 + 64 * 64 + 64 * 32 + 32 * 256
    grad_in = 64 * 64 + 64 * 32 + 32 * 256   # every layer but the first
    sh = bench_floor.shapes("dqn", world)
    # acting forward + target and online forwards + weight and input gradients of the minibatch
    assert bench_floor.macs(sh["step"]) == F + 2 * 64 * F + 64 * F + 64 * grad_in
    table = pd.DataFrame({"updates": [3, 4], "env_steps": [5, 6]})
    c = bench_floor.counts("dqn", table, None, sh)
    assert c["agent_updates"] == 7 and c["macs"] == 7 * bench_floor.macs(sh["step"])
    assert c["optimiser_elements"] == 7 * bench_floor.params((14, 64, 64, 32, 256))


bench_overhead = _load("bench_overhead")


class _Thing:
    def work(self, x):
        return x + 1


def test_phase_timer_counts_calls_and_restores_what_it_patched():
    orig = _Thing.__dict__["work"]
    with bench_overhead.Timed({"work": (_Thing, "work")}) as timed:
        assert _Thing().work(1) == 2 and _Thing().work(2) == 3
        assert _Thing.__dict__["work"] is not orig
    assert _Thing.__dict__["work"] is orig
    assert timed.calls["work"] == 2 and timed.seconds["work"] > 0


def test_op_counts_are_top_level_ops_of_the_innermost_phase():
    import torch
    from torch.profiler import ProfilerActivity, profile, record_function
    x = torch.ones(3, 3)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        with record_function("outer"):
            torch.add(x, x)
            with record_function("inner"):
                x.mul(2)
                x @ x              # aten::matmul calls aten::mm inside it: one top-level op
        torch.sub(x, x)            # outside every phase
    ops, kinds = bench_overhead.count_ops(prof, {"outer", "inner"})
    assert ops["outer"] == 1 and ops["inner"] == 2 and ops[None] == 1
    assert kinds["inner"]["aten::matmul"] == 1 and "aten::mm" not in kinds["inner"]


def test_interpolation_is_piecewise_linear_and_extends_both_ends():
    pts = [(10.0, 1.0), (40.0, 4.0), (130.0, 5.0)]
    assert bench_overhead.interpolate(pts, 20.0) == pytest.approx(2.0)
    assert bench_overhead.interpolate(pts, 85.0) == pytest.approx(4.5)
    assert bench_overhead.interpolate(pts, 0.0) == pytest.approx(0.0)          # the first segment, extended
    assert bench_overhead.interpolate(pts, 220.0) == pytest.approx(6.0)        # the last one


def test_group_model_by_hand(monkeypatch):
    # steady slot 1.5 ms at 10 active agents and 3.5 ms at 30; floor 0.05 and 0.07 ms per agent-update
    runs = [dict(method="dqn", mean_batch=10.0, steady_slot_ms=1.5, floor_ms_per_unit=0.05),
            dict(method="dqn", mean_batch=30.0, steady_slot_ms=3.5, floor_ms_per_unit=0.07)]
    # two shards: 1000 and 600 lockstep slots alone, 12 000 and 8 000 agent-slots
    members = [dict(shard="k", lockstep_slots=1000, agent_slots=12_000, agent_updates=11_400, recorded_share_seconds=1.2),
               dict(shard="j", lockstep_slots=600, agent_slots=8_000, agent_updates=7_600, recorded_share_seconds=0.8)]
    group = dict(shards=["k", "j"], num_users=4, agents=40, lockstep_slots=1000, agent_slots=20_000, agent_updates=19_000,
                 as_run_seconds=2.0, members=members)
    monkeypatch.setattr(bench_overhead, "committed_groups", lambda method: [group])
    # the same shard's rows, as the regrouping reads them: two agents stopping at slots 1000, 500
    monkeypatch.setattr(bench_overhead, "_rows", lambda method, key: pd.DataFrame(
        {"env_steps": [1000, 500], "updates": [990, 490]}))
    m = bench_overhead.group_model(runs)
    (g,) = m["groups"]
    assert g["mean_active_agents"] == 20.0                                    # 20 000 agent-slots / 1000 slots
    assert g["model_seconds"] == pytest.approx(1000 * 2.5e-3)                 # T(20) = 2.5 ms
    assert g["floor_seconds"] == pytest.approx(19_000 * 6e-5)                 # f(20) = 0.06 ms
    assert m["model_floor_ratio"] == pytest.approx(2.5 / 1.14)
    # alone: 12 active agents, T(12) = 1.7 ms; 13.33 active, T = 1.8333 ms; scaled by as run / model = 2.0 / 2.5
    a, b = g["members"]
    assert a["model_seconds_alone"] == pytest.approx(1.7) and b["model_seconds_alone"] == pytest.approx(1.1)
    assert a["projected_seconds_alone"] == pytest.approx(1.36) and b["projected_seconds_alone"] == pytest.approx(0.88)
    (r,) = m["one_group_per_observation_size"]
    assert (r["lockstep_slots"], r["agent_slots"], r["agent_updates"]) == (1000, 3000, 2960)   # both shards' rows
    # 3 active agents: T = 1.5 - 0.1 * 7 ms, f = 0.05 - 0.001 * 7 ms (the first segment, extended)
    assert r["model_floor_ratio"] == pytest.approx(1000 * 0.8e-3 / (2960 * 0.043e-3))


def test_two_groups_merged_by_hand(monkeypatch):
    runs = [dict(method="dqn", mean_batch=10.0, steady_slot_ms=1.5, floor_ms_per_unit=0.05),
            dict(method="dqn", mean_batch=30.0, steady_slot_ms=3.5, floor_ms_per_unit=0.07)]
    a = dict(shards=["a"], num_users=4, agents=40, lockstep_slots=1000, agent_slots=20_000, agent_updates=19_000,
             as_run_seconds=2.0, members=[])
    b = dict(shards=["b"], num_users=4, agents=10, lockstep_slots=500, agent_slots=5_000, agent_updates=4_900,
             as_run_seconds=1.0, members=[])
    other = dict(a, shards=["c"], num_users=6)                       # another observation size: never merged
    monkeypatch.setattr(bench_overhead, "committed_groups", lambda method: [a, b, other])
    monkeypatch.setattr(bench_overhead, "_rows", lambda method, key: pd.DataFrame(
        {"env_steps": [1000, 500], "updates": [990, 490]}))
    (pair,) = bench_overhead.group_model(runs)["merged_pairs"]
    # merged: 1000 slots, 25 active agents, T(25) = 3.0 ms; scaled by (2 + 1) / (2.5 + 0.75) s
    assert pair["shards"] == [["a"], ["b"]] and pair["as_run_seconds"] == [2.0, 1.0]
    assert pair["merged_projected_seconds"] == pytest.approx(3.0 * 3.0 / 3.25)


def test_projected_borrows_the_nearest_measured_spec(tmp_path):
    """A shard not computed yet gets the per-trial time of the nearest measured spec (another
    block of its setting, then its setting with more options on, then its options elsewhere,
    then its setting's plain method, then the method), and none where its method has no
    measured shard; the README's sentence says so."""
    from paper_artifact.runs import experiments as ex
    from paper_artifact.report import tables as report

    def shard(exp, method, setting, first=0, arm=None):
        return next(s for s in ex.shards(ex.get_experiment(exp), "paper") if s.method == method
                    and s.setting == setting and s.first == first and (arm is None or s.arm == arm))
    plain, released = shard("sweep_gain", "ga", "eta=2.5"), shard("released_ga_gain", "ga", "eta=2.5")
    repaired = shard("attribution", "l4v", "setting=default", arm="L4V repaired")
    path = manifest.manifest_path(tmp_path, "paper")
    path.parent.mkdir(parents=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=manifest.COLUMNS)
        w.writeheader()
        for s, wall in ((plain, 100.0), (released, 1000.0), (repaired, 3000.0)):
            w.writerow(dict(file=f"{s.method}/{s.key}__trials0-9.csv", key=s.key, experiment=s.experiment,
                            method=s.method, setting=s.setting, first=0, rows=10, csv_sha256="", pt_sha256="",
                            commit="c", wall_seconds=wall))
    p = schedule.projected(tmp_path, "paper").set_index("key")
    assert not {plain.key, released.key, repaired.key} & set(p.index)      # measured: not projected
    expect = {shard("power_gain", "ga", "eta=2.5", first=10).key: (BASIS[0], 100.0),
              # no early stop is one of the repaired arm's options: its time, not L4V's
              shard("attribution", "l4v", "setting=default", arm="L4V no early stop").key: (BASIS[1], 3000.0),
              shard("released_ga_gain", "ga", "eta=2.0").key: (BASIS[2], 1000.0),
              shard("attribution", "ga", "setting=eta=0.5", arm="GA log2").key: (BASIS[4], 550.0)}   # median of 10 and 100 / trial
    for key, (basis, seconds) in expect.items():
        assert (p.loc[key, "basis"], p.loc[key, "seconds"]) == (basis, pytest.approx(seconds))
    sca = p[p.method == "sca"]
    assert len(sca) and (sca.basis == "none").all() and sca.seconds.isna().all()
    rec = schedule.record(tmp_path, "paper")
    assert rec["projected"]["without_basis"] == int((p.basis == "none").sum()) >= len(sca)
    text = report._projection(rec)
    assert f"{int((p.basis == BASIS[0]).sum())} from {BASIS[0]}" in text
    assert "have no committed shard of their method" in text and "projections, not measurements" in text
    assert "are likely low" not in text
    rec["projected"]["by_basis"][0]["basis"] = schedule.PLAIN_BASIS
    assert "are likely low" in report._projection(rec)


BASIS = [b for b, _ in schedule.BASES]


projection = _load("projection")


def test_projection_steps_by_hand():
    # units: GA in a sweep (2 h) and in a released-GA sweep (4 h), an L4V unit (3 h), and a
    # DDPG group of two shards (5 h as run), recorded seconds
    h = 3600.0
    table = pd.DataFrame([
        dict(unit="g1", method="ga", experiment="sweep_area", settings="a", shards=1, seconds=2 * h, as_run_seconds=2 * h),
        dict(unit="g2", method="ga", experiment="released_ga_area", settings="b", shards=1, seconds=4 * h,
             as_run_seconds=4 * h),
        dict(unit="l1", method="l4v", experiment="sweep_area", settings="c", shards=1, seconds=3 * h, as_run_seconds=3 * h),
        dict(unit="d1", method="ddpg", experiment="sweep_noise", settings="d e", shards=2, seconds=5 * h,
             as_run_seconds=5 * h)]).sort_values("seconds", ascending=False, ignore_index=True)
    entry = lambda fidelity, speedup: dict(method="ga", bit_identical=True, budget={"max_generations": 9},  # noqa: E731
                                           options={"fidelity": fidelity} if fidelity else {}, speedup=speedup,
                                           trials=10, recorded_utc="2026-01-01T00:00:00Z")
    revisions = {"entries": [entry(None, 2.0), entry("released", 4.0),
                             dict(entry(None, 100.0), bit_identical=False),    # not the same bits: never used
                             dict(entry("released", 50.0), budget={"max_generations": 3})]}   # fewer generations
    l4v_paper = {"projection": {"units": [dict(unit="l1", projected_fast_seconds=60.0)]}}
    members = [dict(shard="d1", projected_seconds_alone=3 * h, recorded_share_seconds=2 * h),
               dict(shard="d2", projected_seconds_alone=0.5 * h, recorded_share_seconds=3 * h)]
    overhead = {"group_models": {"ddpg": {"groups": [dict(shards=["d1", "d2"], as_run_seconds=5 * h, members=members)]}}}
    steps, split, ratios = projection.project(table, revisions, l4v_paper, overhead)
    got = {s["step"]: s for s in steps}
    assert [s["step"] for s in steps] == ["committed", "GA exact", "L4V fast path", "groups split"]
    assert got["committed"]["core_hours"] == pytest.approx(14.0)
    assert got["committed"]["longest_unit_hours"] == pytest.approx(5.0) and got["committed"]["units_over_split"] == 4
    # GA: 2 h / 2 and 4 h / 4
    assert got["GA exact"]["core_hours"] == pytest.approx(1 + 1 + 3 + 5)
    assert got["GA exact"]["core_hours_by_method"]["ga"] == pytest.approx(2.0)
    assert got["L4V fast path"]["core_hours"] == pytest.approx(1 + 1 + 60 / h + 5)
    # the group becomes its two shards: 3 h and 0.5 h; the longest unit is now the 3 h shard
    split_step = got["groups split"]
    assert split_step["core_hours"] == pytest.approx(1 + 1 + 60 / h + 3.5)
    assert split_step["longest_unit_hours"] == pytest.approx(3.0)
    assert split_step["longest_unit"]["unit"] == "d1" and split_step["units_over_split"] == 1
    assert split == [dict(method="ddpg", experiment="sweep_noise", settings="d e", group_seconds=5 * h,
                          shard_seconds=[3 * h, 0.5 * h])]
    assert split_step["wall_hours"]["2"] == pytest.approx(3.0)      # 3 h | 1 + 1 + 0.5 + 60 s
    with pytest.raises(SystemExit, match="fidelity=released"):
        projection.project(table, {"entries": [entry(None, 2.0)]}, l4v_paper, overhead)


def test_the_committed_projection_starts_from_the_committed_schedule():
    """``benchmarks/results/projection.json`` (the README's targets table) is of the committed
    shards, its first step is the schedule record's numbers, and every later step only
    lowers GA's and L4V's core-hours."""
    import json
    res = ROOT / "benchmarks" / "results"
    proj, sched = (json.loads((res / n).read_text()) for n in ("projection.json", "schedule.json"))
    now = ex.inputs_digest("paper")
    assert {k: proj[k] for k in now} == now, "benchmarks/results/projection.json is stale: run python benchmarks/projection.py"
    first, ga, fast, split = proj["steps"]
    assert first["core_hours"] == pytest.approx(sched["core_hours"])
    assert first["longest_unit_hours"] * 3600 == pytest.approx(sched["critical_path_seconds"])
    assert first["wall_hours"]["16"] * 3600 == pytest.approx(sched["simulated"]["16"]["lpt_seconds"])
    assert ga["core_hours_by_method"]["ga"] < first["core_hours_by_method"]["ga"]
    assert fast["core_hours_by_method"]["l4v"] < ga["core_hours_by_method"]["l4v"]
    for m in set(first["core_hours_by_method"]) - {"ga", "l4v", "dqn", "ddpg"}:
        assert split["core_hours_by_method"][m] == pytest.approx(first["core_hours_by_method"][m])
    assert all(proj["ga_speedup"][k]["speedup"] > 1 for k in ("artifact", "released"))


def test_a_projection_of_other_input_records_is_reported(tmp_path):
    """The input check compares the digests ``projection.json`` recorded of its input records with
    the records there now: a rerun benchmark makes it stale."""
    import shutil

    from paper_artifact.report import tables as report
    res = tmp_path / "benchmarks" / "results"
    shutil.copytree(ROOT / "benchmarks" / "results", res)
    flagged = lambda: [p for p in report.input_problems("paper", data_root=ROOT / "data", root=tmp_path)  # noqa: E731
                       if "projection.json" in p]
    assert flagged() == []
    with open(res / "bench_overhead.json", "a") as f:
        f.write("\n")
    assert flagged() == ["benchmarks/results/projection.json: made from another bench_overhead.json "
                         "(run python benchmarks/projection.py)"]
