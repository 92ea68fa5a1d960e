"""Batched L4V: equal to the plain per-scenario implementation, per-scenario stopping,
and the behaviour every method must show on easy scenarios."""
import math

import pytest
import torch

from paper_artifact.methods import get, l4v
from paper_artifact.methods.nets import BatchedMLP, MaskedAdam, clip_grad_norm_per_scenario
from paper_artifact.world.model import WorldConfig, obs_dim, sample_scenarios

torch.set_num_threads(1)
from .easy import EASY, assert_common_guarantees
from .resume import killed_then_resumed


@pytest.fixture(scope="module")
def easy_solution():
    s = sample_scenarios(EASY, 3, seed=11)
    return s, l4v.solve(s, EASY, seed=0, max_updates=60)


def test_solution_shape_and_basic_guarantees(easy_solution):
    s, sol = easy_solution
    m = sol.metrics
    assert_common_guarantees(s, EASY, m)
    assert (m.delivered > 0).all()
    assert sol.trajectories["positions"].shape == (3, EASY.horizon + 1, 2)
    assert sol.history["loss"].shape[0] == 3


def test_same_seed_same_result_and_trial_independence(easy_solution):
    s, sol = easy_solution
    again = l4v.solve(s, EASY, seed=0, max_updates=60)
    assert torch.equal(sol.trajectories["positions"], again.trajectories["positions"])
    # Scenario 1 solved alone (first=1) starts bit-identical to scenario 1 inside the batch
    # (layout, initial weights: they depend on (seed, trial) only) ...
    alone_net = BatchedMLP(1, obs_dim(EASY.num_users), 2, seed=0, first=1)
    batch_net = BatchedMLP(len(s), obs_dim(EASY.num_users), 2, seed=0, first=0)
    for a, b in zip(alone_net.state_dict().values(), batch_net.state_dict().values()):
        assert torch.equal(a[0], b[1])
    assert torch.equal(sample_scenarios(EASY, 1, 0, first=1).users, sample_scenarios(EASY, 3, 0).users[1:2])
    # ... but its float32 training is not bit-identical: elementwise kernels round a value
    # differently depending on where it falls in a vectorised block, i.e. on the batch size,
    # so after some updates the two runs differ in the last bits.  On these easy layouts the
    # missions still agree to the slot (on the paper's default layout 0 at the paper
    # budget they do not: 87 slots in the batch, 88 alone; README, Conventions).
    alone = l4v.solve(s[1], EASY, seed=0, first=1, max_updates=60)
    assert torch.allclose(alone.trajectories["positions"][0], sol.trajectories["positions"][1], atol=1e-5)
    assert alone.metrics.completion_slots[0] == sol.metrics.completion_slots[1]
    other = l4v.solve(s, EASY, seed=1, max_updates=60)
    assert not torch.equal(other.trajectories["positions"], sol.trajectories["positions"])


def test_batched_training_equals_the_plain_single_scenario_loop():
    # float64: the batched solver (stacked weights, taped gradients, per-scenario clipping,
    # masked Adam, early rollout stop) must follow the torch.nn / torch.optim reference.
    w = WorldConfig(num_users=3, area_size=5.0)
    s = sample_scenarios(w, 3, seed=5, dtype=torch.float64)
    sol = l4v.solve(s, w, seed=2, max_updates=12, train_slots=80)
    for i in range(3):
        _, losses = l4v.train_one_eager(s.users[i], s.demand[i], w, seed=2, index=i,
                                        max_updates=12, train_slots=80)
        assert sol.history["loss"][i, :len(losses)].tolist() == pytest.approx(losses, rel=1e-9)


def test_stopped_scenarios_are_frozen():
    s = sample_scenarios(EASY, 2, seed=1)
    # With a huge tolerance every loss change after the first counts as "stable" (the
    # first is compared with L_{-1} = inf), so each scenario stops after exactly
    # 1 + conv_patience updates, with converged_at = 1, the first of the stable updates.
    sol = l4v.solve(s, EASY, seed=0, max_updates=40, conv_tol=1e9)
    assert sol.metrics.updates.tolist() == [6, 6]
    assert sol.metrics.converged_at.tolist() == [1, 1]
    capped = l4v.solve(s, EASY, seed=0, max_updates=6)
    for a, b in zip(sol.policy.mlp.parameters(), capped.policy.mlp.parameters()):
        assert torch.equal(a, b)


def test_masked_adam_matches_adamw_and_leaves_other_rows_alone():
    g = torch.Generator().manual_seed(0)
    p = torch.nn.Parameter(torch.randn(4, 3, 2, generator=g, dtype=torch.float64))
    ref = torch.nn.Parameter(p.detach()[[1, 3]].clone())
    opt = MaskedAdam([p], lr=1e-2, weight_decay=0.01)
    ref_opt = torch.optim.AdamW([ref], lr=1e-2, weight_decay=0.01)
    frozen = p.detach()[[0, 2]].clone()
    for _ in range(5):
        grad = torch.randn(2, 3, 2, generator=g, dtype=torch.float64)
        opt.step([grad], torch.tensor([1, 3]))
        ref.grad = grad.clone()
        ref_opt.step()
    assert torch.allclose(p.detach()[[1, 3]], ref.detach(), atol=1e-12)
    assert torch.equal(p.detach()[[0, 2]], frozen)


def test_per_scenario_clipping():
    grads = [torch.tensor([[3.0, 4.0], [0.3, 0.4]]), torch.tensor([[0.0], [0.0]])]
    norms = clip_grad_norm_per_scenario(grads, 1.0)
    assert norms.tolist() == pytest.approx([5.0, 0.5])
    assert grads[0][0].tolist() == pytest.approx([0.6, 0.8], rel=1e-5)   # clipped to norm 1
    assert grads[0][1].tolist() == pytest.approx([0.3, 0.4])             # untouched


