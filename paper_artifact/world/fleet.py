"""M AAVs under one radio budget (paper Sec. VI-J, Fig. stress c): the world model of
``world/model.py`` with positions ``[B, M, 2]``.  Pure, batched torch, like ``world/model.py``.

* One global softmax allocation over every AAV-user pair, ``sum_{j,i} a_{j,i} = 1``, and
  user ``i`` is served by the sum over the AAVs,
  ``R_i = N sum_j a_{j,i} ln(1 + eta xi_{j,i} / (sigma2 max(|q_j - w_i|^2, delta)^(nu/2)))``.
  The factor stays ``N``, not ``M N``: that is how the total radio budget stays the single
  AAV's.  Without an allocation (``alloc=None``) the equal split is over all ``M N`` pairs.
* Independent fading per link ``(j, i, t)``.  AAV 0's draws are the single-AAV draws of the
  same ``(seed, trial, stream, draw)``, AAV ``j >= 1``'s are further independent ones, so one
  AAV and a fleet are scored on shared draws.
* ``M = 1`` is today's single-AAV model exactly: the same floating-point operations in the
  same order (tested against ``world.step``, ``world.closed_loop_rollout`` and
  ``bounds.completion_lower_bound``).

The slot convention is ``world/model.py``'s: the action of slot ``t`` moves every AAV from
``q[t]`` to ``q[t+1]`` and the slot is served at ``q[t+1]``.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from paper_artifact.world.bounds import backlog_bound, straight_line_rates
from paper_artifact.world.scenarios import _STREAMS
from paper_artifact.world.model import (Rollout, Scenarios, WorldConfig, feedback_loop, sample_channel_noise,
                                        service_rate, trial_indices)

__all__ = ["starts", "fleet_noise", "fleet_evaluation_draws", "link_rates", "step", "observe", "obs_dim",
           "FleetRollout", "closed_loop_rollout", "lower_bound", "separation_pairs", "separation", "path_lengths"]


def _check_fleet(fleet) -> int:
    if isinstance(fleet, bool) or not isinstance(fleet, (int, np.integer)) or fleet < 1:
        raise ValueError(f"fleet (the number of AAVs M) must be a positive integer, got {fleet!r}")
    return int(fleet)


def starts(scenarios: Scenarios, fleet: int) -> torch.Tensor:
    """``[B, M, 2]``: every AAV starts at the scenario's start (the paper's one start)."""
    M = _check_fleet(fleet)
    return scenarios.start.unsqueeze(1).expand(-1, M, -1).clone()


def fleet_noise(world: WorldConfig, n: int, fleet: int, slots: int, seed: int, *, first=0,
                dtype=torch.float32, stream: str = "channel", draw: int = 0) -> torch.Tensor:
    """Standard normals ``[n, slots, M, N, 3]``, one independent draw per link.  AAV 0's are
    ``world.sample_channel_noise(..., stream, draw)`` itself; AAV ``j >= 1``'s come from the
    counter ``(seed, stream, trial, draw, j)`` (a nonzero last word: distinct from every
    four-word counter of ``world/model.py``)."""
    M = _check_fleet(fleet)
    base = sample_channel_noise(world, n, slots, seed, first=first, dtype=dtype, stream=stream, draw=draw)
    extra = [torch.as_tensor(np.stack([
        np.random.default_rng([int(seed), _STREAMS[stream], int(i), int(draw), j]).standard_normal(
            (slots, world.num_users, 3)) for i in trial_indices(first, n)]), dtype=dtype) for j in range(1, M)]
    return torch.stack([base, *extra], 2)


def fleet_evaluation_draws(world: WorldConfig, n: int, fleet: int, rollouts: int, seed: int, *, first=0,
                           dtype=torch.float32) -> torch.Tensor:
    """``[n, R, horizon, M, N, 3]``: rollout ``r`` of trial ``i`` is draw ``r`` of ``"channel"``,
    AAV 0's links being ``world.evaluation_draws``' own."""
    return torch.stack([fleet_noise(world, n, fleet, world.horizon, seed, first=first, dtype=dtype, draw=r)
                        for r in range(rollouts)], 1)


def link_rates(rel: torch.Tensor, alloc: torch.Tensor | None, xi: torch.Tensor | None,
               world: WorldConfig) -> torch.Tensor:
    """Rates ``[B, M, N]`` of every link from ``rel = w_i - q_j [B, M, N, 2]``; ``alloc`` and
    ``xi`` are ``[B, M, N]``.  The rate formula is ``world.service_rate``'s."""
    rate = service_rate(None, None, alloc, xi, world, rel=rel)
    M = rel.shape[-3]
    if alloc is None and M > 1:   # the equal split over all M N pairs: N a = 1 / M per link
        rate = rate / M
    return rate


def step(q: torch.Tensor, d: torch.Tensor, users: torch.Tensor, speed: torch.Tensor, heading: torch.Tensor,
         world: WorldConfig, alloc: torch.Tensor | None = None, xi: torch.Tensor | None = None):
    """One slot: ``(q [B,M,2], d [B,N], speed, heading [B,M]) -> (q[t+1], d[t+1], R [B,N], rel [B,M,N,2])``."""
    q_next = q + speed.unsqueeze(-1) * torch.stack((torch.cos(heading), torch.sin(heading)), -1)
    rel = users.unsqueeze(1) - q_next.unsqueeze(-2)
    rate = link_rates(rel, alloc, xi, world).sum(1)
    d_next = torch.clamp(d - world.tau * rate, min=0.0)
    return q_next, d_next, rate, rel


