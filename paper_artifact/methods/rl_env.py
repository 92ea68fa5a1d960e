"""The mission as a reinforcement-learning problem, shared by the model-free baselines
(``dqn``, ``a2c``, ``ddpg``; paper Sec. VI-B).

A batch of scenarios is a *vector environment*: row ``i`` is its own copy of the mission
MDP with its own agent, and every piece of per-agent state (networks, Adam moments, replay
memory, random streams, exploration schedule, episode count, stopping rule) lives in
tensors whose leading dimension is that row.  All rows step in lockstep, one slot at a
time, and reset on their own when their episode ends.

When an agent stops it is *removed from the working set*: every per-agent tensor keeps
only the remaining rows (``keep_rows``).  A stopped agent therefore never changes, costs
nothing afterwards, and the agents still training stay in exact lockstep: they were all
started at slot 0 and each did one environment step (and, once their memories hold a
batch, one update) per lockstep slot, so their buffer fill levels, update counts and Adam
step counts are equal.  This is what lets one Adam (``RowAdam``) serve all of them.

The MDP (the released environment of DQN, A2C and DDPG):

* state: ``observe(q, users - q, d)``, the raw ``3N+2`` vector;
* transition: ``world.step`` with the move cut at the boundary of ``[-L/2, L/2]^2``;
* reward: ``10 * tau * sum_i R_i`` (the released sum-rate of *all* users, not capped at
  what is left, so it keeps paying after a user is done), ``+100`` and terminal when
  ``sum_i d_i < success_tol * N``, ``-5`` when the requested move leaves the area;
* episodes end at success (terminal) or after ``max_slots`` slots (truncated: stored as
  not done, so a value target bootstraps through it, as released).

Several settings can share one vector environment (``stack_settings``): the rows of a
batch may come from blocks of trials of different worlds that differ only in the area
side, the noise power and the gain (``RowWorld`` holds those per row).  Since every row is
its own agent and the arithmetic is row-independent, each setting's agents train exactly
as they would alone; the group only shares the per-slot overhead of the lockstep loop,
which dominates once few agents are left (agents of one setting stop at different times).

Random numbers come from counter-based streams: scenario ``first + i`` owns generators
seeded from ``(seed, first + i, purpose)`` only, so a scenario run alone or inside any
batch draws the same numbers.  Its arithmetic is also batch-independent, so its result
is bit-identical alone or batched (on one thread; tested).  Three kernels would break
that and are avoided: fused Adam (rounds a tensor's vector body and tail differently,
hence ``foreach``), a one-column ``bmm`` (another BLAS path for a batch of one: DDPG's
critic head is a dot product) and reductions over a length set by the other rows (A2C
pads its episodes to the cap).
"""
from __future__ import annotations

import contextlib
import copy
import hashlib
import inspect
import io
import json
import math
import sys
import time
import warnings
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from ..files import atomic_write
from ..solution import Solution, mission_metrics
from ..world import Scenarios, WorldConfig, closed_loop_rollout, obs_dim, observe, step, trial_indices

__all__ = ["project_into_area", "InArea", "RowWorld", "stack_settings", "VecEnv", "ReplayBuffer", "ScenarioStreams", "StopRule",
           "RowAdam", "keep_rows", "store_rows", "discounted_returns", "validate_config", "make_env",
           "make_rule", "Training", "Checkpoint", "train_off_policy", "score"]


# ---------------------------------------------------------------------------
# The environment
# ---------------------------------------------------------------------------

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


class RowWorld:
    """The world of a batch stacked from several settings: ``area_size``, ``eta`` and
    ``sigma2`` are per-row float tensors ``[B, 1]`` (they broadcast against ``[B, N]`` and
    ``[B, 2]``), every other ``WorldConfig`` field is shared and read from the first world.
    ``world.step`` and ``project_into_area`` accept it in place of a ``WorldConfig`` and
    round exactly as they do with each row's own scalars (``world.service_rate``)."""

    ROW_FIELDS = ("area_size", "eta", "sigma2")

    def __init__(self, worlds, dtype=torch.float32):
        base = worlds[0]
        for f in fields(WorldConfig):
            if f.name in self.ROW_FIELDS:
                continue
            values = sorted({getattr(w, f.name) for w in worlds}, key=str)
            if len(values) > 1:
                raise ValueError(f"stacked settings must share WorldConfig.{f.name}, got {values}; "
                                 f"only {', '.join(self.ROW_FIELDS)} may differ between rows")
        self.base = base
        for name in self.ROW_FIELDS:
            setattr(self, name, torch.tensor([getattr(w, name) for w in worlds], dtype=dtype).unsqueeze(-1))

    def __getattr__(self, name):        # the shared fields and properties
        if name == "base":
            raise AttributeError(name)
        return getattr(self.base, name)

    def keep(self, rows: torch.Tensor) -> "RowWorld":
        new = object.__new__(RowWorld)
        new.base = self.base
        for name in self.ROW_FIELDS:
            setattr(new, name, getattr(self, name)[rows])
        return new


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


