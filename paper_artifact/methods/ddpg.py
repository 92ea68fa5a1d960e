"""DDPG baseline (paper Sec. VI-B; Silver et al. 2014 / Lillicrap et al. 2016): a
deterministic actor for continuous heading and speed and a Q-critic on (state, action),
trained per scenario on the mission MDP of ``rl.env`` (released reward), one update per
environment step.

One independent agent per scenario (actor, critic, their targets and Adams, replay
memory, noise scale, episode count, stop), all in lockstep (see ``rl.loop``).  Per slot:

    (theta, v) = (pi tanh z_0, v_max sigmoid z_1) of the actor, plus N(0, s^2) noise on
    each, clipped to [-pi, pi] x [0, v_max]; store (s, a, r, s', terminal)
    once the memory holds 64 transitions, on a minibatch of 64:
        critic: MSE(Q(s, a), r + 0.99 (1 - terminal) Q'(s', mu'(s'))), grad norm <= 1, Adam 2e-3
        actor:  -mean Q(s, mu(s)), grad norm <= 1, Adam 1e-3
        targets: p' <- 0.005 p + 0.995 p';  s <- max(0.995 s, 0.01)

Training ends per scenario after ``max_episodes`` episodes or at the released
convergence rule (``rl.loop.StopRule``, needing 10 episodes here).  The final
deterministic actor is executed on the world model for ``world.horizon`` slots and
scored by ``mission_metrics``.

Deviations from the released code
---------------------------------
* Episodes (training and evaluation) are capped at 500 slots, the paper's horizon; the
  released DDPG uses 1000 (``released_cap=True``: see below).
* A move that leaves the area is cut at the boundary and the slot is served at the
  clamped point (released: served outside, then clamped); see ``dqn`` for the reason.
* Replay minibatches are drawn uniformly with replacement (released: without); see ``dqn``.
* Randomness is seeded per scenario (counter-based streams); the released code sets none.
* Choices kept as released: the same noise scale on the heading (radians) and on the
  speed (range 0.2), decayed per update (so it reaches its floor within the first
  episode); the critic sees the raw action ``(theta, v)``; the uncapped sum-rate reward
  (``cap_reward``).

Released-faithful option (off by default; for the attribution study)
--------------------------------------------------------------------
* ``released_cap=True``: the released 1000-slot episodes, in training (``max_slots`` is set
  to 1000) and in execution (the final actor flies 1000 slots).  Scoring does not change:
  ``completion_slots`` and every other shared column are ``mission_metrics`` on the world's
  500-slot horizon, where a mission of 500-999 slots is a capped failure; the column
  ``released_cap_slots`` adds the completion slot within the 1000 slots (1000 if
  unfinished), as the released code scored it.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace

import torch

from paper_artifact.methods.nets import BatchedMLP, RowAdam, clip_grad_norm_per_scenario, keep_rows
from paper_artifact.world.solution import Solution, check_budget
from paper_artifact.world.model import Scenarios, WorldConfig, obs_dim
from paper_artifact.methods.rl.config import RewardStop
from paper_artifact.methods.rl.env import InArea, stack_settings
from paper_artifact.methods.rl.loop import RELEASED_SLOTS, score, train_off_policy
from paper_artifact.methods.spec import Method, validate_config

__all__ = ["DDPGConfig", "DDPGPolicy", "DDPGLearner", "solve", "solve_settings", "soft_update", "noise_after", "q_value"]


@dataclass(frozen=True)
class DDPGConfig(RewardStop):
    """Hyperparameters, in one place (the reward and stop rule: ``rl.config.RewardStop``); defaults
    are the paper's / the released code's."""

    actor_lr: float = 1e-3
    critic_lr: float = 2e-3
    buffer_size: int = 10_000     # FIFO replay memory per scenario
    batch_size: int = 64
    learning_starts: int = 64
    gamma: float = 0.99
    target_tau: float = 0.005     # soft target factor
    noise_start: float = 0.2      # Gaussian exploration std on heading and speed,
    noise_end: float = 0.01       # s <- max(noise_decay * s, noise_end) after every
    noise_decay: float = 0.995    # update (released)
    grad_clip: float = 1.0        # global L2 norm, per scenario, both networks
    max_episodes: int = 2000
    max_slots: int = 500          # episode cap (released: 1000; see deviations)
    released_cap: bool = False    # True: the released 1000-slot episodes (training and execution)

    def __post_init__(self):
        validate_config(self, unit=("gamma", "target_tau", "noise_decay"), may_be_inf=("high_return_after",),
                        positive=("actor_lr", "critic_lr", "buffer_size", "batch_size",
                                  "learning_starts", "grad_clip", "max_episodes", "max_slots",
                                  "conv_window", "conv_patience"))
        if self.released_cap:
            object.__setattr__(self, "max_slots", RELEASED_SLOTS)


class DDPGPolicy:
    """The deterministic actor of a ``BatchedMLP``: heading ``pi tanh z_0``, speed
    ``v_max sigmoid z_1``.  Call it on observations ``[B, 3N+2]`` (or ``[B, M, 3N+2]``)."""

    def __init__(self, actor: BatchedMLP, world: WorldConfig):
        self.mlp, self.world = actor, world

    def action(self, obs: torch.Tensor, net: BatchedMLP | None = None) -> torch.Tensor:
        z = (net or self.mlp)(obs)
        return torch.stack((math.pi * torch.tanh(z[..., 0]), self.world.v_max * torch.sigmoid(z[..., 1])), -1)

    @torch.no_grad()
    def __call__(self, obs: torch.Tensor) -> dict:
        a = self.action(obs)
        return {"speed": a[..., 1], "heading": a[..., 0]}


def noise_after(updates: int, cfg: DDPGConfig) -> float:
    """Closed form of the noise schedule: ``max(noise_start * noise_decay^k, noise_end)``."""
    return max(cfg.noise_start * cfg.noise_decay ** updates, cfg.noise_end)


@torch.no_grad()
def soft_update(target: BatchedMLP, online: BatchedMLP, tau: float) -> None:
    """``p_target <- tau p + (1 - tau) p_target`` for every parameter."""
    torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)


def q_value(critic: BatchedMLP, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """``Q(s, a)`` ``[B, M]`` of the critic on ``cat(s, a)``.  The scalar head is applied
    as a dot product rather than a one-column ``bmm``: with one column, a batch of one
    scenario takes another BLAS path than a larger batch (different rounding), which
    would make a scenario's training depend on whether it runs alone."""
    h = torch.cat((obs, action), -1)
    for W, b in zip(list(critic.weights)[:-1], list(critic.biases)[:-1]):
        h = torch.relu(torch.baddbmm(b.unsqueeze(1), h, W))
    return (h * critic.weights[-1][..., 0].unsqueeze(1)).sum(-1) + critic.biases[-1]


