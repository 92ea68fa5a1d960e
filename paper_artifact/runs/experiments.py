"""Running experiments: shards computed, stored and read, and the command line.

What to run is ``specs`` (profiles, experiments, the table of them) and ``shard`` (an
experiment expanded into shards, and one shard or a group of them solved); this module
re-exports their names, so ``experiments`` is the one namespace a notebook, a test or a
script needs.  A shard's result is a tidy table (one row per trial, the same metric
columns for every method, plus provenance) written atomically to
``data/<profile>/shards/<method>/<key>__trials<i>-<j>.csv`` next to a ``.pt`` file
with its trajectories and training traces.  The key hashes everything the result
depends on, so a rerun skips finished shards, a changed spec recomputes only what
changed, and an interrupted run resumes and loses nothing finished.
"""
from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import json
import os
import sys
import time
import warnings
from pathlib import Path

import pandas as pd
import torch

from paper_artifact.runs import manifest as _manifest
from paper_artifact.runs import provenance as _prov
from paper_artifact.runs import runlog
from paper_artifact.runs.cli import check_scheduler, check_workers
from paper_artifact.files import (ROOT, atomic_write, canonical_json, check_writable, clean_stale, data_folder,
                                  json_digest, lock_holder, sha256_file, try_lock)
# ``run`` looks up ``get_experiment``, ``groups`` and ``run_group`` here: tests replace them here
from paper_artifact.runs.shard import (CHECKPOINT_SECONDS, FAST_ENV, GROUP, Shard, checkpoint_path, groups, run_group,
                                       run_shard, shards)
from paper_artifact.runs.specs import (EXPERIMENTS, POWER, PROFILES, RELEASED_GA, RELEASED_GA_SWEEPS, SWEEPS,
                                       Experiment, Profile, get_experiment, get_profile)
from paper_artifact.runs.deployment import deploys, TRAINED, training_shard

__all__ = ["Profile", "PROFILES", "Experiment", "EXPERIMENTS", "Shard", "shards", "run", "run_many",
           "with_needs", "run_shard", "run_group", "groups", "GROUP", "missing_shards", "load_artifacts",
           "provenance", "record_measurements", "checkpoint_path", "check_run_args", "check_scheduler",
           "CHECKPOINT_SECONDS", "ROOT", "cpu_model", "get_profile", "get_experiment", "SWEEPS", "POWER",
           "RELEASED_GA", "RELEASED_GA_SWEEPS", "pretrained", "inputs_digest"]


# ---------------------------------------------------------------------------
# provenance
# ---------------------------------------------------------------------------

cpu_model = _prov.cpu_model


def provenance() -> dict:
    """Commit (captured when the package was imported), versions, machine, threads."""
    return _prov.record()


# ---------------------------------------------------------------------------
# running: the shards' results stored, verified and read
# ---------------------------------------------------------------------------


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
    data_root = data_folder(data_root)
    return [s for s in shards(exp, profile) if _manifest.check(s, data_root) != "finished"]


def inputs_digest(profile: Profile | str = "paper", data_root=None) -> dict:
    """What a report of ``profile``'s committed shards is made from: the sha256 of its
    manifest and a digest of every shard key the experiments expand to, so that a report
    stored with them is found stale once a shard is added or an experiment changes."""
    profile = get_profile(profile) if isinstance(profile, str) else profile
    data_root = data_folder(data_root)
    keys = sorted({s.key for exp in EXPERIMENTS.values() for s in shards(exp, profile)})
    path = data_root / profile.name / "manifest.csv"
    return {"manifest_sha256": sha256_file(path) if path.exists() else None, "shard_keys_digest": json_digest(keys)}


