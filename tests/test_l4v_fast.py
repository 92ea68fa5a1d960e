"""L4V's opt-in fast path (``methods.l4v_fast``): the same loss and gradients as the eager
``training_loss`` differentiated by autograd, the same executed missions as
``closed_loop_rollout``, rollouts cut at each scenario's own completion without changing the
objective, and the default path untouched.  No timing here (``benchmarks/bench_l4v_fast.py``)."""
from dataclasses import replace

import pytest
import torch

from paper_artifact.runs import shard
from paper_artifact.methods import get, l4v, l4v_fast
from paper_artifact.methods.nets import BatchedMLP, Tape
from paper_artifact.world.model import (WorldConfig, closed_loop_rollout, fading, obs_dim,
                                        sample_channel_noise, sample_scenarios)

torch.set_num_threads(1)
pytestmark = pytest.mark.skipif(not l4v_fast.available(), reason="the fast path needs a C++ compiler")

FADING = WorldConfig(kappa=1.0, rician_k=8.0)


def _eager(mlp, sc, world, cfg, xi=None, weights=None, compact=True):
    """Loss, executed slots and gradients of the eager path (Tape + autograd)."""
    Ws = [W.detach().clone().requires_grad_() for W in mlp.weights]
    bs = [b.detach().clone().requires_grad_() for b in mlp.biases]
    tape = Tape(Ws, bs)
    policy = l4v.L4VPolicy(mlp, world, cfg.learn_allocation, cfg.heuristic_allocation, cfg.heading)
    loss, executed = l4v.training_loss(policy, tape.forward, sc, world, cfg, xi, compact=compact, weights=weights)
    loss.sum().backward()
    dW, db = tape.grads()
    return loss.detach(), executed, [*dW, *db]


def _fast(mlp, sc, world, cfg, xi=None, weights=None):
    loss, executed, (dW, db) = l4v_fast.rollout_gradient(list(mlp.weights), list(mlp.biases), sc, world, cfg,
                                                         xi, weights)
    return loss, executed, [*dW, *db]


CASES = {
    "released": (WorldConfig(num_users=3, area_size=5.0), dict(train_slots=120), None),
    "paper loss, nu 2.5": (WorldConfig(nu=2.5), dict(train_slots=61, **l4v.LOSS_PRESETS["paper"]), None),
    "energy": (WorldConfig(), dict(train_slots=61, energy_gamma=1e-3), None),
    "fading": (FADING, dict(train_slots=61), None),
    "per-row weights": (WorldConfig(num_users=3, area_size=5.0), dict(train_slots=120),
                        {"smooth_beta": [0.0, 0.01, 0.1, 0.0, 1.0], "energy_gamma": [0.0, 0.0, 1e-3, 1e-4, 0.0]}),
    "vector heading": (WorldConfig(num_users=3, area_size=5.0), dict(train_slots=120, heading="vector"), None),
    "learned allocation, fading": (FADING, dict(train_slots=61, learn_allocation=True), None),
    "allocation rule": (WorldConfig(num_users=3, area_size=5.0), dict(train_slots=120, heuristic_allocation=True),
                        None),
    "everything": (FADING, dict(train_slots=61, heading="vector", learn_allocation=True, energy_gamma=1e-3), None),
}


def _mlp(B, world, cfg, dtype=torch.float64):
    return BatchedMLP(B, obs_dim(world.num_users), cfg.head + (world.num_users if cfg.learn_allocation else 0),
                      seed=1, dtype=dtype)


@pytest.mark.parametrize("case", list(CASES))
def test_loss_and_gradients_equal_autograds_in_float64(case):
    world, budget, weights = CASES[case]
    cfg = replace(l4v.L4VConfig(), **budget)
    sc = sample_scenarios(world, 5, seed=3, dtype=torch.float64)
    mlp = _mlp(5, world, cfg)
    xi = None if world.deterministic_channel else fading(
        sample_channel_noise(world, 5, cfg.train_slots, 0, dtype=torch.float64), world)
    w = None if weights is None else {k: torch.tensor(v, dtype=torch.float64) for k, v in weights.items()}
    loss, executed, grads = _eager(mlp, sc, world, cfg, xi, w)
    floss, fexecuted, fgrads = _fast(mlp, sc, world, cfg, xi, w)
    assert torch.equal(executed, fexecuted)
    assert torch.allclose(floss, loss, rtol=1e-12, atol=0)
    for a, b in zip(fgrads, grads):
        assert (a - b).abs().max() <= 1e-12 * b.abs().max()


