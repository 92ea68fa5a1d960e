"""Rows that agree with their trajectories, and trajectories that agree with the world model.

Every metric of a row that follows from the executed mission (completion slot, success,
delivered data, average rate, energy, path length, largest step; for a fleet or a no-fly
mission also the fleet distance, clearance and collision) is computed by the one scorer
(``solution.mission_metrics``, ``solution.fleet_mission_metrics``) from the positions and
backlog saved in the shard's ``.pt``, and must agree to rounding.  The trajectories are
checked against the world model: they start at the shard's seeded scenario's start, with
its demand; no step is longer than ``v_max``; and until the mission ends every slot's
backlog is ``d[t+1] = max(0, d[t] - tau R(q[t+1]))`` from the saved position (the saved
allocation or the equal split, the shard's evaluation channel draws).  An edited row fails
by name (shard, trial, column); a forgery has to rewrite the trajectories consistently with
the world model, which is a re-computation, and ``verify`` re-runs that from the seed.

Not re-derived: the lower bound (a function of the scenario and the channel draw, not of
the trajectory), ``min_separation`` (it depends on the fleet's formation slots), timings,
training counters and the planners' own diagnostics (tour length, turn variation).  A
deployed policy that allocated the radio itself has no saved allocation: its backlog is
held to the channel's capacity (``_served``) rather than replayed exactly.
"""
from __future__ import annotations

import sys

import numpy as np
import pandas as pd
import torch

__all__ = ["DERIVED", "problems"]

# The columns re-derived, where a row carries them.
DERIVED = ("completion_slots", "success", "delivered", "avg_rate", "energy", "path_length", "max_step",
           "fleet_distance", "min_clearance", "collided", "completion_raw")

RTOL = 1e-9        # the same float64 arithmetic on the same saved floats: agreement to rounding
ATOL = 1e-9        # a value near 0, where a relative tolerance means nothing
STEP_RTOL = 1e-6   # v_max itself rounded to float32; the positions' own rounding is added (_step_tol)
SHARE_RTOL = 1e-6  # a softmax allocation sums to 1 within float32 rounding


def _scenarios(shard):
    """The shard's seeded scenarios, drawn as its method draws them (``shard.run_group``)."""
    from paper_artifact import methods
    from paper_artifact.world.model import sample_scenarios
    solve = methods.get(shard.method).solve
    sample = getattr(sys.modules[solve.__module__], "sample_scenarios", sample_scenarios)
    return sample(shard.world, shard.n, shard.seed, first=shard.first)


def _rows(traj: torch.Tensor, n: int, per_trial: int) -> torch.Tensor:
    """``traj`` with one leading row per table row: a rollout axis after the scenario axis
    (``[n, R, ...]``) is flattened, trial-major like the table."""
    if traj.dim() >= 4 and tuple(traj.shape[:2]) == (n, per_trial):
        return traj.flatten(0, 1)
    return traj


def derived(shard, table: pd.DataFrame, artifacts: dict) -> pd.DataFrame:
    """The scorer's metrics of the trajectories in ``artifacts`` (one row per table row)."""
    from paper_artifact.world.fleet import FleetRollout, starts
    from paper_artifact.world.solution import fleet_mission_metrics, mission_metrics
    from paper_artifact.world.model import Rollout
    traj = artifacts["trajectories"]
    per_trial = len(table) // shard.n
    positions = _rows(traj["positions"], shard.n, per_trial)
    backlog = _rows(traj["backlog"], shard.n, per_trial)
    scen = _scenarios(shard)
    if per_trial > 1:
        scen = scen[torch.arange(shard.n).repeat_interleave(per_trial)]
    kw = dict(train_seconds=0.0, exec_seconds=0.0, updates=0, first=shard.first, bound=False)
    if "collided" in table:          # a fleet (or one AAV among obstacles): [B, T+1, M, 2]
        if positions.dim() == 3:
            positions = positions.unsqueeze(2)
        roll = FleetRollout(positions, backlog, None)
        m = fleet_mission_metrics(scen, shard.world, roll, starts(scen, positions.shape[2]), **kw)
    else:
        m = mission_metrics(scen, shard.world, Rollout(positions, backlog, None), **kw)
    m["_served_slot"], m["_served"] = _served(shard, scen, positions, backlog, traj, per_trial)
    m["_finite"] = (torch.isfinite(positions).reshape(len(positions), -1).all(1)
                    & torch.isfinite(backlog).reshape(len(backlog), -1).all(1)).numpy()
    m["_start"] = (positions[:, 0].reshape(len(positions), -1, 2) == scen.start.unsqueeze(1)).all((1, 2)).numpy()
    m["_demand"] = (backlog[:, 0] == scen.demand).all(1).numpy()
    q = positions.double()           # the steps of the saved float32 positions, without new rounding
    step = torch.linalg.vector_norm(q[:, 1:] - q[:, :-1], dim=-1)
    m["_step"] = step.reshape(len(step), -1).amax(1).numpy()
    m["_step_tol"] = (4 * torch.finfo(positions.dtype).eps * q.abs().reshape(len(q), -1).amax(1)).numpy()
    return m


