"""A shard, the unit of work: one method on one setting for a block of trials.

``shards`` expands an experiment under a profile into its shards; a shard's key hashes
everything its result depends on (``Shard.key``), so a rerun skips finished shards and a
changed spec recomputes only what changed.  ``run_group`` solves one shard, or a group of
shards trained together, into tidy tables and artifacts; it is pure in its inputs, so it
can run in another process or on a Dask worker.  Storing and reading results is
``experiments``'s.

Scenarios are paired: trial ``i`` of a setting is the same layout for every method
(``sample_scenarios(world, ..., seed)``, scenario ``i`` depending only on ``(seed, i)``).
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import functools
import hashlib
import inspect
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from paper_artifact.runs import deployment
from paper_artifact import methods as _methods
from paper_artifact.runs import provenance as _prov
from paper_artifact.runs import runlog
from paper_artifact.methods.rl.checkpoint import Checkpoint
from paper_artifact.world import deploy as _deploy
from paper_artifact.world.solution import METRIC_COLUMNS, on_held_out_draws
from paper_artifact.runs.specs import Experiment, Profile, get_profile
from paper_artifact.world.model import RowWorld, WorldConfig, sample_scenarios

__all__ = ["Shard", "ROW_COLUMNS", "columns_of", "shards", "GROUP", "groups", "run_shard", "run_group",
           "CHECKPOINT_SECONDS", "checkpoint_path", "FAST_ENV", "fast_enabled"]

# Set (to anything but "" or "0") by ``--fast`` of the runners: every shard of a method with an
# opt-in fast path (``Method.fast_budget``: L4V) takes it.  The option is part of the shard's
# budget and so of its key: fast shards never replace, and are never mistaken for, the shards
# of the default path (other rounding, other bits).
FAST_ENV = "L4V_FAST"


def fast_enabled() -> bool:
    return os.environ.get(FAST_ENV, "") not in ("", "0")


@dataclass(frozen=True)
class Shard:
    experiment: str
    profile: str
    method: str
    param: str | None
    value: object
    world: WorldConfig
    seed: int
    first: int
    n: int
    budget: dict
    options: dict
    arm: str = ""          # not part of the key: the options say what the arm is

    @property
    def key(self) -> str:
        spec = dict(method=self.method, world=dataclasses.asdict(self.world), seed=self.seed,
                    first=self.first, n=self.n, budget=self.budget, options=self.options)
        return hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()[:12]

    @property
    def setting(self) -> str:
        return "base" if self.param is None else f"{self.param}={self.value}"

    def path(self, data_root: Path) -> Path:
        # Not under the experiment's name: a shard is defined by its key alone, so the same
        # method on the same setting is computed once and shared by every experiment that
        # contains it (the default configuration appears in all four sweeps).
        return (Path(data_root) / self.profile / "shards" / self.method
                / f"{self.key}__trials{self.first}-{self.first + self.n - 1}.csv")


def shards(exp: Experiment, profile: Profile | str) -> list[Shard]:
    profile = get_profile(profile) if isinstance(profile, str) else profile
    for m in exp.method_names:
        _methods.get(m)                                     # unknown method: fail before any work
    if isinstance(exp.trials_factor, bool) or not isinstance(exp.trials_factor, int) or exp.trials_factor < 1:
        raise ValueError(f"trials_factor must be a positive integer, got {exp.trials_factor!r}")
    if isinstance(exp.seed, bool) or not isinstance(exp.seed, int) or exp.seed < 0:
        raise ValueError(f"Experiment.seed must be a non-negative integer, got {exp.seed!r}")
    n = exp.trials.get(profile.name) if isinstance(exp.trials, dict) else exp.trials
    n = n or profile.trials * exp.trials_factor
    block = exp.block or min(n, profile.trials)
    arms = exp.arms or {"": {}}
    asked = fast_enabled()
    out = []
    for arm, arm_options in arms.items():
        for m in [m for m in exp.method_names if not exp.arms_only_named or m in arm_options]:
            options = {**exp.options.get(m, {}), **arm_options.get(m, {})}
            budget = {**profile.budget_of(m), **exp.budgets.get(profile.name, {}).get(m, {})}
            fast_budget = _methods.get(m).fast_budget
            if fast_budget is not None and (asked or profile.fast):
                budget.update(fast_budget(options, optional=not asked))
            for value, world in exp.settings(profile.name):
                for first in range(0, n, block):
                    out.append(Shard(exp.name, profile.name, m, exp.param, value, world, exp.seed, first,
                                     min(block, n - first), dict(budget), dict(options), arm))
    return out


# Shards of a method with ``solve_settings`` (DQN, DDPG) that differ only in area, noise
# or gain are trained together, up to this many per group: each agent trains exactly as
# alone (``methods.rl.env.stack_settings``; tested), but the group shares the lockstep loop's
# per-slot overhead, which dominates a shard's tail when few of its agents are left.
GROUP = 4


def groups(todo: list[Shard], size: int = GROUP) -> list[list[Shard]]:
    """``todo`` as units of work, in groups of at most ``size``: shards of a method that
    groups over settings (DQN, DDPG) with the same spec apart from the area, noise and gain;
    shards of a method that groups over trials (L4V) with the same spec apart from their
    block of trials, each block of at most the method's ``group_rows``; every other shard
    (a deployment of trained policies among them) alone."""
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ValueError(f"group size must be a positive integer, got {size!r}")
    out, open_ = [], {}
    for s in todo:
        m = _methods.get(s.method)
        trials = m.group_over == "trials"
        if (size == 1 or m.solve_settings is None or deployment.deploys(s)
                or (trials and s.n > m.group_rows)):
            out.append([s])
            continue
        world = dataclasses.asdict(s.world)
        if trials:   # options that may differ row by row (loss weights) do not split groups
            shared = {k: v for k, v in s.options.items() if k not in m.row_options}
            spec = [s.profile, s.method, s.seed, s.n, s.budget, shared, world]
        else:
            spec = [s.profile, s.method, s.seed, s.first, s.n, s.budget, s.options,
                    {k: v for k, v in world.items() if k not in RowWorld.ROW_FIELDS}]
        spec = json.dumps(spec, sort_keys=True, default=str)
        group = open_.get(spec)
        if group is None or len(group) == size:
            group = open_[spec] = []
            out.append(group)
        group.append(s)
    return out


def run_shard(shard: Shard):
    """Solve one shard; returns ``(tidy table, artifacts dict)``.  Pure in its inputs,
    so it can run in another process or on a Dask worker."""
    return run_group([shard])[0]


# A DQN/DDPG group trains for up to hours (an L4V or GA shard for up to one or two); it saves
# its whole training state this often
# (``methods.rl.checkpoint.Checkpoint``, beside its shards) so that a killed run resumes where it was,
# with identical results.  A save of a 40-agent group is about 60 MB and takes a second.
CHECKPOINT_SECONDS = 600.0


def checkpoint_path(group: list[Shard], data_root: Path) -> Path:
    """Where ``group``'s training state is saved while it runs (removed once its shards are)."""
    tag = hashlib.sha256(" ".join(s.key for s in group).encode()).hexdigest()[:12]
    return group[0].path(data_root).parent / f"group-{tag}.ckpt"