class VecEnv:
    """``B`` copies of the mission MDP (module docstring), stepped together.

    ``step`` returns the next observation *before* any reset (what a replay memory
    stores); ``reset(mask)`` restarts the rows in ``mask`` from their start state.
    ``ep_return`` (float64, so that the 1e-3 plateau test is not decided by float32
    rounding) and ``t`` are the running return and slot count of each row's episode.
    """

    def __init__(self, scenarios, world: WorldConfig, *, max_slots: int, reward_scale: float,
                 success_bonus: float, oob_penalty: float, cap_reward: bool):
        scenarios.check_world(world)
        self.world, self.max_slots = world, max_slots
        self.reward_scale, self.success_bonus = reward_scale, success_bonus
        self.oob_penalty, self.cap_reward = oob_penalty, cap_reward
        self.users, self.demand, self.start = scenarios.users, scenarios.demand, scenarios.start
        B = len(scenarios)
        self.q, self.d = self.start.clone(), self.demand.clone()
        self.rel = self.users - self.q.unsqueeze(-2)
        self.t = torch.zeros(B, dtype=torch.int64)
        self.ep_return = torch.zeros(B, dtype=torch.float64)

    def obs(self) -> torch.Tensor:
        return observe(self.q, self.rel, self.d)

    def step(self, speed: torch.Tensor, heading: torch.Tensor):
        w = self.world
        speed, heading, out = project_into_area(self.q, speed, heading, w)
        q, d, rate, rel = step(self.q, self.d, self.users, speed, heading, w)
        delivered = (self.d - d).sum(-1) if self.cap_reward else w.tau * rate.sum(-1)
        terminated = d.sum(-1) < w.done_threshold
        reward = (self.reward_scale * delivered + self.success_bonus * terminated.to(d.dtype)
                  - self.oob_penalty * out.to(d.dtype))
        self.q, self.d, self.rel = q, d, rel
        self.t = self.t + 1
        truncated = ~terminated & (self.t >= self.max_slots)
        self.ep_return = self.ep_return + reward.double()
        return observe(q, rel, d), reward, terminated, truncated

    def reset(self, mask: torch.Tensor) -> None:
        m = mask.unsqueeze(-1)
        self.q = torch.where(m, self.start, self.q)
        self.d = torch.where(m, self.demand, self.d)
        self.rel = self.users - self.q.unsqueeze(-2)
        self.t = torch.where(mask, 0, self.t)
        self.ep_return = torch.where(mask, 0.0, self.ep_return)

    def keep(self, rows: torch.Tensor) -> None:
        for name in ("users", "demand", "start", "q", "d", "rel", "t", "ep_return"):
            setattr(self, name, getattr(self, name)[rows])
        if isinstance(self.world, RowWorld):
            self.world = self.world.keep(rows)


# ---------------------------------------------------------------------------
# Replay memory and random streams
# ---------------------------------------------------------------------------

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


# ---------------------------------------------------------------------------
# The released convergence rule
# ---------------------------------------------------------------------------