def _channel(shard, n: int, per_trial: int, fleet: int, dtype):
    """The fading ``xi [B, T, M, N]`` the shard's rows were executed on (None: xi = 1) and the
    world they were executed in: the held-out evaluation draws ``(seed, trial, "channel", r)``
    that every method is scored on, in the deployment's channel for a deployment shard."""
    from paper_artifact.world.deploy import condition_world
    from paper_artifact.world.fleet import fleet_evaluation_draws
    from paper_artifact.world.model import evaluation_draws, fading, trial_indices
    world = shard.world if "deploy" not in shard.options else condition_world(shard.world, shard.options["deploy"])
    if world.deterministic_channel:
        return None, world
    trials = trial_indices(shard.first, n)
    if fleet > 1:
        noise = fleet_evaluation_draws(world, n, fleet, per_trial, shard.seed, first=trials, dtype=dtype)
    else:
        noise = evaluation_draws(world, n, per_trial, shard.seed, first=trials, dtype=dtype).unsqueeze(-3)
    return fading(noise.flatten(0, 1), world), world


def _served(shard, scen, positions, backlog, traj, per_trial):
    """Per row, the first slot before the mission ended (it is frozen after) whose saved
    backlog is not the world model's ``d[t+1] = max(0, d[t] - tau R(q[t+1]))`` from the saved
    position (0: none), and what differs there.  With the allocation saved (or the equal
    split) ``R`` is the world's rate and must agree to float32 rounding; a policy that
    allocated the radio itself without its allocation saved (a deployment) is held to the
    channel's capacity instead: no backlog grows, and the shares ``served_i / (N tau R_i)``
    of the equal-split rate ``R_i`` sum to at most 1 (the allocation is a softmax)."""
    from paper_artifact.world.fleet import link_rates
    from paper_artifact.world.model import completion_slots
    q = positions if positions.dim() == 4 else positions.unsqueeze(2)        # [B, T+1, M, 2]
    M, T = q.shape[2], q.shape[1] - 1
    xi, world = _channel(shard, shard.n, per_trial, M, positions.dtype)
    alloc = traj.get("alloc")
    if alloc is not None:
        alloc = _rows(alloc, shard.n, per_trial)
        alloc = alloc if alloc.dim() == 4 else alloc.unsqueeze(2)           # [B, T, M, N]
    rel = scen.users[:, None, None] - q[:, 1:, :, None]                      # [B, T, M, N, 2]
    rate = link_rates(rel, alloc, None if xi is None else xi[:, :T], world).sum(2)   # [B, T, N]
    live = torch.arange(T)[None, :] < completion_slots(backlog, world)[:, None]
    tol = 4 * torch.finfo(backlog.dtype).eps * backlog[:, :1].amax((1, 2), keepdim=True)  # [B, 1, 1]
    before, after = backlog[:, :-1], backlog[:, 1:]
    if alloc is None and (shard.options.get("learn_allocation") or shard.options.get("heuristic_allocation")):
        served = before - after
        share = ((served - tol).clamp(min=0) / (world.num_users * world.tau * rate)).sum(-1)
        bad = ((share > 1 + SHARE_RTOL) | (served < -tol).any(-1)) & live
        what = lambda i, t: (f"backlog serves shares summing to {float(share[i, t - 1]):.6g} of the channel "
                             f"at slot {t} (at most 1)")
    else:
        expected = torch.clamp(before - world.tau * rate, min=0.0)
        bad = ((expected - after).abs() > tol).any(-1) & live
        what = lambda i, t: (f"backlog at slot {t} is {after[i, t - 1].tolist()}, the world model gives "
                             f"{expected[i, t - 1].tolist()} from its position")
    first = torch.where(bad.any(1), bad.to(torch.int8).argmax(1) + 1, torch.zeros(len(bad), dtype=torch.long))
    return first.numpy(), [what(i, int(t)) if t else "" for i, t in enumerate(first.tolist())]


