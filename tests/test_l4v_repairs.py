"""L4V's repair options (select, heading, no early stop) and the divergence flag: each
option changes only what it names, and the defaults are the released L4V's."""
import math

import pytest
import torch

from paper_artifact.methods import l4v, l4v_loss
from paper_artifact.world.model import WorldConfig, sample_scenarios

from .easy import EASY

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def scen():
    return sample_scenarios(EASY, 3, seed=4)


@pytest.fixture(scope="module")
def last(scen):
    return l4v.solve(scen, EASY, seed=0, max_updates=30)


def test_defaults_are_the_released_options(last):
    cfg = l4v.L4VConfig()
    assert (cfg.heading, cfg.select, cfg.conv_tol, cfg.preact_l2, cfg.head) == ("tanh", "last", 1e-3, 1e-3, 2)
    assert not last.metrics.diverged.any() and (last.metrics.diverged_at == -1).all()
    assert "selected_update" not in last.metrics


def test_select_best_trains_the_same_and_keeps_the_best_training_rollout(scen):
    # a large step makes training non-monotone, so the best rollout is not the last one
    last = l4v.solve(scen, EASY, seed=0, max_updates=30, lr=0.02)
    best = l4v.solve(scen, EASY, seed=0, max_updates=30, lr=0.02, select="best")
    # training is untouched: the same losses and training rollouts, update by update
    assert torch.equal(best.history["loss"], last.history["loss"])
    assert torch.equal(best.history["train_slots"], last.history["train_slots"])
    slots = best.history["train_slots"]
    at = torch.tensor(best.metrics.selected_update.tolist())
    assert torch.equal(slots[torch.arange(3), at], torch.nan_to_num(slots, nan=math.inf).min(1).values)
    # deterministic channel: the kept policy, re-executed, finishes when its training rollout did
    assert best.metrics.completion_slots.tolist() == slots[torch.arange(3), at].tolist()
    assert (best.metrics.completion_slots < last.metrics.completion_slots).any()
    assert (at < 29).any()
    # the kept weights are those the selected update started from, i.e. after `at` updates
    i = int(at.argmin())
    ref = l4v.solve(scen, EASY, seed=0, max_updates=int(at[i]), lr=0.02)
    for a, b in zip(ref.policy.mlp.parameters(), best.policy.mlp.parameters()):
        assert torch.equal(a[i], b[i])


def test_select_best_is_refused_under_a_stochastic_channel():
    w = WorldConfig(num_users=2, area_size=4.0, kappa=0.15, rician_k=6.0)
    with pytest.raises(ValueError, match="select='best' needs a deterministic channel"):
        l4v.solve(sample_scenarios(w, 1, seed=0), w, seed=0, max_updates=2, select="best",
                  train_noise="resample")


def test_vector_heading_has_no_seam():
    seg = l4v_loss._Segment()
    for h in (math.pi - 0.01, -math.pi + 0.01):     # a small turn through the -x direction
        seg.add(torch.ones(1, dtype=torch.bool), torch.zeros(1, 2), torch.ones(1, 1),
                {"heading": torch.tensor([h]), "speed": torch.zeros(1)})
    vec = seg.terms(None, l4v.L4VConfig(heading="vector"), EASY)["smooth"]
    tanh = l4v.L4VConfig(heading_preact_l2=0.0)      # the released difference, unwrapped
    assert float(vec) == pytest.approx(0.02 ** 2, rel=1e-4)
    assert float(seg.terms(None, tanh, EASY)["smooth"]) == pytest.approx((2 * math.pi - 0.02) ** 2, rel=1e-4)
    # the angle of (1 + z_c, z_s) reaches the whole circle continuously
    pol = l4v.L4VPolicy(None, EASY, False, heading="vector")
    out = torch.tensor([[-2.0, 0.0, 1e-3], [-2.0, 0.0, -1e-3], [0.0, 0.0, 0.0]])
    a = pol.act(None, forward=lambda _: out)
    assert a["heading"][0] == pytest.approx(math.pi, abs=1e-2) and a["heading"][1] == pytest.approx(-math.pi, abs=1e-2)
    assert a["heading"][2] == 0.0 and "z" not in a


