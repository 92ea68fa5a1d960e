"""The measured cost of a profile beyond one machine: core-hours, the critical path, and a
list-schedule simulation of the measured shard times on W workers.

    python benchmarks/schedule.py [--profile paper] [--workers 2 16 64] [--source manifest|runlog]
                                  [--out benchmarks/results/schedule.json]

It writes its report to ``--out`` (``benchmarks/results/schedule.json`` by default), with the
digests of the manifest and of the profile's shard keys it was made from: the README's
schedule block is generated from that record (``report.tables.schedule_summary``), and the
tables' input check calls it stale once the committed shards or the experiments change.

A *unit* is what one worker computes in one go: a shard, or a group of DQN/DDPG shards
trained together (``experiments.groups``).  Its seconds are measured ones: the manifest's
``wall_seconds`` of every finished shard (a grouped shard records its share of the group's
wall time, so a group's seconds are the sum over its committed shards; the group is read
from the shard's artifact, key ``group``), or the ``end`` lines of the run log
(``runlog``; there each shard is its own unit).  Nothing is recomputed.

The simulation is a greedy list schedule (``simulate``): units are taken in order
(longest first, LPT, or as given, e.g. the runner's submission order) and each goes to the
worker that is free first; it ignores start-up, transfer and contention, so it is a
prediction from measured shard times, not a measurement (``benchmarks/bench_schedule.py``
compares it with a real ``LocalCluster``).  No schedule can beat
``max(total / W, longest unit)``, reported beside it.  ``one_experiment_at_a_time_seconds``
sums the experiments' own schedules: the wall time of a runner that computes one experiment at
a time, each waiting for its own longest unit (``experiments.run`` called per experiment).  The
all-at-once schedule is the prediction for ``experiments.run_many``, which ``run_all.sh
--workers N`` and ``python -m paper_artifact.runs.experiments`` with several experiments use.  Units longer than ``SPLIT_SECONDS``
(30 minutes on one core) are listed as candidates to split.

``projected`` gives each shard not computed yet a time from the measured ones, so the
whole profile's cost can be stated before all of it exists: the median seconds per trial of
the committed shards nearest in spec (``BASES``, nearest first: the same setting and options
in another block of trials; the same setting with these options and more on; the same
options at another setting; the same setting with the method's plain options; the method
anywhere), times its trials.  It is a
projection, labelled as one wherever it is shown, and never mixed into the measured numbers.
"""
from __future__ import annotations

import heapq
import json
import math
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact import methods as _methods  # noqa: E402
from paper_artifact.files import ROOT, data_folder, write_json  # noqa: E402
from paper_artifact.runs import experiments as _exp  # noqa: E402
from paper_artifact.runs import manifest as _manifest  # noqa: E402
from paper_artifact.runs import runlog  # noqa: E402
from paper_artifact.runs.provenance import utc_now  # noqa: E402

__all__ = ["SPLIT_SECONDS", "BASES", "PLAIN_BASIS", "simulate", "units", "units_from_runlog", "unmeasured",
           "projected", "report", "record", "main"]

OUT = ROOT / "benchmarks" / "results" / "schedule.json"

SPLIT_SECONDS = 1800.0
WORKERS = (2, 16, 64)


def _check_times(times) -> list[float]:
    out = []
    for i, t in enumerate(times):
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ValueError(f"unit seconds must be numbers, got {t!r} at position {i}") from None
        if not math.isfinite(t) or t < 0:
            raise ValueError(f"unit seconds must be finite and non-negative, got {t!r} at position {i}")
        out.append(t)
    return out


