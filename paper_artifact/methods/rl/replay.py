"""What each agent of a batch owns besides its networks: a replay memory and its random
streams, both per row of the batch and packed so that one call serves every row."""
from __future__ import annotations

import numpy as np
import torch

from paper_artifact.world.model import trial_indices

__all__ = ["ReplayBuffer", "ScenarioStreams"]


class ReplayBuffer:
    """One FIFO replay memory of ``capacity`` transitions per row, packed in one tensor
    ``[B, capacity, 2*obs + act + 2]`` so that a minibatch of every row is one gather.

    Rows are filled in lockstep (one transition each per slot), so the write position
    and fill level are shared.  ``sample(u)`` turns uniforms ``u [B, batch]`` from each
    row's own stream into indices ``floor(u * size)``: uniform *with* replacement
    within the row's own memory (see the deviations in ``dqn``)."""

    def __init__(self, batch: int, capacity: int, obs_dim: int, act_dim: int, dtype=torch.float32):
        self.capacity, self.obs_dim, self.act_dim = capacity, obs_dim, act_dim
        self.data = torch.zeros(batch, capacity, 2 * obs_dim + act_dim + 2, dtype=dtype)
        self.ptr = 0
        self.size = 0

    def add(self, obs, act, reward, next_obs, done) -> None:
        o, a = self.obs_dim, self.act_dim
        row = self.data[:, self.ptr]
        row[:, :o] = obs
        row[:, o:o + a] = act.reshape(act.shape[0], a)
        row[:, o + a] = reward
        row[:, o + a + 1:2 * o + a + 1] = next_obs
        row[:, -1] = done
        self.ptr = (self.ptr + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def indices(self, u: torch.Tensor) -> torch.Tensor:
        return (u * self.size).long().clamp_(max=self.size - 1)

    def gather(self, idx: torch.Tensor) -> torch.Tensor:
        """Transitions ``idx`` ``[B, batch]`` of each row, ``[B, batch, D]``: the same copy as
        ``data[rows, idx]``, gathered from the flattened memory, which is about 5x faster
        than two-tensor advanced indexing on CPU."""
        B, C, D = self.data.shape
        flat = (idx + C * torch.arange(B).unsqueeze(1)).view(-1)
        return self.data.view(B * C, D).index_select(0, flat).view(B, -1, D)

    def sample(self, u: torch.Tensor):
        """``(obs, act, reward, next_obs, done)``, each ``[B, batch, ...]``."""
        x = self.gather(self.indices(u))
        o, a = self.obs_dim, self.act_dim
        return x[..., :o], x[..., o:o + a], x[..., o + a], x[..., o + a + 1:2 * o + a + 1], x[..., -1]

    def keep(self, rows: torch.Tensor) -> None:
        self.data = self.data[rows]


_PURPOSES = {"explore": 0, "replay": 1, "evaluate": 2}


def _generator(seed: int, index: int, purpose: str) -> torch.Generator:
    # world.trial_generator's counter-based scheme (numpy seed words [seed, stream,
    # index]) with one more word, so that a method owns several independent streams per
    # trial that never coincide with the "method" stream (DDPG's critic initialisation).
    rng = np.random.default_rng([int(seed), 3, int(index), 100 + _PURPOSES[purpose]])
    return torch.Generator().manual_seed(int(rng.integers(2**63 - 1)))


class ScenarioStreams:
    """Per-row random numbers: ``next()`` returns the next ``[B, width]`` draws, row
    ``i`` from its own generator, fetched in blocks of ``block`` draws (one Python call per
    row per block rather than per slot).  ``restart()`` makes the next call start a fresh
    block (A2C: one block per episode, so that consumption is per episode)."""

    def __init__(self, seed: int, first, batch: int, width: int, purpose: str, *,
                 block: int = 512, normal: bool = False, dtype=torch.float32):
        self.gens = [_generator(seed, i, purpose) for i in trial_indices(first, batch)]
        self.width, self.block, self.normal, self.dtype = width, block, normal, dtype
        self.buf = torch.empty(batch, block, width, dtype=dtype)
        self.ptr = block

    def next(self) -> torch.Tensor:
        if self.ptr == self.block:
            draw = torch.randn if self.normal else torch.rand
            for i, g in enumerate(self.gens):
                self.buf[i] = draw(self.block, self.width, generator=g, dtype=self.dtype)
            self.ptr = 0
        out = self.buf[:, self.ptr]
        self.ptr += 1
        return out

    def restart(self) -> None:
        self.ptr = self.block

    def keep(self, rows: torch.Tensor) -> None:
        self.gens = [self.gens[int(r)] for r in rows]
        self.buf = self.buf[rows]
