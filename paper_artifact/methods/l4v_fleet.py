"""L4V for M AAVs under one radio budget, optionally around a no-fly region (Sec. VI-J,
Fig. stress c, d): the released L4V (``l4v.py``: loss, AdamW, per-scenario clipping, the
convergence rule, one independent 64-64-32 network per scenario) on the fleet world model
(``fleet.py``).

* The controller sees the joint state ``[q_1..q_M, (w_i - q_j)_{j,i}, d]`` and has a heading
  and a speed head per AAV and ``M N`` allocation logits under one global softmax
  (``fleet.py``: the total radio budget equals one AAV's).
* The training loss is the released one with every per-AAV term summed over the AAVs
  (out-of-area penalty, heading smoothness, heading pre-activation) plus the separation
  penalty ``w_sep sum_t relu(d_sep - |q_j - q_k|)^2`` over AAV pairs, in training only.
  Plain readings: ``d_sep = 2 sqrt(delta)`` (the clamp-disk diameter), ``w_sep = 1`` in
  released-loss units (added to the loss as is, not divided by ``sum_i D_i``).
* On ``obstacle.ObstacleScenarios``: an *aware* policy (``aware=True``) sees ``(c - q_j, r)``
  appended to its observation and trains with the barrier ``w_b sum_t relu(r + 0.20 -
  |q[t] - c|)^2`` (``w_b = 250``; squared, not divided by ``sum_i D_i``: the plain reading;
  ``barrier_hinge="linear"`` is the sensitivity); an *unaware* one is the nominal L4V on the
  same layouts.  Both are scored with the hard collision indicator
  (``solution.fleet_mission_metrics``).

With ``fleet=1`` and no obstacle this is ``l4v.solve`` exactly (same weights, draws, loss,
updates and metrics; tested), so the one-AAV arm of a comparison is the nominal L4V.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace

import pandas as pd
import torch

from paper_artifact.world import fleet as F
from paper_artifact.world import obstacle
from paper_artifact.methods.nets import BatchedMLP
from paper_artifact.world.solution import FLEET_COLUMNS, Solution, fleet_mission_metrics
from paper_artifact.world.model import Scenarios, WorldConfig, trial_indices
from paper_artifact.methods.l4v import LOSS_PRESETS, L4VConfig, check_solve_args
from paper_artifact.methods.l4v_train import optimizer, train, training_fading
from paper_artifact.methods.spec import Method, variant_execute

__all__ = ["FleetConfig", "FleetPolicy", "solve", "training_loss", "D_SEP"]

D_SEP = 2 * math.sqrt(WorldConfig().delta)   # the clamp-disk diameter, about 0.632


@dataclass(frozen=True)
class FleetConfig:
    """The structural options, in one place (the L4V hyperparameters are ``L4VConfig``'s)."""

    fleet: int = 1                       # M AAVs
    d_sep: float = D_SEP                 # minimum inter-AAV distance of the penalty
    w_sep: float = 1.0                   # its weight (released-loss units)
    aware: bool = False                  # obstacle in the observation and the barrier in the loss
    barrier_weight: float = obstacle.WEIGHT
    barrier_buffer: float = obstacle.BUFFER
    barrier_hinge: str = "squared"

    def __post_init__(self):
        F._check_fleet(self.fleet)
        if not isinstance(self.aware, bool):
            raise ValueError(f"FleetConfig.aware must be a bool, got {self.aware!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("d_sep", "w_sep", "barrier_weight", "barrier_buffer") and (
                    isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0 or math.isinf(v)):
                raise ValueError(f"FleetConfig.{f.name} must be a finite number >= 0, got {v!r}")
        if self.barrier_hinge not in ("squared", "linear"):
            raise ValueError(f"FleetConfig.barrier_hinge must be 'squared' or 'linear', got {self.barrier_hinge!r}")

    @property
    def formation(self) -> int:
        """Slots two AAVs from one start need before they can be ``d_sep`` apart."""
        return math.ceil(self.d_sep / (2 * WorldConfig().v_max) - 1e-9)


class FleetPolicy:
    """Heads on a ``BatchedMLP``: per AAV ``j`` a heading ``pi tanh(z_j)`` (output ``2j``) and a
    speed ``v_max sigmoid`` (output ``2j + 1``); then ``M N`` allocation logits under one
    softmax, reshaped ``[M, N]``.  For M = 1 the layout of ``l4v.L4VPolicy``.  ``obstacle``:
    ``(centre, radius)`` of the rows it acts on, appended to the observation (aware)."""

    def __init__(self, mlp: BatchedMLP, world: WorldConfig, fleet: int, learn_allocation: bool, obstacle=None):
        self.mlp, self.world, self.fleet, self.learn_allocation = mlp, world, fleet, learn_allocation
        self.obstacle = obstacle

    def act(self, obs: torch.Tensor, forward=None, obstacle_rows=None) -> dict:
        geo = obstacle_rows if obstacle_rows is not None else self.obstacle
        if geo is not None:
            obs = obstacle.observe(obs, *geo, fleet=self.fleet)
        out = (forward or self.mlp)(obs)
        M = self.fleet
        z = out[..., 0:2 * M:2]
        a = {"z": z, "heading": math.pi * torch.tanh(z),
             "speed": self.world.v_max * torch.sigmoid(out[..., 1:2 * M:2])}
        if self.learn_allocation:
            a["alloc"] = torch.softmax(out[..., 2 * M:], -1).unflatten(-1, (M, self.world.num_users))
        return a

    __call__ = act


def training_loss(policy: FleetPolicy, forward, scenarios: Scenarios, world: WorldConfig, cfg: L4VConfig,
                  fc: FleetConfig, xi: torch.Tensor | None = None, geo=None):
    """One closed-loop training rollout of every row; the per-row loss ``[B]`` and the executed
    slots.  The terms are ``l4v_loss.training_loss``'s (collected per slot, summed in float64 on
    the stacked slots), summed over the AAVs, plus the separation penalty and the barrier."""
    users = scenarios.users
    M = fc.fleet
    q, d = F.starts(scenarios, M), scenarios.demand
    rel = users.unsqueeze(1) - q.unsqueeze(-2)
    alive = torch.ones(len(scenarios), dtype=torch.bool)
    al, qs, ds, zs, hs = [], [], [], [], []
    for t in range(cfg.train_slots or world.horizon):
        a = policy.act(F.observe(q, rel, d), forward, geo)
        q, d, _, rel = F.step(q, d, users, a["speed"], a["heading"], world, a.get("alloc"),
                              None if xi is None else xi[:, t])
        al.append(alive), qs.append(q), ds.append(d), zs.append(a["z"]), hs.append(a["heading"])
        alive = alive & (d.detach().sum(-1) >= world.done_threshold)
        if not bool(alive.any()):
            break

    def total(x):   # float64 sums over the slots, as in l4v_loss._Segment.terms
        return x.sum(1, dtype=torch.float64)

    m = torch.stack(al, 1).to(d.dtype)                                   # [B, slots]: alive before the slot
    Q = torch.stack(qs, 1)                                               # [B, slots, M, 2]
    cost = torch.stack(ds, 1).sum(-1)
    if cfg.position_penalty:
        cost = cost + cfg.position_penalty * torch.relu(Q.abs().sum(-1) - world.area_size).sum(-1)
    executed = total(m).to(d.dtype)
    scale = 1.0 / scenarios.demand.sum(-1) if cfg.normalize_by_demand else 1.0
    loss = scale * total(m * cost).to(d.dtype)
    if cfg.heading_preact_l2:
        loss = loss + cfg.heading_preact_l2 * total(m * (torch.stack(zs, 1) ** 2).sum(-1)).to(d.dtype)
    if cfg.energy_gamma:
        raise ValueError("l4v_fleet: energy_gamma is not supported (set it on l4v)")
    if cfg.smooth_beta:
        h = torch.stack(hs, 1)
        dh2 = ((h[:, 1:] - h[:, :-1]) ** 2).sum(-1)
        loss = loss + cfg.smooth_beta * total(m[:, 1:] * dh2).to(d.dtype) / (executed - 1).clamp(min=1)
    if M > 1 and fc.w_sep:
        gap = torch.relu(fc.d_sep - F.separation_pairs(Q))
        loss = loss + fc.w_sep * total(m * (gap * gap).sum(-1)).to(d.dtype)
    if geo is not None and fc.aware and fc.barrier_weight:
        pen = obstacle.barrier(Q if M > 1 else Q[:, :, 0], *geo, buffer=fc.barrier_buffer, hinge=fc.barrier_hinge)
        loss = loss + fc.barrier_weight * total(m * pen).to(d.dtype)
    return loss, executed


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0, loss: str = "released",
          train_noise: str | None = None, eval_rollouts: int = 1, progress: bool = False,
          fleet: int = 1, d_sep: float = D_SEP, w_sep: float = 1.0, aware: bool = False,
          barrier_weight: float = obstacle.WEIGHT, barrier_buffer: float = obstacle.BUFFER,
          barrier_hinge: str = "squared", **budget) -> Solution:
    """Train one fleet policy per scenario and execute it, frozen, on ``eval_rollouts`` held-out
    draws (``fleet.fleet_evaluation_draws``).  ``budget`` overrides ``L4VConfig`` fields; the
    stochastic-channel protocol is ``l4v.solve``'s (``train_noise="resample"``: a fresh
    training draw per update, ``(seed, trial, "channel_train", update)`` per link)."""
    check_solve_args("l4v_fleet", budget, loss, train_noise, eval_rollouts)
    for name in ("heading", "select"):          # the attribution study's repairs are single-AAV options
        if name in budget and budget[name] != getattr(L4VConfig(), name):
            raise ValueError(f"l4v_fleet: {name}={budget[name]!r} is an option of single-AAV L4V only "
                             f"(l4v_fleet uses {getattr(L4VConfig(), name)!r})")
    fc = FleetConfig(fleet, d_sep, w_sep, aware, barrier_weight, barrier_buffer, barrier_hinge)
    cfg = replace(L4VConfig(), **{**LOSS_PRESETS[loss], **budget})
    if cfg.heuristic_allocation or cfg.energy_gamma:
        raise ValueError("l4v_fleet: heuristic_allocation and energy_gamma are not supported")
    if aware and not isinstance(scenarios, obstacle.ObstacleScenarios):
        raise ValueError("l4v_fleet: aware=True needs obstacle.ObstacleScenarios (a no-fly region)")
    scenarios.check_world(world)
    B, N, M, dtype = len(scenarios), world.num_users, fc.fleet, scenarios.dtype
    trials = trial_indices(first, B)
    geo = (scenarios.centre, scenarios.radius) if aware else None
    eval_noise = None
    if not world.deterministic_channel:
        if train_noise is None:
            raise ValueError("l4v_fleet: the world has a stochastic channel: train_noise must be 'resample' "
                             "or 'fixed'")
        eval_noise = F.fleet_evaluation_draws(world, B, M, eval_rollouts, seed, first=trials, dtype=dtype)
    extra = 2 * M + 1 if aware else 0
    mlp = BatchedMLP(B, F.obs_dim(N, M) + extra, 2 * M + (M * N if cfg.learn_allocation else 0), seed=seed,
                     first=first, dtype=dtype)
    policy = FleetPolicy(mlp, world, M, cfg.learn_allocation, geo)
    opt = optimizer(mlp, cfg)
    train_slots = cfg.train_slots or world.horizon
    train_xi = training_fading(world, train_noise, eval_noise, lambda idx, e: F.fleet_noise(
        world, len(idx), M, train_slots, seed, first=[trials[i] for i in idx.tolist()], dtype=dtype,
        stream="channel_train", draw=e))

    def rollout_loss(idx, forward, e):
        rows_geo = None if geo is None else (geo[0][idx], geo[1][idx])
        return training_loss(policy, forward, scenarios[idx], world, cfg, fc, train_xi(idx, e), rows_geo)

    updates, converged_at, history, train_seconds, marks = train(mlp, opt, rollout_loss, cfg, B, progress)

    R = 1 if eval_noise is None else eval_noise.shape[1]
    q0 = F.starts(scenarios, M)
    tables, trajs = [], []
    for r in range(R):
        eps = None if eval_noise is None else eval_noise[:, r]
        t1 = time.perf_counter()
        with torch.no_grad():
            roll, acts = F.closed_loop_rollout(policy, scenarios, world, q0, noise=eps)
        exec_seconds = (time.perf_counter() - t1) / B
        m = fleet_mission_metrics(scenarios, world, roll, q0, train_seconds=train_seconds,
                                  exec_seconds=exec_seconds, updates=updates, noise=eps, first=first, rollout=r,
                                  allocation="free" if cfg.learn_allocation else "equal",
                                  formation=fc.formation if M > 1 else 0)
        m["converged_at"] = converged_at.numpy()
        m["diverged"] = (marks["diverged_at"] >= 0).numpy()     # the shared loop's divergence stop
        m["diverged_at"] = marks["diverged_at"].numpy()
        tables.append(m)
        positions = roll.positions[:, :, 0] if M == 1 else roll.positions
        trajs.append({"positions": positions, "backlog": roll.backlog,
                      **{k: (v[:, :, 0] if M == 1 and k in ("speed", "heading", "z", "alloc") else v)
                         for k, v in acts.items()}})
    metrics = pd.concat(tables).sort_values(["scenario", "rollout"], kind="stable").reset_index(drop=True)
    trajectories = trajs[0] if R == 1 else {k: torch.stack([t[k] for t in trajs], 1) for k in trajs[0]}
    return Solution(method="l4v_fleet", metrics=metrics, trajectories=trajectories, history=history, policy=policy)


# Profile budgets: the smoke profile also caps the training rollouts at 100 slots
# (evaluation keeps the 500-slot horizon).
METHOD = Method(
    name="l4v_fleet", label="L4V, M AAVs", config=L4VConfig, solve=solve,
    execute=variant_execute("l4v_fleet"), role="variant",
    trained=True, color="tab:cyan", marker="v", fast=False,
    columns=("converged_at", "diverged", "diverged_at", *FLEET_COLUMNS),
    budgets={"smoke": {"max_updates": 10, "train_slots": 100}, "quick": {"max_updates": 20}})