def run_group(group: list[Shard], progress: bool = False, checkpoint: Path | str | None = None,
              log: Path | str | None = None, pretrained: dict | None = None):
    """Solve the shards of one group (``groups``) in one run; returns each shard's
    ``(table, artifacts)``, identical to ``run_shard``'s but for the timing columns:
    ``shard_wall_seconds`` is the shard's share of the group's wall time and
    ``train_seconds`` the group's training time per scenario.  The artifacts name the
    group (``group``: its shard keys).  ``progress``: the method's own progress bar (its
    episodes, updates or generations, with an ETA).  ``checkpoint``: a file for methods
    that can resume (DQN, DDPG, L4V, GA: a ``checkpoint`` argument) to save their training to
    and resume from; the artifacts
    then count the resumptions (``resumed``).  ``log``: the run log to note the start in
    (``runlog``).  ``pretrained``: the trained policies deployment shards execute
    (``experiments.pretrained``).  Pure in its inputs, like ``run_shard``, but for that line."""
    runlog.write(log, "start", group)
    started = _dt.datetime.now(_dt.timezone.utc)
    t0 = time.perf_counter()
    first = group[0]
    method = _methods.get(first.method)
    sample = getattr(sys.modules[method.solve.__module__], "sample_scenarios", sample_scenarios)  # its own layouts (no-fly)
    blocks = [(sample(s.world, s.n, s.seed, first=s.first), s.world) for s in group]
    kwargs = dict(seed=first.seed, first=first.first, progress=progress, **first.options, **first.budget)
    ckpt = None
    if checkpoint is not None and "checkpoint" in inspect.signature(method.solve).parameters:
        ckpt = kwargs["checkpoint"] = Checkpoint(checkpoint, every=CHECKPOINT_SECONDS, tag=_prov.git_commit())
    if deployment.deploys(first):       # frozen deployment of trained policies or a planner (Fig. 6)
        sols = [deployment.solve(first, *blocks[0], pretrained=pretrained, **kwargs)]
    elif len(group) == 1:
        solve = method.solve
        if "eval_rollouts" in kwargs and "eval_rollouts" not in inspect.signature(solve).parameters:
            solve = functools.partial(on_held_out_draws, solve)   # a planner on the shared held-out draws
            if ckpt is not None:   # one solve per draw: a single save would be resumed by the wrong one
                kwargs.pop("checkpoint")
                ckpt = None
        sols = [solve(*blocks[0], **kwargs)]
    elif method.group_over == "trials":
        kwargs.pop("first")
        rows = {k: [s.options.get(k) for s in group] for k in method.row_options
                if any(k in s.options for s in group)}
        for k in rows:
            kwargs.pop(k, None)
        sols = method.solve_settings(blocks, firsts=[s.first for s in group], row_options=rows, **kwargs)
    else:
        sols = method.solve_settings(blocks, **kwargs)
    # a resumed group's wall time includes the training time its checkpoint carried
    wall = time.perf_counter() - t0 + (ckpt.restored_seconds if ckpt is not None else 0.0)
    out = []
    for shard, sol in zip(group, sols):
        table, artifacts = _result(shard, sol, wall / len(group), started)
        if len(group) > 1:
            artifacts["group"] = [s.key for s in group]
        if ckpt is not None:
            artifacts["resumed"] = ckpt.resumed
        out.append((table, artifacts))
    return out


