"""Experiment specs, profiles, shards and the result cache.

An ``Experiment`` names the methods, the world around which it varies one parameter,
and the seed.  A ``Profile`` sets the number of trials and the budgets (``smoke`` for CI,
``quick`` for a reviewer's first look, ``paper`` for the paper's trial counts and
budgets).  Together they expand into ``Shard``s: one method on one setting for a block
of trials.  A shard's result is a tidy table (one row per trial, the same metric
columns for every method, plus provenance) written atomically to
``data/<profile>/shards/<method>/<key>__trials<i>-<j>.csv`` next to a ``.pt`` file
with its trajectories and training traces.  The key hashes everything the result
depends on, so a rerun skips finished shards, a changed spec recomputes only what
changed, and an interrupted run resumes and loses nothing finished.

Scenarios are paired: trial ``i`` of a setting is the same layout for every method
(``sample_scenarios(world, ..., seed)``, scenario ``i`` depending only on ``(seed, i)``).
"""
from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import functools
import hashlib
import inspect
import json
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import torch

from . import experiments_alloc_energy as _fig4
from . import experiments_stress as _stress
from . import experiments_structural as _fig6s
from . import experiments_attribution as _attribution
from . import manifest as _manifest
from . import methods as _methods
from . import provenance as _prov
from . import runlog
from .cli import check_scheduler
from .files import ROOT, atomic_write, canonical_json, clean_stale, json_digest
from .methods.rl.checkpoint import Checkpoint
from .solution import on_held_out_draws
from .world import RowWorld, WorldConfig, sample_scenarios

__all__ = ["Profile", "PROFILES", "Experiment", "EXPERIMENTS", "Shard", "shards", "run",
           "run_shard", "run_group", "groups", "GROUP", "missing_shards", "load_artifacts",
           "provenance", "record_measurements", "checkpoint_path", "check_run_args", "check_scheduler",
           "CHECKPOINT_SECONDS", "ROOT",
           "get_profile", "get_experiment", "SWEEPS", "POWER", "RELEASED_GA_SWEEPS", "ALL_METHODS", "POWER_METHODS"]



@dataclass(frozen=True)
class Profile:
    name: str
    trials: int                                     # trials per setting
    budgets: dict = field(default_factory=dict)     # method -> budget overrides


# Budgets left out mean the method's own defaults, which are the paper's.  The smoke
# and quick budgets (each method's ``budgets``) only shorten the search; they never change
# what is optimised.  quick: every panel of every figure, 5 trials per setting, in 11 minutes
# on the 2-core machine with --workers 2 (652 s measured end to end, target at most 20); the
# curves are noisier and the learners shorter-trained than in the paper profile.  Sized from
# a timed quick run: per setting about l4v 74 s at 150 updates, ddpg 42 s and dqn 28 s at 15
# episodes, a2c 21 s at 100 episodes, ga 13 s at 200 generations (one core each).  L4V's
# median training rollout at 80 updates is 58 slots on the paper's default layouts (53 at
# 150, 48 at the paper's 2000; its training traces).
PROFILES = {
    "smoke": Profile("smoke", trials=3, budgets=_methods.budgets_of("smoke")),
    "quick": Profile("quick", trials=5, budgets=_methods.budgets_of("quick")),
    "paper": Profile("paper", trials=10, budgets={}),
}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise ValueError(f"unknown profile {name!r}; valid: {', '.join(PROFILES)}")
    return PROFILES[name]


@dataclass(frozen=True)
class Experiment:
    """``methods`` on ``world`` (overrides of the default ``WorldConfig``), with ``param``
    set to each of ``values`` in turn (``param=None``: the base world only)."""

    name: str
    methods: tuple
    param: str | None = None
    values: tuple = ()
    world: dict = field(default_factory=dict)
    seed: int = 0
    trials: int | dict | None = None                 # None: the profile's (times trials_factor);
                                                     # a dict: per profile name
    arms: dict = field(default_factory=dict)         # arm name -> {method: solve() keywords}, added
                                                     # to ``options``; every arm runs every method
    options: dict = field(default_factory=dict)      # method -> extra solve() keywords
    block: int | None = None                         # trials per shard (None: the profile's trials)
    trials_factor: int = 1                           # run this many times the profile's trials
    needs: tuple = ()                                # experiments run first (e.g. those that train
                                                     # the policies a deployment executes)
    worlds: dict = field(default_factory=dict)       # named settings (name -> world overrides), used
                                                     # instead of param/values; ``param`` names them
    arms_only_named: bool = False                    # True: an arm runs only the methods it names
    budgets: dict = field(default_factory=dict)      # profile -> method -> budget overrides of this
                                                     # experiment only (e.g. a tinier smoke run)

    def settings(self):
        base = WorldConfig().replace(**self.world)
        if self.worlds:
            return [(name, base.replace(**w)) for name, w in self.worlds.items()]
        if self.param is None:
            return [(None, base)]
        return [(v, base.replace(**{self.param: v})) for v in self.values]


