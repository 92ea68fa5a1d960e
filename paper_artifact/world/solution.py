"""What every method returns: one ``Solution`` with the same per-scenario metrics.

All metrics are computed here, from executed trajectories on the world model, so no
method scores itself: completion time, success, delivered demand, average collection
rate (delivered demand / mission length, the paper's definition, not the released
code's initial-demand one), propulsion energy and path length up to completion.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import torch

from paper_artifact.world.bounds import completion_lower_bound
from paper_artifact.world.energy import energy_per_slot
from paper_artifact.world.model import Rollout, Scenarios, WorldConfig, completion_slots, trial_indices

__all__ = ["Solution", "mission_metrics", "fleet_mission_metrics", "on_held_out_draws", "METRIC_COLUMNS", "FLEET_COLUMNS",
           "check_budget"]

# the columns ``fleet_mission_metrics`` adds (a fleet or a no-fly mission)
FLEET_COLUMNS = ("fleet_distance", "min_separation", "min_clearance", "collided", "completion_raw")
METRIC_COLUMNS = [
    "scenario", "rollout", "completion_slots", "success", "lower_bound", "delivered", "avg_rate",
    "energy", "path_length", "max_step", "train_seconds", "exec_seconds", "updates",
    "batch_size",
]


@dataclass
class Solution:
    """``metrics``: one row per scenario (``METRIC_COLUMNS``).  ``trajectories``:
    ``positions [B,T+1,2]``, ``backlog [B,T+1,N]`` and the executed controls; from the
    completion slot on a mission is frozen at its final state.  ``history``: per-update
    training traces ``[B, updates]`` (NaN once a scenario has stopped).  ``policy``:
    whatever the method learned, for reuse (e.g. a ``BatchedMLP``)."""

    method: str
    metrics: pd.DataFrame
    trajectories: dict
    history: dict = field(default_factory=dict)
    policy: object = None


def mission_metrics(scenarios: Scenarios, world: WorldConfig, roll: Rollout, *,
                    train_seconds, exec_seconds, updates, noise=None,
                    first: int = 0, rollout: int = 0, allocation: str = "equal", bound: bool = True) -> pd.DataFrame:
    """Per-scenario metrics of executed rollouts (``roll`` covers at least the mission).

    ``noise`` is the channel draw the rollouts were executed on (``rollout`` numbers it
    among a trial's evaluation draws).  ``allocation="free"`` for a method that allocates
    the radio itself: a user can then receive up to N times the equal-split rate, and only
    the free-allocation lower bound is a bound.  ``bound=False``: ``lower_bound`` is NaN (the
    trajectory's metrics alone, as ``consistency`` re-derives them from a saved rollout)."""
    T = completion_slots(roll.backlog, world)                     # [B]
    B, Tp1 = roll.positions.shape[:2]
    steps = torch.linalg.vector_norm(roll.positions[:, 1:] - roll.positions[:, :-1], dim=-1)
    in_mission = torch.arange(Tp1 - 1)[None, :] < T[:, None]     # slots 0..T-1 were executed
    steps = torch.where(in_mission, steps, torch.zeros_like(steps))
    energy = (energy_per_slot(steps.double(), world) * in_mission).sum(1)
    end = roll.backlog[torch.arange(B), T.clamp(max=Tp1 - 1)]    # backlog at completion / cap
    delivered = (scenarios.demand - end).sum(-1).double()

    def per(x):
        x = torch.as_tensor(x, dtype=torch.float64)
        return x.expand(B) if x.dim() == 0 else x

    return pd.DataFrame({
        "scenario": np.asarray(trial_indices(first, B), dtype=np.int64),
        "rollout": rollout,
        "completion_slots": T.numpy(),
        "success": (roll.backlog[:, 1:world.horizon + 1].sum(-1) < world.done_threshold).any(1).numpy(),
        "lower_bound": completion_lower_bound(scenarios, world, noise=noise, allocation=allocation).numpy()
        if bound else np.full(B, np.nan),
        "delivered": delivered.numpy(),
        "avg_rate": (delivered / T.double()).numpy(),
        "energy": energy.numpy(),
        "path_length": steps.double().sum(1).numpy(),
        "max_step": steps.double().amax(1).numpy(),
        "train_seconds": per(train_seconds).numpy(),
        "exec_seconds": per(exec_seconds).numpy(),
        "updates": per(updates).numpy().astype("int64"),
        "batch_size": B,
    })[METRIC_COLUMNS]


def fleet_mission_metrics(scenarios: Scenarios, world: WorldConfig, roll, q0: torch.Tensor, *,
                          train_seconds, exec_seconds, updates, noise=None, first: int = 0, rollout: int = 0,
                          allocation: str = "equal", formation: int = 0, bound: bool = True) -> pd.DataFrame:
    """``mission_metrics`` of M AAVs (``fleet.FleetRollout``, from ``q0 [B,M,2]``, on ``noise
    [B,T,M,N,3]``), plus ``fleet_distance`` (every AAV's path up to completion or the cap,
    summed; also ``path_length``), ``min_separation`` (the smallest inter-AAV distance over
    slots ``formation..completion``: AAVs that start together need a few slots to separate;
    NaN for one AAV), ``min_clearance`` and ``collided``.  Energy is the fleet's, the lower
    bound ``fleet.lower_bound``.  For M = 1 the common columns are ``mission_metrics``' own.

    On ``obstacle.ObstacleScenarios`` the no-fly region is scored with the hard indicator
    (every executed segment, ``obstacle.clearance``): a collided rollout is a failure, its
    ``completion_slots`` is the horizon and ``success`` False (``completion_raw`` keeps the
    slot at which its backlog was cleared).  Elsewhere ``min_clearance`` is NaN."""
    from paper_artifact.world import fleet, obstacle
    M = roll.positions.shape[2]
    m = mission_metrics(scenarios, world, roll.aav(0), train_seconds=train_seconds, exec_seconds=exec_seconds,
                        updates=updates, noise=None if noise is None else noise[:, :, 0], first=first,
                        rollout=rollout, allocation=allocation, bound=bound)
    T = torch.as_tensor(m.completion_slots.to_numpy().copy())
    if M > 1:
        steps = torch.linalg.vector_norm(roll.positions[:, 1:] - roll.positions[:, :-1], dim=-1).double()
        live = (torch.arange(steps.shape[1])[None, :] < T[:, None]).unsqueeze(-1)
        m["energy"] = (energy_per_slot(steps, world) * live).sum((1, 2)).numpy()
        m["path_length"] = (steps * live).sum((1, 2)).numpy()
        m["max_step"] = (steps * live).amax((1, 2)).numpy()
        if bound:
            m["lower_bound"] = fleet.lower_bound(scenarios, world, q0, noise=noise, allocation=allocation).numpy()
    m["fleet_distance"] = m.path_length
    sep = fleet.separation(roll.positions.double())
    t = torch.arange(sep.shape[1])[None, :]
    sep = torch.where((t >= formation) & (t <= T[:, None]), sep, torch.full_like(sep, float("inf"))).amin(1)
    m["min_separation"] = torch.where(torch.isinf(sep), torch.full_like(sep, float("nan")), sep).numpy()
    m["min_clearance"] = float("nan")
    m["collided"] = False
    if isinstance(scenarios, obstacle.ObstacleScenarios):
        clear = obstacle.clearance(roll.positions, T, scenarios.centre, scenarios.radius)
        hit = (clear < 0).numpy()
        m["completion_raw"] = m.completion_slots
        m["min_clearance"], m["collided"] = clear.numpy(), hit
        m.loc[hit, "completion_slots"] = world.horizon
        m.loc[hit, "success"] = False
    return m


def on_held_out_draws(solve, scenarios: Scenarios, world: WorldConfig, *, seed: int, first=0,
                      eval_rollouts: int = 1, **kwargs) -> Solution:
    """``solve`` (a method without its own ``eval_rollouts``: a planner that never samples the
    fading, TSP, SCA) scored on the ``eval_rollouts`` held-out draws ``(seed, trial, "channel",
    r)`` that every other method is scored on, one solve per draw (``noise=``); the rows get
    their ``rollout`` and the trajectories a rollout axis after the scenario axis."""
    from paper_artifact.world.model import evaluation_draws, trial_indices
    if world.deterministic_channel:
        return solve(scenarios, world, seed=seed, first=first, **kwargs)
    noise = evaluation_draws(world, len(scenarios), eval_rollouts, seed, first=trial_indices(first, len(scenarios)),
                             dtype=scenarios.dtype)
    sols = [solve(scenarios, world, seed=seed, first=first, noise=noise[:, r], **kwargs) for r in range(eval_rollouts)]
    metrics = pd.concat([s.metrics.assign(rollout=r) for r, s in enumerate(sols)])
    metrics = metrics.sort_values(["scenario", "rollout"], kind="stable").reset_index(drop=True)
    traj = sols[0].trajectories if eval_rollouts == 1 else {
        k: torch.stack([s.trajectories[k] for s in sols], 1) for k in sols[0].trajectories}
    return Solution(sols[0].method, metrics, traj, sols[0].history, sols[0].policy)


def check_budget(method: str, given: dict, config) -> None:
    """Budget keywords for ``config`` (a config dataclass, or the valid names): unknown
    names are an error that lists the valid ones; a value for an ``int`` field must be a
    whole number (2.5 updates or True episodes are refused here, not deep in torch)."""
    import dataclasses
    import numbers
    fields = {f.name: f for f in dataclasses.fields(config)} if dataclasses.is_dataclass(config) else {}
    valid = list(fields) or list(config)
    unknown = set(given) - set(valid)
    if unknown:
        raise ValueError(f"{method}: unknown budget keyword(s) {sorted(unknown)}; "
                         f"valid: {', '.join(sorted(valid))}")
    for name, value in given.items():
        t = fields[name].type if name in fields else ""
        kind = t if isinstance(t, str) else getattr(t, "__name__", str(t))
        if kind in ("int", "int | None", "Optional[int]") and not (value is None and "None" in kind):
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise ValueError(f"{method}: budget {name} must be an integer, got {value!r}")
