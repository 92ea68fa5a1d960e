"""A2C baseline (paper Sec. VI-B): a categorical policy over 8 headings at fixed speed
``v_max`` and a state-value critic on one shared 64-64-32 trunk, trained per scenario on
the mission MDP of ``rl.env`` (released reward) with one update per whole episode.

One independent agent per scenario, all in lockstep (see ``rl.loop``).  Per update every
still-training scenario samples one episode from its start (until success or
``max_slots``); then, with whole-episode Monte-Carlo returns ``G_t`` (gamma = 0.99, no
bootstrap at the cap, as released) and advantages ``A_t = G_t - V(s_t)`` (detached,
not normalised):

    loss = -mean_t log pi(a_t|s_t) A_t + 0.5 mean_t (V(s_t) - G_t)^2 - 0.01 mean_t H(pi(.|s_t))

per scenario, gradient norm clipped to 1 per scenario, one Adam step.  The episode is
collected without a graph and the network is re-applied to the stacked episode once (the
same loss and gradient: the weights do not change during an episode).

Training ends after ``max_episodes`` updates or at the released convergence rule
(``rl.loop.StopRule``, needing 10 episodes here).  The final policy is executed on the
world model for ``world.horizon`` slots, *sampling* its actions (released), and scored
by ``mission_metrics``.

Deviations from the released code
---------------------------------
* Episodes (training and evaluation) are capped at 500 slots, the paper's horizon; the
  released A2C uses 1000, so that its missions of 500-999 slots count as successes there
  but as capped failures under the paper's rule (``released_cap=True``: see below).
* The entropy bonus is the entropy of the policy distribution, ``-sum_k pi_k log pi_k``;
  the released term is ``-pi(a_t) log pi(a_t)`` of the sampled action only, which is not
  an entropy (it does not even push towards uniform).  ``released_entropy=True``
  reproduces it.
* A move that leaves the area is cut at the boundary and the slot is served at the
  clamped point (released: served outside, then clamped); see ``dqn`` for the reason.
* Randomness is seeded per scenario (counter-based streams); the released code sets none.
* Choices kept: evaluation *samples* from the policy, as released (``eval_greedy=True``
  takes the argmax instead): the agent was trained as a stochastic policy, and the greedy
  policy of an 8-heading categorical in a deterministic world can lock into a cycle that
  sampling escapes.  The reward is the released uncapped sum-rate (``cap_reward``).

Released-faithful options (off by default; for the attribution study)
---------------------------------------------------------------------
* ``released_cap=True``: the released 1000-slot episodes, in training (``max_slots`` is set
  to 1000) and in execution (the final policy flies 1000 slots).  Scoring does not change:
  ``completion_slots`` and every other shared column are ``mission_metrics`` on the world's
  500-slot horizon, where a mission of 500-999 slots is a capped failure; the column
  ``released_cap_slots`` adds the completion slot within the 1000 slots (1000 if
  unfinished), as the released code scored it.
* ``released_entropy=True``: the released entropy bonus, ``-pi(a_t) log pi(a_t)`` of the
  sampled action (it changes only the entropy term of the loss).
* The released sampled evaluation needs no option: it is the default (``eval_greedy=False``).
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F

from paper_artifact.methods.nets import (BatchedMLP, RowAdam, clip_grad_norm_per_scenario, keep_rows,
                                         store_rows)
from paper_artifact.world.solution import Solution, check_budget
from paper_artifact.world.model import Scenarios, WorldConfig, obs_dim
from paper_artifact.methods.rl.config import RewardStop
from paper_artifact.methods.rl.env import InArea, MissionMDP, observation, reset, step
from paper_artifact.methods.rl.loop import RELEASED_SLOTS, Training, make_rule, score
from paper_artifact.methods.rl.replay import ScenarioStreams
from paper_artifact.methods.spec import Method, check_outputs, validate_config

__all__ = ["A2CConfig", "A2CPolicy", "episode_loss", "discounted_returns", "solve"]


@dataclass(frozen=True)
class A2CConfig(RewardStop):
    """Hyperparameters, in one place (the reward and stop rule: ``rl.config.RewardStop``); defaults
    are the paper's / the released code's."""

    num_headings: int = 8          # headings k pi / 4 at speed v_max
    lr: float = 1e-3               # Adam
    gamma: float = 0.99
    entropy_coef: float = 0.01
    value_coef: float = 0.5
    grad_clip: float = 1.0         # global L2 norm, per scenario
    max_episodes: int = 1000       # = updates (one per episode)
    max_slots: int = 500           # episode cap (released: 1000; see deviations)
    released_entropy: bool = False  # True: the released -pi(a) log pi(a) of the sampled action
    released_cap: bool = False     # True: the released 1000-slot episodes (training and execution)
    eval_greedy: bool = False      # False: evaluation samples, as released

    def __post_init__(self):
        validate_config(self, unit=("gamma",), may_be_inf=("high_return_after",),
                        positive=("num_headings", "lr", "grad_clip", "max_episodes", "max_slots",
                                  "conv_window", "conv_patience"))
        if self.released_cap:
            object.__setattr__(self, "max_slots", RELEASED_SLOTS)


class A2CPolicy:
    """The categorical heading policy of an actor-critic ``BatchedMLP`` (outputs: ``K``
    logits, then the value).  Samples with per-scenario uniforms from ``stream`` (a
    ``ScenarioStreams`` of width 1), or takes the argmax when ``stream`` is None."""

    def __init__(self, net: BatchedMLP, world: WorldConfig, num_headings: int, stream=None):
        self.mlp, self.world, self.num_headings, self.stream = net, world, num_headings, stream

    def heading(self, k: torch.Tensor, dtype) -> torch.Tensor:
        return k.to(dtype) * (2 * math.pi / self.num_headings)

    def sample(self, logits: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        # inverse CDF: the first k with u < P(a <= k)
        cdf = torch.softmax(logits, -1).cumsum(-1)
        return (cdf < u).sum(-1).clamp_(max=self.num_headings - 1)

    @torch.no_grad()
    def __call__(self, obs: torch.Tensor) -> dict:
        logits = self.mlp(obs)[..., :self.num_headings]
        k = logits.argmax(-1) if self.stream is None else self.sample(logits, self.stream.next())
        return {"speed": torch.full_like(obs[..., 0], self.world.v_max), "heading": self.heading(k, obs.dtype)}


def discounted_returns(rewards: torch.Tensor, gamma: float) -> torch.Tensor:
    """``G_t = sum_{s >= t} gamma^(s-t) r_s`` along the last axis (``[B, T]``), by the
    backward recursion (rewards after a row's end must already be zero)."""
    G = torch.zeros_like(rewards)
    acc = torch.zeros_like(rewards[..., 0])
    for t in range(rewards.shape[-1] - 1, -1, -1):
        acc = rewards[..., t] + gamma * acc
        G[..., t] = acc
    return G


def episode_loss(net: BatchedMLP, obs, actions, rewards, live, cfg: A2CConfig):
    """Per-scenario A2C loss of one episode each: ``obs [B,T,3N+2]``, ``actions [B,T]``,
    ``rewards [B,T]``, ``live [B,T]`` (the slots each scenario executed).  Returns the loss
    ``[B]`` and its three terms."""
    K = cfg.num_headings
    m = live.to(obs.dtype)
    n = m.sum(1).clamp(min=1)
    out = net(obs)
    logp_all = torch.log_softmax(out[..., :K], -1)
    value = out[..., K]
    logp = logp_all.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    G = discounted_returns(rewards * m, cfg.gamma)
    advantage = (G - value).detach()
    if cfg.released_entropy:
        entropy = -logp.exp() * logp
    else:
        entropy = -(logp_all.exp() * logp_all).sum(-1)
    actor = -(m * logp * advantage).sum(1) / n
    critic = (m * (value - G) ** 2).sum(1) / n
    entropy = (m * entropy).sum(1) / n
    return actor + cfg.value_coef * critic - cfg.entropy_coef * entropy, (actor, critic, entropy)


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0,
          progress: bool = False, **budget) -> Solution:
    """Train one A2C agent per scenario and execute its policy.

    ``budget`` overrides ``A2CConfig`` fields (e.g. ``max_episodes``).  Scenario ``i``'s
    result depends only on ``(seed, first + i)`` and its own layout.  ``history`` holds
    per-episode traces: return, slots, loss and its actor / critic / entropy terms.
    """
    check_budget("a2c", budget, A2CConfig)
    scenarios.check_world(world)
    cfg = replace(A2CConfig(), **budget)
    B, N, dtype = len(scenarios), world.num_users, scenarios.dtype
    K, T = cfg.num_headings, cfg.max_slots

    # released init: Xavier trunk, zero biases, both heads U(+-0.01) with zero bias
    net = BatchedMLP(B, obs_dim(N), K + 1, seed=seed, first=first, trunk_bias="zero",
                     head_bias="zero", head_scale=0.01, dtype=dtype)
    final = copy.deepcopy(net)              # each scenario's network once it has stopped
    opt = RowAdam(net, lr=cfg.lr)
    policy = A2CPolicy(net, world, K)
    mdp = MissionMDP.of(scenarios, world, cfg)
    explore = ScenarioStreams(seed, first, B, 1, "explore", block=T, dtype=dtype)
    rule = make_rule(B, cfg)

    rows = torch.arange(B)                  # working row -> scenario
    out_episodes = torch.zeros(B, dtype=torch.int64)
    out_converged = torch.full((B,), -1, dtype=torch.int64)
    env_steps = torch.zeros(B, dtype=torch.int64)
    history = {k: torch.full((B, cfg.max_episodes), math.nan, dtype=torch.float64)
               for k in ("return", "episode_slots", "loss", "actor", "critic", "entropy")}

    bar = _progress(cfg.max_episodes, progress)
    t0 = time.perf_counter()
    for e in range(cfg.max_episodes):
        # --- one sampled episode per scenario, without a graph -------------------------
        env = reset(mdp)
        explore.restart()   # one block of T uniforms per episode: draws never depend on other rows
        live = torch.ones(len(rows), dtype=torch.bool)
        obs_l, act_l, rew_l, live_l = [], [], [], []
        obs = observation(env)
        for t in range(T):
            with torch.no_grad():
                k = policy.sample(net(obs)[:, :K], explore.next())
            env, next_obs, reward, terminated, truncated = step(
                mdp, env, torch.full_like(obs[:, 0], world.v_max), policy.heading(k, dtype))
            obs_l.append(obs), act_l.append(k), rew_l.append(reward), live_l.append(live)
            live = live & ~terminated        # a finished row keeps stepping, masked out
            obs = next_obs
            if not bool(live.any()):
                break
        # Padded to the cap: the reductions over slots then have the same length whatever
        # the other scenarios did, so a scenario's update is bit-identical alone or batched.
        pad = T - len(obs_l)
        obs_t = F.pad(torch.stack(obs_l, 1), (0, 0, 0, pad))
        act_t = F.pad(torch.stack(act_l, 1), (0, pad))
        rew_t = F.pad(torch.stack(rew_l, 1), (0, pad))
        live_t = F.pad(torch.stack(live_l, 1), (0, pad))
        returns = (rew_t.double() * live_t).sum(1)
        slots = live_t.sum(1)

        # --- one update per episode ------------------------------------------------------
        loss, terms = episode_loss(net, obs_t, act_t, rew_t, live_t, cfg)
        g = opt.flat(torch.autograd.grad(loss.sum(), list(net.parameters())))
        clip_grad_norm_per_scenario([g], cfg.grad_clip)      # per scenario
        opt.step(g)

        env_steps[rows] += slots
        history["return"][rows, e] = returns
        history["episode_slots"][rows, e] = slots.double()
        history["loss"][rows, e] = loss.detach().double()
        for name, v in zip(("actor", "critic", "entropy"), terms):
            history[name][rows, e] = v.detach().double()
        stop = rule.update(torch.ones(len(rows), dtype=torch.bool), returns)
        if e == cfg.max_episodes - 1:
            stop = torch.ones_like(stop)
        if bool(stop.any()):
            done = rows[stop]
            store_rows(final, net, done, stop)
            out_episodes[done] = rule.episodes[stop]
            out_converged[done] = rule.converged_at[stop]
            keep = (~stop).nonzero().squeeze(1)
            keep_rows(keep, parts=(opt, explore, rule))
            mdp = mdp.keep(keep)
            rows = rows[keep]
        bar.update(1)
        bar.set_postfix(training=len(rows), slots=int(slots.max()))
        if not len(rows):
            break
    bar.close()

    E = int(out_episodes.max())
    training = Training(final=final, updates=out_episodes, env_steps=env_steps, episodes=out_episodes,
                        converged_at=out_converged, history={k: v[:, :E] for k, v in history.items()},
                        train_seconds=(time.perf_counter() - t0) / B)
    stream = None if cfg.eval_greedy else ScenarioStreams(seed, first, B, 1, "evaluate",
                                                          block=world.horizon, dtype=dtype)
    return score("a2c", A2CPolicy(final, world, K, stream), scenarios, world, training, first=first,
                 slots=RELEASED_SLOTS if cfg.released_cap else None)