def simulate(times, workers: int, order: str = "lpt") -> float:
    """Makespan (seconds) of a greedy list schedule of ``times`` on ``workers`` identical
    workers: each unit, in ``order`` (``"lpt"``: longest first; ``"given"``: as listed),
    starts on the worker that is free first."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if order not in ("lpt", "given"):
        raise ValueError(f"order must be 'lpt' or 'given', got {order!r}")
    times = _check_times(times)
    if order == "lpt":
        times = sorted(times, reverse=True)
    free = [0.0] * workers             # the time each worker is next free (a heap)
    for t in times:
        heapq.heappush(free, heapq.heappop(free) + t)
    return max(free)


def units(data_root: Path | str | None = None, profile: str = "paper") -> pd.DataFrame:
    """The units of work of ``profile``'s finished shards, from the manifest: columns
    ``unit`` (the first shard key), ``method``, ``experiment``, ``settings`` (of its shards),
    ``shards``, ``seconds`` and ``as_run_seconds``, the longest first.  ``seconds`` sums the
    committed shards' times (each shard counted once: their sum is the profile's core time);
    ``as_run_seconds`` is the group's whole wall time as it ran (a share times the group's
    size), longer where a shard of the group was later recomputed elsewhere."""
    import torch
    data_root = data_folder(data_root)
    entries = _manifest.entries(data_root, profile)
    if not entries:
        raise FileNotFoundError(f"no manifest of profile {profile!r} under {data_root}")
    rows = []
    for file, e in entries.items():
        try:
            sec = float(e["wall_seconds"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"manifest entry {file}: wall_seconds must be a number, got "
                             f"{e.get('wall_seconds')!r}") from None
        _check_times([sec])
        unit, size = e["key"], 1
        if _methods.get(e["method"]).solve_settings is not None:    # maybe trained in a group
            pt = data_root / profile / "shards" / Path(file).with_suffix(".pt")
            group = torch.load(pt, weights_only=True, mmap=True).get("group") if pt.exists() else None
            unit, size = (group[0], len(group)) if group else (unit, 1)
        rows.append(dict(unit=unit, method=e["method"], experiment=e["experiment"], setting=e["setting"],
                         seconds=sec, as_run=sec * size))
    t = pd.DataFrame(rows)
    out = t.groupby("unit", sort=False).agg(method=("method", "first"), experiment=("experiment", "first"),
                                            settings=("setting", " ".join), shards=("seconds", "size"),
                                            seconds=("seconds", "sum"), as_run_seconds=("as_run", "max")).reset_index()
    return out.sort_values("seconds", ascending=False, ignore_index=True)


def units_from_runlog(path: Path | str) -> pd.DataFrame:
    """The units of a run log: each shard's last ``end`` line (a rerun replaces an earlier
    one), one unit per shard; the same columns as ``units``."""
    log = runlog.read(path)
    end = log[log.event == "end"].drop_duplicates("shard", keep="last")
    if end.empty:
        raise ValueError(f"run log {path}: no 'end' lines (no finished shard)")
    bad = end[pd.to_numeric(end.wall_s, errors="coerce").isna()]
    if len(bad):
        raise ValueError(f"run log {path}: wall_s must be a number, got {bad.wall_s.iloc[0]!r} "
                         f"(shard {bad.shard.iloc[0]})")
    out = pd.DataFrame(dict(unit=end.shard, method=end.method, experiment=end.experiment, settings=end.setting,
                            shards=1, seconds=_check_times(end.wall_s.astype(float))))
    return out.sort_values("seconds", ascending=False, ignore_index=True)


def unmeasured(data_root: Path | str | None = None, profile: str = "paper") -> dict:
    """``{experiment: shards}`` of the profile's shards with no manifest entry (not computed:
    their time is not in the schedule)."""
    data_root = data_folder(data_root)
    done = {e["key"] for e in _manifest.entries(data_root, profile).values()}
    seen, out = set(), {}
    for name, exp in _exp.EXPERIMENTS.items():
        for s in _exp.shards(exp, profile):
            if s.key not in done and s.key not in seen:
                seen.add(s.key)
                out[name] = out.get(name, 0) + 1
    return out


def _same(*fields):
    return lambda a, b: all(getattr(a, f) == getattr(b, f) for f in fields)


# the basis that ignores the shard's options (likely low where they lengthen the missions)
PLAIN_BASIS = "the same setting with the method's plain options"
# how a shard not computed yet borrows a measured time, nearest spec first: (basis, match)
BASES = (("another block of the same setting and options", _same("method", "world", "seed", "budget", "options")),
         ("the same setting with these options and more",
          lambda a, b: _same("method", "world", "seed", "budget")(a, b) and b.options != a.options
          and all(k in b.options and b.options[k] == v for k, v in a.options.items())),
         ("the same options at another setting", _same("method", "seed", "budget", "options")),
         (PLAIN_BASIS, lambda a, b: _same("method", "world", "budget")(a, b) and not b.options),
         ("the same method", _same("method")))


def projected(data_root: Path | str | None = None, profile: str = "paper") -> pd.DataFrame:
    """The profile's shards with no manifest entry, each with a projected ``seconds``: the
    median seconds per trial of the committed shards of its nearest ``BASES`` level (column
    ``basis``; ``based_on`` counts them) times its trials; ``unit`` and ``unit_seconds``
    group them as the runner would train them (``shard.groups``; a unit of several shards
    sums their projections).  A shard whose method has no committed shard at all has basis
    ``"none"`` and no seconds (NaN)."""
    from paper_artifact.runs.shard import groups
    data_root = data_folder(data_root)
    entries = _manifest.entries(data_root, profile)
    wall = {e["key"]: float(e["wall_seconds"]) for e in entries.values()}
    spec = {}
    for exp in _exp.EXPERIMENTS.values():
        for s in _exp.shards(exp, profile):
            spec.setdefault(s.key, s)
    measured = [(spec[k], sec / spec[k].n) for k, sec in wall.items() if k in spec]
    todo = [s for k, s in spec.items() if k not in wall]
    rows = []
    for unit in groups(todo):
        for s in unit:
            for basis, match in BASES:
                per_trial = [t for b, t in measured if match(s, b)]
                if per_trial:
                    break
            else:
                basis, per_trial = "none", []
            rows.append(dict(key=s.key, unit=unit[0].key, experiment=s.experiment, method=s.method,
                             setting=s.setting, arm=s.arm, trials=s.n, basis=basis, based_on=len(per_trial),
                             seconds=float(pd.Series(per_trial).median()) * s.n if per_trial else float("nan")))
    out = pd.DataFrame(rows, columns=["key", "unit", "experiment", "method", "setting", "arm", "trials", "basis",
                                      "based_on", "seconds"])
    out["unit_seconds"] = out.groupby("unit").seconds.transform("sum")
    return out


def report(table: pd.DataFrame, workers=WORKERS, split_seconds: float = SPLIT_SECONDS) -> dict:
    """Core-hours, the critical path, the simulated wall time on each of ``workers`` and the
    units longer than ``split_seconds``, of a ``units`` table."""
    if "seconds" not in table:
        raise ValueError(f"the units table needs a 'seconds' column; it has {list(table.columns)}")
    sec = _check_times(table.seconds)
    total, longest = sum(sec), max(sec, default=0.0)
    crit = table.iloc[0] if len(table) else None
    as_run = float(table.as_run_seconds.max()) if "as_run_seconds" in table and len(table) else longest
    sims = {str(w): dict(lpt_seconds=simulate(sec, w), given_order_seconds=simulate(sec, w, "given"),
                         lower_bound_seconds=max(total / w, longest)) for w in workers}
    if "experiment" in table and len(table):
        # experiments computed one at a time (``run`` per experiment): each waits for its longest unit
        for w in workers:
            sims[str(w)]["one_experiment_at_a_time_seconds"] = sum(
                simulate(g.seconds.tolist(), w) for _, g in table.groupby("experiment", sort=False))
    long = table[table.seconds > split_seconds]
    return dict(units=len(table), shards=int(table.shards.sum()) if "shards" in table else len(table),
                core_hours=total / 3600, critical_path_seconds=longest,
                critical_path=None if crit is None else {k: crit[k] for k in ("unit", "method", "experiment", "settings")
                                                         if k in crit},
                longest_unit_as_run_seconds=as_run, simulated=sims, split_seconds=split_seconds,
                longer_than_split=[{k: (float(v) if k == "seconds" else v) for k, v in r.items()}
                                   for r in long.to_dict("records")])


def record(data_root: Path | str | None = None, profile: str = "paper", workers=WORKERS) -> dict:
    """The whole report of a profile from its manifest: ``report`` of its units, the shards
    not computed yet (``unmeasured_shards``) and, when there are any, their projection
    (``projected``: shards, core-hours and median basis counts per basis, and the whole
    profile's simulated wall time with the projected units added), plus ``inputs_digest``."""
    root = data_folder(data_root)
    table = units(root, profile)
    rep = report(table, workers)
    rep.update(profile=profile, recorded_utc=utc_now(),
               plain_basis=PLAIN_BASIS, unmeasured_shards=unmeasured(root, profile),
               **_exp.inputs_digest(profile, root))
    if rep["unmeasured_shards"]:
        proj = projected(root, profile)
        known = proj[proj.seconds.notna()]
        extra = known.drop_duplicates("unit").unit_seconds.tolist()
        rep["projected"] = dict(
            by_basis=[dict(basis=b, shards=int(len(g)), core_hours=float(g.seconds.sum() / 3600))
                      for b, g in known.groupby("basis", sort=False)],
            core_hours=float(known.seconds.sum() / 3600), without_basis=int(len(proj) - len(known)),
            profile_core_hours=float((table.seconds.sum() + known.seconds.sum()) / 3600),
            simulated={str(w): simulate(table.seconds.tolist() + extra, w) for w in workers})
    return rep


def main(argv=None) -> int:
    from paper_artifact.runs.cli import Parser, positive_int
    ap = Parser(prog="python benchmarks/schedule.py", description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper", choices=list(_exp.PROFILES))
    ap.add_argument("--data-root", default=None, help="the data folder (default: the repository's data/)")
    ap.add_argument("--source", default="manifest", choices=("manifest", "runlog"))
    ap.add_argument("--workers", nargs="+", type=positive_int, default=list(WORKERS))
    ap.add_argument("--out", default=str(OUT), help="where the report is written (JSON)")
    args = ap.parse_args(argv)
    root = data_folder(args.data_root or None)
    if not root.is_dir():
        ap.error(f"--data-root: {root} is not a folder")
    source = root / args.profile / ("manifest.csv" if args.source == "manifest" else "run.log")
    if not source.is_file():       # a profile with no data says so
        ap.error(f"no data for the {args.profile} profile: {source} does not exist (--source {args.source}; "
                 f"compute some: ./run_all.sh --profile {args.profile})")
    try:
        if args.source == "manifest":
            rep = record(root, args.profile, args.workers)
        else:
            rep = report(units_from_runlog(source), args.workers)
            rep.update(profile=args.profile, source="runlog",
                       recorded_utc=utc_now())
    except (ValueError, KeyError, OSError) as err:     # a damaged manifest or run log
        ap.exit(1, f"{ap.prog}: error: {source}: {' '.join(str(err).split())}\n")
    print(f"{rep['shards']} measured shards in {rep['units']} units: {rep['core_hours']:.1f} core-hours; "
          f"critical path {rep['critical_path_seconds'] / 3600:.2f} h ({rep['critical_path']}); longest "
          f"group as it ran {rep['longest_unit_as_run_seconds'] / 3600:.2f} h")
    for w, s in rep["simulated"].items():
        print(f"  {w:>3} workers: {s['lpt_seconds'] / 3600:6.2f} h simulated (LPT), lower bound "
              f"{s['lower_bound_seconds'] / 3600:.2f} h")
    print(f"units over {SPLIT_SECONDS / 60:.0f} min on one core: {len(rep['longer_than_split'])}")
    for r in rep["longer_than_split"]:
        print(f"  {r['seconds'] / 3600:5.2f} h  {r['method']:5} {r['experiment']:18} {r['settings']}")
    if rep.get("unmeasured_shards"):
        print(f"not measured (no finished shard): {sum(rep['unmeasured_shards'].values())} shards, "
              f"{json.dumps(rep['unmeasured_shards'])}")
        p = rep["projected"]
        print(f"  projected from measured shards (not a measurement): {p['core_hours']:.1f} core-hours")
        for r in p["by_basis"]:
            print(f"    {r['shards']:4} shards {r['core_hours']:6.2f} core-hours  basis: {r['basis']}")
    rep.update(**_exp.provenance())
    print(f"wrote {write_json(args.out, rep)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
