"""The mission as a reinforcement-learning problem (the released environment of DQN, A2C and
DDPG), as a pure batched step in the style of gymnax: ``step(mdp, state, speed, heading) ->
(state, obs, reward, terminated, truncated)``, no hidden state.

* ``MissionMDP``: what does not change during training (each row's layout and world, and
  the reward's constants); ``EnvState``: what does (position, backlog, slot, return).
* state: ``observe(q, users - q, d)``, the raw ``3N+2`` vector;
* transition: ``world.step`` with the move cut at the boundary of ``[-L/2, L/2]^2``;
* reward: ``10 * tau * sum_i R_i`` (the released sum-rate of *all* users, not capped at
  what is left, so it keeps paying after a user is done), ``+100`` and terminal when
  ``sum_i d_i < success_tol * N``, ``-5`` when the requested move leaves the area;
* episodes end at success (terminal) or after ``max_slots`` slots (truncated: stored as
  not done, so a value target bootstraps through it, as released).

Several settings can share one vector environment (``stack_settings``): the rows of a
batch may come from blocks of trials of different worlds that differ only in the area
side, the noise power and the gain (``world.RowWorld`` holds those per row).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import torch

from paper_artifact.world.model import (RowWorld, Scenarios, WorldConfig, observe, step as world_step,
                                        trial_indices)

__all__ = ["project_into_area", "InArea", "stack_settings", "MissionMDP", "EnvState", "reset", "restart",
           "observation", "step"]


def project_into_area(q: torch.Tensor, speed: torch.Tensor, heading: torch.Tensor,
                      world: WorldConfig):
    """The released out-of-area rule, as a cut of the move at the boundary.

    The released code moves to ``q + v [cos, sin]`` and, if a coordinate leaves
    ``[-L/2, L/2]``, clamps it back.  Here the same clamped point is the *executed* move,
    returned as ``(speed, heading)`` so that ``world.step`` both moves the AAV there and
    serves the slot there (see the deviation in ``dqn``'s docstring).  Returns the
    executed speed and heading and whether the requested move left the area ``[B]``.
    """
    half = world.area_size / 2
    # world.step moves in polar form, so a clamped coordinate can land an ulp outside;
    # testing the request from the clamped point keeps boundary-hugging moves legal.
    q_in = q.clamp(-half, half)
    target = q_in + speed.unsqueeze(-1) * torch.stack((torch.cos(heading), torch.sin(heading)), -1)
    out = (target.abs() > half).any(-1)
    if not bool(out.any()):
        return speed, heading, out
    move = target.clamp(-half, half) - q
    speed = torch.where(out, torch.linalg.vector_norm(move, dim=-1), speed)
    heading = torch.where(out, torch.atan2(move[..., 1], move[..., 0]), heading)
    return speed, heading, out


def stack_settings(settings, first):
    """One batch from ``settings``, a list of ``(scenarios, world)`` blocks of trials all
    numbered from ``first``: returns ``(scenarios, world, trial indices)`` for the learners
    and ``train_off_policy``.  A single setting is returned as it is (its own
    ``WorldConfig`` and ``first``), so a setting solved alone runs the code it always ran."""
    for scen, world in settings:
        scen.check_world(world)
    if len(settings) == 1:
        return settings[0][0], settings[0][1], first
    dtypes = {scen.dtype for scen, _ in settings}
    if len(dtypes) > 1:
        raise ValueError(f"stacked settings must share one dtype, got {sorted(map(str, dtypes))}")
    world = RowWorld([w for s, w in settings for _ in range(len(s))], dtype=settings[0][0].dtype)
    scen = Scenarios(*(torch.cat([getattr(s, k) for s, _ in settings]) for k in ("users", "demand", "start")))
    index = [i for s, _ in settings for i in trial_indices(first, len(s))]
    return scen, world, index


class InArea:
    """A policy ``obs -> dict(speed, heading)`` whose moves are cut at the area boundary,
    for ``closed_loop_rollout``: the agent is executed under the rule it was trained in.
    ``q`` is read from the observation (its first two entries)."""

    def __init__(self, policy, world: WorldConfig):
        self.policy, self.world = policy, world

    def __call__(self, obs: torch.Tensor) -> dict:
        a = self.policy(obs)
        speed, heading, _ = project_into_area(obs[..., :2], a["speed"], a["heading"], self.world)
        return {"speed": speed, "heading": heading}


@dataclass(frozen=True)
class MissionMDP:
    """``B`` copies of the mission MDP (module docstring), one per row: each row's layout,
    its world (a ``WorldConfig``, or a ``RowWorld`` of stacked settings) and the reward."""

    users: torch.Tensor
    demand: torch.Tensor
    start: torch.Tensor
    world: WorldConfig | RowWorld
    max_slots: int
    reward_scale: float
    success_bonus: float
    oob_penalty: float
    cap_reward: bool

    @classmethod
    def of(cls, scenarios: Scenarios, world, cfg) -> "MissionMDP":
        """The MDP of ``scenarios`` in ``world`` with the reward and cap of config ``cfg``."""
        scenarios.check_world(world)
        return cls(scenarios.users, scenarios.demand, scenarios.start, world, max_slots=cfg.max_slots,
                   reward_scale=cfg.reward_scale, success_bonus=cfg.success_bonus,
                   oob_penalty=cfg.oob_penalty, cap_reward=cfg.cap_reward)

    def keep(self, rows: torch.Tensor) -> "MissionMDP":
        world = self.world.keep(rows) if isinstance(self.world, RowWorld) else self.world
        return replace(self, users=self.users[rows], demand=self.demand[rows], start=self.start[rows], world=world)


class EnvState(NamedTuple):
    """Each row's position ``q``, backlog ``d``, ``rel = users - q``, slot ``t`` of its
    episode and running return (float64, so that the 1e-3 plateau test is not decided by
    float32 rounding)."""

    q: torch.Tensor
    d: torch.Tensor
    rel: torch.Tensor
    t: torch.Tensor
    ep_return: torch.Tensor

    def keep(self, rows: torch.Tensor) -> "EnvState":
        return EnvState(*(x[rows] for x in self))


def reset(mdp: MissionMDP) -> EnvState:
    """Every row at its start."""
    q, d = mdp.start.clone(), mdp.demand.clone()
    B = len(q)
    return EnvState(q, d, mdp.users - q.unsqueeze(-2), torch.zeros(B, dtype=torch.int64),
                    torch.zeros(B, dtype=torch.float64))


def restart(mdp: MissionMDP, state: EnvState, mask: torch.Tensor) -> EnvState:
    """The rows in ``mask`` back at their start, the others as they were."""
    m = mask.unsqueeze(-1)
    q = torch.where(m, mdp.start, state.q)
    d = torch.where(m, mdp.demand, state.d)
    return EnvState(q, d, mdp.users - q.unsqueeze(-2), torch.where(mask, 0, state.t),
                    torch.where(mask, 0.0, state.ep_return))


def observation(state: EnvState) -> torch.Tensor:
    return observe(state.q, state.rel, state.d)


def step(mdp: MissionMDP, state: EnvState, speed: torch.Tensor, heading: torch.Tensor):
    """One slot of every row: ``(state, next obs, reward, terminated, truncated)``; the
    next observation is the one *before* any restart (what a replay memory stores)."""
    w = mdp.world
    speed, heading, out = project_into_area(state.q, speed, heading, w)
    q, d, rate, rel = world_step(state.q, state.d, mdp.users, speed, heading, w)
    delivered = (state.d - d).sum(-1) if mdp.cap_reward else w.tau * rate.sum(-1)
    terminated = d.sum(-1) < w.done_threshold
    reward = (mdp.reward_scale * delivered + mdp.success_bonus * terminated.to(d.dtype)
              - mdp.oob_penalty * out.to(d.dtype))
    t = state.t + 1
    truncated = ~terminated & (t >= mdp.max_slots)
    return EnvState(q, d, rel, t, state.ep_return + reward.double()), observe(q, rel, d), reward, terminated, truncated