# read from the method registry when used, so a registered method is in every experiment
ALL_METHODS = _methods.selection("all")
POWER_METHODS = _methods.selection("fast")      # minutes per setting, not hours

EXPERIMENTS = {
    "l4v_default": Experiment("l4v_default", methods=("l4v",)),
    # every method on the same 10 default-configuration layouts (the baselines issue)
    "baselines_default": Experiment("baselines_default", methods=ALL_METHODS),
    # The broad sweeps (Figs. area/noise and density/gain): one parameter varied at a time
    # around the default.  Values are written with the field's own type (10.0, not 10) so
    # the default setting's shard key is the same in every sweep and it is computed once.
    "sweep_area": Experiment("sweep_area", methods=ALL_METHODS, param="area_size",
                             values=(5.0, 10.0, 15.0, 20.0, 25.0)),
    "sweep_noise": Experiment("sweep_noise", methods=ALL_METHODS, param="sigma2",
                              values=(0.05, 0.1, 0.15, 0.2, 0.25)),
    "sweep_density": Experiment("sweep_density", methods=ALL_METHODS, param="num_users",
                                values=(2, 4, 6, 8, 10)),
    "sweep_gain": Experiment("sweep_gain", methods=ALL_METHODS, param="eta",
                             values=(0.5, 1.0, 1.5, 2.0, 2.5)),
    # The compute table's "single scenario alone" solve times: every method on the first
    # default layout by itself (the batch-of-10 times come from baselines_default).
    "compute_single": Experiment("compute_single", methods=ALL_METHODS, trials=1),
    # More power where it is cheap: at the default and both ends of each sweep, 40 further
    # paired layouts (trials 10-49) for the methods that take minutes, not hours.  Shards are
    # blocks of the profile's trials, so the first block of each is the broad sweep's own
    # shard (same key) and only the new layouts are computed.  The claims keep their
    # paper-protocol (10-layout) verdicts; these say whether they would stand with more data.
    **{f"power_{name}": Experiment(f"power_{name}", methods=POWER_METHODS, param=param,
                                   values=values, trials_factor=5)
       for name, param, values in (("area", "area_size", (5.0, 10.0, 25.0)),
                                   ("noise", "sigma2", (0.05, 0.25)),
                                   ("density", "num_users", (2, 10)),
                                   ("gain", "eta", (0.5, 2.5)))},
    **_fig4.specs(Experiment),        # Fig. 4: allocation under fading, the energy weight
    **_stress.specs(Experiment),      # Fig. 6 a, b, f: frozen deployment, the smoothness weight
    **_fig6s.specs(Experiment),       # Fig. 6 (c, d, e): two AAVs, a no-fly region, zero-shot
    **_attribution.specs(Experiment),  # why the comparative claims fail: one arm per released deviation
}
SWEEPS = ("sweep_area", "sweep_noise", "sweep_density", "sweep_gain")
# The broad sweep once more with GA as the paper ran it: the released fitness channel and
# elitism (``GAConfig(fidelity="released")``), scored on the shared world model as every
# method is, plus the released GA's own evaluation formula as an extra column
# (``released_eval_slots``).  So every S-claim can be judged against GA as run here and
# against GA as released (the attribution issue).
RELEASED_GA = {"ga": {"fidelity": "released", "released_scoring": True}}
EXPERIMENTS.update({f"released_ga_{name[6:]}": dataclasses.replace(
    EXPERIMENTS[name], name=f"released_ga_{name[6:]}", methods=("ga",), options=RELEASED_GA) for name in SWEEPS})
RELEASED_GA_SWEEPS = tuple(f"released_ga_{name[6:]}" for name in SWEEPS)
POWER = ("power_area", "power_noise", "power_density", "power_gain")


