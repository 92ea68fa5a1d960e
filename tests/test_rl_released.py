"""The released-faithful options of A2C and DDPG (off by default) each change only what they
name, and scoring stays ``mission_metrics`` on the world's horizon: the released 1000-slot
cap adds its own column beside the shared ones."""
import math

import pandas as pd
import pytest
import torch

from paper_artifact.methods import a2c, ddpg
from paper_artifact.methods.rl.loop import RELEASED_SLOTS, Training, score
from paper_artifact.methods.nets import BatchedMLP
from paper_artifact.world.model import Scenarios, WorldConfig

torch.set_num_threads(1)
# a weak channel: a mission takes hundreds of slots, so 500-slot episodes are truncated
SLOW = WorldConfig(num_users=1, area_size=10.0, eta=0.01)
SLOW_SCENARIOS = Scenarios.from_arrays([[[4.5, 0.0]]], [[3.0]])
SHARED = ["completion_slots", "success", "lower_bound", "delivered", "avg_rate", "energy", "path_length",
          "max_step", "updates", "episodes", "env_steps", "converged_at"]


def test_the_released_cap_executes_1000_slots_and_scores_the_horizon_beside_it():
    # fly slowly east to the user (about 600 slots), then hover: done after the 500-slot
    # horizon, within the released 1000
    def creep(obs):
        return {"speed": torch.where(obs[:, 0] < 4.5, 0.0075, 0.0), "heading": torch.zeros(len(obs))}
    one = torch.zeros(1, dtype=torch.int64)
    training = Training(final=None, updates=one, env_steps=one, episodes=one, converged_at=one - 1,
                        history={}, train_seconds=0.0)
    plain = score("x", creep, SLOW_SCENARIOS, SLOW, training, first=0)
    capped = score("x", creep, SLOW_SCENARIOS, SLOW, training, first=0, slots=RELEASED_SLOTS)
    assert plain.metrics.completion_slots.item() == SLOW.horizon and not plain.metrics.success.item()
    assert SLOW.horizon < capped.metrics.released_cap_slots.item() < RELEASED_SLOTS
    pd.testing.assert_frame_equal(capped.metrics[SHARED], plain.metrics[SHARED])   # scoring unchanged
    assert set(capped.metrics.columns) - set(plain.metrics.columns) == {"released_cap_slots"}
    assert capped.trajectories["positions"].shape[1] == RELEASED_SLOTS + 1
    assert torch.equal(capped.trajectories["positions"][:, :SLOW.horizon + 1], plain.trajectories["positions"])


@pytest.mark.parametrize("module, budget", [(a2c, dict(max_episodes=1)),
                                            (ddpg, dict(max_episodes=1, learning_starts=5000))])  # no update: cheap
def test_released_cap_is_the_1000_slot_episode_and_nothing_else(module, budget):
    cfg = module.A2CConfig if module is a2c else module.DDPGConfig
    assert cfg().released_cap is False and cfg(released_cap=True).max_slots == RELEASED_SLOTS
    capped = module.solve(SLOW_SCENARIOS, SLOW, seed=0, released_cap=True, **budget)
    plain = module.solve(SLOW_SCENARIOS, SLOW, seed=0, **budget)
    long = module.solve(SLOW_SCENARIOS, SLOW, seed=0, max_slots=RELEASED_SLOTS, **budget)
    assert plain.history["episode_slots"].max() == 500 and capped.history["episode_slots"].max() == 1000
    # training: exactly 1000-slot episodes; the executed policy: 1000 slots, the first 500 as scored
    for k in capped.history:
        torch.testing.assert_close(capped.history[k], long.history[k], rtol=0, atol=0, equal_nan=True)
    for a, b in zip(capped.policy.mlp.parameters(), long.policy.mlp.parameters()):
        assert torch.equal(a, b)
    pd.testing.assert_frame_equal(capped.metrics[SHARED], long.metrics[SHARED])
    assert set(capped.metrics.columns) - set(long.metrics.columns) == {"released_cap_slots"}
    assert (capped.metrics.released_cap_slots >= capped.metrics.completion_slots).all()
    T = SLOW.horizon + 1
    assert torch.equal(capped.trajectories["positions"][:, :T], long.trajectories["positions"])


def test_released_entropy_changes_only_the_entropy_term():
    net = BatchedMLP(2, 8, 9, seed=0)
    g = torch.Generator().manual_seed(1)
    obs, act = torch.randn(2, 7, 8, generator=g), torch.randint(0, 8, (2, 7), generator=g)
    rewards = torch.rand(2, 7, generator=g)
    live = torch.tensor([[True] * 7, [True] * 4 + [False] * 3])
    _, (actor, critic, ent) = a2c.episode_loss(net, obs, act, rewards, live, a2c.A2CConfig())
    _, (actor_r, critic_r, ent_r) = a2c.episode_loss(net, obs, act, rewards, live, a2c.A2CConfig(released_entropy=True))
    assert torch.equal(actor, actor_r) and torch.equal(critic, critic_r) and not torch.equal(ent, ent_r)


def test_sampled_evaluation_is_the_released_default_and_greedy_changes_only_the_execution():
    assert a2c.A2CConfig().eval_greedy is False                  # as released: the policy samples
    s = Scenarios.from_arrays([[[1.0, 1.0], [-1.5, 0.5]]], [[2.0, 2.5]])
    w = WorldConfig(num_users=2, area_size=4.0)
    sampled = a2c.solve(s, w, seed=0, max_episodes=3)
    greedy = a2c.solve(s, w, seed=0, max_episodes=3, eval_greedy=True)
    for k in sampled.history:
        torch.testing.assert_close(sampled.history[k], greedy.history[k], rtol=0, atol=0, equal_nan=True)
    for a, b in zip(sampled.policy.mlp.parameters(), greedy.policy.mlp.parameters()):
        assert torch.equal(a, b)                                 # the same training
    headings = [set(sol.trajectories["heading"][0, :20].tolist()) for sol in (sampled, greedy)]
    assert len(headings[1]) <= len(headings[0]) and not math.isnan(greedy.metrics.completion_slots.item())
