"""Zero-shot L4V (Sec. VI-J, Fig. stress e): ONE 64-64-32 policy pretrained across many
independently drawn layouts, then frozen and executed on unseen test layouts, with no
gradient step, fine-tuning or planning at test time.

Pretraining (``pretrain``; the plain reading, matching the released ``L4V.py``, which
redraws the layout each episode): ``pretrain_layouts / pretrain_batch`` updates, each on ``pretrain_batch``
fresh layouts ``(pretrain_seed, u B + b, "pretrain")`` with a fresh channel draw
``(pretrain_seed, u B + b, "channel_train")`` apiece (1,600 updates of one layout: 1,600
layouts); the released loss on the full horizon with the early stop at completion
(``l4v_loss.training_loss``), AdamW, the gradient of the minibatch's mean loss clipped to norm
``C``, no convergence stop.  The heads are the nominal ones (learned allocation included).
Layouts come from the ``"pretrain"`` stream under seed 1, test layouts from the ``"layout"``
stream under seed 0, so no test layout can be a pretraining layout (tested).  A process
pretrains a configuration once and reuses it for every shard that needs it.

Testing (``solve``, ``finetune=0``): the frozen policy on each test layout and held-out
evaluation draw ``(seed, trial, "channel", r)`` (the draws every per-layout method is scored
on), one rollout at a time (batch 1, as deployed), each timed after a warm-up:
``exec_seconds`` is that wall time.  ``finetune=k > 0``: ``k`` per-layout L4V updates from the
pretrained weights (``l4v.solve(init=...)``, training draws ``"channel_train"``), the bridge
to per-layout optimisation.  Beyond the paper, a test world with fewer users than pretrained
is run by padding the observation with finished users (demand 0, at user 1's position)
and renormalising the allocation over the real users; more users than pretrained cannot be
fed to the network's fixed input and are an error.
"""
from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, replace

import pandas as pd
import torch

from paper_artifact.methods.nets import BatchedMLP, MaskedAdam, Tape, clip_grad_norm_per_scenario
from paper_artifact.world.solution import Solution, check_budget, mission_metrics
from paper_artifact.world.model import (Scenarios, WorldConfig, closed_loop_rollout, evaluation_draws, fading,
                                        obs_dim, observe, sample_channel_noise, sample_scenarios,
                                        trial_indices)
from paper_artifact.methods import l4v, l4v_loss
from paper_artifact.methods.l4v import L4VConfig, L4VPolicy
from paper_artifact.methods.l4v_train import _progress
from paper_artifact.methods.spec import Method, variant_execute

__all__ = ["ZeroShotConfig", "configs", "pretrain", "frozen_policy", "solve", "PRETRAIN_SEED"]

PRETRAIN_SEED = 1   # no test layout is drawn under it (and none from the "pretrain" stream)


@dataclass(frozen=True)
class ZeroShotConfig:
    pretrain_layouts: int = 1600      # independently drawn pretraining layouts, each used once
    pretrain_batch: int = 1           # layouts per update: 1,600 updates of one (the sensitivity: 100 of 16)
    pretrain_seed: int = PRETRAIN_SEED
    pretrain_users: int = 4           # K and L of the pretraining layouts
    pretrain_area: float = 10.0
    finetune: int = 0                 # per-layout updates at test time (0: zero-shot)

    def __post_init__(self):
        for f in ("pretrain_layouts", "pretrain_batch", "pretrain_users", "pretrain_seed", "finetune"):
            v = getattr(self, f)
            low = 0 if f in ("finetune", "pretrain_seed") else 1
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"ZeroShotConfig.{f} must be an integer >= {low}, got {v!r}")
        if self.pretrain_layouts % self.pretrain_batch:
            raise ValueError(f"ZeroShotConfig.pretrain_layouts={self.pretrain_layouts} must be a multiple of "
                             f"pretrain_batch={self.pretrain_batch}")
        if not self.pretrain_area > 0:
            raise ValueError(f"ZeroShotConfig.pretrain_area must be > 0, got {self.pretrain_area!r}")

    @property
    def pretrain_updates(self) -> int:
        return self.pretrain_layouts // self.pretrain_batch


_PRETRAINED: dict = {}   # this process's pretrained policies, by configuration


