"""Deployment of frozen controllers under a condition the policy was not trained on
(paper Sec. VI-J; Fig. stress a, b, f).

A *condition* is a deployment channel (overrides of the training world: kappa, K_r, nu)
and a set of observation faults (``faults.py``).  Every controller is executed frozen on
``rollouts`` held-out evaluation draws ``(seed, trial, "channel", r)``: the same standard
normals under every condition, so a mismatched channel is the same noise pushed through
another ``(kappa, K_r)`` (reparameterised pairing), and the faults of rollout ``r`` are the
same wherever a condition uses them.  Nothing is trained or updated here.

* ``deploy_policy``: a trained feedback policy (L4V's, rebuilt from the weights its
  training shard saved) under the condition's channel and faults, one batched closed loop
  per rollout (the loop ``l4v.solve`` evaluates with, so the nominal condition gives the
  training shard's own evaluation rows);
* ``deploy_method``: a planner that needs no training (MPC, TSP), run through its own
  ``solve`` on the deployment world with every (trial, rollout) stacked on the batch axis.
  It plans on the deployment world's mean channel (xi = 1, the deployment's nu), never on
  the evaluation draw.  Observation faults are not applied to planners (see the README).

Rows: ``solution.mission_metrics``'s, one per (trial, rollout), plus the turn variation
(``turn_variation``), why a rollout failed (``diagnostics``) and the condition itself.
"""
from __future__ import annotations

import math
import time

import pandas as pd
import torch

from paper_artifact.world import faults as _faults
from paper_artifact.world.solution import Solution, mission_metrics
from paper_artifact.world.model import (Scenarios, WorldConfig, closed_loop_rollout, completion_slots,
                                        evaluation_draws, trial_indices)

__all__ = ["COLUMNS", "CONDITION_KEYS", "check_condition", "condition_world", "turn_variation", "diagnostics",
           "deploy_policy", "deploy_method", "KEPT"]

CONDITION_KEYS = ("world", "faults", "bias_std", "mask_prob")
MISMATCH_FIELDS = ("kappa", "rician_k", "nu")      # what a deployment channel may change
# the columns a deployed rollout adds to its method's (``_columns``)
COLUMNS = ("turn_variation", "turn_variation_resultant", "backlog_left", "users_left", "hover_fraction",
           "final_gap", *(f"deploy.{k}" for k in MISMATCH_FIELDS), "faults")
KEPT = ("positions", "backlog", "speed", "heading")  # the per-rollout trajectories saved
HOVER = 0.05                                        # a slot flown below 5 % of v_max is hovering


def check_condition(condition: dict) -> dict:
    """``condition`` with its defaults; an unknown key, channel field or fault is an error naming it."""
    if not isinstance(condition, dict):
        raise ValueError(f"deploy: a condition is a dict with keys {CONDITION_KEYS}, got {condition!r}")
    bad = set(condition) - set(CONDITION_KEYS)
    if bad:
        raise ValueError(f"deploy: unknown condition key(s) {sorted(bad)}; valid: {', '.join(CONDITION_KEYS)}")
    world = dict(condition.get("world", {}))
    bad = set(world) - set(MISMATCH_FIELDS)
    if bad:
        raise ValueError(f"deploy: condition.world may change only {', '.join(MISMATCH_FIELDS)}, got {sorted(bad)}")
    kinds = list(condition.get("faults", []))
    _faults.check(kinds, condition.get("bias_std", 0.30), condition.get("mask_prob", 0.5))
    return {"world": world, "faults": kinds, "bias_std": condition.get("bias_std", 0.30),
            "mask_prob": condition.get("mask_prob", 0.5)}


def condition_world(world: WorldConfig, condition: dict) -> WorldConfig:
    """The deployment world: the training world with the condition's channel."""
    return world.replace(**check_condition(condition)["world"])