class StopRule:
    """The released early stop on episode returns, per row.

    After episode ``e`` (0-based) ends, once at least ``min_episodes`` returns exist:
    ``m_e`` = mean of the last (up to) ``window`` returns; a counter counts consecutive
    episodes with ``|m_e - m_prev| < tol`` (``m_prev`` starts at -inf); at ``patience``
    the row has converged at ``e - (patience - 1)``.  Independently, ``e > high_after``
    and ``m_e > high_return`` stops it at ``e`` (the released "return > 2000" rule).
    """

    def __init__(self, batch: int, *, min_episodes: int, window: int, tol: float,
                 patience: int, high_return: float, high_after: int):
        self.min_episodes, self.window, self.tol = min_episodes, window, tol
        self.patience, self.high_return, self.high_after = patience, high_return, high_after
        self.episodes = torch.zeros(batch, dtype=torch.int64)
        self.recent = torch.zeros(batch, window, dtype=torch.float64)  # ring of last returns
        self.prev = torch.full((batch,), -math.inf, dtype=torch.float64)
        self.stable = torch.zeros(batch, dtype=torch.int64)
        self.converged_at = torch.full((batch,), -1, dtype=torch.int64)

    def update(self, ended: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
        """Record ``returns`` of the rows in ``ended``; returns the rows that stop now."""
        e = self.episodes
        slot = (torch.arange(len(e)), e % self.window)
        self.recent[slot] = torch.where(ended, returns.double(), self.recent[slot])
        e = self.episodes = e + ended.long()
        eligible = ended & (e >= self.min_episodes)
        mean = self.recent.sum(1) / e.clamp(min=1, max=self.window)
        close = (mean - self.prev).abs() < self.tol
        self.stable = torch.where(eligible, torch.where(close, self.stable + 1, 0), self.stable)
        self.prev = torch.where(eligible, mean, self.prev)
        plateau = eligible & (self.stable >= self.patience)
        high = eligible & ~plateau & (e - 1 > self.high_after) & (mean > self.high_return)
        self.converged_at = torch.where(plateau, e - self.patience, self.converged_at)
        self.converged_at = torch.where(high, e - 1, self.converged_at)
        return plateau | high

    def keep(self, rows: torch.Tensor) -> None:
        for name in ("episodes", "recent", "prev", "stable", "converged_at"):
            setattr(self, name, getattr(self, name)[rows])


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------

@torch.no_grad()
def keep_rows(rows: torch.Tensor, *, nets=(), parts=()) -> None:
    """Shrink the working set to ``rows``: the weights of ``BatchedMLP`` networks without
    an optimizer (targets) and every object with a ``keep(rows)`` method (``RowAdam``,
    environment, memory, streams, rule).  Parameters are replaced by new, smaller ones:
    autograd caches a leaf's shape, so resizing ``p.data`` in place is not allowed."""
    for net in nets:
        for plist in (net.weights, net.biases):
            for k, p in enumerate(plist):
                plist[k] = torch.nn.Parameter(p.detach()[rows].clone(), requires_grad=p.requires_grad)
        net.batch = len(rows)
    for part in parts:
        part.keep(rows)


class RowAdam:
    """Adam for the working set of a ``BatchedMLP`` (``torch.optim.Adam``'s update rule, no
    weight decay) on one flat ``[B, P]`` buffer of which the network's parameters are views.

    Why not ``torch.optim.Adam``: its ``foreach`` path runs ~10 kernels per parameter
    tensor, about 1 ms per DQN update here, and its ``fused`` kernel rounds a tensor's
    vector body and tail differently (a scenario's result would depend on its position in
    the batch).  On one buffer a step is seven elementwise kernels.  Every agent of the
    working set steps at every call (lockstep), so the step count is shared.
    Usage: ``g = opt.flat(grads)`` (per-parameter gradients, scenario-leading), clip ``g``
    per scenario, ``opt.step(g)``; ``keep(rows)`` shrinks the working set.
    """

    def __init__(self, net, lr: float, betas=(0.9, 0.999), eps: float = 1e-8):
        self.net, self.lr, self.betas, self.eps = net, lr, betas, eps
        self.buf = self._adopt(self.flat(list(net.parameters())).detach().clone())
        self.m = torch.zeros_like(self.buf)
        self.v = torch.zeros_like(self.buf)
        self.steps = 0
        # torch's vectorised sqrt takes a slow path on zeros and subnormals (about 16x
        # slower per element here), and half of v is zero: parameters no minibatch has
        # touched yet, e.g. the heads of DQN's unchosen headings.  Raising v to the
        # smallest normal number first leaves every denominator bit-identical whenever
        # sqrt(tiny) / sqrt(1 - b2) (the largest that term can then be, at step 1) is
        # below a quarter ulp of eps: sqrt(v)/c + eps rounds to eps either way.  For
        # float32 and eps = 1e-8: 3.4e-18 against 2.2e-16.
        tiny = torch.finfo(self.buf.dtype).tiny
        exact = math.sqrt(tiny) / math.sqrt(1 - betas[1]) < eps * 2.0 ** -26
        self._v_floor = tiny if exact else 0.0

    @staticmethod
    def flat(tensors) -> torch.Tensor:
        return torch.cat([t.reshape(t.shape[0], -1) for t in tensors], 1)

    def _adopt(self, buf: torch.Tensor) -> torch.Tensor:
        # parameters() lists the weights, then the biases: the order of ``flat``
        off = 0
        for plist in (self.net.weights, self.net.biases):
            for k, p in enumerate(plist):
                n = p[0].numel()
                plist[k] = torch.nn.Parameter(buf[:, off:off + n].view(buf.shape[0], *p.shape[1:]))
                off += n
        self.net.batch = buf.shape[0]
        return buf

    @torch.no_grad()
    def step(self, g: torch.Tensor) -> None:
        b1, b2 = self.betas
        self.steps += 1
        self.m.mul_(b1).add_(g, alpha=1 - b1)
        self.v.mul_(b2).addcmul_(g, g, value=1 - b2)
        denom = (self.v.clamp(min=self._v_floor).sqrt() / math.sqrt(1 - b2 ** self.steps)).add_(self.eps)
        self.buf.addcdiv_(self.m, denom, value=-self.lr / (1 - b1 ** self.steps))

    def keep(self, rows: torch.Tensor) -> None:
        self.buf = self._adopt(self.buf[rows])
        self.m, self.v = self.m[rows], self.v[rows]


@torch.no_grad()
def store_rows(dest, src, dest_rows: torch.Tensor, src_rows: torch.Tensor) -> None:
    """Copy networks ``src_rows`` of ``src`` into ``dest_rows`` of ``dest`` (BatchedMLPs)."""
    for pd, ps in zip(dest.parameters(), src.parameters()):
        pd[dest_rows] = ps[src_rows]


def discounted_returns(rewards: torch.Tensor, gamma: float) -> torch.Tensor:
    """``G_t = sum_{s >= t} gamma^(s-t) r_s`` along the last axis (``[B, T]``), by the
    backward recursion (rewards after a row's end must already be zero)."""
    G = torch.zeros_like(rewards)
    acc = torch.zeros_like(rewards[..., 0])
    for t in range(rewards.shape[-1] - 1, -1, -1):
        acc = rewards[..., t] + gamma * acc
        G[..., t] = acc
    return G


def validate_config(cfg, *, positive=(), unit=()) -> None:
    """Bool fields must be bools, the rest finite-or-inf non-negative numbers; ``positive``
    fields must be > 0 and ``unit`` fields lie in [0, 1]."""
    name = type(cfg).__name__
    for f in fields(cfg):
        v = getattr(cfg, f.name)
        if isinstance(f.default, bool):
            if not isinstance(v, bool):
                raise ValueError(f"{name}.{f.name} must be a bool, got {v!r}")
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise ValueError(f"{name}.{f.name} must be a number, got {v!r}")
        if isinstance(f.default, int) and not isinstance(v, int) and not math.isinf(v):
            raise ValueError(f"{name}.{f.name} must be an integer, got {v!r}")
        if v < 0 or (f.name in positive and v <= 0) or (f.name in unit and v > 1):
            raise ValueError(f"{name}.{f.name} has an invalid value {v!r}")


# ---------------------------------------------------------------------------
# The off-policy training loop (DQN, DDPG) and the common scoring
# ---------------------------------------------------------------------------

@dataclass
class Training:
    """What a training run hands to ``score``: every scenario's final policy network,
    its counters ``[B]`` and per-episode histories ``[B, episodes]`` (NaN after its stop)."""

    final: torch.nn.Module
    updates: torch.Tensor
    env_steps: torch.Tensor
    episodes: torch.Tensor
    converged_at: torch.Tensor
    history: dict
    train_seconds: float

    def split(self, sizes) -> list["Training"]:
        """The trainings of consecutive blocks of ``sizes`` rows (the settings of a stacked
        batch), each with its histories cut to its own longest run, as if trained alone;
        ``train_seconds`` stays the whole batch's time per scenario."""
        out, start = [], 0
        for n in sizes:
            idx = torch.arange(start, start + n)
            E = int(self.episodes[idx].max())
            out.append(Training(final=self.final.select(idx), updates=self.updates[idx],
                                env_steps=self.env_steps[idx], episodes=self.episodes[idx],
                                converged_at=self.converged_at[idx],
                                history={k: v[idx, :E] for k, v in self.history.items()},
                                train_seconds=self.train_seconds))
            start += n
        return out


# Training runs with subnormal floats flushed to zero (FTZ/DAZ).  Adam's moments of the
# parameters a minibatch no longer touches decay into the subnormal range and stay there
# (0.9 m rounds back to m for the smallest ones), and every arithmetic op on a subnormal
# costs a microcode assist: without the flush, Adam is most of a late DQN/DDPG step.
# What it can change: a subnormal m moves a parameter by at most
# lr / (1 - b1) * 1.2e-38 / eps = 2.4e-32 (critic lr 2e-3), below half an ulp (x * 2^-24)
# of any float32 parameter x above 2.4e-32 * 2^24 = 4e-25, which FLUSH_EXACT_ABOVE rounds up
# to 1e-24; a subnormal v only enters sqrt(v) + eps, far below
# eps.  So the flush changes no parameter larger than that directly, but a parameter that
# is itself tiny (a dead unit's bias sitting at 0) may end at 0 instead of, say, -1.5e-30
# (seen once among 40 DDPG agents in benchmarks/bench_rl.py).  Subnormal activations and
# gradients flushed to 0 are of the same scale.  Such differences are far too small to
# move an action, and no row or trajectory has ever differed: tests/test_rl.py runs DQN
# and DDPG with and without it and requires identical results, bench_rl requires identical
# trajectories, and the full-length default shards came out identical (test_regression).
FLUSH_DENORMALS = True
FLUSH_EXACT_ABOVE = 1e-24


@contextlib.contextmanager
def _flushing_denormals(enabled: bool):
    # the flag is per thread and torch has no getter: this sets it and clears it again
    if enabled:
        torch.set_flush_denormal(True)
    try:
        yield
    finally:
        if enabled:
            torch.set_flush_denormal(False)


class Checkpoint:
    """Where a long training run saves its whole state, every ``every`` seconds, and
    resumes from.  A paper-budget DQN/DDPG group trains for hours; killed and restarted, it
    goes on from its last save and ends with exactly the agents, rows and histories of an
    uninterrupted run (tested).  Its ``train_seconds`` add up the saved runs' time, so the
    work lost since the last save is not counted; ``resumed`` says how often that happened
    and ``restored_seconds`` how much training time the resumed save carried.

    A save is only resumed by the same run: same learner, configuration, world, seed,
    trials and layouts, and the same source of the modules that make a training step.
    Anything else (say, a code change between the two) starts afresh with a warning that
    names the save's ``tag`` (``experiments`` tags saves with the git commit, so a run can
    be finished from a checkout of the code that began it)."""

    def __init__(self, path, every: float = 600.0, tag: str = ""):
        if not (isinstance(every, (int, float)) and every >= 0):
            raise ValueError(f"Checkpoint.every must be a number of seconds >= 0, got {every!r}")
        self.path, self.every, self.tag = Path(path), float(every), tag
        self.resumed, self.restored_seconds = 0, 0.0
        self._last = time.perf_counter()

    def due(self) -> bool:
        return time.perf_counter() - self._last >= self.every

    # The file is one JSON line (fingerprint, tag) and then the pickled state: the state
    # holds whole objects (the learner) and needs a full unpickle, which runs code, so the
    # fingerprint is checked on the JSON line first and a file of another run is never unpickled.
    MAGIC = b"l4v-checkpoint 1 "

    def save(self, state: dict) -> None:
        head = json.dumps({"fingerprint": state.get("fingerprint"), "tag": self.tag}).encode()
        buf = io.BytesIO()
        torch.save({**state, "tag": self.tag}, buf)

        def write(tmp):
            with open(tmp, "wb") as f:
                f.write(self.MAGIC + head + b"\n")
                f.write(buf.getbuffer())
        atomic_write(self.path, write)
        self._last = time.perf_counter()

    def load(self, fingerprint: str) -> dict | None:
        self._last = time.perf_counter()
        if not self.path.exists():
            return None
        try:
            with open(self.path, "rb") as f:
                line = f.readline(1 << 16)
                if not line.startswith(self.MAGIC):
                    raise ValueError("not a checkpoint of this code")
                head = json.loads(line[len(self.MAGIC):])
                if head.get("fingerprint") != fingerprint:
                    warnings.warn(f"checkpoint {self.path} (tag {head.get('tag')!r}) is of another run or "
                                  f"other training code; training from the start")
                    return None
                state = torch.load(io.BytesIO(f.read()), weights_only=False)  # ours: fingerprint matched
        except Exception as err:                                 # e.g. truncated by a full disk
            warnings.warn(f"unreadable checkpoint {self.path} ({err}); training from the start")
            return None
        if state.get("fingerprint") != fingerprint:
            warnings.warn(f"checkpoint {self.path} is inconsistent (its state is of another run); "
                          f"training from the start")
            return None
        self.resumed += 1
        self.restored_seconds = float(state["elapsed"])
        return state


def _fingerprint(learner, scenarios, world, cfg, seed, first) -> str:
    """What a training run is a function of (see ``Checkpoint``)."""
    h = hashlib.sha256()
    base = world.base if isinstance(world, RowWorld) else world
    h.update(repr((type(learner).__qualname__, cfg, base, int(seed),
                   [int(i) for i in trial_indices(first, len(scenarios))])).encode())
    tensors = [scenarios.users, scenarios.demand, scenarios.start]
    if isinstance(world, RowWorld):
        tensors += [getattr(world, f) for f in RowWorld.ROW_FIELDS]
    for t in tensors:
        h.update(t.contiguous().numpy().tobytes())
    for name in sorted({__name__, type(learner).__module__, "paper_artifact.nets", "paper_artifact.world"}):
        h.update(inspect.getsource(sys.modules[name]).encode())
    return h.hexdigest()


def make_env(scenarios, world, cfg) -> VecEnv:
    return VecEnv(scenarios, world, max_slots=cfg.max_slots, reward_scale=cfg.reward_scale,
                  success_bonus=cfg.success_bonus, oob_penalty=cfg.oob_penalty, cap_reward=cfg.cap_reward)


def make_rule(batch: int, cfg) -> StopRule:
    return StopRule(batch, min_episodes=cfg.conv_min_episodes, window=cfg.conv_window, tol=cfg.conv_tol,
                    patience=cfg.conv_patience, high_return=cfg.high_return, high_after=cfg.high_return_after)


def train_off_policy(learner, scenarios, world, cfg, *, seed: int, first,
                     progress: bool, desc: str, checkpoint: Checkpoint | None = None) -> Training:
    """The lockstep interaction loop of an off-policy learner, one update per slot.
    ``world`` and ``first`` may be a ``RowWorld`` and per-row trial indices (``stack_settings``).

    ``learner`` provides ``act(obs, draws) -> (action [B, A], speed, heading)`` (``draws``:
    this slot's ``explore_width`` per-scenario random numbers), ``update(batch) -> loss
    [B]``, ``policy_net`` (the network that is kept), ``exploration`` ``[B]`` (epsilon or
    noise scale, for the history), ``updates`` ``[B]`` and ``keep(rows)``.
    ``checkpoint``: save there now and then, and resume from there (``Checkpoint``).
    """
    with _flushing_denormals(FLUSH_DENORMALS):
        return _train_off_policy(learner, scenarios, world, cfg, seed=seed, first=first,
                                 progress=progress, desc=desc, checkpoint=checkpoint)


# the loop's state besides the learner (restored into the caller's learner object)
_LOOP_STATE = ("env", "memory", "explore", "replay", "rule", "final", "rows", "out", "history",
               "ep_loss", "steps", "obs")


def _train_off_policy(learner, scenarios, world, cfg, *, seed, first, progress, desc,
                      checkpoint) -> Training:
    B, dtype = len(scenarios), scenarios.dtype
    env = make_env(scenarios, world, cfg)
    memory = ReplayBuffer(B, cfg.buffer_size, obs_dim(world.num_users), learner.action_dim, dtype)
    explore = ScenarioStreams(seed, first, B, learner.explore_width, "explore",
                              normal=learner.explore_normal, dtype=torch.float64)
    replay = ScenarioStreams(seed, first, B, cfg.batch_size, "replay", dtype=torch.float64)
    rule = make_rule(B, cfg)
    final = copy.deepcopy(learner.policy_net)   # each scenario's network once it has stopped

    rows = torch.arange(B)                      # working row -> scenario
    out = {k: torch.zeros(B, dtype=torch.int64) for k in ("updates", "env_steps", "episodes")}
    out["converged_at"] = torch.full((B,), -1, dtype=torch.int64)
    history = {k: torch.full((B, cfg.max_episodes), math.nan, dtype=torch.float64)
               for k in ("return", "episode_slots", "loss", "exploration")}
    ep_loss = torch.zeros(B, dtype=torch.float64)

    steps = 0
    obs = env.obs()
    elapsed = 0.0
    if checkpoint is not None:
        fingerprint = _fingerprint(learner, scenarios, world, cfg, seed, first)
        saved = checkpoint.load(fingerprint)
        if saved is not None:
            learner.__dict__.update(saved["learner"].__dict__)
            (env, memory, explore, replay, rule, final, rows, out, history,
             ep_loss, steps, obs) = (saved[k] for k in _LOOP_STATE)
            elapsed = saved["elapsed"]
    bar = _progress(cfg.max_episodes, progress, desc)
    bar.update(int(rule.episodes.min()) if len(rows) else 0)
    t0 = time.perf_counter() - elapsed
    while len(rows):
        if checkpoint is not None and checkpoint.due():
            state = dict(zip(_LOOP_STATE, (env, memory, explore, replay, rule, final, rows, out,
                                           history, ep_loss, steps, obs)))
            checkpoint.save({**state, "learner": learner, "fingerprint": fingerprint,
                             "elapsed": time.perf_counter() - t0})
        action, speed, heading = learner.act(obs, explore.next())
        next_obs, reward, terminated, truncated = env.step(speed, heading)
        memory.add(obs, action, reward, next_obs, terminated)
        steps += 1
        if memory.size >= cfg.learning_starts:
            ep_loss += learner.update(memory.sample(replay.next())).double()

        obs = next_obs
        ended = terminated | truncated
        if not bool(ended.any()):
            continue
        r, e = rows[ended], rule.episodes[ended]
        history["return"][r, e] = env.ep_return[ended]
        history["episode_slots"][r, e] = env.t[ended].double()
        history["loss"][r, e] = ep_loss[ended] / env.t[ended].double()
        history["exploration"][r, e] = learner.exploration[ended].double()
        ep_loss = torch.where(ended, 0.0, ep_loss)
        stop = rule.update(ended, env.ep_return) | (rule.episodes >= cfg.max_episodes)
        env.reset(ended & ~stop)
        obs = torch.where(ended.unsqueeze(-1), env.obs(), obs)
        if bool(stop.any()):
            done = rows[stop]
            store_rows(final, learner.policy_net, done, stop)
            out["updates"][done] = learner.updates[stop]
            out["env_steps"][done] = steps       # lockstep: every row stepped every slot
            out["episodes"][done] = rule.episodes[stop]
            out["converged_at"][done] = rule.converged_at[stop]
            keep = (~stop).nonzero().squeeze(1)
            learner.keep(keep)
            keep_rows(keep, parts=(env, memory, explore, replay, rule))
            rows, ep_loss, obs = rows[keep], ep_loss[keep], obs[keep]
        bar.update((int(rule.episodes.min()) if len(rows) else cfg.max_episodes) - bar.n)
        bar.set_postfix(training=len(rows))
    bar.close()
    E = int(out["episodes"].max())
    return Training(final=final, history={k: v[:, :E] for k, v in history.items()},
                    train_seconds=(time.perf_counter() - t0) / B, **out)


def score(method: str, policy, scenarios, world: WorldConfig, training: Training, *,
          first: int) -> Solution:
    """Execute ``policy`` (obs -> speed, heading) under the area rule on the world model
    for ``world.horizon`` slots and score it with ``mission_metrics``."""
    t1 = time.perf_counter()
    with torch.no_grad():
        roll, acts = closed_loop_rollout(InArea(policy, world), scenarios, world)
    exec_seconds = (time.perf_counter() - t1) / len(scenarios)
    metrics = mission_metrics(scenarios, world, roll, train_seconds=training.train_seconds,
                              exec_seconds=exec_seconds, updates=training.updates, first=first)
    metrics["episodes"] = training.episodes.numpy()
    metrics["env_steps"] = training.env_steps.numpy()
    metrics["converged_at"] = training.converged_at.numpy()
    return Solution(method=method, metrics=metrics,
                    trajectories={"positions": roll.positions, "backlog": roll.backlog, **acts},
                    history=training.history, policy=policy)


def _progress(total, enabled, desc):
    from tqdm.auto import tqdm
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False)
