"""The certified per-instance lower bound on the completion slot (``completion_lower_bound``):
no feasible trajectory finishes before it, so the gap to it bounds how far a mission is from
optimal.  ``fleet.lower_bound`` builds the bound of several AAVs from the same two pieces."""
from __future__ import annotations

import torch

from paper_artifact.world.scenarios import Scenarios
from paper_artifact.world.model import WorldConfig, completion_slots, fading

__all__ = ["completion_lower_bound", "straight_line_rates", "backlog_bound"]


def completion_lower_bound(scenarios: Scenarios, world: WorldConfig, *,
                           noise: torch.Tensor | None = None,
                           allocation: str = "equal") -> torch.Tensor:
    """A certified per-instance lower bound on the completion slot (int64 ``[B]``).

    Claim: no feasible trajectory (``|q[t+1]-q[t]| <= v_max``) finishes before the
    returned slot.

    Proof.  Write ``r_i = |q[0] - w_i|``.  After ``s`` moves the AAV is at distance
    ``|q[s] - w_i| >= rho_i(s) = max(r_i - s v_max, 0)`` from user ``i`` (triangle
    inequality).  Under equal split the rate of user ``i`` in slot ``s`` depends only on
    that distance (and on the fixed draw ``xi_i[s]``) and is non-increasing in it, so
    ``R_i[s] <= Rbar_i[s] := ln(1 + eta xi_i[s] / (sigma2 max(rho_i(s)^2, delta)^(nu/2)))``.
    The recursion ``d[t] = max(0, d[t-1] - tau R[t])`` with ``R >= 0`` unrolls to
    ``d_i[t] = max(0, D_i - tau sum_{s<=t} R_i[s])``, which is non-increasing in every
    ``R_i[s]``; hence ``d_i[t] >= dbar_i[t] := max(0, D_i - tau sum_{s<=t} Rbar_i[s])``
    for every trajectory, and the total backlog is at least ``sum_i dbar_i[t]``.  The
    mission cannot have succeeded at slot ``t`` while ``sum_i dbar_i[t] >= success_tol N``.
    The bound is the first ``t >= 1`` with ``sum_i dbar_i[t] < success_tol N`` (capped at
    the horizon, like ``completion_slots``).  ``Rbar_i`` is what user ``i`` receives by
    flying straight at it at ``v_max`` and hovering on it, so each user's own term is
    tight; the bound is loose only because it lets every user have the AAV at once.

    With ``allocation="free"`` (learned allocation, ``0 <= a_i <= 1``) the per-user rate
    factor ``N a_i`` is at most ``N``, and the same argument holds with ``Rbar`` scaled
    by ``N``.  ``noise`` (``[B,T,N,3]``) fixes the fading draw of the rollouts compared.
    """
    if allocation not in ("equal", "free"):
        raise ValueError(f"allocation must be 'equal' or 'free', got {allocation!r}")
    scenarios.check_world(world)
    dt = torch.float64
    r0 = torch.linalg.vector_norm(scenarios.users.to(dt) - scenarios.start.to(dt).unsqueeze(1), dim=-1)
    rbar = straight_line_rates(r0, world, noise) * (world.num_users if allocation == "free" else 1.0)
    return backlog_bound(scenarios.demand, rbar, world)


def straight_line_rates(r0: torch.Tensor, world: WorldConfig, noise: torch.Tensor | None = None) -> torch.Tensor:
    """``Rbar [B, T, ...]`` of ``completion_lower_bound``: the equal-split rate of slot ``s`` at
    distance ``rho(s) = max(r0 - s v_max, 0)`` from start distances ``r0 [B, ...]`` (float64), on
    the draw ``noise [B, T, ..., 3]``."""
    T = world.horizon
    dt = torch.float64
    s = torch.arange(1, T + 1, dtype=dt).view(1, T, *([1] * (r0.dim() - 1)))
    rho = (r0.unsqueeze(1) - s * world.v_max).clamp(min=0.0)
    path = (rho ** 2).clamp(min=world.delta) ** (world.nu / 2.0)
    snr = world.eta / (world.sigma2 * path)
    xi = fading(None if noise is None else noise.to(dt)[:, :T], world)
    if xi is not None:
        snr = snr * xi
    return torch.log1p(snr)


def backlog_bound(demand: torch.Tensor, rbar: torch.Tensor, world: WorldConfig) -> torch.Tensor:
    """The first slot at which the backlog under the rate bounds ``rbar [B, T, N]`` can be below
    ``success_tol N`` (the backlog recursion is monotone in every rate)."""
    dt = torch.float64
    dbar = (demand.to(dt).unsqueeze(1) - world.tau * rbar.cumsum(1)).clamp(min=0.0)
    return completion_slots(torch.cat((demand.to(dt).unsqueeze(1), dbar), 1), world)