def test_float32_agrees_to_rounding():
    world, cfg = WorldConfig(), replace(l4v.L4VConfig(), train_slots=200)
    sc = sample_scenarios(world, 10, seed=0)
    mlp = BatchedMLP(10, obs_dim(world.num_users), 2, seed=0)
    loss, executed, grads = _eager(mlp, sc, world, cfg)
    floss, fexecuted, fgrads = _fast(mlp, sc, world, cfg)
    assert torch.equal(executed, fexecuted)
    assert torch.allclose(floss, loss, rtol=1e-5)
    for a, b in zip(fgrads, grads):
        assert (a - b).abs().max() <= 1e-4 * b.abs().max()


def test_cutting_each_rollout_at_its_own_completion_leaves_the_objective_unchanged():
    # Rows that finish early: the eager rollout that keeps every row to the slowest one's
    # end (compact=False), the eager rollout that drops finished rows (compact=True) and the
    # fast path (each row stops at its own completion) are one objective and one gradient.
    world = WorldConfig(num_users=3, area_size=5.0)
    cfg = replace(l4v.L4VConfig(), train_slots=150)
    sc = sample_scenarios(world, 12, seed=3, dtype=torch.float64)
    mlp = BatchedMLP(12, obs_dim(world.num_users), 2, seed=1, dtype=torch.float64)
    full = _eager(mlp, sc, world, cfg, compact=False)
    dropped = _eager(mlp, sc, world, cfg, compact=True)
    fast = _fast(mlp, sc, world, cfg)
    assert int(full[1].min()) < int(full[1].max())            # some rows did finish early
    for other in (dropped, fast):
        assert torch.equal(other[1], full[1])
        assert torch.allclose(other[0], full[0], rtol=1e-12, atol=0)
        for a, b in zip(other[2], full[2]):
            assert (a - b).abs().max() <= 1e-12 * b.abs().max()


def test_a_scenarios_numbers_do_not_depend_on_its_batch():
    world, cfg = WorldConfig(), replace(l4v.L4VConfig(), train_slots=100)
    sc = sample_scenarios(world, 6, seed=0)
    mlp = BatchedMLP(6, obs_dim(world.num_users), 2, seed=0)
    batch = _fast(mlp, sc, world, cfg)
    rows = torch.tensor([4])
    alone = _fast(mlp.select(rows), sc[rows], world, cfg)
    assert torch.equal(alone[0], batch[0][rows]) and torch.equal(alone[1], batch[1][rows])
    for a, b in zip(alone[2], batch[2]):
        assert torch.equal(a, b[rows])


EXECUTED = {"deterministic": (WorldConfig(), {}), "fading": (FADING, {"train_noise": "resample"}),
            "vector heading": (WorldConfig(), {"heading": "vector"}),
            "learned allocation": (FADING, {"train_noise": "resample", "learn_allocation": True}),
            "allocation rule": (WorldConfig(), {"heuristic_allocation": True})}


@pytest.mark.parametrize("case", list(EXECUTED))
def test_the_executor_is_the_closed_loop_rollout(case):
    world, kw = EXECUTED[case]
    sc = sample_scenarios(world, 6, seed=0, dtype=torch.float64)
    policy = l4v.solve(sc, world, seed=0, max_updates=15, fast=True, **kw).policy
    noise = None if world.deterministic_channel else sample_channel_noise(world, 6, world.horizon, 5,
                                                                          dtype=torch.float64)
    for stop in (True, False):
        with torch.no_grad():
            roll, acts = closed_loop_rollout(policy, sc, world, noise=noise, stop_when_done=stop)
        froll, facts = l4v_fast.execute(policy, sc, world, noise=noise, stop_when_done=stop)
        for a, b in zip(froll, roll):
            assert torch.allclose(a, b, rtol=0, atol=1e-12)
        assert list(facts) == list(acts)
        for k in acts:
            assert torch.allclose(facts[k], acts[k], rtol=0, atol=1e-12)


def test_solve_fast_follows_the_eager_solve_in_float64():
    w = WorldConfig(num_users=3, area_size=5.0)
    s = sample_scenarios(w, 3, seed=5, dtype=torch.float64)
    eager = l4v.solve(s, w, seed=2, max_updates=12, train_slots=80)
    fast = l4v.solve(s, w, seed=2, max_updates=12, train_slots=80, fast=True)
    assert torch.allclose(fast.history["loss"], eager.history["loss"], rtol=1e-9, equal_nan=True)
    assert torch.equal(fast.history["train_slots"], eager.history["train_slots"])
    assert fast.metrics.completion_slots.tolist() == eager.metrics.completion_slots.tolist()