def check_run_args(exp: Experiment, methods=None, workers=1, group=GROUP, scheduler=None) -> Experiment:
    """Validate ``run``'s arguments before any work; returns ``exp`` limited to ``methods``."""
    if methods is not None:
        unknown = set(methods) - set(exp.method_names)
        if unknown:
            raise ValueError(f"methods {sorted(unknown)} are not in experiment {exp.name!r}; "
                             f"valid: {', '.join(exp.method_names)}")
        exp = dataclasses.replace(exp, methods=tuple(m for m in exp.method_names if m in methods))
    if scheduler is None:               # local processes: as many as this machine holds
        check_workers(workers)
    elif isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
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
    ``group``: how many DQN/DDPG shards (of several settings) or L4V shards (blocks of
    trials of one setting) may train together (``groups``; 1: each alone); the rows are
    the same either way.  ``allow_dirty``: write paper-profile shards from a
    tree with uncommitted changes (default: the ``L4V_ALLOW_DIRTY`` environment variable,
    which ``run_all.sh --allow-dirty`` sets); otherwise that is refused before any work.

    Every shard read is verified against the manifest (``manifest.py``); a damaged one
    raises ``manifest.ShardError`` naming the file, also with ``compute=False``."""
    exp = get_experiment(exp) if isinstance(exp, str) else exp
    exp = check_run_args(exp, methods, workers, group, scheduler if compute else None)
    profile = get_profile(profile) if isinstance(profile, str) else profile
    data_root = data_folder(data_root)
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
    if todo:                                      # before any work: a read-only folder fails now
        check_writable(data_root / profile.name, "the data folder")
    for s in todo:
        if state[s.path(data_root)] == "unfinished":
            warnings.warn(f"recomputing {_manifest._name(s.path(data_root))}: its artifact is missing "
                          f"or not the one the manifest lists")
    clean_stale(data_root / profile.name)        # temporary files of interrupted writes
    from tqdm.auto import tqdm
    bar = tqdm(total=len(todo_all), initial=len(todo_all) - len(todo), desc=f"{exp.name} [{profile.name}]",
               unit="shard", disable=not progress)
    try:                                 # closed on an error too: its message then starts a line
        _compute(groups(todo, group), len(todo_all), len(todo_all) - len(todo), data_root, log, bar,
                 scheduler=scheduler, workers=workers, progress=progress, allow_dirty=allow_dirty)
    finally:
        bar.close()
    table = pd.concat([_read(s, data_root) for s in todo_all], ignore_index=True)
    table.insert(0, "experiment", exp.name)
    return table


def with_needs(experiments) -> list[Experiment]:
    """``experiments`` (names or ``Experiment``s) and, before each, what it needs
    (``Experiment.needs``, recursively), each experiment once, in that order."""
    out = {}

    def add(exp):
        exp = exp if isinstance(exp, Experiment) else get_experiment(exp)
        if exp.name not in out:
            for name in exp.needs:
                add(name)
            out.setdefault(exp.name, exp)
    for exp in experiments:
        add(exp)
    return list(out.values())

def run_many(experiments, profile: Profile | str, *, data_root: Path | str | None = None, scheduler: str | None = None,
             progress: bool = True, workers: int = 1, group: int = GROUP, allow_dirty: bool | None = None) -> int:
    """Compute every unfinished shard of ``experiments`` (names or ``Experiment``s) as one pool of work, and
    return how many shards were computed.  ``run`` computes one experiment at a time, so a
    cluster idles while each experiment waits for its own longest unit; here every unit of
    every experiment goes to the workers together.  Experiments that others need
    (``Experiment.needs``: the training a deployment executes) come first, in waves: a wave
    starts when the one it needs has finished.  A shard two experiments share is computed
    once; each experiment's units are the ones ``run`` would make, so the rows are the same."""
    profile = get_profile(profile) if isinstance(profile, str) else profile
    data_root = data_folder(data_root)
    if allow_dirty is None:
        allow_dirty = os.environ.get("L4V_ALLOW_DIRTY") == "1"
    exps = {e.name: check_run_args(e, None, workers, group, scheduler) for e in with_needs(experiments)}
    wave = {}

    def level(name):
        if name not in wave:
            wave[name] = 1 + max((level(n) for n in exps[name].needs), default=-1)
        return wave[name]
    waves = sorted({level(n) for n in exps})
    seen, plans = set(), []
    for w in waves:
        units, todo = [], []
        for name in (n for n in exps if wave[n] == w):
            mine = [s for s in missing_shards(exps[name], profile, data_root=data_root) if s.key not in seen]
            seen.update(s.key for s in mine)
            todo += mine
            units += groups(mine, group)
        plans.append((units, todo))
    total = sum(len(t) for _, t in plans)
    if total and profile.name == "paper" and _prov.DIRTY and not allow_dirty:
        raise RuntimeError(_DIRTY)
    if total:
        check_writable(data_root / profile.name, "the data folder")
    for s in (s for _, t in plans for s in t):
        if _manifest.check(s, data_root) == "unfinished":
            warnings.warn(f"recomputing {_manifest._name(s.path(data_root))}: its artifact is missing "
                          f"or not the one the manifest lists")
    clean_stale(data_root / profile.name)
    from tqdm.auto import tqdm
    bar = tqdm(total=total, desc=f"{len(exps)} experiments [{profile.name}]", unit="shard", disable=not progress)
    log, n_done = data_root / profile.name / "run.log", 0
    try:
        for units, todo in plans:
            _compute(units, total, n_done, data_root, log, bar, scheduler=scheduler, workers=workers,
                     progress=progress, allow_dirty=allow_dirty)
            n_done += len(todo)
    finally:
        bar.close()
    return total


LOCK_POLL = 5.0     # seconds between two looks at shards another run is computing