def obs_dim(num_users: int, fleet: int) -> int:
    return 2 * fleet + 2 * fleet * num_users + num_users


def observe(q: torch.Tensor, rel: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
    """The joint state ``[q_1..q_M, (w_i - q_j)_{j, i}, d]``, raw; for M = 1 ``world.observe``'s."""
    return torch.cat((q.flatten(-2), rel.flatten(-3), d), -1)


class FleetRollout(NamedTuple):
    positions: torch.Tensor  # [B, T+1, M, 2]
    backlog: torch.Tensor    # [B, T+1, N]
    rates: torch.Tensor      # [B, T, N]  (user rates, summed over the AAVs)

    def aav(self, j: int) -> Rollout:
        """AAV ``j``'s positions with the fleet's backlog (a single-AAV ``Rollout``)."""
        return Rollout(self.positions[:, :, j], self.backlog, self.rates)


def closed_loop_rollout(policy, scenarios: Scenarios, world: WorldConfig, q0: torch.Tensor, *,
                        noise: torch.Tensor | None = None, slots: int | None = None,
                        stop_when_done: bool = True) -> tuple[FleetRollout, dict]:
    """``world.closed_loop_rollout`` for a fleet: ``policy(obs) -> dict(speed, heading [B,M][,
    alloc [B,M,N]])`` from ``q0 [B,M,2]``, with ``noise [B,T,M,N,3]``.  A finished mission
    is frozen; with ``stop_when_done`` the arrays are padded with the final state."""
    scenarios.check_world(world)
    positions, backlog, rates, acts = feedback_loop(
        policy, scenarios.users, q0, scenarios.demand, world, step=step,
        observe=lambda t, q, rel, d, prev: observe(q, rel, d), slots=slots, noise=noise,
        stop_when_done=stop_when_done)
    return FleetRollout(positions, backlog, rates), acts


def lower_bound(scenarios: Scenarios, world: WorldConfig, q0: torch.Tensor, *,
                noise: torch.Tensor | None = None, allocation: str = "equal") -> torch.Tensor:
    """A certified lower bound on the completion slot of M AAVs from ``q0 [B,M,2]`` (int64 ``[B]``);
    ``noise [B,T,M,N,3]`` fixes the draw.  For M = 1 it is ``bounds.completion_lower_bound``.

    Proof (``bounds.completion_lower_bound``'s, per link).  After ``s`` moves AAV ``j`` is at
    least ``rho_{j,i}(s) = max(|q_j[0] - w_i| - s v_max, 0)`` from user ``i``, so the rate of
    link ``(j, i)`` is at most ``rbar_{j,i}[s] = ln(1 + eta xi_{j,i}[s] / (sigma2 max(rho^2,
    delta)^(nu/2)))`` per unit of ``N a_{j,i}``.  With a free allocation ``sum_j a_{j,i} <= 1``
    (the global softmax), so ``R_i <= N max_j rbar_{j,i}``: user ``i`` at best has the AAV that
    reaches it first (the nearest one flying straight at it) with the whole budget.  Under the
    equal split ``N a_{j,i} = 1/M`` and ``R_i <= mean_j rbar_{j,i}``.  The backlog recursion is
    monotone in every rate, so the first slot whose bound on the total backlog falls below
    ``success_tol N`` is a bound."""
    if allocation not in ("equal", "free"):
        raise ValueError(f"allocation must be 'equal' or 'free', got {allocation!r}")
    scenarios.check_world(world)
    dt = torch.float64
    r0 = torch.linalg.vector_norm(scenarios.users.to(dt).unsqueeze(1) - q0.to(dt).unsqueeze(2), dim=-1)  # [B,M,N]
    link = straight_line_rates(r0, world, noise)                                                        # [B,T,M,N]
    rbar = link.amax(2) * world.num_users if allocation == "free" else link.mean(2) * 1.0
    return backlog_bound(scenarios.demand, rbar, world)


def separation_pairs(q: torch.Tensor) -> torch.Tensor:
    """Distances of every AAV pair ``j < k``: ``q [..., M, 2] -> [..., M (M - 1) / 2]``."""
    j, k = torch.triu_indices(q.shape[-2], q.shape[-2], 1)
    return torch.linalg.vector_norm(q[..., j, :] - q[..., k, :], dim=-1)


def separation(positions: torch.Tensor) -> torch.Tensor:
    """The smallest distance between two AAVs at every slot, ``[B, T+1]`` (inf for M = 1)."""
    if positions.shape[-2] == 1:
        return torch.full(positions.shape[:2], float("inf"), dtype=positions.dtype)
    return separation_pairs(positions).amin(-1)


def path_lengths(positions: torch.Tensor, completion: torch.Tensor) -> torch.Tensor:
    """Each AAV's path length up to completion (or the cap), ``[B, M]`` float64."""
    steps = torch.linalg.vector_norm(positions[:, 1:] - positions[:, :-1], dim=-1).double()   # [B,T,M]
    live = torch.arange(steps.shape[1])[None, :] < completion[:, None]
    return (steps * live.unsqueeze(-1)).sum(1)