def pretrain(world: WorldConfig, zc: ZeroShotConfig, cfg: L4VConfig, progress: bool = False) -> dict:
    """Pretrain one policy on ``world`` (its K and L are the pretraining layouts').  Returns
    ``{"state": BatchedMLP state dict (one row), "seconds": wall time, "loss", "train_slots":
    [1, updates]}``; computed once per process and configuration."""
    zc = replace(zc, finetune=0)   # what happens after pretraining is not part of it
    key = json.dumps([dataclasses.asdict(world), dataclasses.asdict(zc), dataclasses.asdict(cfg)],
                     sort_keys=True, default=str)
    if key in _PRETRAINED:
        return _PRETRAINED[key]
    N, nb, seed = world.num_users, zc.pretrain_batch, zc.pretrain_seed
    mlp = BatchedMLP(1, obs_dim(N), 2 + N, seed=seed, first=0)
    policy = L4VPolicy(mlp, world, learn_allocation=True)
    opt = MaskedAdam([p for pair in zip(mlp.weights, mlp.biases) for p in pair], lr=cfg.lr,
                     weight_decay=cfg.weight_decay)
    slots = cfg.train_slots or world.horizon
    losses = torch.full((1, zc.pretrain_updates), float("nan"), dtype=torch.float64)
    lengths = losses.clone()
    bar = _progress(zc.pretrain_updates, progress)
    t0 = time.perf_counter()
    for u in range(zc.pretrain_updates):
        layouts = sample_scenarios(world, nb, seed, first=u * nb, stream="pretrain")
        xi = None if world.deterministic_channel else fading(sample_channel_noise(
            world, nb, slots, seed, first=u * nb, stream="channel_train"), world)
        # the one network, seen by every layout of the minibatch: its rows are views of it
        tape = Tape([W.detach().expand(nb, -1, -1).requires_grad_() for W in mlp.weights],
                    [b.detach().expand(nb, -1).requires_grad_() for b in mlp.biases])
        loss_i, executed = l4v_loss.training_loss(policy, tape.forward, layouts, world, cfg, xi)
        loss_i.sum().backward()
        dWs, dbs = tape.grads()
        grads = [g.mean(0, keepdim=True) for pair in zip(dWs, dbs) for g in pair]   # of the mean loss
        clip_grad_norm_per_scenario(grads, cfg.grad_clip)
        opt.step(grads)
        losses[0, u], lengths[0, u] = loss_i.detach().double().mean(), executed.double().mean()
        bar.update(1)
        bar.set_postfix(slots=float(lengths[0, u]))
    bar.close()
    out = {"state": {k: v.detach().clone() for k, v in mlp.state_dict().items()},
           "seconds": time.perf_counter() - t0, "loss": losses, "train_slots": lengths}
    _PRETRAINED[key] = out
    return out


class frozen_policy:
    """The one pretrained network acting on any batch of layouts of ``world`` (K <= the
    pretrained K: missing users are finished phantoms, see the module docstring)."""

    def __init__(self, state: dict, world: WorldConfig, pretrained_users: int):
        N = world.num_users
        if N > pretrained_users:
            raise ValueError(f"l4v_zeroshot: the policy was pretrained on {pretrained_users} users; its fixed "
                             f"input cannot take num_users={N}")
        self.N, self.pad = N, pretrained_users - N
        self.head = l4v.policy_from_state(state, world, learn_allocation=True)
        self.mlp = self.head.mlp

    def __call__(self, obs: torch.Tensor) -> dict:
        N, P = self.N, self.pad
        if P:
            q, rel, d = obs[:, :2], obs[:, 2:2 + 2 * N].unflatten(-1, (N, 2)), obs[:, 2 + 2 * N:]
            obs = observe(q, torch.cat((rel, rel[:, :1].expand(-1, P, -1)), 1),
                          torch.cat((d, d.new_zeros(len(d), P)), 1))
        a = self.head.act(obs, lambda x: self.mlp(x.unsqueeze(0)).squeeze(0))
        if P:   # the allocation over the real users, renormalised
            alloc = a["alloc"][:, :N]
            a["alloc"] = alloc / alloc.sum(-1, keepdim=True)
        return a