def get_experiment(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]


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
    for m in exp.methods:
        _methods.get(m)                                     # unknown method: fail before any work
    if isinstance(exp.trials_factor, bool) or not isinstance(exp.trials_factor, int) or exp.trials_factor < 1:
        raise ValueError(f"trials_factor must be a positive integer, got {exp.trials_factor!r}")
    if isinstance(exp.seed, bool) or not isinstance(exp.seed, int) or exp.seed < 0:
        raise ValueError(f"Experiment.seed must be a non-negative integer, got {exp.seed!r}")
    n = exp.trials.get(profile.name) if isinstance(exp.trials, dict) else exp.trials
    n = n or profile.trials * exp.trials_factor
    block = exp.block or min(n, profile.trials)
    arms = exp.arms or {"": {}}
    out = []
    for arm, arm_options in arms.items():
        for m in [m for m in exp.methods if not exp.arms_only_named or m in arm_options]:
            for value, world in exp.settings():
                for first in range(0, n, block):
                    out.append(Shard(exp.name, profile.name, m, exp.param, value, world, exp.seed, first,
                                     min(block, n - first),
                                     {**profile.budgets.get(m, {}), **exp.budgets.get(profile.name, {}).get(m, {})},
                                     {**exp.options.get(m, {}), **arm_options.get(m, {})}, arm))
    return out


# ---------------------------------------------------------------------------
# provenance and atomic writes
# ---------------------------------------------------------------------------

cpu_model = _prov.cpu_model


def provenance() -> dict:
    """Commit (captured when the package was imported), versions, machine, threads."""
    return _prov.record()


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------

# Shards of a method with ``solve_settings`` (DQN, DDPG) that differ only in area, noise
# or gain are trained together, up to this many per group: each agent trains exactly as
# alone (``methods.rl.env.stack_settings``; tested), but the group shares the lockstep loop's
# per-slot overhead, which dominates a shard's tail when few of its agents are left.
GROUP = 4


def groups(todo: list[Shard], size: int = GROUP) -> list[list[Shard]]:
    """``todo`` as units of work: shards of a groupable method with the same spec apart
    from the area, noise and gain, in groups of at most ``size``; every other shard alone."""
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ValueError(f"group size must be a positive integer, got {size!r}")
    out, open_ = [], {}
    for s in todo:
        if size == 1 or _methods.get(s.method).solve_settings is None:
            out.append([s])
            continue
        shared = {k: v for k, v in dataclasses.asdict(s.world).items() if k not in RowWorld.ROW_FIELDS}
        spec = json.dumps([s.profile, s.method, s.seed, s.first, s.n, s.budget, s.options, shared],
                          sort_keys=True, default=str)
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


# A DQN/DDPG group trains for up to hours; it saves its whole training state this often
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
    that can resume (DQN, DDPG) to save their training to and resume from; the artifacts
    then count the resumptions (``resumed``).  ``log``: the run log to note the start in
    (``runlog``).  ``pretrained``: the trained policies deployment shards execute
    (``experiments_stress.pretrained``).  Pure in its inputs, like ``run_shard``, but for that line."""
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
    if _stress.deploys(first):       # frozen deployment of trained policies or a planner (Fig. 6)
        sols = [_stress.solve(first, *blocks[0], pretrained=pretrained, **kwargs)]
    elif len(group) == 1:
        solve = method.solve
        if "eval_rollouts" in kwargs and "eval_rollouts" not in inspect.signature(solve).parameters:
            solve = functools.partial(on_held_out_draws, solve)   # a planner on the shared held-out draws
        sols = [solve(*blocks[0], **kwargs)]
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
    for k, v in provenance().items():
        table[k] = v
    artifacts = {"trajectories": {k: v.detach().cpu() for k, v in sol.trajectories.items()},
                 "history": {k: v.detach().cpu() for k, v in sol.history.items()}}
    net = getattr(sol.policy, "mlp", None)
    if isinstance(net, torch.nn.Module):   # learned weights, e.g. for the gradient checks
        artifacts["policy_state"] = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    return table, artifacts


def _save(shard: Shard, data_root: Path, table: pd.DataFrame, artifacts: dict, allow_dirty=False) -> None:
    if shard.profile == "paper" and _prov.DIRTY and not allow_dirty:
        raise RuntimeError(_DIRTY)     # run() refuses before any work; this is the last guard
    path = shard.path(data_root)
    data = table.to_csv(index=False, lineterminator="\n").encode()
    # artifact, manifest entry, CSV: a shard counts as finished once its CSV exists and
    # matches its entry, so a kill anywhere leaves it missing or unfinished (manifest.py)
    atomic_write(path.with_suffix(".pt"), lambda tmp: torch.save(artifacts, tmp))
    _manifest.record(shard, data_root, table, data)
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


_DIRTY = (f"refusing to write paper-profile shards from a dirty tree (commit {_prov.COMMIT[:12]} with "
          "uncommitted changes to tracked files, as loaded): commit them, or pass --allow-dirty "
          "(the rows then record the commit as '-dirty')")


def missing_shards(exp: Experiment | str, profile: Profile | str, *, data_root=None) -> list[Shard]:
    """The shards of ``exp`` under ``profile`` that have no finished result yet (no CSV,
    or an artifact that is missing or not the listed one); a damaged shard raises."""
    exp = get_experiment(exp) if isinstance(exp, str) else exp
    data_root = Path(data_root) if data_root is not None else ROOT / "data"
    return [s for s in shards(exp, profile) if _manifest.check(s, data_root) != "finished"]


def check_run_args(exp: Experiment, methods=None, workers=1, group=GROUP, scheduler=None) -> Experiment:
    """Validate ``run``'s arguments before any work; returns ``exp`` limited to ``methods``."""
    if methods is not None:
        unknown = set(methods) - set(exp.methods)
        if unknown:
            raise ValueError(f"methods {sorted(unknown)} are not in experiment {exp.name!r}; "
                             f"valid: {', '.join(exp.methods)}")
        exp = dataclasses.replace(exp, methods=tuple(m for m in exp.methods if m in methods))
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    groups([], group)                       # a bad group size fails before any work
    if scheduler is not None:
        check_scheduler(scheduler)
    return exp


