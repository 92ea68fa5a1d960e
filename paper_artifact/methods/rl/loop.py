"""The lockstep training of a batch of agents, one per scenario, and their common scoring.

Every piece of per-agent state (networks, Adam moments, replay memory, random streams,
exploration schedule, episode count, stopping rule) lives in tensors whose leading
dimension is the agent's row.  All rows step in lockstep, one slot at a time, and restart
on their own when their episode ends.  When an agent stops it is *removed from the working
set*: every per-agent tensor keeps only the remaining rows (``nets.keep_rows``).  A
stopped agent therefore never changes, costs nothing afterwards, and the agents still
training stay in exact lockstep: they were all started at slot 0 and each did one
environment step (and, once their memories hold a batch, one update) per lockstep slot,
so their buffer fill levels, update counts and Adam step counts are equal.  This is what
lets one Adam (``nets.RowAdam``) serve all of them.

Since every row is its own agent and the arithmetic is row-independent, settings stacked
into one batch (``env.stack_settings``) train exactly as they would alone; the group only
shares the per-slot overhead of the loop, which dominates once few agents are left.
Random numbers come from counter-based streams (``replay.ScenarioStreams``): scenario
``first + i`` owns generators seeded from ``(seed, first + i, purpose)`` only, so a
scenario run alone or inside any batch draws the same numbers.  Its arithmetic is also
batch-independent, so its result is bit-identical alone or batched (on one thread;
tested).  Three kernels would break that and are avoided: fused Adam (rounds a tensor's
vector body and tail differently, hence ``foreach``), a one-column ``bmm`` (another BLAS
path for a batch of one: DDPG's critic head is a dot product) and reductions over a length
set by the other rows (A2C pads its episodes to the cap).
"""
from __future__ import annotations

import contextlib
import copy
import math
import time
from dataclasses import dataclass
from typing import Protocol

import torch

from paper_artifact.methods.nets import BatchedMLP, keep_rows, store_rows
from paper_artifact.world.solution import Solution, mission_metrics
from paper_artifact.world.model import WorldConfig, closed_loop_rollout, completion_slots, obs_dim
from paper_artifact.methods.rl.checkpoint import Checkpoint, fingerprint
from paper_artifact.methods.rl.env import InArea, MissionMDP, observation, reset, restart, step
from paper_artifact.methods.rl.replay import ReplayBuffer, ScenarioStreams

__all__ = ["StopRule", "make_rule", "Training", "OffPolicyLearner", "train_off_policy", "score",
           "RELEASED_SLOTS", "FLUSH_DENORMALS", "FLUSH_EXACT_ABOVE"]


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


def make_rule(batch: int, cfg) -> StopRule:
    return StopRule(batch, min_episodes=cfg.conv_min_episodes, window=cfg.conv_window, tol=cfg.conv_tol,
                    patience=cfg.conv_patience, high_return=cfg.high_return, high_after=cfg.high_return_after)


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


class OffPolicyLearner(Protocol):
    """What ``train_off_policy`` drives: the ``B`` agents of a batch (``dqn.DQNLearner``,
    ``ddpg.DDPGLearner``)."""

    action_dim: int        # width of a stored action
    explore_width: int     # random numbers per agent per slot for ``act``
    explore_normal: bool   # standard normals (else uniforms)
    policy_net: BatchedMLP  # the network that is kept
    exploration: torch.Tensor  # [B] epsilon or noise scale, for the history
    updates: torch.Tensor      # [B] gradient updates so far

    def act(self, obs: torch.Tensor, draws: torch.Tensor):
        """``(action [B, action_dim], speed [B], heading [B])`` from this slot's draws."""

    def update(self, batch) -> torch.Tensor:
        """One update on a minibatch ``(s, a, r, s', terminal)`` per agent; losses ``[B]``."""

    def keep(self, rows: torch.Tensor) -> None:
        """Shrink every per-agent tensor to ``rows``."""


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


def train_off_policy(learner: OffPolicyLearner, scenarios, world, cfg, *, seed: int, first,
                     progress: bool, desc: str, checkpoint: Checkpoint | None = None) -> Training:
    """The lockstep interaction loop of an off-policy learner, one update per slot.
    ``world`` and ``first`` may be a ``RowWorld`` and per-row trial indices (``stack_settings``).
    ``cfg``: the learner's config (replay, cap, reward and stopping fields).
    ``checkpoint``: save there now and then, and resume from there (``Checkpoint``).
    """
    with _flushing_denormals(FLUSH_DENORMALS):
        return _train_off_policy(learner, scenarios, world, cfg, seed=seed, first=first,
                                 progress=progress, desc=desc, checkpoint=checkpoint)


