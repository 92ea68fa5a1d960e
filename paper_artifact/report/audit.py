"""Audit: re-compute a seeded random sample of the committed paper-profile shards that fits a
time budget, with every page that has shards represented, and report it shard by shard.

    ./run_all.sh --audit [--minutes 10] [--seed S] [--workers 2]
    python -m paper_artifact.report.audit --minutes 3 --seed 11

Units.  A unit is what is recomputed in one go: a committed shard, or, where its shard was
trained in a group (its ``.pt`` names the group), the whole group, since a shard solved in
another batch need not give the same bits.  A unit's cost is its committed wall time (a
group's: the shares of its shards summed; a zero-shot shard whose pretraining the committing
process had already done: plus that pretraining, ``pretrain_seconds``).  A unit belongs to
every page whose experiments (``pages.experiments_of``, with what they need) contain one of
its shards.

Calibration.  First, for each machine that committed shards, one fixed short committed shard of
it (``CALIBRATE_SECONDS``, SCA or MPC) is recomputed, all on the workers at once; its wall time
here over its committed one scales that machine's costs (a machine without one takes the
largest factor).  These shards are audited like the others.  ``--scale F`` replaces the factors.

Sample.  The seed orders the units (numpy's PCG64 permutation of the units sorted by file, the
same on every machine); each page takes them in that order.  In rounds, each page in turn (the
page with the costliest cheapest unit first) takes its next unit that still fits: every unit
taken, at its scaled cost plus ``OVERHEAD``, packed longest first on the workers, must end within
the budget.  The calibration comes on top of the budget.  So the order depends on the seed only,
and the sample on the seed, the budget, the workers and the scale factors, all printed: with the
same ``--scale`` a second reviewer re-computes the same sample on any machine.

Re-computation.  Each unit runs in a worker process started with ``ATEN_CPU_CAPABILITY`` and
``MKL_CBWR`` set to what ``verify.kernels_for`` picks for it (the kernels it recorded, or those
its machine's name suggests, where this CPU has them; the MKL path it recorded, else unset) and
with the committed thread count, into a scratch folder;
each shard is compared with ``verify.compare``: ``equal``, ``equal to rounding``, or, beyond
rounding, ``another sample`` (committed and recomputed median missions and successes side by
side), ``DIFFERS`` where bits were promised.  The report, ``audit-<seed>.md``, is written to
``--out`` (default ``audits/`` in the checkout, which git ignores).

Exit status 1 where bits were promised and differ (or a unit failed to compute), 0 otherwise;
2 for bad arguments.
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import datetime as _dt
import functools
import heapq
import multiprocessing
import os
import secrets
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from paper_artifact.runs import experiments as ex
from paper_artifact.runs import deployment
from paper_artifact.runs import pages
from paper_artifact.report.tables import markdown
from paper_artifact.report import verify
from paper_artifact.runs.cli import Parser, positive_int
from paper_artifact.runs.shard import FAST_ENV
from paper_artifact.files import ROOT, atomic_write, data_folder
from paper_artifact.runs.provenance import COMMIT, DIRTY, kernels, kernels_available, machine

__all__ = ["Unit", "units", "order", "makespan", "draw", "calibration_units", "Outcome", "write_report", "main"]

PROFILE = "paper"
CALIBRATE_SECONDS = 5.0     # the committed wall time of the calibration shard sought per machine
CALIBRATE_METHODS = ("sca", "mpc")
OVERHEAD = 2.0              # seconds per unit beyond its compute: reading, writing and comparing
MINUTES = 10.0


@dataclass(frozen=True, eq=False)       # one unit is one object (its shards hold dicts)
class Unit:
    shards: tuple            # ex.Shard, recomputed together
    pages: tuple             # the pages it represents
    cost: float              # committed seconds
    machine: str             # the machine it was committed on
    threads: int             # the committed torch thread count

    @property
    def name(self) -> str:
        return self.shards[0].path(Path(".")).name


def _pages_of(computed_for: dict) -> dict:
    """``{shard path (relative to the data root): [shard, set of pages]}`` over every page's
    experiments; the shard as specified by the experiment it was computed for
    (``computed_for``: path to experiment), whose setting and arm its rows name."""
    out = {}
    for page in pages.NOTEBOOKS:
        for exp in ex.with_needs(pages.experiments_of(page, PROFILE)):
            for s in ex.shards(exp, PROFILE):
                entry = out.setdefault(str(s.path(Path("."))), [s, set()])
                if s.experiment == computed_for.get(str(s.path(Path(".")))):
                    entry[0] = s
                entry[1].add(page)
    return out


def units(data_root: Path | None = None) -> list[Unit]:
    """Every committed paper-profile shard on a page, as units (the module docstring)."""
    data_root = data_folder(data_root)
    manifest = pd.read_csv(data_root / PROFILE / "manifest.csv")
    wall = {f"{PROFILE}/shards/{f}": w for f, w in zip(manifest.file, manifest.wall_seconds)}
    known = _pages_of({f"{PROFILE}/shards/{f}": e for f, e in zip(manifest.file, manifest.experiment)})
    by_key = {v[0].key: v for p, v in known.items()}
    out, seen = [], set()
    for path in sorted(p for p in known if p in wall):
        if path in seen:
            continue
        shard, _ = known[path]
        group = [path]
        if _groups(shard):
            art = torch.load(shard.path(data_root).with_suffix(".pt"), weights_only=True, mmap=True)
            members = [by_key.get(k) for k in art.get("group", [])]
            if None in members or any(str(m[0].path(Path("."))) not in wall for m in members):
                continue            # a group member no longer committed or specified: not recomputable as made
            group = [str(m[0].path(Path("."))) for m in members] or group
        seen.update(group)
        rows = pd.concat([verify._read(data_root / p) for p in group], ignore_index=True)
        cost = sum(wall[p] for p in group)
        if "pretrain_seconds" in rows and rows.pretrain_seconds.notna().any():
            pre = float(rows.pretrain_seconds.max())
            cost += pre if cost < pre else 0.0      # pretrained by an earlier shard of its process
        out.append(Unit(tuple(known[p][0] for p in group), tuple(sorted(set().union(*(known[p][1] for p in group)),
                                                                         key=pages.NOTEBOOKS.index)),
                        float(cost), "; ".join(sorted(set(rows.machine))), int(rows.torch_threads.max())))
    return out


def _groups(shard) -> bool:
    from paper_artifact import methods
    return methods.get(shard.method).solve_settings is not None


def order(all_units: list[Unit], seed: int) -> list[Unit]:
    """The units in the seed's order: the same on every machine."""
    ranked = sorted(all_units, key=lambda u: u.name)
    return [ranked[i] for i in np.random.default_rng(seed).permutation(len(ranked))]