def _agree(saved: pd.Series, derived: pd.Series) -> np.ndarray:
    """Per row: the saved value is the re-derived one (booleans and integers exactly, floats
    to rounding, NaN where NaN)."""
    if saved.dtype == bool or derived.dtype == bool:
        return saved.to_numpy() == derived.to_numpy()    # a bool saved as text ("yes") disagrees
    a = pd.to_numeric(saved, errors="coerce").to_numpy(float)      # text where a number belongs: NaN
    return np.isclose(a, derived.to_numpy(float), rtol=RTOL, atol=ATOL, equal_nan=True) & (
        saved.isna().to_numpy() | ~np.isnan(a))


def problems(shard, table: pd.DataFrame, artifacts: dict) -> list[str]:
    """How the rows of ``table`` disagree with the trajectories of ``artifacts``: one line
    per (trial, column), e.g. ``trial 3 (rollout 0): completion_slots 40, its trajectory
    gives 87``."""
    traj = artifacts.get("trajectories") if isinstance(artifacts, dict) else None
    if not isinstance(traj, dict) or not {"positions", "backlog"} <= set(traj):
        return ["the artifact holds no trajectories (positions, backlog) to check the rows against"]
    try:
        m = derived(shard, table, artifacts)
    except (RuntimeError, IndexError, KeyError, TypeError, ValueError) as err:   # shapes that fit no table of this shard
        return [f"its trajectories do not fit its rows ({type(err).__name__}: {str(err).splitlines()[0]})"]
    checks = {   # per row: True where it holds
        "_finite": m["_finite"].to_numpy(), "_start": m["_start"].to_numpy(), "_demand": m["_demand"].to_numpy(),
        "_step": m["_step"].to_numpy() <= shard.world.v_max * (1 + STEP_RTOL) + m["_step_tol"].to_numpy(),
        "_served": m["_served_slot"].to_numpy() == 0,
        **{col: _agree(table[col], m[col]) for col in DERIVED if col in table and col in m}}
    out = []
    rollout = table["rollout"] if "rollout" in table else None
    for i in np.flatnonzero(~np.logical_and.reduce(list(checks.values()))):
        where = f"trial {table['scenario'].iloc[i]}" + (
            f" (rollout {rollout.iloc[i]})" if rollout is not None and len(table) > shard.n else "")
        for name, holds in checks.items():
            if not holds[i]:
                out.append(f"{where}: {_say(name, i, table, m, shard.world.v_max)}")
    return out


def _say(name: str, i: int, table: pd.DataFrame, m: pd.DataFrame, v_max: float) -> str:
    """What check ``name`` of ``problems`` found in row ``i``."""
    if name == "_finite":
        return "trajectory or backlog is not finite (NaN or inf)"
    if name == "_start":
        return "trajectory does not start at its scenario's start"
    if name == "_demand":
        return "backlog does not start at its scenario's demand"
    if name == "_step":
        return f"trajectory has a step of {m['_step'].iloc[i]:.6g} > v_max {v_max}"
    if name == "_served":
        return m["_served"].iloc[i]
    return f"{name} {table[name].iloc[i]}, its trajectory gives {m[name].iloc[i]}"
