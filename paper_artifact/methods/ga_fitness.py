"""GA's fitness: one batched rollout of many plans on the world model's channel (or on the
released GA's, switch by switch: ``FitnessChannel``), and the plain per-plan loops it is
tested against (``fitness_reference`` on the world model, ``fitness_reference_released``
literally as the released code computes it).  See ``ga`` for the algorithm."""
from __future__ import annotations

from dataclasses import dataclass

import torch

from paper_artifact.world.model import WorldConfig, service_rate, squared_norm

__all__ = ["PENALTY", "FitnessChannel", "RELEASED_EVALUATION", "fitness", "fitness_reference",
           "fitness_reference_released"]

PENALTY = 20000.0    # released fitness: T^2 + 20000 * unfinished


@dataclass(frozen=True)
class FitnessChannel:
    """The channel a plan is scored on inside the GA (the defaults: the world model's)."""

    log2: bool = False
    sigma2: bool = True
    distance_clamp: float | None = None
    premove: bool = False
    per_user_done: bool = False

    @property
    def shared(self) -> bool:
        return self == FitnessChannel()

    def rate(self, rel: torch.Tensor, world: WorldConfig) -> torch.Tensor:
        if self.shared:   # exactly the world model's rate (same rounding)
            return service_rate(None, None, None, None, world, rel=rel)
        dist2 = squared_norm(rel)
        dist2 = dist2.clamp(min=world.delta) if self.distance_clamp is None \
            else dist2.sqrt().clamp(min=self.distance_clamp) ** 2
        path = dist2 if world.nu == 2.0 else dist2 ** (world.nu / 2.0)
        snr = world.eta / (world.sigma2 * path if self.sigma2 else path)   # (x * 1.0 is x: one op fewer)
        return torch.log2(1 + snr) if self.log2 else torch.log1p(snr)


# The released GA's evaluation formula: log2 with sigma^2, distance clamp 1e-3, pre-move,
# every user done (released_scoring).
RELEASED_EVALUATION = FitnessChannel(log2=True, sigma2=True, distance_clamp=1e-3, premove=True,
                                     per_user_done=True)


# ---------------------------------------------------------------------------
# Fitness: one batched rollout of many plans on the world model
# ---------------------------------------------------------------------------

_CHUNK = 32  # slots per block: plans that finished in a block are not rolled further


def _every_user(ok: torch.Tensor) -> torch.Tensor:
    """``ok.all(-1)`` as a chain of ``&`` over the users: the same booleans, faster than a
    reduction over a last dimension of 2-10 (``benchmarks/bench_ga.py``)."""
    out = ok[..., 0].clone()
    for i in range(1, ok.shape[-1]):
        out &= ok[..., i]
    return out