def test_released_initialisation():
    mlp = BatchedMLP(2, 14, 2, seed=0)
    out = mlp(torch.zeros(2, 14))
    # zero input: output = head bias path; heads start near-neutral (|w| <= 0.01)
    assert mlp.weights[-1].abs().max() <= 0.01
    assert mlp.biases[-1].abs().max() <= 1 / math.sqrt(32)
    bound = math.sqrt(6 / (14 + 64))
    assert mlp.weights[0].abs().max() <= bound and mlp.weights[0].abs().max() > 0.9 * bound
    assert out.shape == (2, 2)
    assert not torch.equal(mlp.weights[0][0], mlp.weights[0][1])          # independent networks


def test_allocation_head_and_paper_loss_run():
    w = WorldConfig(num_users=2, area_size=4.0, kappa=0.15, rician_k=6.0)
    s = sample_scenarios(w, 2, seed=0)
    from paper_artifact.world.model import sample_channel_noise
    noise = sample_channel_noise(w, 2, w.horizon, seed=0)
    sol = l4v.solve(s, w, seed=0, max_updates=5, learn_allocation=True, loss="paper", noise=noise,
                    train_noise="fixed")
    alloc = sol.trajectories["alloc"]
    assert alloc.shape == (2, w.horizon, 2)
    assert torch.allclose(alloc.sum(-1), torch.ones(2, w.horizon))
    assert (sol.metrics.completion_slots >= sol.metrics.lower_bound).all()


def test_bad_budget_and_method_names():
    s = sample_scenarios(EASY, 1, seed=0)
    with pytest.raises(ValueError, match="unknown budget keyword.*max_updates"):
        l4v.solve(s, EASY, seed=0, max_update=3)
    with pytest.raises(ValueError, match="unknown loss preset"):
        l4v.solve(s, EASY, seed=0, loss="mine")
    with pytest.raises(ValueError, match="L4VConfig.lr"):
        l4v.solve(s, EASY, seed=0, lr=-1.0)
    with pytest.raises(ValueError, match="unknown method 'ppo'; valid: l4v"):
        get("ppo")


def test_an_interrupted_run_resumes_from_its_checkpoint_with_identical_results(tmp_path):
    """A stochastic-channel shard trains for an hour or more: killed after a save and
    restarted, it goes on from the save and ends with exactly the uninterrupted rows."""
    from paper_artifact.methods.rl.checkpoint import Checkpoint
    world = WorldConfig(num_users=2, area_size=4.0, kappa=0.15, rician_k=6.0, horizon=60)
    sc = sample_scenarios(world, 2, seed=0)
    kw = dict(seed=0, train_noise="resample", eval_rollouts=2, max_updates=6, conv_tol=0.0)
    ref = l4v.solve(sc, world, **kw)
    out, ckpt = killed_then_resumed(l4v, "training_loss", 4, lambda **c: l4v.solve(sc, world, **kw, **c),
                                    tmp_path / "run.ckpt")
    assert ckpt.resumed == 1
    timing = ["train_seconds", "exec_seconds"]
    assert out.metrics.drop(columns=timing).equals(ref.metrics.drop(columns=timing))
    assert torch.equal(out.trajectories["positions"], ref.trajectories["positions"])
    assert all(torch.allclose(out.history[k], ref.history[k], equal_nan=True, rtol=0, atol=0)
               for k in ref.history)
    # a save of another run (here: another budget) is never resumed
    other = Checkpoint(tmp_path / "run.ckpt", every=0)
    with pytest.warns(UserWarning, match="another run"):
        l4v.solve(sc, world, checkpoint=other, **{**kw, "max_updates": 5})
    assert other.resumed == 0


def test_a_rollout_that_half_finishes_in_its_last_training_slot(monkeypatch):
    # Half of 16 rows (>= MIN_DROP) finish in the last slot the training rollout runs: the
    # rollout used to drop them there and then evaluate the empty segment that follows
    # ("stack expects a non-empty TensorList", a paper-profile power_area L4V shard at L = 25).
    # Nothing runs after the last slot, so nothing is dropped: the loss equals the
    # never-compacted rollout's bit for bit.
    from paper_artifact.methods import l4v_loss
    from paper_artifact.methods.nets import Tape
    from paper_artifact.world.scenarios import Scenarios
    w = WorldConfig(num_users=3, area_size=5.0)
    s = sample_scenarios(w, 16, seed=3)
    tiny = torch.full((8, 3), 1.01 * w.done_threshold / 3)     # served within one slot
    s = Scenarios(s.users, torch.cat([tiny, s.demand[8:]]), s.start)
    drops = []
    real = Tape.restrict

    def restrict(self, rows):            # records each drop of finished rows (rows kept)
        if rows is not None:
            drops.append(len(rows))
        real(self, rows)
    monkeypatch.setattr(Tape, "restrict", restrict)

    def loss(slots, compact):
        mlp = BatchedMLP(16, obs_dim(3), 2, seed=0, first=0)
        tape = Tape([W.detach().requires_grad_() for W in mlp.weights],
                    [b.detach().requires_grad_() for b in mlp.biases])
        return l4v_loss.training_loss(l4v.L4VPolicy(mlp, w, learn_allocation=False), tape.forward, s, w,
                                      l4v.L4VConfig(train_slots=slots), compact=compact)
    loss(2, True)
    assert drops == [8]                 # the tiny rows do finish in the first slot: 8 rows kept
    drops.clear()
    last, plain = loss(1, True), loss(1, False)
    assert drops == []                  # ... and when it is the last slot, none is dropped
    assert last[1].tolist() == [1.0] * 16
    assert torch.equal(last[0], plain[0])
