"""One circular no-fly region (paper Sec. VI-J, Fig. stress d).  Pure, batched torch.

The paper gives no centre or radius; the construction (a plain reading, the same for every
arm and method):

* the disc has centre ``c = rho (cos phi, sin phi)`` with ``rho = 2`` and radius ``r = 1``,
  ``phi ~ U[0, 2 pi)`` per layout;
* each user is drawn uniformly in ``[-L/2, L/2]^2`` by rejection and kept only if it lies
  more than ``r + 0.5`` from the centre (the 0.20 training buffer plus 0.30) and the segment
  from the start to it crosses the disc: every user lies beyond the region as seen from
  the start, in the 60-degree shadow cone behind it (``asin(r / rho) = 30`` degrees each side);
* demands are uniform in ``[2, 4)`` as usual, and the start is the origin.

Everything of a layout (``phi``, the users, the demands) comes from its own counter-based
``"obstacle"`` stream ``(seed, trial)``.

The hard collision indicator is evaluated on every executed segment ``[q[t], q[t+1]]``, not
only at the slot ends: a segment meets the open disc when its distance from the centre is
below ``r``.  The signed clearance of a rollout is the smallest such distance minus ``r``
(negative: it entered the disc), so ``collided == (min_clearance < 0)``.  (The spec's reading
``min_t |q[t] - c| - r`` at the slot ends could show a positive clearance on a rollout the
hard indicator marks as collided; the segment reading cannot.)  With the training buffer
0.20 and ``v_max = 0.2``, a segment whose two ends keep the buffer cannot cross the disc
(its midpoint stays ``sqrt(1.2^2 - 0.1^2) - 1 = 0.196`` outside), so the slot-end barrier of
training is enough for the hard indicator of evaluation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from paper_artifact.world.scenarios import Scenarios, _trial_rng, trial_indices
from paper_artifact.world.model import WorldConfig

__all__ = ["RHO", "RADIUS", "MARGIN", "BUFFER", "WEIGHT", "ObstacleScenarios", "sample_scenarios",
           "segment_distance", "clearance", "barrier", "observe", "OBS_EXTRA"]

RHO, RADIUS = 2.0, 1.0        # centre distance from the start, radius
MARGIN = 0.5                  # users at least r + 0.5 from the centre: the 0.20 buffer plus 0.30
BUFFER, WEIGHT = 0.20, 250.0  # the paper's training buffer and barrier weight
MAX_TRIES = 100_000           # rejection draws per user before the geometry is declared impossible


@dataclass(frozen=True)
class ObstacleScenarios(Scenarios):
    """``Scenarios`` with one disc per layout: ``centre [B,2]``, ``radius [B]``."""

    centre: torch.Tensor = None
    radius: torch.Tensor = None

    def __post_init__(self):
        super().__post_init__()
        B = self.users.shape[0]
        for name, shape in (("centre", [B, 2]), ("radius", [B])):
            t = getattr(self, name)
            if not isinstance(t, torch.Tensor) or list(t.shape) != shape:
                raise ValueError(f"ObstacleScenarios.{name} must be a tensor of shape {shape}, "
                                 f"got {None if not isinstance(t, torch.Tensor) else list(t.shape)}")
            if not torch.isfinite(t).all():
                raise ValueError(f"ObstacleScenarios.{name} must be finite")
        if not (self.radius > 0).all():
            raise ValueError(f"ObstacleScenarios.radius must be > 0, got min {self.radius.min().item()}")

    def __getitem__(self, idx) -> "ObstacleScenarios":
        if isinstance(idx, int):
            idx = slice(idx, idx + 1)
        return ObstacleScenarios(self.users[idx], self.demand[idx], self.start[idx],
                                 self.centre[idx], self.radius[idx])

    def to(self, dtype=None) -> "ObstacleScenarios":
        return ObstacleScenarios(self.users.to(dtype), self.demand.to(dtype), self.start.to(dtype),
                                 self.centre.to(dtype), self.radius.to(dtype))


def _crosses(w: np.ndarray, c: np.ndarray, r: float) -> bool:
    """Does the segment from the origin to ``w`` meet the open disc ``(c, r)``?"""
    t = min(max(float(c @ w) / max(float(w @ w), 1e-30), 0.0), 1.0)
    return float(np.linalg.norm(t * w - c)) < r


def sample_scenarios(world: WorldConfig, n: int, seed: int, *, first=0, dtype=torch.float32,
                     rho: float = RHO, radius: float = RADIUS, margin: float = MARGIN) -> ObstacleScenarios:
    """``n`` no-fly layouts (the construction above); layout ``i`` depends only on ``(seed, i)``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"obstacle.sample_scenarios: n must be a positive integer, got {n!r}")
    if not 0 < radius < rho:
        raise ValueError(f"obstacle.sample_scenarios: radius must be in (0, rho={rho}) so that the start "
                         f"lies outside the disc, got {radius}")
    N, L = world.num_users, world.area_size
    index = trial_indices(first, n)
    users, demand, centre = np.empty((n, N, 2)), np.empty((n, N)), np.empty((n, 2))
    for b, i in enumerate(index):
        rng = _trial_rng(seed, i, "obstacle")
        phi = 2 * math.pi * rng.random()
        c = rho * np.array([math.cos(phi), math.sin(phi)])
        for k in range(N):
            for _ in range(MAX_TRIES):
                w = (rng.random(2) - 0.5) * L
                if np.linalg.norm(w - c) > radius + margin and _crosses(w, c, radius):
                    break
            else:
                raise ValueError(f"obstacle.sample_scenarios: no user position behind the disc (rho={rho}, "
                                 f"radius={radius}, margin={margin}) within the area (area_size={L}) in "
                                 f"{MAX_TRIES} draws (layout {i})")
            users[b, k] = w
        demand[b] = 2.0 + 2.0 * rng.random(N)
        centre[b] = c
    as_t = lambda x: torch.as_tensor(x, dtype=dtype)   # noqa: E731
    return ObstacleScenarios(as_t(users), as_t(demand), torch.zeros(n, 2, dtype=dtype), as_t(centre),
                             torch.full((n,), float(radius), dtype=dtype))