def turn_variation(heading: torch.Tensor, completion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The circular turn variation of each mission over its executed slots ``t = 1..T-1``:
    ``mean_t (1 - cos(theta[t] - theta[t-1]))`` (about mean dtheta^2 / 2 for small turns), and
    the alternative reading ``1 - |mean_t exp(i dtheta_t)|``.  Hover slots count, as in
    J_smooth.  A mission of one slot has no turn (0).  ``heading [B,T]``, ``completion [B]``."""
    h = heading.double()
    dh = h[:, 1:] - h[:, :-1]                                      # column j: dtheta at slot j + 1
    live = (torch.arange(1, h.shape[1])[None] < completion[:, None]).double()
    n = live.sum(1).clamp(min=1)
    tv = ((1 - torch.cos(dh)) * live).sum(1) / n
    c, s = (torch.cos(dh) * live).sum(1) / n, (torch.sin(dh) * live).sum(1) / n
    resultant = torch.where(live.sum(1) > 0, 1 - torch.sqrt(c * c + s * s), torch.zeros_like(c))
    return tv, resultant


def diagnostics(scenarios: Scenarios, world: WorldConfig, positions, backlog, speed) -> dict:
    """Why a rollout failed: the backlog left at completion or the cap, the users still
    unserved (``d_i >= success_tol``), the fraction of executed slots spent hovering, and, for
    a failed mission, the distance from its final position to the nearest unserved user
    (NaN for a mission that succeeded)."""
    T = completion_slots(backlog, world)
    B = len(T)
    end = backlog[torch.arange(B), T.clamp(max=backlog.shape[1] - 1)].double()
    left = end >= world.success_tol
    last = positions[torch.arange(B), T.clamp(max=positions.shape[1] - 1)].double()
    gap = torch.linalg.vector_norm(scenarios.users.double() - last[:, None], dim=-1)
    gap = torch.where(left, gap, torch.full_like(gap, math.inf)).amin(1)
    live = torch.arange(speed.shape[1])[None] < T[:, None]
    hover = ((speed.double() < HOVER * world.v_max) & live).sum(1) / T.double()
    return {"backlog_left": end.sum(1).numpy(), "users_left": left.sum(1).numpy(),
            "hover_fraction": hover.numpy(),
            "final_gap": torch.where(end.sum(1) >= world.done_threshold, gap, math.nan).numpy()}


def _columns(m: pd.DataFrame, scenarios, world, roll_pos, roll_backlog, acts, condition) -> pd.DataFrame:
    T = torch.as_tensor(m.completion_slots.to_numpy().copy())
    tv, res = turn_variation(acts["heading"], T)
    m["turn_variation"], m["turn_variation_resultant"] = tv.numpy(), res.numpy()
    for k, v in diagnostics(scenarios, world, roll_pos, roll_backlog, acts["speed"]).items():
        m[k] = v
    for k in MISMATCH_FIELDS:
        m[f"deploy.{k}"] = getattr(world, k)
    m["faults"] = "+".join(condition["faults"]) or "none"
    return m


def deploy_policy(policy, scenarios: Scenarios, world: WorldConfig, condition: dict, *, seed: int,
                  first=0, rollouts: int, allocation: str = "equal", updates=0) -> Solution:
    """Execute a frozen feedback ``policy`` (trained on ``world``) under ``condition``:
    one row per (trial, rollout); trajectories ``[B, R, ...]``."""
    condition = check_condition(condition)
    deployed = world.replace(**condition["world"])
    scenarios.check_world(deployed)
    B, trials = len(scenarios), trial_indices(first, len(scenarios))
    eps = evaluation_draws(deployed, B, rollouts, seed, first=trials, dtype=scenarios.dtype)
    tables, trajs = [], []
    for r in range(rollouts):
        obs_fn = _faults.draw(condition["faults"], deployed, seed, trials, r, bias_std=condition["bias_std"],
                              mask_prob=condition["mask_prob"], dtype=scenarios.dtype)
        t0 = time.perf_counter()
        with torch.no_grad():
            roll, acts = closed_loop_rollout(policy, scenarios, deployed, noise=eps[:, r], observe_fn=obs_fn)
        m = mission_metrics(scenarios, deployed, roll, train_seconds=0.0, exec_seconds=(time.perf_counter() - t0) / B,
                            updates=updates, noise=eps[:, r], first=first, rollout=r, allocation=allocation)
        tables.append(_columns(m, scenarios, deployed, roll.positions, roll.backlog, acts, condition))
        trajs.append({"positions": roll.positions, "backlog": roll.backlog, **{k: acts[k] for k in KEPT[2:]}})
    metrics = pd.concat(tables).sort_values(["scenario", "rollout"], kind="stable").reset_index(drop=True)
    return Solution(method="deployed", metrics=metrics,
                    trajectories={k: torch.stack([t[k] for t in trajs], 1) for k in KEPT})


def deploy_method(solve, scenarios: Scenarios, world: WorldConfig, condition: dict, *, seed: int,
                  first=0, rollouts: int, **budget) -> Solution:
    """Run a planner's ``solve`` under ``condition``'s channel on every (trial, rollout) at
    once (row ``b R + r``: trial ``b``, draw ``r``); faults are refused (see the module doc)."""
    condition = check_condition(condition)
    if condition["faults"]:
        raise ValueError(f"deploy: observation faults {condition['faults']} are applied to trained policies "
                         "only; a planner holds the true user positions (README, Fig. 6)")
    deployed = world.replace(**condition["world"])
    B, trials = len(scenarios), trial_indices(first, len(scenarios))
    eps = evaluation_draws(deployed, B, rollouts, seed, first=trials, dtype=scenarios.dtype)
    stacked = Scenarios(*(x.repeat_interleave(rollouts, 0) for x in (scenarios.users, scenarios.demand,
                                                                      scenarios.start)))
    sol = solve(stacked, deployed, seed=seed, first=0, noise=eps.flatten(0, 1), **budget)
    m = sol.metrics.copy()
    m["scenario"] = [i for i in trials for _ in range(rollouts)]
    m["rollout"] = list(range(rollouts)) * B
    traj = sol.trajectories
    m = _columns(m, stacked, deployed, traj["positions"], traj["backlog"], traj, condition)
    return Solution(method=sol.method, metrics=m.reset_index(drop=True),
                    trajectories={k: traj[k].unflatten(0, (B, rollouts)) for k in KEPT}, policy=None)