def makespan(costs, workers: int) -> float:
    """The wall time of ``costs`` on ``workers``, longest first, each to the least loaded."""
    loads = [0.0] * workers
    for c in sorted(costs, reverse=True):
        heapq.heapreplace(loads, loads[0] + c)
    return max(loads)


def draw(all_units: list[Unit], seed: int, budget: float, workers: int, scale, exclude=()) -> list[Unit]:
    """The sample: the seed's order of ``all_units`` (less ``exclude``), taken page by page in
    rounds while it fits ``budget`` seconds on ``workers`` at ``scale(unit) * cost + OVERHEAD``."""
    est = {u: scale(u) * u.cost + OVERHEAD for u in all_units}
    exclude = set(exclude)
    ordered = [u for u in order(all_units, seed) if u not in exclude]
    queue = {p: [u for u in ordered if p in u.pages] for p in pages.NOTEBOOKS}
    turn = sorted((p for p in pages.NOTEBOOKS if queue[p]),
                  key=lambda p: (-min(u.cost for u in queue[p]), pages.NOTEBOOKS.index(p)))
    chosen, taken = [], set()
    grew = True
    while grew:
        grew = False
        for p in turn:
            while queue[p]:
                u = queue[p].pop(0)
                if u in taken:
                    continue
                if makespan([est[v] for v in chosen + [u]], workers) <= budget:
                    chosen.append(u)
                    taken.add(u)
                    grew = True
                    break
    return chosen


