"""The benchmarks keep working, and their checks that every arm computes the same thing can
fail (their timings are not tested: they belong to benchmarks/results)."""
import json
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from paper_artifact.methods.rl import loop, replay
from ._benchmarks import load as _load

ROOT = Path(__file__).resolve().parents[1]




bench_rl = _load("bench_rl")
FLUSH = next(a for a in bench_rl.ARMS if a[3])
NO_FLUSH = bench_rl.ARMS[0]


def _sol(positions, *params):
    mlp = SimpleNamespace(parameters=lambda: [torch.tensor(p) for p in params])
    return SimpleNamespace(trajectories={"positions": torch.tensor(positions)},
                           policy=SimpleNamespace(mlp=mlp))


def test_same_agents_counts_only_tiny_parameters_moved_by_the_flush():
    ref = [_sol([0.0, 1.0], [0.5, -1.5e-30])]
    assert bench_rl._same_agents(ref, ref, NO_FLUSH) == 0
    tiny = [_sol([0.0, 1.0], [0.5, 0.0])]             # the case bench_rl found in DDPG
    assert bench_rl._same_agents(tiny, ref, FLUSH) == 1
    with pytest.raises(AssertionError):               # only the flush may do that
        bench_rl._same_agents(tiny, ref, NO_FLUSH)
    big = [_sol([0.0, 1.0], [0.5 + 2 ** -20, -1.5e-30])]
    with pytest.raises(AssertionError):               # a parameter above the bound moved
        bench_rl._same_agents(big, ref, FLUSH)
    moved = [_sol([0.0, 1.25], [0.5, -1.5e-30])]
    with pytest.raises(AssertionError):               # a trajectory moved
        bench_rl._same_agents(moved, ref, FLUSH)
    assert loop.FLUSH_EXACT_ABOVE > 1.5e-30


def test_bench_rl_runs_every_arm_and_writes_its_table(tmp_path):
    out = tmp_path / "bench_rl.json"
    assert bench_rl.main(["--episodes", "1", "--group", "1", "--methods", "dqn", "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["arm"] for r in rows] == [a[0] for a in bench_rl.ARMS]
    assert all(r["agent_updates"] > 0 and r["seconds"] > 0 for r in rows)
    assert rows[0]["speedup_vs_before"] == 1.0
    # the arms restore the code they swapped out
    assert loop.FLUSH_DENORMALS is True
    assert replay.ReplayBuffer.gather is not bench_rl._advanced_index_gather


def test_bench_pretrain_checks_it_timed_the_committed_pretraining(tmp_path, monkeypatch, capsys):
    bench = _load("bench_pretrain")
    with pytest.raises(SystemExit):
        bench.main(["--arm", "k=7"])
    assert "--arm 'k=7' is not an arm of zeroshot" in capsys.readouterr().err
    # a shortened pretraining (2 layouts) is not the committed one: timed, and refused
    configs = bench.l4v_zeroshot.configs

    def short(world, budget):
        pre_world, zc, cfg, lb = configs(world, budget)
        return pre_world, bench.l4v_zeroshot.replace(zc, pretrain_layouts=2), cfg, lb
    monkeypatch.setattr(bench.l4v_zeroshot, "configs", short)
    out = tmp_path / "bench_pretrain.json"
    assert bench.main(["--out", str(out)]) == 1
    rec = json.loads(out.read_text())
    assert rec["updates"] == 2 and rec["bit_identical_to_committed"] is False and rec["seconds"] > 0
    assert rec["committed_shard_pretrain_seconds"] > 0 and rec["paper_seconds"] == 453.0


def test_bench_overhead_times_every_phase_of_a_mission_and_restores_what_it_patched(tmp_path):
    from paper_artifact.world import model as W
    from paper_artifact.methods import l4v
    bench = _load("bench_overhead")
    before = (W.step, W.observe, W.feedback_loop, l4v.L4VPolicy.__dict__["__call__"])
    out = tmp_path / "overhead.json"
    assert bench.main(["--quick", "--methods", "l4v_mission", "--out", str(out)]) == 0
    assert (W.step, W.observe, W.feedback_loop, l4v.L4VPolicy.__dict__["__call__"]) == before
    (r,) = json.loads(out.read_text())["results"]
    slots = r["mission_slots"] * r["runs"]
    phases = {p["phase"]: p for p in r["phases"]}
    # one observation, one policy call and one world step per slot of every timed mission
    assert all(phases[k]["calls"] == slots for k in ("observation", "policy", "world step"))
    assert phases["policy"]["top_ops_per_slot"]["aten::baddbmm"] == 4       # the 4 layers' products
    assert r["ops_per_slot"] == sum(p["ops_per_slot"] for p in r["phases"] if p["steady"]) > 0
    assert r["steady_slot_ms"] > r["floor_slot_ms"] > 0


bench_revisions = _load("bench_revisions")


def test_bench_revisions_digest_tells_results_apart_and_its_arguments_are_checked(tmp_path):
    # two runs of one spec on this tree give one digest; another seed gives another
    spec = dict(method="ga", budget={"max_generations": 2}, options={"population": 6}, world={}, trials=2, seed=0)
    a, b = bench_revisions._run(ROOT, spec), bench_revisions._run(ROOT, spec)
    assert a["digest"] == b["digest"] and len(a["completion_slots"]) == 2 and a["seconds"] > 0
    assert bench_revisions._run(ROOT, dict(spec, seed=1))["digest"] != a["digest"]
    assert bench_revisions._pairs(["max_generations=3", "fidelity=released", "flag=true", "x=1.5"], "--budget") == \
        {"max_generations": 3, "fidelity": "released", "flag": True, "x": 1.5}
    with pytest.raises(SystemExit, match="--budget 'generations' is not key=value"):
        bench_revisions._pairs(["generations"], "--budget")
    with pytest.raises(SystemExit, match="--baseline 'no-such-rev' is not a revision"):
        bench_revisions.main(["--baseline", "no-such-rev", "--out", str(tmp_path / "x.json")])
    with pytest.raises(SystemExit, match="the run in .* failed"):
        bench_revisions._run(ROOT, dict(spec, budget={"no_such_field": 1}))


def test_bench_revisions_finds_this_revision_bit_identical_to_itself(tmp_path):
    # HEAD checked out beside this tree: the method's code is the same, so are the digests
    out = tmp_path / "revisions.json"
    assert bench_revisions.main(["--baseline", "HEAD", "--budget", "max_generations=2", "--option", "population=6",
                                 "--trials", "2", "--repeats", "1", "--out", str(out)]) == 0
    (entry,) = json.loads(out.read_text())["entries"]
    assert entry["bit_identical"] and entry["speedup"] > 0 and len(entry["seconds"]["baseline"]) == 1
    assert entry["options"] == {"population": 6} and entry["budget"] == {"max_generations": 2}
