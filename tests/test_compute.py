"""Execution timing (``compute``): the rebuilt executors act exactly as the methods
executed, the timer runs the requested work, and the compute table is assembled from
whatever default-configuration shards exist."""
import math

import pytest
import torch

from paper_artifact.areas.tab_compute import compute
from paper_artifact.runs import experiments as ex
from paper_artifact import methods
from paper_artifact.world.model import WorldConfig, closed_loop_rollout, completion_slots, sample_scenarios

torch.set_num_threads(1)   # the bit-for-bit comparisons below assume one thread, like the shards
EASY = WorldConfig(num_users=2, area_size=4.0)


def _shard(method, n=2):
    # a two-scenario shard on the easy world with the smoke budget: what run_shard saves
    return ex.Shard("test", "smoke", method, None, None, EASY, 0, 0, n,
                    ex.PROFILES["smoke"].budget_of(method), {})


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    cache = {}

    def get(method):
        if method not in cache:
            shard = _shard(method)
            _, artifacts = ex.run_shard(shard)
            path = tmp_path_factory.mktemp(method) / "a.pt"       # through the saved file
            torch.save(artifacts, path)
            cache[method] = shard, torch.load(path, weights_only=True)
        return cache[method]
    return get


@pytest.mark.parametrize("method", methods.BUILTIN)
def test_executor_reproduces_the_executed_trajectory(solved, method):
    shard, art = solved(method)
    scen = sample_scenarios(shard.world, shard.n, shard.seed, first=shard.first)
    ref = art["trajectories"]["positions"]
    for rows in (None, [1]):   # the whole batch, and one scenario alone (its own row)
        policy = compute.executor(method, art, scen, shard.world, rows, budget=shard.budget,
                                  seed=shard.seed, first=shard.first)
        sub = scen if rows is None else scen[torch.tensor(rows)]
        with torch.no_grad():
            roll, _ = closed_loop_rollout(policy, sub, shard.world)
        expected = ref if rows is None else ref[rows]
        assert torch.equal(roll.positions, expected), f"{method} rows={rows}"


def test_time_execution_runs_exactly_the_requested_slots(solved, monkeypatch):
    shard, art = solved("tsp")
    scen = sample_scenarios(shard.world, shard.n, shard.seed)
    slots = int(completion_slots(art["trajectories"]["backlog"], shard.world).max()) + 5  # past the end
    calls = []
    real = compute.executor

    def counting(*a, **k):
        inner = real(*a, **k)
        return lambda obs: (calls.append(1), inner(obs))[1]
    monkeypatch.setattr(compute, "executor", counting)
    out = compute.time_execution("tsp", art, scen, shard.world, slots=slots, repeats=3)
    assert len(calls) == 4 * slots             # warm-up + 3 repeats, none cut short at completion
    assert out["repeats"] == 3 and out["slots"] == slots and out["batch"] == 2
    assert out["seconds"] > 0 and math.isfinite(out["seconds"])
    assert out["seconds_per_scenario"] == pytest.approx(out["seconds"] / 2)


@pytest.mark.parametrize("method", ["l4v", "mpc"])
def test_time_execution_positive_finite(solved, method):
    shard, art = solved(method)
    scen = sample_scenarios(shard.world, shard.n, shard.seed)
    out = compute.time_execution(method, art, scen, shard.world, slots=4, repeats=2, rows=[0],
                                 budget=shard.budget)
    assert out["repeats"] == 2 and out["batch"] == 1
    assert 0 < out["seconds"] < math.inf and out["seconds_per_scenario"] == out["seconds"]


def test_unknown_method_and_bad_arguments(solved):
    shard, art = solved("tsp")
    scen = sample_scenarios(shard.world, shard.n, shard.seed)
    with pytest.raises(ValueError, match="valid: l4v, ga, dqn, a2c, ddpg, mpc, tsp, sca"):
        compute.executor("ppo", art, scen, shard.world)
    with pytest.raises(ValueError, match="slots"):
        compute.time_execution("tsp", art, scen, shard.world, slots=0)


def test_execution_table_has_a_row_per_existing_shard(tmp_path):
    # only the tsp shard of the smoke default configuration exists: one row, no crash
    s = next(s for s in ex.shards(ex.get_experiment("baselines_default"), "smoke") if s.method == "tsp")
    table, artifacts = ex.run_shard(s)
    ex._save(s, tmp_path, table, artifacts)
    out = compute.execution_table("smoke", data_root=tmp_path, repeats=2)
    assert out.method.tolist() == ["tsp"]
    row = out.iloc[0]
    assert row.median_slots == max(1, math.floor(table.completion_slots.median() + 0.5))
    assert row.repeats == 2 and row.exec_single_seconds > 0 and row.exec_batch_seconds_per_scenario > 0
    assert row.solve_batch_seconds_per_scenario == pytest.approx(table.exec_seconds.median())
    assert list(out.columns[:6]) == ["method", "median_slots", "exec_single_seconds",
                                     "exec_batch_seconds_per_scenario", "repeats",
                                     "solve_batch_seconds_per_scenario"]