# the loop's state besides the learner (restored into the caller's learner object)
_LOOP_STATE = ("mdp", "env", "memory", "explore", "replay", "rule", "final", "rows", "out", "history",
               "ep_loss", "steps", "obs")


def _train_off_policy(learner, scenarios, world, cfg, *, seed, first, progress, desc,
                      checkpoint) -> Training:
    B, dtype = len(scenarios), scenarios.dtype
    mdp = MissionMDP.of(scenarios, world, cfg)
    env = reset(mdp)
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
    obs = observation(env)
    elapsed = 0.0
    if checkpoint is not None:
        fp = fingerprint(learner, scenarios, world, cfg, seed, first)
        saved = checkpoint.load(fp)
        if saved is not None:
            learner.__dict__.update(saved["learner"].__dict__)
            (mdp, env, memory, explore, replay, rule, final, rows, out, history,
             ep_loss, steps, obs) = (saved[k] for k in _LOOP_STATE)
            elapsed = saved["elapsed"]
    bar = _progress(cfg.max_episodes, progress, desc)
    bar.update(int(rule.episodes.min()) if len(rows) else 0)
    t0 = time.perf_counter() - elapsed
    while len(rows):
        if checkpoint is not None and checkpoint.due():
            state = dict(zip(_LOOP_STATE, (mdp, env, memory, explore, replay, rule, final, rows, out,
                                           history, ep_loss, steps, obs)))
            checkpoint.save({**state, "learner": learner, "fingerprint": fp,
                             "elapsed": time.perf_counter() - t0})
        action, speed, heading = learner.act(obs, explore.next())
        env, next_obs, reward, terminated, truncated = step(mdp, env, speed, heading)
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
        env = restart(mdp, env, ended & ~stop)
        obs = torch.where(ended.unsqueeze(-1), observation(env), obs)
        if bool(stop.any()):
            done = rows[stop]
            store_rows(final, learner.policy_net, done, stop)
            out["updates"][done] = learner.updates[stop]
            out["env_steps"][done] = steps       # lockstep: every row stepped every slot
            out["episodes"][done] = rule.episodes[stop]
            out["converged_at"][done] = rule.converged_at[stop]
            keep = (~stop).nonzero().squeeze(1)
            learner.keep(keep)
            keep_rows(keep, parts=(memory, explore, replay, rule))
            mdp, env = mdp.keep(keep), env.keep(keep)
            rows, ep_loss, obs = rows[keep], ep_loss[keep], obs[keep]
        bar.update((int(rule.episodes.min()) if len(rows) else cfg.max_episodes) - bar.n)
        bar.set_postfix(training=len(rows))
    bar.close()
    E = int(out["episodes"].max())
    return Training(final=final, history={k: v[:, :E] for k, v in history.items()},
                    train_seconds=(time.perf_counter() - t0) / B, **out)


# The released A2C and DDPG cap every episode, in training and evaluation, at this many
# slots (the paper, and every method here, at the world's 500-slot horizon).
RELEASED_SLOTS = 1000


def score(method: str, policy, scenarios, world: WorldConfig, training: Training, *,
          first: int, slots: int | None = None) -> Solution:
    """Execute ``policy`` (obs -> speed, heading) under the area rule on the world model
    and score it with ``mission_metrics``, over ``world.horizon`` slots.

    ``slots`` > horizon (the released 1000-slot cap): the mission is executed for that many
    slots; the shared columns still score it on the world's horizon (the first slots are
    the same either way), and ``released_cap_slots`` adds its completion slot within
    ``slots`` (``slots`` if unfinished), as the released code scored it."""
    t1 = time.perf_counter()
    with torch.no_grad():
        roll, acts = closed_loop_rollout(InArea(policy, world), scenarios, world, slots=slots)
    exec_seconds = (time.perf_counter() - t1) / len(scenarios)
    metrics = mission_metrics(scenarios, world, roll, train_seconds=training.train_seconds,
                              exec_seconds=exec_seconds, updates=training.updates, first=first)
    metrics["episodes"] = training.episodes.numpy()
    metrics["env_steps"] = training.env_steps.numpy()
    metrics["converged_at"] = training.converged_at.numpy()
    if slots is not None:
        metrics["released_cap_slots"] = completion_slots(roll.backlog, world.replace(horizon=slots)).numpy()
    return Solution(method=method, metrics=metrics,
                    trajectories={"positions": roll.positions, "backlog": roll.backlog, **acts},
                    history=training.history, policy=policy)


def _progress(total, enabled, desc):
    from tqdm.auto import tqdm
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False)