def run(exp: Experiment | str, profile: Profile | str, *, data_root: Path | str | None = None,
        scheduler: str | None = None, progress: bool = True, methods=None,
        compute: bool = True, workers: int = 1, group: int = GROUP,
        allow_dirty: bool | None = None) -> pd.DataFrame:
    """Run every unfinished shard of ``exp`` under ``profile`` and return all its rows.

    ``scheduler``: a Dask distributed scheduler address; shards then run on its workers
    (results are written here, by this process).  ``workers > 1`` (no scheduler): the
    same on a local Dask cluster of that many single-threaded processes, to use every
    core; results are identical to a serial run.  ``methods``: only these of the
    experiment's methods (e.g. to spread one experiment over several processes).
    ``compute=False``: compute nothing, return the rows of the finished shards only
    (``missing_shards`` says what is absent), e.g. to render a partial paper run.
    ``group``: how many DQN/DDPG shards may train together (``groups``; 1: each alone);
    the rows are the same either way.  ``allow_dirty``: write paper-profile shards from a
    tree with uncommitted changes (default: the ``L4V_ALLOW_DIRTY`` environment variable,
    which ``run_all.sh --allow-dirty`` sets); otherwise that is refused before any work.

    Every shard read is verified against the manifest (``manifest.py``); a damaged one
    raises ``manifest.ShardError`` naming the file, also with ``compute=False``."""
    exp = get_experiment(exp) if isinstance(exp, str) else exp
    exp = check_run_args(exp, methods, workers, group, scheduler if compute else None)
    profile = get_profile(profile) if isinstance(profile, str) else profile
    data_root = Path(data_root) if data_root is not None else ROOT / "data"
    if compute:
        for name in exp.needs:     # e.g. the training of the policies a deployment executes
            run(name, profile, data_root=data_root, scheduler=scheduler, progress=progress, workers=workers,
                group=group, allow_dirty=allow_dirty)
    todo_all = shards(exp, profile)
    state = {s.path(data_root): _manifest.check(s, data_root) for s in todo_all}
    todo = [s for s in todo_all if state[s.path(data_root)] != "finished"]
    log = data_root / profile.name / "run.log"     # runlog: each shard's start, end, wall time
    if not compute:
        bad = [s for s in todo if state[s.path(data_root)] == "unfinished"]
        if bad:
            raise _manifest.ShardError(
                f"shard {_manifest._name(bad[0].path(data_root))} has a verified table but its artifact "
                f"{bad[0].path(data_root).with_suffix('.pt').name} is missing or not the listed one "
                f"({len(bad)} such shard(s)); run with computing to recompute it")
        done = [_read(s, data_root) for s in todo_all if s not in todo]
        table = pd.concat(done, ignore_index=True) if done else pd.DataFrame()
        if len(table):
            table.insert(0, "experiment", exp.name)
        return table
    if allow_dirty is None:
        allow_dirty = os.environ.get("L4V_ALLOW_DIRTY") == "1"
    if todo and profile.name == "paper" and _prov.DIRTY and not allow_dirty:
        raise RuntimeError(_DIRTY)
    for s in todo:
        if state[s.path(data_root)] == "unfinished":
            warnings.warn(f"recomputing {_manifest._name(s.path(data_root))}: its artifact is missing "
                          f"or not the one the manifest lists")
    clean_stale(data_root / profile.name)        # temporary files of interrupted writes
    from tqdm.auto import tqdm
    bar = tqdm(total=len(todo_all), initial=len(todo_all) - len(todo), desc=f"{exp.name} [{profile.name}]",
               unit="shard", disable=not progress)
    units = groups(todo, group)
    trained = _stress.pretrained(todo, data_root)
    n_done = len(todo_all) - len(todo)      # for the run log (the bar counts nothing when disabled)
    if todo and (scheduler or workers > 1):
        from dask.distributed import Client, LocalCluster, as_completed
        with contextlib.ExitStack() as stack:
            if scheduler:
                try:
                    client = stack.enter_context(Client(scheduler, timeout="10s"))
                except (OSError, TimeoutError) as err:
                    raise RuntimeError(f"cannot reach the Dask scheduler at {scheduler!r}: {err}") from err
            else:  # this machine's cores, one single-threaded worker process each
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address=None, env={"OMP_NUM_THREADS": "1"}))
                client = stack.enter_context(Client(cluster))
            # local workers share this file system and can checkpoint; remote ones may not
            # and write the run log's start lines; a remote one's start is not seen here
            futures = {client.submit(run_group, g, checkpoint=None if scheduler else checkpoint_path(g, data_root),
                                     log=None if scheduler else log, pretrained=trained, pure=False): g for g in units}
            if scheduler:
                runlog.write(log, "queued", todo)
            for fut in as_completed(futures):
                for s, (table, artifacts) in zip(futures[fut], _logged(fut.result, futures[fut], log)):
                    _save(s, data_root, table, artifacts, allow_dirty)
                    bar.update(1)
                    n_done += 1
                    runlog.write(log, "end", [s], wall=table.shard_wall_seconds.iloc[0], done=n_done, total=len(todo_all))
                checkpoint_path(futures[fut], data_root).unlink(missing_ok=True)
    else:
        for g in units:
            bar.set_postfix_str(f"{g[0].method} {' '.join(s.setting for s in g)}")
            ckpt = checkpoint_path(g, data_root)
            for s, (table, artifacts) in zip(g, _logged(lambda: run_group(g, progress=progress, checkpoint=ckpt,
                                                                          log=log, pretrained=trained), g, log)):
                _save(s, data_root, table, artifacts, allow_dirty)
                bar.update(1)
                n_done += 1
                runlog.write(log, "end", [s], wall=table.shard_wall_seconds.iloc[0], done=n_done, total=len(todo_all))
            ckpt.unlink(missing_ok=True)     # only once every shard of the group is saved
    bar.close()
    table = pd.concat([_read(s, data_root) for s in todo_all], ignore_index=True)
    table.insert(0, "experiment", exp.name)
    return table