# what ``_result`` adds to every row, beside the world's fields and the provenance record
ROW_COLUMNS = ("method", "param", "value", "arm", "profile", "seed", "budget", "options", "shard_key",
               "shard_wall_seconds", "started_utc")


def columns_of(shard: Shard) -> set:
    """Every column a row of ``shard`` may carry: the scorer's metrics, its method's own
    (``Method.columns``), a deployment's, the row's provenance; a column beyond these was
    written by no code of the artifact."""
    out = {*ROW_COLUMNS, *METRIC_COLUMNS, *(f"world.{f.name}" for f in dataclasses.fields(WorldConfig)),
           *_prov.RECORD_KEYS, *_methods.get(shard.method).columns}
    if deployment.deploys(shard):
        out |= {*_deploy.COLUMNS, *deployment.COLUMNS}
    return out


def _result(shard: Shard, sol, wall: float, started) -> tuple:
    table = sol.metrics.copy()
    table.insert(0, "method", shard.method)
    table.insert(1, "param", shard.param or "")
    table.insert(2, "value", shard.value if shard.value is not None else "")
    table.insert(3, "arm", shard.arm)
    for k, v in {**dataclasses.asdict(shard.world)}.items():
        table[f"world.{k}"] = v
    table["profile"] = shard.profile
    table["seed"] = shard.seed
    table["budget"] = json.dumps(shard.budget, sort_keys=True)
    table["options"] = json.dumps(shard.options, sort_keys=True)
    table["shard_key"] = shard.key
    table["shard_wall_seconds"] = wall
    table["started_utc"] = started.isoformat(timespec="seconds")
    for k, v in _prov.record().items():
        table[k] = v
    artifacts = {"trajectories": {k: v.detach().cpu() for k, v in sol.trajectories.items()},
                 "history": {k: v.detach().cpu() for k, v in sol.history.items()}}
    net = getattr(sol.policy, "mlp", None)
    if isinstance(net, torch.nn.Module):   # learned weights, e.g. for the gradient checks
        artifacts["policy_state"] = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    return table, artifacts