def _progress(total, enabled):
    from tqdm.auto import tqdm
    return tqdm(total=total, desc="a2c updates", disable=not enabled, leave=False)


def _execute(artifacts, scenarios, world, rows, *, budget=None, seed=0, first=0):
    """The trained policy as ``score`` ran it: sampling from the per-scenario "evaluate"
    stream (scenario ``first + r`` owns row ``r``'s draws), argmax with ``eval_greedy``."""
    cfg = replace(A2CConfig(), **(budget or {}))
    net = BatchedMLP.from_state(artifacts["policy_state"], rows)
    check_outputs("a2c", net, cfg.num_headings + 1)               # logits, then the value
    stream = None
    if not cfg.eval_greedy:
        n = len(scenarios) if rows is None else int(rows.max()) + 1
        stream = ScenarioStreams(seed, first, n, 1, "evaluate", block=world.horizon, dtype=scenarios.dtype)
        if rows is not None:
            stream.keep(rows)
    return InArea(A2CPolicy(net, world, cfg.num_headings, stream), world)


METHOD = Method(
    name="a2c", label="A2C", config=A2CConfig, solve=solve, execute=_execute, role="comparator",
    trained=True, color="tab:red", marker="v", fast=False, released_name="a2c",
    columns=("converged_at", "env_steps", "episodes"),
    budgets={"smoke": {"max_episodes": 3}, "quick": {"max_episodes": 10}}, paper_times=(2475.0, 0.131))