def calibration_units(all_units: list[Unit]) -> list[Unit]:
    """Per committing machine, its single SCA or MPC shard whose cost is nearest
    ``CALIBRATE_SECONDS`` (ties by name)."""
    out = {}
    for u in sorted(all_units, key=lambda u: (abs(u.cost - CALIBRATE_SECONDS), u.name)):
        if len(u.shards) == 1 and u.shards[0].method in CALIBRATE_METHODS and u.cost >= 1.0 \
                and not deployment.deploys(u.shards[0]):
            out.setdefault(u.machine, u)
    return [out[m] for m in sorted(out)]


# ---------------------------------------------------------------------------
# re-computation: worker processes per kernel set
# ---------------------------------------------------------------------------

def _worker_paths(threads: int) -> tuple:
    torch.set_num_threads(threads)
    return kernels(), os.environ.get("MKL_CBWR", "")


def _recompute(group, pretrained, threads: int):
    from paper_artifact.runs.shard import run_group
    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    out = run_group(list(group), pretrained=pretrained)
    return time.perf_counter() - t0, _worker_paths(threads), out


_SPAWN = threading.Lock()     # os.environ is the spawned process's: one spawn at a time


class _Slot:
    """One worker: a process per (kernels, MKL_CBWR, threads), started on first use with
    ``ATEN_CPU_CAPABILITY`` and ``MKL_CBWR`` set, since torch and MKL pick their code paths
    once, when they load."""

    def __init__(self):
        self.pools = {}

    def submit(self, run_kernels: str, cbwr: str, threads: int, *args):
        key = (run_kernels, cbwr, threads)
        if key not in self.pools:
            with _SPAWN:
                env = {**verify.mkl_env(cbwr), "ATEN_CPU_CAPABILITY": run_kernels.lower()}
                before = {k: os.environ.get(k) for k in env}
                for k, v in env.items():
                    os.environ.pop(k, None) if v is None else os.environ.__setitem__(k, v)
                try:
                    pool = cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
                    got = pool.submit(_worker_paths, threads).result()     # started now, with them
                finally:
                    for k, v in before.items():
                        os.environ.pop(k, None) if v is None else os.environ.__setitem__(k, v)
            if got != (run_kernels, cbwr):
                pool.shutdown()
                raise RuntimeError(f"a worker asked for {run_kernels} kernels, MKL_CBWR={cbwr!r} runs {got}")
            self.pools[key] = pool
        return self.pools[key].submit(_recompute, *args).result()

    def close(self):
        for pool in self.pools.values():
            pool.shutdown()


@dataclass
class Outcome:
    unit: Unit
    role: str                      # "calibration" or "sample"
    seconds: float = float("nan")  # recomputed wall time here
    estimate: float = float("nan")  # the sample's expected seconds here
    results: list = dataclasses.field(default_factory=list)   # verify.Result per shard
    error: str = ""

    @property
    def failed(self) -> bool:
        """Bits promised and different, or no result."""
        return bool(self.error) or any(r.promised and not r.equal for r in self.results)


def _verdict(r: verify.Result) -> str:
    if r.equal:
        return "equal"
    if r.equal_to_rounding:
        return "equal to rounding"
    return "DIFFERS" if r.promised else "another sample"


def _kernels_cell(k: verify.Kernels) -> str:
    how = "recorded" if k.recorded else "not recorded; its machine's name suggests it" if k.made else "not recorded"
    lacking = "; this CPU lacks them" if k.made and k.made != k.run else ""
    return f"{k.made or '?'} ({how}{lacking}); re-run with {k.run}: bits {'promised' if k.promised else 'not promised'}"


def _side_by_side(r: verify.Result) -> str:
    def summary(t):
        if t is None or "completion_slots" not in t:
            return "-"
        ok = int(t.success.astype(bool).sum()) if "success" in t else "?"
        return f"median {t.completion_slots.median():g} slots, {ok}/{len(t)} successes"
    return f"committed {summary(r.committed)}; recomputed {summary(r.recomputed)}"