def _logged(solve, group, log):
    """``solve()``, noting a failure (or an interruption) of ``group`` in the run log."""
    try:
        return solve()
    except BaseException as err:
        runlog.write(log, "failed", group, note=f"{type(err).__name__}: {err}".splitlines()[0][:200])
        raise


def _read(shard: Shard, data_root: Path) -> pd.DataFrame:
    t = _manifest.verified_table(shard, data_root)
    # The param/value columns are the shard's own setting (a shared shard may have been
    # computed for another experiment whose varied parameter had another name).
    t["param"], t["value"] = shard.param or "", shard.value
    if shard.arm or "arm" in t:     # likewise the arm: the experiment's name for these options
        t["arm"] = shard.arm
    return t


def load_artifacts(exp: Experiment | str, profile: Profile | str, *, data_root=None) -> dict:
    """``{(method, value): artifacts}`` of finished shards (trajectories, training traces);
    blocks of the same setting are concatenated along the scenario axis.  An experiment
    with ``arms`` is keyed ``(method, value, arm)``."""
    exp = get_experiment(exp) if isinstance(exp, str) else exp
    data_root = Path(data_root) if data_root is not None else ROOT / "data"
    out = {}
    for s in shards(exp, profile):
        status = _manifest.check(s, data_root)
        if status == "missing":                # a partial run: absent from the dict
            continue
        if status != "finished":
            raise _manifest.ShardError(f"shard {_manifest._name(s.path(data_root))}: its artifact is missing "
                                       "or not the one the manifest lists")
        art = torch.load(s.path(data_root).with_suffix(".pt"), weights_only=True)
        key = (s.method, s.value, s.arm) if exp.arms else (s.method, s.value)
        prev = out.get(key)
        if prev is None:
            out[key] = art
        else:
            for part in ("trajectories", "history", "policy_state"):
                for k, v in art.get(part, {}).items():
                    a, b = prev[part][k], v
                    if part == "history" and a.shape[1] != b.shape[1]:
                        w = max(a.shape[1], b.shape[1])
                        pad = lambda x: torch.nn.functional.pad(x, (0, w - x.shape[1]), value=float("nan"))
                        a, b = pad(a), pad(b)
                    prev[part][k] = torch.cat((a, b))
    return out