def _step(opt: RowAdam, loss: torch.Tensor, clip: float) -> None:
    # the sum of per-scenario losses: slice i of each gradient is scenario i's own
    g = opt.flat(torch.autograd.grad(loss.sum(), list(opt.net.parameters())))
    clip_grad_norm_per_scenario([g], clip)
    opt.step(g)


class DDPGLearner:
    """The ``B`` DDPG agents of a batch: actors, critics, their targets, one Adam per
    network kind (the agents update in lockstep) and their noise scales.
    ``rl.loop.train_off_policy`` drives it."""

    action_dim, explore_width, explore_normal = 2, 2, True

    def __init__(self, batch: int, world: WorldConfig, cfg: DDPGConfig, *, seed: int, first: int,
                 dtype=torch.float32):
        self.world, self.cfg = world, cfg
        S = obs_dim(world.num_users)
        # released init: Xavier everywhere with zero biases, actor heads U(+-0.01); the
        # critic's weights come from the trial's "method" stream, the actor's from "policy"
        self.actor = BatchedMLP(batch, S, 2, seed=seed, first=first, trunk_bias="zero",
                                head_bias="zero", head_scale=0.01, dtype=dtype)
        self.critic = BatchedMLP(batch, S + 2, 1, seed=seed, first=first, trunk_bias="zero",
                                 head_bias="zero", head_scale=None, dtype=dtype, stream="method")
        self.actor_t, self.critic_t = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        for p in (*self.actor_t.parameters(), *self.critic_t.parameters()):
            p.requires_grad_(False)
        self.actor_opt = RowAdam(self.actor, lr=cfg.actor_lr)
        self.critic_opt = RowAdam(self.critic, lr=cfg.critic_lr)
        self.policy = DDPGPolicy(self.actor, world)
        self.noise = torch.full((batch,), cfg.noise_start, dtype=torch.float64)
        self.updates = torch.zeros(batch, dtype=torch.int64)
        self.low = torch.tensor([-math.pi, 0.0], dtype=dtype)
        self.high = torch.tensor([math.pi, world.v_max], dtype=dtype)

    @property
    def policy_net(self) -> BatchedMLP:
        return self.actor

    @property
    def exploration(self) -> torch.Tensor:
        return self.noise

    def act(self, obs: torch.Tensor, n: torch.Tensor):
        """The actor's (heading, speed) plus ``noise * n`` (``n [B, 2]`` standard normals),
        clipped to ``[-pi, pi] x [0, v_max]``."""
        with torch.no_grad():
            a = self.policy.action(obs)
        a = a + (self.noise.unsqueeze(-1) * n).to(a.dtype)
        a = torch.max(torch.min(a, self.high), self.low)
        return a, a[:, 1], a[:, 0]

    def update(self, batch) -> torch.Tensor:
        """One critic and one actor step on a minibatch per agent, then the soft target
        updates; returns the critic losses ``[B]``."""
        cfg = self.cfg
        s, a, r, s2, done = batch
        with torch.no_grad():
            y = r + cfg.gamma * (1.0 - done) * q_value(self.critic_t, s2, self.policy.action(s2, self.actor_t))
        critic_loss = (q_value(self.critic, s, a) - y).pow(2).mean(-1)
        _step(self.critic_opt, critic_loss, cfg.grad_clip)
        actor_loss = -q_value(self.critic, s, self.policy.action(s)).mean(-1)
        _step(self.actor_opt, actor_loss, cfg.grad_clip)
        soft_update(self.actor_t, self.actor, cfg.target_tau)
        soft_update(self.critic_t, self.critic, cfg.target_tau)
        self.updates += 1
        self.noise = (self.noise * cfg.noise_decay).clamp_(min=cfg.noise_end)
        return critic_loss.detach()

    def keep(self, rows: torch.Tensor) -> None:
        self.actor_opt.keep(rows)
        self.critic_opt.keep(rows)
        keep_rows(rows, nets=(self.actor_t, self.critic_t))
        self.noise, self.updates = self.noise[rows], self.updates[rows]


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0,
          progress: bool = False, checkpoint=None, **budget) -> Solution:
    """Train one DDPG agent per scenario and execute its deterministic actor.

    ``budget`` overrides ``DDPGConfig`` fields (e.g. ``max_episodes``).  Scenario ``i``'s
    result depends only on ``(seed, first + i)`` and its own layout.  ``history`` holds
    per-episode traces: return, slots, mean critic loss, noise scale at the episode's end.
    ``checkpoint``: an ``rl.checkpoint.Checkpoint`` to save to and resume from.
    """
    return solve_settings([(scenarios, world)], seed=seed, first=first, progress=progress,
                          checkpoint=checkpoint, **budget)[0]