def segment_distance(p0: torch.Tensor, p1: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Distance from ``c`` to the segment ``[p0, p1]`` (``[..., 2]`` each, broadcast)."""
    d, f = p1 - p0, c - p0
    t = ((f * d).sum(-1) / (d * d).sum(-1).clamp(min=1e-30)).clamp(0.0, 1.0)
    return torch.linalg.vector_norm(p0 + t.unsqueeze(-1) * d - c, dim=-1)


def clearance(positions: torch.Tensor, completion: torch.Tensor, centre: torch.Tensor,
              radius: torch.Tensor) -> torch.Tensor:
    """The signed minimum clearance ``[B]`` (float64) over the executed segments ``[q[t], q[t+1]]``,
    ``t < completion``: the smallest distance from the centre minus the radius.  ``positions``
    is ``[B,T+1,2]`` or a fleet's ``[B,T+1,M,2]`` (every AAV counts)."""
    p = positions.double()
    c = centre.double()[:, None, :] if p.dim() == 3 else centre.double()[:, None, None, :]
    dist = segment_distance(p[:, :-1], p[:, 1:], c)                               # [B,T(,M)]
    live = torch.arange(dist.shape[1])[None, :] < completion[:, None]
    if dist.dim() == 3:
        live = live.unsqueeze(-1)
    dist = torch.where(live, dist, torch.full_like(dist, math.inf))
    return dist.flatten(1).amin(1) - radius.double()


def barrier(q: torch.Tensor, centre: torch.Tensor, radius: torch.Tensor, *, buffer: float = BUFFER,
            hinge: str = "squared") -> torch.Tensor:
    """The soft clearance barrier of training at slot positions ``q [B,S,2]`` (or ``[B,S,M,2]``,
    summed over the AAVs): ``relu(r + buffer - |q - c|)`` squared (the plain reading) or linear."""
    if hinge not in ("squared", "linear"):
        raise ValueError(f"barrier hinge must be 'squared' or 'linear', got {hinge!r}")
    fleet = q.dim() == 4
    c = centre[:, None, None, :] if fleet else centre[:, None, :]
    r = radius[:, None, None] if fleet else radius[:, None]
    gap = torch.relu(r + buffer - torch.linalg.vector_norm(q - c, dim=-1))
    pen = gap * gap if hinge == "squared" else gap
    return pen.sum(-1) if fleet else pen


OBS_EXTRA = 3   # (c - q) and r, appended to a single AAV's observation


def observe(obs: torch.Tensor, centre: torch.Tensor, radius: torch.Tensor, fleet: int = 1) -> torch.Tensor:
    """The obstacle-aware observation: ``obs`` (its first ``2M`` entries are the AAV positions)
    with ``(c - q_j)`` for every AAV and ``r`` appended (``2M + 1`` entries)."""
    q = obs[..., :2 * fleet].unflatten(-1, (fleet, 2))
    return torch.cat((obs, (centre.unsqueeze(-2) - q).flatten(-2), radius.unsqueeze(-1)), -1)