def configs(world: WorldConfig, budget: dict):
    """``(pretraining world, ZeroShotConfig, L4VConfig, the L4V fields of budget)`` of a
    test world and a shard's budget: what ``pretrain`` is called with (also by
    ``benchmarks/bench_pretrain.py``, which times it alone)."""
    zfields = {f.name for f in dataclasses.fields(ZeroShotConfig)}
    check_budget("l4v_zeroshot", budget, sorted(zfields | {f.name for f in dataclasses.fields(L4VConfig)}))
    zc = ZeroShotConfig(**{k: v for k, v in budget.items() if k in zfields})
    lb = {k: v for k, v in budget.items() if k not in zfields}
    check_budget("l4v_zeroshot", lb, L4VConfig)        # its integers are whole numbers
    cfg = replace(L4VConfig(), **lb, learn_allocation=True)
    return world.replace(num_users=zc.pretrain_users, area_size=zc.pretrain_area), zc, cfg, lb


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0, train_noise: str | None = None,
          eval_rollouts: int = 1, progress: bool = False, **budget) -> Solution:
    """Pretrain (or reuse) the one policy and test it on ``scenarios`` (see the module
    docstring).  ``budget``: ``ZeroShotConfig`` and ``L4VConfig`` fields."""
    pre_world, zc, cfg, lb = configs(world, budget)
    scenarios.check_world(world)
    if not world.deterministic_channel and train_noise != "resample":
        raise ValueError("l4v_zeroshot: a stochastic world needs train_noise='resample' (fresh draws per update)")
    pre = pretrain(pre_world, zc, cfg, progress)
    extra = {"pretrain_seconds": pre["seconds"], "pretrain_layouts": zc.pretrain_layouts,
             "pretrain_updates": zc.pretrain_updates,
             "pretrain_batch": zc.pretrain_batch, "finetune": zc.finetune}
    history = {"pretrain_loss": pre["loss"], "pretrain_slots": pre["train_slots"]}
    if zc.finetune:
        sol = l4v.solve(scenarios, world, seed=seed, first=first, train_noise=train_noise,
                        eval_rollouts=eval_rollouts, progress=progress, init=pre["state"],
                        **{**lb, "learn_allocation": True, "max_updates": zc.finetune, "conv_tol": 0.0})
        sol.metrics = sol.metrics.assign(**extra)
        return Solution("l4v_zeroshot", sol.metrics, sol.trajectories, {**sol.history, **history}, sol.policy)

    policy = frozen_policy(pre["state"], world, zc.pretrain_users)
    B, dtype = len(scenarios), scenarios.dtype
    trials = trial_indices(first, B)
    R = 1 if world.deterministic_channel else eval_rollouts
    eval_noise = None if world.deterministic_channel else evaluation_draws(world, B, R, seed, first=trials, dtype=dtype)
    tables, trajs = [], {}
    with torch.no_grad():
        closed_loop_rollout(policy, scenarios[0], world, noise=None if eval_noise is None else eval_noise[:1, 0])
        for i in range(B):            # one mission at a time, as deployed, each timed
            for r in range(R):
                eps = None if eval_noise is None else eval_noise[i:i + 1, r]
                t1 = time.perf_counter()
                roll, acts = closed_loop_rollout(policy, scenarios[i], world, noise=eps)
                seconds = time.perf_counter() - t1
                tables.append(mission_metrics(scenarios[i], world, roll, train_seconds=0.0, exec_seconds=seconds,
                                              updates=0, noise=eps, first=trials[i], rollout=r, allocation="free"))
                for k, v in {"positions": roll.positions, "backlog": roll.backlog, **acts}.items():
                    trajs.setdefault(k, []).append(v[0])
    metrics = pd.concat(tables).sort_values(["scenario", "rollout"], kind="stable").reset_index(drop=True)
    metrics = metrics.assign(converged_at=-1, **extra)
    trajectories = {k: torch.stack(v).unflatten(0, (B, R)) if R > 1 else torch.stack(v) for k, v in trajs.items()}
    return Solution("l4v_zeroshot", metrics, trajectories, history, policy)


# Profile budgets: the smoke profile also caps the training rollouts at 100 slots
# (evaluation keeps the 500-slot horizon).
METHOD = Method(
    name="l4v_zeroshot", label="L4V, zero-shot", config=ZeroShotConfig, solve=solve,
    execute=variant_execute("l4v_zeroshot"), role="variant",
    trained=True, color="tab:pink", marker="*", fast=False,
    columns=("converged_at", "diverged", "diverged_at", "finetune", "pretrain_batch", "pretrain_layouts",
             "pretrain_seconds", "pretrain_updates"),
    budgets={"smoke": {"pretrain_layouts": 32, "train_slots": 100}, "quick": {"pretrain_layouts": 32}})