def test_vector_heading_changes_only_the_heading_head(scen):
    vec = l4v.solve(scen, EASY, seed=0, max_updates=3, heading="vector")
    from paper_artifact.methods.nets import BatchedMLP
    from paper_artifact.world.model import obs_dim
    a = BatchedMLP(3, obs_dim(2), 2, seed=0)
    b = BatchedMLP(3, obs_dim(2), 3, seed=0)
    for k in range(3):                               # the trunk's initial weights are shared
        assert torch.equal(a.weights[k], b.weights[k]) and torch.equal(a.biases[k], b.biases[k])
    assert vec.policy.mlp.weights[-1].shape[-1] == 3 and "z" not in vec.trajectories
    # the tanh pre-activation L2 has nothing to act on under the vector heading
    off = l4v.solve(scen, EASY, seed=0, max_updates=3, heading="vector", heading_preact_l2=0.0)
    assert torch.equal(off.history["loss"], vec.history["loss"])
    # (under the tanh heading it is a term of the loss)
    on = l4v.solve(scen, EASY, seed=0, max_updates=3, heading_preact_l2=0.0)
    assert not torch.equal(on.history["loss"], l4v.solve(scen, EASY, seed=0, max_updates=3).history["loss"])


def test_conv_tol_zero_runs_every_update(scen):
    full = l4v.solve(scen, EASY, seed=0, max_updates=25, conv_tol=0.0)
    assert (full.metrics.updates == 25).all() and (full.metrics.converged_at == -1).all()
    stopped = l4v.solve(scen, EASY, seed=0, max_updates=25, conv_tol=1e9)
    assert (stopped.metrics.updates == 6).all()


def test_a_diverged_scenario_is_stopped_and_flagged(scen, monkeypatch):
    calls = {"n": 0}
    real = l4v.training_loss

    def poisoned(policy, forward, scenarios, world, cfg, xi=None, **kw):
        loss, executed = real(policy, forward, scenarios, world, cfg, xi, **kw)
        calls["n"] += 1
        if calls["n"] == 4:               # update 3: scenario 1's loss (and so its gradient) is NaN
            loss = loss * torch.tensor([1.0, math.nan, 1.0], dtype=loss.dtype)
        return loss, executed

    monkeypatch.setattr(l4v, "training_loss", poisoned)
    sol = l4v.solve(scen, EASY, seed=0, max_updates=10, conv_tol=0.0)
    monkeypatch.undo()
    m = sol.metrics
    assert m.diverged.tolist() == [False, True, False] and m.diverged_at.tolist() == [-1, 3, -1]
    assert m.updates.tolist() == [10, 3, 10]
    assert m.completion_slots.notna().all() and m.avg_rate.notna().all()
    clean = l4v.solve(scen, EASY, seed=0, max_updates=10, conv_tol=0.0)
    assert m.completion_slots[[0, 2]].tolist() == clean.metrics.completion_slots[[0, 2]].tolist()
    # the diverged scenario keeps its last finite weights: those after 3 updates
    three = l4v.solve(scen, EASY, seed=0, max_updates=3, conv_tol=0.0)
    for a, b in zip(sol.policy.mlp.parameters(), three.policy.mlp.parameters()):
        assert torch.equal(a[1], b[1]) and torch.isfinite(a).all()


def test_bad_repair_options_name_the_field():
    with pytest.raises(ValueError, match="L4VConfig.heading must be one of .*'polar'"):
        l4v.L4VConfig(heading="polar")
    with pytest.raises(ValueError, match="L4VConfig.select must be one of .*'first'"):
        l4v.L4VConfig(select="first")