def test_the_default_path_does_not_use_the_fast_one(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("the default path called the fast kernel")
    monkeypatch.setattr(l4v_fast, "rollout_gradient", refuse)
    monkeypatch.setattr(l4v_fast, "execute", refuse)
    assert l4v.L4VConfig().fast is False
    s = sample_scenarios(WorldConfig(), 2, seed=0)
    l4v.solve(s, WorldConfig(), seed=0, max_updates=2, train_slots=20)


def test_a_stacked_world_is_refused_by_name():
    from paper_artifact.world.model import RowWorld
    with pytest.raises(ValueError, match="RowWorld"):
        l4v_fast.check(l4v.L4VConfig(fast=True), RowWorld([WorldConfig(), WorldConfig(area_size=5.0)]))


def test_the_fast_option_is_in_the_shard_key_only_when_asked_for(monkeypatch):
    from paper_artifact.runs import experiments as E
    exp = E.get_experiment("attribution")
    monkeypatch.delenv(shard.FAST_ENV, raising=False)
    plain = [s for s in E.shards(exp, "paper") if s.method == "l4v"]
    assert all("fast" not in s.budget for s in plain)
    monkeypatch.setenv(shard.FAST_ENV, "1")
    fast = [s for s in E.shards(exp, "paper") if s.method == "l4v"]
    assert len(plain) == len(fast)
    for a, b in zip(plain, fast):
        assert b.budget == {**a.budget, "fast": True} and b.key != a.key
    assert get("l4v").fast_budget({"heading": "vector"}) == {"fast": True}


def test_select_best_and_divergence_on_the_fast_path():
    w = WorldConfig(num_users=3, area_size=5.0)
    s = sample_scenarios(w, 3, seed=5, dtype=torch.float64)
    eager = l4v.solve(s, w, seed=2, max_updates=10, train_slots=80, select="best")
    fast = l4v.solve(s, w, seed=2, max_updates=10, train_slots=80, select="best", fast=True)
    assert fast.metrics.selected_update.tolist() == eager.metrics.selected_update.tolist()
    for a, b in zip(fast.policy.mlp.parameters(), eager.policy.mlp.parameters()):
        assert torch.allclose(a, b, rtol=1e-9, atol=1e-12)
    # a row whose rollout is not finite is stopped at that update and keeps its weights
    init = BatchedMLP(3, obs_dim(3), 2, seed=2, dtype=torch.float64).state_dict()
    init["biases.3"][1, 0] = float("nan")
    sol = l4v.solve(s, w, seed=2, max_updates=5, train_slots=80, fast=True, init=init)
    assert sol.metrics.diverged.tolist() == [False, True, False]
    assert sol.metrics.diverged_at.tolist() == [-1, 0, -1]
    assert torch.equal(sol.policy.mlp.biases[3][1].isnan(), torch.tensor([True, False]))
    assert sol.metrics.updates.tolist() == [5, 0, 5]


def test_an_interrupted_fast_run_resumes_with_identical_results(tmp_path):
    from .resume import killed_then_resumed
    world = WorldConfig(num_users=2, area_size=4.0, kappa=0.15, rician_k=6.0, horizon=60)
    sc = sample_scenarios(world, 2, seed=0)
    kw = dict(seed=0, train_noise="resample", eval_rollouts=2, max_updates=6, conv_tol=0.0, fast=True)
    ref = l4v.solve(sc, world, **kw)
    out, ckpt = killed_then_resumed(l4v_fast.Trainer, "step", 4, lambda **c: l4v.solve(sc, world, **kw, **c),
                                    tmp_path / "run.ckpt")
    assert ckpt.resumed == 1
    timing = ["train_seconds", "exec_seconds"]
    assert out.metrics.drop(columns=timing).equals(ref.metrics.drop(columns=timing))
    assert torch.equal(out.trajectories["positions"], ref.trajectories["positions"])
    for k in ref.history:
        assert torch.equal(out.history[k].nan_to_num(-1), ref.history[k].nan_to_num(-1))


def test_the_fast_paths_benchmarks_run_and_their_arms_agree(tmp_path):
    import importlib.util
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "benchmarks"
    mods = {}
    for name in ("bench_l4v_fast", "bench_l4v_equivalence"):
        spec = importlib.util.spec_from_file_location(name, root / f"{name}.py")
        mods[name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mods[name])
    rows, _ = mods["bench_l4v_fast"].per_slot([2], 1, with_compile=False)
    assert rows[0]["agreement_float32"]["fast"]["grad_rel"] < 1e-4
    assert rows[0]["slot_rows"]["fast"] <= rows[0]["slot_rows"]["eager"]
    res = mods["bench_l4v_equivalence"].run_setting("default", 2, 2, 2)
    assert res["layouts"] == 2 and len(res["completion_fast"]) == 2