def run_units(todo: list[tuple[Unit, str, float]], workers: int, data_root: Path, scratch: Path,
              report=print) -> list[Outcome]:
    """Recompute ``todo`` (unit, role, expected seconds), longest first, on ``workers`` slots;
    compare each shard with its committed one as it finishes, and ``report`` a line per unit."""
    available = kernels_available()
    queue = sorted(todo, key=lambda t: -t[2])
    lock = threading.Lock()
    out = []

    def slot_loop():
        slot = _Slot()
        try:
            while True:
                with lock:
                    if not queue:
                        return
                    unit, role, estimate = queue.pop(0)
                rows = pd.concat([verify._read(s.path(data_root)) for s in unit.shards], ignore_index=True)
                k = verify.kernels_for(rows, available, current="")
                o = Outcome(unit, role, estimate=estimate)
                try:
                    trained = ex.pretrained(list(unit.shards), data_root)
                    o.seconds, ran, results = slot.submit(k.run, k.cbwr, unit.threads, unit.shards, trained,
                                                          unit.threads)
                    with lock:
                        for s, (table, artifacts) in zip(unit.shards, results):
                            ex._save(s, scratch, table, artifacts, allow_dirty=True)
                        o.results = [verify.compare(s, data_root, scratch, *ran) for s in unit.shards]
                except Exception as err:           # a unit that fails is reported, the others go on
                    o.error = f"{type(err).__name__}: {' '.join(str(err).split())}"[:300]
                with lock:
                    out.append(o)
                    report(_line(o, len(out), len(todo)))
        finally:
            slot.close()

    threads = [threading.Thread(target=slot_loop) for _ in range(max(1, min(workers, len(todo))))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return out


def _line(o: Outcome, done: int, total: int) -> str:
    u = o.unit
    what = ", ".join(f"{s.method} {s.setting} trials {s.first}-{s.first + s.n - 1}" for s in u.shards)
    verdicts = o.error or ", ".join(_verdict(r) for r in o.results)
    return (f"[{done}/{total}] {o.role}: {what} ({', '.join(u.pages) or 'no page'}): {verdicts} "
            f"({o.seconds:.0f} s here, expected {o.estimate:.0f}; committed {u.cost:.0f} s on {u.machine})")


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------

def summary(outcomes: list[Outcome], page_names=pages.NOTEBOOKS, with_shards=()) -> str:
    results = [r for o in outcomes for r in o.results]
    n = {k: sum(_verdict(r) == k for r in results) for k in ("equal", "equal to rounding", "another sample",
                                                            "DIFFERS")}
    covered = {p for o in outcomes if not o.error for p in o.unit.pages}
    missing = [p for p in page_names if p in set(with_shards) and p not in covered]
    failed = sum(bool(o.error) for o in outcomes)
    return (f"{len(results)} shards in {len(outcomes)} units: {n['equal']} equal, {n['equal to rounding']} equal to "
            f"rounding, {n['another sample']} another sample, {n['DIFFERS']} differing where bits were promised"
            + (f", {failed} unit(s) failed to compute" if failed else "")
            + f"; pages covered: {len(set(with_shards)) - len(missing)} of {len(set(with_shards))}"
            + (f" (not: {', '.join(missing)}, whose cheapest unit does not fit)" if missing else ""))


def write_report(path: Path, outcomes: list[Outcome], header: dict, page_names=pages.NOTEBOOKS,
                 with_shards=()) -> Path:
    """``audit-<seed>.md``: the header (what was run, where, how), a table row per shard,
    the differences beyond rounding, and the summary line; written whole or not at all."""
    lines = ["# Audit of the committed paper-profile shards", ""]
    lines += [f"* {k}: {v}" for k, v in header.items()]
    lines.append("")
    table = []
    i = 0
    notes = []
    for o in outcomes:
        u = o.unit
        for j, s in enumerate(u.shards):
            i += 1
            r = o.results[j] if j < len(o.results) else None
            result = o.error or _verdict(r)
            if r is not None and not r.equal_to_rounding:
                result += f": {_side_by_side(r)}"
                notes.append((i, s, r))
            kern = _kernels_cell(r.kernels) if r is not None else "-"
            table.append([i, o.role, ", ".join(u.pages), s.method, s.setting, f"{s.first}-{s.first + s.n - 1}",
                          u.machine, kern, result, f"{o.seconds:.0f} ({o.estimate:.0f}; {u.cost:.0f})"])
    lines.append(markdown(table, ["#", "role", "page(s)", "method", "setting", "trials", "committed on", "kernels",
                                  "result", "seconds here (expected; committed)"]))
    if notes:
        lines += ["", "## Differences beyond rounding", ""]
        for i, s, r in notes:
            lines.append(f"* {i}. {s.method} {s.setting} trials {s.first}-{s.first + s.n - 1}: "
                         + "; ".join(r.beyond_rounding[:verify.SHOW])
                         + (f"; ... and {len(r.beyond_rounding) - verify.SHOW} more"
                            if len(r.beyond_rounding) > verify.SHOW else ""))
    lines += ["", f"**Summary.** {summary(outcomes, page_names, with_shards)}", ""]
    atomic_write(path, lambda tmp: Path(tmp).write_text("\n".join(lines)))
    return path


# ---------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------

def _positive(what: str):
    """An argparse type: a finite number > 0, refused naming ``what`` it should be."""
    import argparse

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not 0 < value < float("inf"):
            raise argparse.ArgumentTypeError(f"must be {what} > 0, got {text!r}")
        return value
    return parse


def _seed(text: str) -> int:
    import argparse
    try:
        value = int(text, 10)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    return value


def _fast_saving(path: Path = ROOT / "benchmarks" / "results" / "bench_l4v_paper.json") -> str:
    """What L4V's fast path saves on the paper units ``benchmarks/bench_l4v_paper.py``
    recomputed with it, as a clause ("" without the record)."""
    import json
    try:
        cal = json.loads(path.read_text())["calibration"]
    except (OSError, ValueError, KeyError):
        return ""
    speed = [c["speedup_vs_recorded"] for c in cal]
    return (f"; {min(speed):.0f}-{max(speed):.0f}x less time than recorded on the {len(cal)} paper units "
            f"of `benchmarks/results/{path.name}`")


def main(argv=None) -> int:
    ap = Parser(prog="run_all.sh --audit", description="Re-compute a seeded random sample of the committed "
                "paper-profile shards that fits a time budget, and compare each with its committed result.")
    ap.add_argument("--minutes", type=_positive("a number of minutes"), default=MINUTES, help="the budget of the sample (default 10)")
    ap.add_argument("--seed", type=_seed, default=None, help="the sample's seed (default: drawn and printed)")
    ap.add_argument("--workers", type=positive_int, default=2, help="worker processes (one per core; default 2)")
    ap.add_argument("--scale", type=_positive("a factor"), default=None,
                    help="this machine's seconds per committed second, replacing the calibration's factors")
    ap.add_argument("--out", default=str(ROOT / "audits"), help="folder of the report (default: audits/)")
    ap.add_argument("--scratch", default=None, help="keep the recomputed shards here (default: a temporary folder)")
    ap.add_argument("--data", default=None, help="the committed data folder (default: the repository's data/)")
    args = ap.parse_args(argv)
    # The committed shards are the default path's: with L4V's opt-in fast path asked for, their
    # keys would not be found (the option is in a shard's key), and its rounding would make
    # every L4V shard another sample.
    os.environ.pop(FAST_ENV, None)
    t_start = time.perf_counter()
    seed = secrets.randbelow(1_000_000) if args.seed is None else args.seed
    data_root = data_folder(args.data)
    if not (data_root / PROFILE / "manifest.csv").is_file():
        ap.error(f"--data: no {PROFILE}-profile manifest under {data_root}")
    out_path = Path(args.out) / f"audit-{seed}.md"
    print(f"audit: seed {seed} (repeat with --seed {seed}), budget {args.minutes:g} min on {args.workers} worker(s), "
          f"commit {COMMIT[:12]}{' (with uncommitted changes)' if DIRTY else ''}, {machine()}, "
          f"kernels available here: {', '.join(kernels_available())}", flush=True)
    everything = units(data_root)
    with_shards = sorted({p for u in everything for p in u.pages}, key=pages.NOTEBOOKS.index)
    cal = calibration_units(everything)
    with tempfile.TemporaryDirectory(prefix="l4v-audit-") as tmp:
        scratch = Path(args.scratch) if args.scratch is not None else Path(tmp)
        report = functools.partial(print, flush=True)
        print(f"calibration: {len(cal)} shard(s), one per committing machine", flush=True)
        outcomes = run_units([(u, "calibration", u.cost) for u in cal], args.workers, data_root, scratch, report)
        factor = {o.unit.machine: o.seconds / o.unit.cost for o in outcomes if not o.error and o.unit.cost > 0}
        worst = max(factor.values(), default=1.0)
        scale = (lambda u: args.scale) if args.scale is not None else (lambda u: factor.get(u.machine, worst))
        budget = args.minutes * 60.0
        sample = draw(everything, seed, budget, args.workers, scale, exclude=cal)
        est = {u: scale(u) * u.cost + OVERHEAD for u in sample}
        print(f"sample: {len(sample)} unit(s), {sum(len(u.shards) for u in sample)} shard(s), expected "
              f"{makespan(est.values(), args.workers):.0f} s on {args.workers} worker(s)", flush=True)
        outcomes += run_units([(u, "sample", est[u]) for u in sample], args.workers, data_root, scratch, report)
    wall = time.perf_counter() - t_start
    load = os.getloadavg() if hasattr(os, "getloadavg") else ()
    header = {
        "command": f"./run_all.sh --audit --minutes {args.minutes:g} --seed {seed} --workers {args.workers}"
                   + (f" --scale {args.scale:g}" if args.scale is not None else ""),
        "run": f"{_dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds')}, commit {COMMIT[:12]}"
               + (" (with uncommitted changes)" if DIRTY else "") + f", {machine()}, load average "
               + " ".join(f"{x:.1f}" for x in load) + f" at the end, {wall:.0f} s in all",
        "kernels": f"available here {', '.join(kernels_available())}; each unit is re-run with the kernels it "
                   "recorded or, for an older shard, that its machine's name suggests (AVX-512 for the committing "
                   "Xeons, AVX2 for the EPYCs), where this CPU has them, else with AVX2. Bits are promised where "
                   "the kernels (and BLAS) are the recorded ones, and for an unrecorded Xeon shard re-run with "
                   "AVX-512 (measured bit for bit there); a shard made with kernels this CPU lacks cannot have "
                   "its bits promised here, and a difference beyond rounding is another sample",
        "fast path": "not used: every committed L4V shard was made on L4V's default path, and the audit re-runs "
                     f"each shard on the path that made it. L4V's opt-in fast path (`--fast`{_fast_saving()}) "
                     "rounds otherwise, so with it every L4V shard would be another sample, not a check of its "
                     "committed bits",
        "scale": (f"--scale {args.scale:g} for every machine" if args.scale is not None else
                  "calibrated: " + "; ".join(f"{m}: {f:.2f}" for m, f in sorted(factor.items()))
                  + " seconds here per committed second"),
        "sample": f"the seed's order of the {len(everything)} committed units, taken page by page while they fit "
                  f"{budget:.0f} s on {args.workers} worker(s) (at the scaled cost plus {OVERHEAD:g} s each), "
                  "after the calibration shards",
    }
    write_report(out_path, outcomes, header, with_shards=with_shards)
    print(summary(outcomes, with_shards=with_shards))
    print(f"report: {out_path}")
    return 1 if any(o.failed for o in outcomes) else 0


if __name__ == "__main__":
    sys.exit(main())