def fitness(genes: torch.Tensor, users: torch.Tensor, demand: torch.Tensor, start: torch.Tensor,
            world: WorldConfig, penalty: float = PENALTY, channel: FitnessChannel = FitnessChannel()):
    """Fitness ``T^2 + penalty * unfinished`` of ``M`` plans ``genes [M,G,2]`` (each row
    with its own ``users [M,N,2]``, ``demand [M,N]``, ``start [M,2]``).  Returns the
    float64 fitness ``[M]`` and the completion slot ``T [M]`` (``G`` if unfinished).
    ``channel``: the released switches (``FitnessChannel``); the default is the world model.

    The slots are rolled in blocks: within a block positions are a cumulative sum of the
    genes, the rate is ``world.service_rate`` at the post-move positions, and the backlog
    is the unrolled recursion ``d[t] = max(0, D - tau sum_{s<=t} R[s])`` (exact because
    ``R >= 0``, see ``completion_lower_bound``).  A plan leaves the batch in the block
    where it succeeds, so a generation that mostly finishes early costs little.
    """
    M, G, _ = genes.shape
    thr = world.done_threshold
    T = torch.full((M,), G, dtype=torch.int64)
    unfinished = torch.zeros(M, dtype=torch.float64)
    rows = torch.arange(M)
    steps = torch.view_as_complex(genes.contiguous())   # a gene (dx, dy) as dx + i dy: moved as one number
    q = torch.view_as_complex(start.contiguous())
    w = torch.view_as_complex(users.contiguous())                                       # [M,N]
    served = torch.zeros_like(demand)        # tau * sum of rates so far, per user
    for t0 in range(0, G, _CHUNK):
        # index_select copies each row's block as one piece (an advanced index addresses each gene)
        path = torch.cat((q.unsqueeze(1), steps[:, t0:t0 + _CHUNK].index_select(0, rows)), 1).cumsum(1)
        at = path[:, :-1] if channel.premove else path[:, 1:]   # served before / after the move
        path = path[:, 1:]
        rel = torch.view_as_real(w.index_select(0, rows).unsqueeze(1) - at.unsqueeze(-1))  # [m,c,N,2]
        rate = channel.rate(rel, world)
        got = served.unsqueeze(1) + world.tau * rate.cumsum(1)
        left = (demand.index_select(0, rows).unsqueeze(1) - got).clamp(min=0.0)          # [m,c,N]
        total = left.sum(-1)                                                              # [m,c]
        done = _every_user(left <= thr) if channel.per_user_done else total < thr
        hit = done.any(1)
        T[rows[hit]] = t0 + 1 + torch.argmax(done[hit].to(torch.int8), 1)
        if channel.per_user_done and bool(hit.any()):  # released: penalised whenever total > tol
            at_T = total[hit].gather(1, (T[rows[hit]] - 1 - t0).unsqueeze(1)).squeeze(1)
            unfinished[rows[hit]] = torch.where(at_T > thr, at_T, torch.zeros_like(at_T)).double()
        if t0 + _CHUNK >= G:
            unfinished[rows[~hit]] = total[~hit, -1].double()
        rows, q, served = rows[~hit], path[~hit, -1], got[~hit, -1]
        if rows.numel() == 0:
            break
    return T.double() ** 2 + penalty * unfinished, T


def fitness_reference(genes: torch.Tensor, users: torch.Tensor, demand: torch.Tensor,
                      start: torch.Tensor, world: WorldConfig, penalty: float = PENALTY):
    """The plain per-individual implementation (the released code's loop structure on the
    world model's channel, ``world.service_rate`` and its backlog recursion): one plan
    ``genes [G,2]``, a Python loop over slots.  Kept as the reference that ``fitness`` is
    tested and benchmarked against.  Returns (fitness, T)."""
    q = start.clone()
    d = demand.clone()
    G = genes.shape[0]
    for t in range(G):
        q = q + genes[t]
        d = torch.clamp(d - world.tau * service_rate(q, users, None, None, world), min=0.0)
        if float(d.sum()) < world.done_threshold:
            return float((t + 1) ** 2), t + 1
    return float(G ** 2 + penalty * float(d.sum())), G


def fitness_reference_released(genes: torch.Tensor, users: torch.Tensor, demand: torch.Tensor,
                               world: WorldConfig, penalty: float = PENALTY,
                               evaluation: bool = False):
    """The released GA's fitness (``evaluation``: its evaluation formula), literally as the
    released-code notes describe it: one plan from the origin, a Python loop over slots,
    served at the pre-move position, ``log2(1 + eta / max(dist, 1e-3)^2)`` (evaluation:
    with sigma^2), delivery capped at the backlog, done when every ``d_i <= 1e-3 N``.
    The reference the batched ``fitness(channel=...)`` is tested against.  Returns (fitness, T)."""
    p = torch.zeros(2, dtype=genes.dtype)
    d = demand.clone()
    thr = world.done_threshold
    G = genes.shape[0]
    T = G
    for t in range(G):
        dist = torch.sqrt(((users - p) ** 2).sum(-1)).clamp(min=1e-3)
        rate = torch.log2(1 + world.eta / ((world.sigma2 if evaluation else 1.0) * dist ** 2))
        d = d - torch.minimum(rate * world.tau, d)
        p = p + genes[t]
        if bool((d <= thr).all()):
            T = t + 1
            break
    unfinished = float(d.clamp(min=0).sum())
    return float(T ** 2 + (penalty * unfinished if unfinished > thr else 0.0)), T
