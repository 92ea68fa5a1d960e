"""DQN baseline (paper Sec. VI-B; Mnih et al. 2015): a Q-network over 256 headings at
fixed speed ``v_max``, trained per scenario by epsilon-greedy interaction with the
mission MDP of ``rl.env`` (released reward), one update per environment step.

One independent agent per scenario (Q-network, target network, Adam, replay memory,
epsilon, episode count, stop), all stepping in lockstep (see ``rl.loop``).  Per slot:

    a  = argmax_k Q(s, k) with probability 1 - eps, else uniform over the 256 headings
    s' = env.step(v_max, 2 pi a / 256); store (s, a, r, s', terminal)
    once the memory holds 64 transitions:  y = r + 0.99 (1 - terminal) max_k Q_target(s', k)
        Huber(Q(s, a), y) over a minibatch of 64, gradient clipped elementwise to [-1, 1],
        one Adam step; eps <- 0.995 eps while eps > 0.01; every 10th update Q_target <- Q

Training ends per scenario after ``max_episodes`` episodes or at the released
convergence rule (``rl.loop.StopRule``).  The final greedy policy is executed on the
world model for ``world.horizon`` slots and scored by ``mission_metrics``.

Deviations from the released code
---------------------------------
* The shared world model (``world.step``): the channel and the post-move slot convention
  are the released ones, so nothing changes there.
* A move that leaves the area is cut at the boundary and the slot is *served at the
  clamped point*; the released code serves it at the unclamped point outside the area
  and clamps afterwards.  Reason: the scored trajectory must be the one that was served
  (positions, backlog and the ``v_max`` bound consistent on the world model); the
  projection onto the square, which contains every user, never lowers any user's rate,
  so the change can only help the baseline.  The -5 penalty is kept.
* Replay minibatches are drawn uniformly *with* replacement (as Stable-Baselines3 /
  CleanRL do) instead of without: then a minibatch of every scenario is one batched
  gather from its own random stream.  Each draw has the same uniform distribution;
  only repeats within a batch differ (about 0.2 repeated pairs per batch of 64 from a
  full memory of 10 000, more while the memory is filling).
* Randomness is seeded per scenario (counter-based streams); the released code sets no
  seed at all.
* Not a deviation, a choice kept: the reward is the released one, ``10 tau sum_i R_i``
  over *all* users, not capped at the remaining demand (``cap_reward=True`` caps it);
  the shaping is part of what the baseline is, and the paper's numbers come from it.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F

from paper_artifact.methods.nets import BatchedMLP, RowAdam, keep_rows, store_rows
from paper_artifact.world.solution import Solution, check_budget
from paper_artifact.world.model import Scenarios, WorldConfig, obs_dim
from paper_artifact.methods.rl.config import RewardStop
from paper_artifact.methods.rl.env import InArea, stack_settings
from paper_artifact.methods.rl.loop import score, train_off_policy
from paper_artifact.methods.spec import Method, check_outputs, validate_config

__all__ = ["DQNConfig", "DQNPolicy", "DQNLearner", "epsilon_after", "solve", "solve_settings"]


@dataclass(frozen=True)
class DQNConfig(RewardStop):
    """Hyperparameters, in one place (the reward and stop rule: ``rl.config.RewardStop``); defaults
    are the paper's / the released code's."""

    num_headings: int = 256       # discrete headings k 2 pi / 256 at speed v_max
    lr: float = 1e-3              # Adam
    buffer_size: int = 10_000     # FIFO replay memory per scenario
    batch_size: int = 64
    learning_starts: int = 64     # first update once the memory holds a batch
    gamma: float = 0.99
    eps_start: float = 1.0        # epsilon-greedy: eps <- eps_decay * eps after every
    eps_end: float = 0.01         # update while eps > eps_end (released: per update,
    eps_decay: float = 0.995      # so exploration is over within ~2 episodes)
    target_period: int = 10       # hard target copy every this many updates
    grad_value_clip: float = 1.0  # elementwise clip (released: value, not norm)
    max_episodes: int = 2000
    max_slots: int = 500          # training episode cap (evaluation: world.horizon)
    conv_min_episodes: int = 5    # released: the rule applies from the 5th episode

    def __post_init__(self):
        validate_config(self, unit=("gamma", "eps_start", "eps_end", "eps_decay"),
                        positive=("num_headings", "lr", "buffer_size", "batch_size", "learning_starts",
                                  "target_period", "grad_value_clip", "max_episodes", "max_slots",
                                  "conv_window", "conv_patience"), may_be_inf=("high_return_after",))


class DQNPolicy:
    """The greedy policy of ``BatchedMLP`` Q-networks: heading ``2 pi argmax_k Q / K`` at
    ``v_max``.  Call it on observations ``[B, 3N+2]``; wrap in ``InArea`` to execute."""

    def __init__(self, qnet: BatchedMLP, world: WorldConfig, num_headings: int):
        self.mlp, self.world, self.num_headings = qnet, world, num_headings

    def heading(self, k: torch.Tensor, dtype) -> torch.Tensor:
        return k.to(dtype) * (2 * math.pi / self.num_headings)

    @torch.no_grad()
    def __call__(self, obs: torch.Tensor) -> dict:
        k = self.mlp(obs).argmax(-1)
        return {"speed": torch.full_like(obs[..., 0], self.world.v_max), "heading": self.heading(k, obs.dtype)}


def epsilon_after(updates: int, cfg: DQNConfig) -> float:
    """Closed form of the schedule: ``eps_start * eps_decay^k`` until it first drops to
    ``eps_end`` or below, constant afterwards."""
    eps = cfg.eps_start
    k_stop = 0 if eps <= cfg.eps_end else math.ceil(math.log(cfg.eps_end / eps) / math.log(cfg.eps_decay))
    return eps * cfg.eps_decay ** min(updates, k_stop)


class DQNLearner:
    """The ``B`` DQN agents of a batch: Q-networks, target networks, one Adam (the agents
    update in lockstep) and their epsilons.  ``rl.loop.train_off_policy`` drives it."""

    action_dim, explore_width, explore_normal = 1, 2, False

    def __init__(self, batch: int, world: WorldConfig, cfg: DQNConfig, *, seed: int, first: int,
                 dtype=torch.float32):
        self.world, self.cfg = world, cfg
        # released init: PyTorch's nn.Linear default everywhere
        self.qnet = BatchedMLP(batch, obs_dim(world.num_users), cfg.num_headings, seed=seed,
                               first=first, init="torch", dtype=dtype)
        self.target = copy.deepcopy(self.qnet)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.opt = RowAdam(self.qnet, lr=cfg.lr)
        self.policy = DQNPolicy(self.qnet, world, cfg.num_headings)
        self.eps = torch.full((batch,), cfg.eps_start, dtype=torch.float64)
        self.updates = torch.zeros(batch, dtype=torch.int64)

    @property
    def policy_net(self) -> BatchedMLP:
        return self.qnet

    @property
    def exploration(self) -> torch.Tensor:
        return self.eps

    def act(self, obs: torch.Tensor, u: torch.Tensor):
        """Epsilon-greedy from the uniforms ``u [B, 2]`` (explore test, random heading)."""
        K = self.cfg.num_headings
        with torch.no_grad():
            greedy = self.qnet(obs).argmax(-1)
        k = torch.where(u[:, 0] < self.eps, (u[:, 1] * K).long().clamp_(max=K - 1), greedy)
        return k, torch.full_like(obs[:, 0], self.world.v_max), self.policy.heading(k, obs.dtype)

    def update(self, batch) -> torch.Tensor:
        """One DQN step on a minibatch ``[B, 64, ...]`` per agent; returns the losses ``[B]``."""
        cfg = self.cfg
        s, a, r, s2, done = batch
        with torch.no_grad():
            y = r + cfg.gamma * (1.0 - done) * self.target(s2).amax(-1)
        q = self.qnet(s).gather(-1, a.long()).squeeze(-1)
        loss = F.smooth_l1_loss(q, y, reduction="none").mean(-1)      # per scenario
        # the sum of per-scenario losses: slice i of each gradient is scenario i's own
        g = self.opt.flat(torch.autograd.grad(loss.sum(), list(self.qnet.parameters())))
        self.opt.step(g.clamp_(-cfg.grad_value_clip, cfg.grad_value_clip))
        self.updates += 1
        self.eps = torch.where(self.eps > cfg.eps_end, self.eps * cfg.eps_decay, self.eps)
        due = self.updates % cfg.target_period == 0
        if bool(due.any()):
            store_rows(self.target, self.qnet, due, due)
        return loss.detach()

    def keep(self, rows: torch.Tensor) -> None:
        self.opt.keep(rows)
        keep_rows(rows, nets=(self.target,))
        self.eps, self.updates = self.eps[rows], self.updates[rows]


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0,
          progress: bool = False, checkpoint=None, **budget) -> Solution:
    """Train one DQN agent per scenario and execute its greedy policy.

    ``budget`` overrides ``DQNConfig`` fields (e.g. ``max_episodes``).  Scenario ``i``'s
    result depends only on ``(seed, first + i)`` and its own layout.  ``history`` holds
    per-episode traces: return, slots, mean update loss, epsilon at the episode's end.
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
    check_budget("dqn", budget, DQNConfig)
    cfg = replace(DQNConfig(), **budget)
    scen, world, index = stack_settings(settings, first)
    learner = DQNLearner(len(scen), world, cfg, seed=seed, first=index, dtype=scen.dtype)
    training = train_off_policy(learner, scen, world, cfg, seed=seed, first=index,
                                progress=progress, desc="dqn episodes", checkpoint=checkpoint)
    return [score("dqn", DQNPolicy(t.final, w, cfg.num_headings), s, w, t, first=first)
            for (s, w), t in zip(settings, training.split([len(s) for s, _ in settings]))]


def _execute(artifacts, scenarios, world, rows, *, budget=None, **_):
    cfg = replace(DQNConfig(), **(budget or {}))
    net = BatchedMLP.from_state(artifacts["policy_state"], rows)
    check_outputs("dqn", net, cfg.num_headings)
    return InArea(DQNPolicy(net, world, cfg.num_headings), world)


METHOD = Method(
    name="dqn", label="DQN", config=DQNConfig, solve=solve, solve_settings=solve_settings, execute=_execute,
    role="comparator", trained=True, color="tab:green", marker="^", fast=False, released_name="dqn",
    columns=("converged_at", "env_steps", "episodes"),
    budgets={"smoke": {"max_episodes": 2}, "quick": {"max_episodes": 2}}, paper_times=(887.0, 0.118))