def solve_settings(settings, *, seed: int, first: int = 0, progress: bool = False,
                   checkpoint=None, **budget) -> list[Solution]:
    """``solve`` for several settings at once, ``settings`` a list of ``(scenarios, world)``
    blocks of trials numbered from ``first`` whose worlds differ at most in area, noise
    and gain: their agents train in one lockstep vector environment (``rl.env.stack_settings``)
    and each setting's ``Solution`` is exactly the one ``solve`` returns for it alone."""
    check_budget("ddpg", budget, DDPGConfig)
    cfg = replace(DDPGConfig(), **budget)
    scen, world, index = stack_settings(settings, first)
    learner = DDPGLearner(len(scen), world, cfg, seed=seed, first=index, dtype=scen.dtype)
    training = train_off_policy(learner, scen, world, cfg, seed=seed, first=index,
                                progress=progress, desc="ddpg episodes", checkpoint=checkpoint)
    return [score("ddpg", DDPGPolicy(t.final, w), s, w, t, first=first,
                  slots=RELEASED_SLOTS if cfg.released_cap else None)
            for (s, w), t in zip(settings, training.split([len(s) for s, _ in settings]))]


def _execute(artifacts, scenarios, world, rows, **_):
    return InArea(DDPGPolicy(BatchedMLP.from_state(artifacts["policy_state"], rows), world), world)


METHOD = Method(
    name="ddpg", label="DDPG", config=DDPGConfig, solve=solve, solve_settings=solve_settings, execute=_execute,
    role="comparator", trained=True, color="tab:purple", marker="D", fast=False, released_name="ddpg",
    columns=("converged_at", "env_steps", "episodes"),
    budgets={"smoke": {"max_episodes": 2}, "quick": {"max_episodes": 2}}, paper_times=(3506.0, 0.111))
