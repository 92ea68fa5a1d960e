"""Scenarios and the random streams of the world model (paper Sec. VI-A).

A ``Scenarios`` batch holds the problem instances; every random number of a trial (its
layout, its channel draws, its networks' initialisation, its observation faults) comes from
a counter-based stream of ``(seed, stream, trial)``, so trial ``i`` depends only on
``(seed, i)`` and can be re-run alone.  ``world`` re-exports the public names here: nearly
every caller takes a world and its scenarios together.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:                # only as a type: a world is read by its fields here
    from paper_artifact.world.model import WorldConfig

__all__ = ["Scenarios", "sample_scenarios", "sample_channel_noise", "evaluation_draws", "trial_indices",
           "trial_generator"]


@dataclass(frozen=True)
class Scenarios:
    """A batch of problem instances: users ``[B,N,2]``, demand ``[B,N]``, start ``[B,2]``."""

    users: torch.Tensor
    demand: torch.Tensor
    start: torch.Tensor

    def __post_init__(self):
        for name in ("users", "demand", "start"):
            if not isinstance(getattr(self, name), torch.Tensor):
                raise ValueError(f"Scenarios.{name} must be a torch.Tensor, "
                                 f"got {type(getattr(self, name)).__name__}")
        u, d, s = self.users, self.demand, self.start
        if u.dim() != 3 or u.shape[-1] != 2:
            raise ValueError(f"Scenarios.users must have shape [B,N,2], got {list(u.shape)}")
        B, N = u.shape[:2]
        if B < 1 or N < 1:
            raise ValueError(f"Scenarios.users needs B >= 1 and N >= 1, got {list(u.shape)}")
        if list(d.shape) != [B, N]:
            raise ValueError(f"Scenarios.demand must have shape [B,N]={[B, N]}, got {list(d.shape)}")
        if list(s.shape) != [B, 2]:
            raise ValueError(f"Scenarios.start must have shape [B,2]={[B, 2]}, got {list(s.shape)}")
        for name in ("users", "demand", "start"):
            t = getattr(self, name)
            if not torch.is_floating_point(t) or not torch.isfinite(t).all():
                raise ValueError(f"Scenarios.{name} must be finite floating point")
        if (d < 0).any():
            raise ValueError(f"Scenarios.demand must be >= 0, got min {d.min().item()}")

    @classmethod
    def from_arrays(cls, users, demand, start=None, dtype=torch.float32) -> "Scenarios":
        """Build from array-likes; a single instance (``[N,2]``, ``[N]``) is batched."""
        users = torch.as_tensor(np.asarray(users, dtype=np.float64), dtype=dtype)
        demand = torch.as_tensor(np.asarray(demand, dtype=np.float64), dtype=dtype)
        if users.dim() == 2:
            users, demand = users[None], demand[None]
        if start is None:
            start = torch.zeros(users.shape[0], 2, dtype=dtype)
        else:
            start = torch.as_tensor(np.asarray(start, dtype=np.float64), dtype=dtype)
            if start.dim() == 1:
                start = start[None]
        return cls(users, demand, start)

    def __len__(self) -> int:
        return self.users.shape[0]

    @property
    def num_users(self) -> int:
        return self.users.shape[1]

    def __getitem__(self, idx) -> "Scenarios":
        if isinstance(idx, int):
            idx = slice(idx, idx + 1)
        return Scenarios(self.users[idx], self.demand[idx], self.start[idx])

    def to(self, dtype=None) -> "Scenarios":
        return Scenarios(self.users.to(dtype), self.demand.to(dtype), self.start.to(dtype))

    @property
    def dtype(self) -> torch.dtype:
        return self.users.dtype

    def check_world(self, world: WorldConfig) -> None:
        if self.num_users != world.num_users:
            raise ValueError(f"Scenarios have {self.num_users} users but "
                             f"WorldConfig.num_users={world.num_users}")


def _trial_rng(seed: int, index: int, stream: str) -> np.random.Generator:
    # A counter-based seed: trial i's numbers depend on (seed, stream, i) only, so a
    # trial can be re-run alone and a batch can grow without changing old trials.
    for name, v in (("seed", seed), ("trial index", index)):
        # int(1.5) would silently be seed 1: only whole numbers are seeds
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
    return np.random.default_rng([int(seed), _STREAMS[stream], int(index)])


# "channel" holds the held-out evaluation draws, "channel_train" the draws that training or
# planning may sample: disjoint streams, so no evaluation draw is ever seen before scoring.
_STREAMS = {"layout": 0, "channel": 1, "policy": 2, "method": 3, "observation": 4,
            "channel_train": 5, "obstacle": 6, "pretrain": 7}
# "obstacle": the no-fly-region layouts (obstacle.py); "pretrain": the layouts a zero-shot policy
# is pretrained on, a stream no test layout is ever drawn from


def trial_indices(first, n: int) -> list[int]:
    """The trial indices of a batch of ``n`` scenarios: ``first, first+1, ...`` for an int
    ``first``, or ``first`` itself, one index per scenario (a batch stacked from several
    settings' blocks of trials, each numbered from its own ``first``)."""
    if isinstance(first, (int, np.integer)) and not isinstance(first, bool):
        return list(range(int(first), int(first) + n))
    index = [int(i) for i in first]
    if len(index) != n:
        raise ValueError(f"first: {len(index)} trial indices for a batch of {n} scenarios")
    return index


def trial_generator(seed: int, index: int, stream: str) -> torch.Generator:
    """A torch generator owned by one trial (used for network initialisation etc.)."""
    g = torch.Generator()
    g.manual_seed(int(_trial_rng(seed, index, stream).integers(2**63 - 1)))
    return g


def sample_scenarios(world: WorldConfig, n: int, seed: int, *, first: int = 0,
                     dtype=torch.float32, stream: str = "layout") -> Scenarios:
    """``n`` layouts: users uniform in ``[-L/2, L/2]^2``, demand uniform in ``[2, 4)``,
    start at the origin (Sec. VI-A).  Scenario ``first + i`` depends only on ``(seed, first + i)``
    (and ``stream``: ``"pretrain"`` draws the pretraining layouts, disjoint from every test layout)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"sample_scenarios: n must be a positive integer, got {n!r}")
    if stream not in ("layout", "pretrain"):
        raise ValueError(f"sample_scenarios: stream must be 'layout' or 'pretrain', got {stream!r}")
    N, L = world.num_users, world.area_size
    users = np.empty((n, N, 2))
    demand = np.empty((n, N))
    for i in range(n):
        rng = _trial_rng(seed, first + i, stream)
        users[i] = (rng.random((N, 2)) - 0.5) * L
        demand[i] = 2.0 + 2.0 * rng.random(N)
    return Scenarios(torch.as_tensor(users, dtype=dtype), torch.as_tensor(demand, dtype=dtype),
                     torch.zeros(n, 2, dtype=dtype))


def sample_channel_noise(world: WorldConfig, n: int, slots: int, seed: int, *, first: int = 0,
                         dtype=torch.float32, stream: str = "channel",
                         draw: int | None = None) -> torch.Tensor:
    """Standard normals ``[n, slots, N, 3]`` (eps, eps_r, eps_i of eq. fading), one
    stream per trial so that trial ``first + i`` depends only on ``(seed, first + i)``.

    ``stream="channel"`` is the held-out evaluation stream, ``"channel_train"`` the one
    training and planning may use.  ``draw`` numbers further independent draws of a trial
    (evaluation rollout ``r``, training update ``e``): ``(seed, trial, stream, draw)``;
    ``draw=None`` is the original single draw of the evaluation stream."""
    if stream not in ("channel", "channel_train"):
        raise ValueError(f"sample_channel_noise: stream must be 'channel' or 'channel_train', got {stream!r}")

    def rng(index):
        if draw is None:
            return _trial_rng(seed, index, stream)
        return np.random.default_rng([int(seed), _STREAMS[stream], int(index), int(draw)])

    eps = np.stack([rng(i).standard_normal((slots, world.num_users, 3))
                    for i in trial_indices(first, n)])
    return torch.as_tensor(eps, dtype=dtype)


def evaluation_draws(world: WorldConfig, n: int, rollouts: int, seed: int, *, first: int = 0,
                     dtype=torch.float32) -> torch.Tensor:
    """The held-out evaluation draws ``[n, R, horizon, N, 3]``: rollout ``r`` of trial ``i``
    is ``(seed, i, "channel", r)``, the same for every arm and method scored on it."""
    return torch.stack([sample_channel_noise(world, n, world.horizon, seed, first=first, dtype=dtype,
                                             draw=r) for r in range(rollouts)], 1)