def lock_path(shard: Shard, data_root: Path) -> Path:
    """The lock file of a shard: held (``files.try_lock``) by the run computing it."""
    return Path(data_root) / shard.profile / "locks" / shard.method / f"{shard.path(data_root).stem}.lock"


def _compute(units: list, total: int, n_done: int, data_root: Path, log: Path, bar, **kw) -> None:
    """Compute and save ``units`` (groups of shards), each under the locks of its shards, so
    that two runs on one data folder never compute the same shard: a unit another run holds
    is left for later; once this run has nothing else, it waits for it, and computes only
    what that run did not finish (a killed run's locks are free at once)."""
    pending, said = list(units), set()
    while pending:
        mine, others = [], []
        with contextlib.ExitStack() as held:
            for g in pending:
                locks = [try_lock(lock_path(s, data_root)) for s in g]
                if all(locks):
                    for f in locks:
                        held.callback(f.close)
                    mine.append(g)
                else:
                    for f in filter(None, locks):
                        f.close()
                    others.append(g)
            # under the locks: what another run finished since this one looked is read, not redone
            todo = [[s for s in g if _manifest.check(s, data_root) != "finished"] for g in mine]
            skipped = sum(len(g) - len(t) for g, t in zip(mine, todo))
            bar.update(skipped)
            n_done += skipped
            todo = [t for t in todo if t]
            if todo:
                _compute_units(todo, total, n_done, data_root, log, bar, **kw)
                n_done += sum(map(len, todo))
        pending = others
        if pending and not mine:
            s = pending[0][0]
            if s.key not in said:
                said.add(s.key)
                print(f"waiting for another run (pid {lock_holder(lock_path(s, data_root))}) computing "
                      f"{_manifest._name(s.path(data_root))} and {sum(map(len, pending)) - 1} more shard(s)",
                      file=sys.stderr)
            time.sleep(LOCK_POLL)


def _compute_units(units: list, total: int, n_done: int, data_root: Path, log: Path, bar, *, scheduler=None,
                   workers: int = 1, progress: bool = True, allow_dirty: bool = False) -> None:
    """Compute and save ``units`` (groups of shards): in this process, or on a Dask cluster
    (``scheduler``, or ``workers`` local processes) with every unit submitted at once.
    ``total``/``n_done``: the run log's count of the shards the caller is computing."""
    trained = pretrained([s for g in units for s in g], data_root)
    if units and (scheduler or workers > 1):
        from dask.distributed import Client, LocalCluster, as_completed
        with contextlib.ExitStack() as stack:
            if scheduler:
                try:
                    client = stack.enter_context(Client(scheduler, timeout="10s"))
                except Exception as err:   # whatever the client trips on: one line, the address named
                    raise RuntimeError(f"cannot use the Dask scheduler at {scheduler!r}: {type(err).__name__}: "
                                       f"{' '.join(str(err).split())[:200]}") from None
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
                runlog.write(log, "queued", [s for g in units for s in g])
            for fut in as_completed(futures):
                for s, (table, artifacts) in zip(futures[fut], _logged(fut.result, futures[fut], log)):
                    _save(s, data_root, table, artifacts, allow_dirty)
                    bar.update(1)
                    n_done += 1
                    runlog.write(log, "end", [s], wall=table.shard_wall_seconds.iloc[0], done=n_done, total=total)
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
                runlog.write(log, "end", [s], wall=table.shard_wall_seconds.iloc[0], done=n_done, total=total)
            ckpt.unlink(missing_ok=True)     # only once every shard of the group is saved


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
    data_root = data_folder(data_root)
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


def record_measurements(name: str, profile: str, values: dict, *, data_root=None,
                        provenance_of: dict | None = None) -> Path:
    """Store the numbers a notebook measured (for the claims report), with provenance.
    ``provenance_of``: an earlier record whose measurement this one carries over unchanged
    (``tab_compute --no-compute``: timings are not re-taken), so its time, commit and
    machine are kept, with this render's beside them."""
    data_root = data_folder(data_root)
    path = data_root / profile / "measured" / f"{name}.json"
    values = canonical_json(values)
    now = {"recorded_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), **provenance()}
    if provenance_of is not None:
        now = {**{k: provenance_of[k] for k in now if k in provenance_of},
               "rendered_utc": now["recorded_utc"], "rendered_commit": now["git_commit"]}
    # the digest binds every value to its summary text: an edited record no longer verifies
    payload = {"notebook": name, "profile": profile, "values": values, "values_sha256": json_digest(values),
               **now,
               # the shards this kernel read or found missing: what makes the record stale
               "inputs": {k: v for k, v in sorted(_manifest.INPUTS.items()) if k.startswith(f"{profile}/")}}
    atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(payload, indent=2, default=float)))
    return path