def record_measurements(name: str, profile: str, values: dict, *, data_root=None) -> Path:
    """Store the numbers a notebook measured (for the claims report), with provenance."""
    data_root = Path(data_root) if data_root is not None else ROOT / "data"
    path = data_root / profile / "measured" / f"{name}.json"
    values = canonical_json(values)
    # the digest binds every value to its summary text: an edited record no longer verifies
    payload = {"notebook": name, "profile": profile, "values": values, "values_sha256": json_digest(values),
               "recorded_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               **provenance()}
    atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(payload, indent=2, default=float)))
    return path


def main(argv=None) -> int:
    """``python -m paper_artifact.experiments EXPERIMENT [EXPERIMENT ...] --profile P``: compute
    shards without a notebook (e.g. in the background, before rendering).  Several experiments
    run one after the other in this one process, so that what a method caches in a process (a
    pretrained zero-shot policy) is computed once for all of them."""
    from .cli import Parser, positive_int
    ap = Parser(prog="python -m paper_artifact.experiments")
    ap.add_argument("experiment", nargs="+", choices=sorted(EXPERIMENTS))
    ap.add_argument("--profile", default="paper", choices=list(PROFILES))
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    ap.add_argument("--methods", nargs="+", default=None, help="only these methods")
    ap.add_argument("--workers", type=positive_int, default=1, help="local worker processes (one per core)")
    ap.add_argument("--group", type=positive_int, default=GROUP,
                    help="DQN/DDPG shards trained together (1: each alone); same rows either way")
    ap.add_argument("--values", nargs="+", default=None,
                    help="only these values of the varied parameter (e.g. to split a sweep over processes)")
    ap.add_argument("--arms", nargs="+", default=None,
                    help="only these arms (e.g. to leave an arm another process is computing)")
    ap.add_argument("--allow-dirty", action="store_true",
                    help="write paper-profile shards from a tree with uncommitted changes (recorded)")
    args = ap.parse_args(argv)
    if len(args.experiment) > 1 and (args.values is not None or args.methods is not None or args.arms is not None):
        ap.error("--values, --methods and --arms name one experiment's values, methods and arms: give a single experiment")
    exps = []
    for name in args.experiment:
        exp = get_experiment(name)
        if args.values is not None:
            def match(text):             # "5" picks 5.0: compared as numbers
                try:
                    return next(v for v in exp.values if float(v) == float(text))
                except (ValueError, StopIteration):
                    return None
            bad = [v for v in args.values if match(v) is None]
            if bad:
                ap.error(f"--values {bad} are not values of {exp.name} ({exp.param}: "
                         f"{', '.join(map(str, exp.values))})")
            exp = dataclasses.replace(exp, values=tuple(match(v) for v in args.values))
        try:                            # every argument is checked before any work starts
            exp = check_run_args(exp, args.methods, args.workers, args.group, args.scheduler)
            if args.profile == "paper" and _prov.DIRTY and not args.allow_dirty and missing_shards(exp, args.profile):
                raise RuntimeError(_DIRTY)
        except (ValueError, RuntimeError) as err:
            ap.error(str(err))
        if args.arms is not None:
            bad = [a for a in args.arms if a not in exp.arms]
            if bad:
                ap.error(f"--arms {bad} are not arms of {exp.name} ({', '.join(exp.arms) or 'it has none'})")
            exp = dataclasses.replace(exp, arms={a: exp.arms[a] for a in args.arms})
        exps.append(exp)
    for exp in exps:
        table = run(exp, args.profile, scheduler=args.scheduler, workers=args.workers, group=args.group,
                    allow_dirty=args.allow_dirty)
        by = ["method", "arm", "value"] if exp.arms else ["method", "value"]
        print(exp.name, table.groupby(by, dropna=False).completion_slots.median().to_string(), sep="\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