def main(argv=None) -> int:
    """``python -m paper_artifact.runs.experiments EXPERIMENT [EXPERIMENT ...] --profile P``: compute
    shards without a notebook (e.g. in the background, before rendering).  Several experiments
    run one after the other in this one process, so that what a method caches in a process (a
    pretrained zero-shot policy) is computed once for all of them; with ``--workers N`` or
    ``--scheduler`` they are first computed together (``run_many``)."""
    from paper_artifact.runs.cli import Parser, positive_int, workers_int
    ap = Parser(prog="python -m paper_artifact.runs.experiments")
    ap.add_argument("experiment", nargs="+", choices=sorted(EXPERIMENTS))
    ap.add_argument("--profile", default="paper", choices=list(PROFILES))
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    ap.add_argument("--methods", nargs="+", default=None, help="only these methods")
    ap.add_argument("--workers", type=workers_int, default=1, help="local worker processes (one per core)")
    ap.add_argument("--group", type=positive_int, default=GROUP,
                    help="DQN/DDPG shards of several settings, or L4V blocks of trials of one setting, "
                         "trained together (1: each alone); same rows either way")
    ap.add_argument("--values", nargs="+", default=None,
                    help="only these values of the varied parameter (e.g. to split a sweep over processes)")
    ap.add_argument("--arms", nargs="+", default=None,
                    help="only these arms (e.g. to leave an arm another process is computing)")
    ap.add_argument("--allow-dirty", action="store_true",
                    help="write paper-profile shards from a tree with uncommitted changes (recorded)")
    ap.add_argument("--fast", action="store_true",
                    help="L4V's opt-in fast path (its own shards: other rounding than the committed ones)")
    args = ap.parse_args(argv)
    if args.fast:
        os.environ[FAST_ENV] = "1"
    if len(args.experiment) > 1 and (args.values is not None or args.methods is not None or args.arms is not None):
        ap.error("--values, --methods and --arms name one experiment's values, methods and arms: give a single experiment")
    exps = []
    for name in args.experiment:
        exp = get_experiment(name)
        if args.values is not None:
            args.values = list(dict.fromkeys(args.values))   # a value named twice is computed once
            def match(text):             # "5" picks 5.0: numbers compared as numbers, names as text
                def same(v):
                    try:
                        return float(v) == float(text)
                    except (TypeError, ValueError):
                        return str(v) == text
                return next((v for v in exp.values if same(v)), None)
            bad = [v for v in args.values if match(v) is None]
            if bad:
                ap.error(f"--values {bad} are not values of {exp.name} ({exp.param}: "
                         f"{', '.join(map(str, exp.values))})")
            exp = dataclasses.replace(exp, values=tuple(dict.fromkeys(match(v) for v in args.values)))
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
    try:
        if len(exps) > 1 and (args.scheduler or args.workers > 1):    # the workers take every experiment's units at once
            run_many(exps, args.profile, scheduler=args.scheduler, workers=args.workers, group=args.group,
                     allow_dirty=args.allow_dirty)
        for exp in exps:
            table = run(exp, args.profile, scheduler=args.scheduler, workers=args.workers, group=args.group,
                        allow_dirty=args.allow_dirty)
            by = ["method", "arm", "value"] if exp.arms else ["method", "value"]
            print(exp.name, table.groupby(by, dropna=False).completion_slots.median().to_string(), sep="\n")
    except (ValueError, RuntimeError) as err:    # a damaged shard, a full disk, a failed scheduler
        print(f"{ap.prog}: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 1
    return 0


def pretrained(todo, data_root) -> dict:
    """``{training shard key: {"policy_state", "updates"}}`` for the deployment shards in
    ``todo`` (read once, in the process that runs the experiment, so that workers need no
    access to its files).  A training shard not finished is an error naming it."""
    import torch

    from paper_artifact.runs import manifest
    out = {}
    for s in todo:
        if not deploys(s) or s.method not in TRAINED:
            continue
        t = training_shard(s)
        if t.key in out:
            continue
        path = t.path(data_root)
        if manifest.check(t, data_root) != "finished":
            raise manifest.ShardError(
                f"deployment shard {s.experiment} [{s.arm}] trials {s.first}-{s.first + s.n - 1} executes the "
                f"policies of training shard {path.parent.name}/{path.name}, which is not finished: run the "
                "experiment that trains them first (the deployment experiment's needs)")
        art = torch.load(path.with_suffix(".pt"), weights_only=True)
        loss = art["history"]["loss"]
        out[t.key] = {"policy_state": art["policy_state"], "updates": (~loss.isnan()).sum(1)}
    return out


if __name__ == "__main__":
    sys.exit(main())
