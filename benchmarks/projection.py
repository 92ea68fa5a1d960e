"""What the paper profile would cost with each measured speed-up applied, one after another,
against the targets (core-hours, the simulated wall time on 16 cores, the longest unit).

    python benchmarks/projection.py [--out benchmarks/results/projection.json]

Nothing is run: every step replaces some units' recorded seconds (``schedule.units``, the
committed shards) by a measured or modelled figure from a benchmark record, and the schedule
is simulated again (``schedule.report``).  The steps, cumulative:

1. **GA's exact speed-ups** (the same bits: ``bench_revisions.py``'s record of this code against
   the revision before them): every GA unit's seconds divided by the measured ratio, the one
   measured with every released switch on for the units of the experiments whose GA arms turn
   one or more on (attribution, ``released_ga_*``), the world model's for the others.
2. **L4V's opt-in fast path** (another sample, not the committed bits): every L4V unit at its
   projected fast-path seconds (``bench_l4v_paper.py``'s record: measured unit costs times
   the unit's own counts, eight units recomputed).
3. **DQN/DDPG groups longer than ``SPLIT`` split into their shards** (``--group 1``; exact):
   each shard at its seconds alone by ``bench_overhead.py``'s model (its own lockstep slots at
   the steady slot cost of its mean active agents, scaled by its group's recorded over modelled
   seconds).

It is a projection, labelled as one wherever it is shown: units are not recomputed, and
recorded seconds come from other days and loads.  Its inputs are named with their commits;
the README's target table is generated from ``benchmarks/results/projection.json``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import schedule as S  # noqa: E402
from paper_artifact.files import ROOT, sha256_file, write_json  # noqa: E402
from paper_artifact.runs import experiments as E  # noqa: E402
from paper_artifact.runs.provenance import benchmark_record  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
OUT = RESULTS / "projection.json"
SPLIT = 3600.0                         # the target: no unit over one hour on one core
# every performance target, in one place (the README's targets table reads them from the record)
TARGETS = dict(l4v_floor_ratio=10.0, mission_ms=5.0, job_seconds=300.0, dqn_floor_ratio=1.5, ddpg_floor_ratio=1.5,
               a2c_floor_ratio=5.0, core_hours=35.0, wall_16_cores_hours=2.0, longest_unit_hours=1.0)
RELEASED_GA = ("attribution", "released_ga_")   # experiments whose GA arms turn released switches on


INPUTS = ("bench_revisions.json", "bench_l4v_paper.json", "bench_overhead.json")


def _load(name: str) -> dict:
    path = RESULTS / name
    if not path.exists():
        raise SystemExit(f"projection: {path.name} is missing; run benchmarks/{name.replace('.json', '.py')} first")
    return json.loads(path.read_text())


def ga_ratios(rec: dict) -> dict:
    """``{"artifact": entry, "released": entry}``: the measured GA speed-ups of ``bench_revisions``'s
    record (bit-identical runs only; of each channel the entry with the most generations, then
    trials, then the latest)."""
    out = {}
    order = lambda e: (e["budget"].get("max_generations", 0), e["trials"], e["recorded_utc"])  # noqa: E731
    for e in sorted(rec["entries"], key=order):
        if e["method"] == "ga" and e["bit_identical"]:
            out["released" if e["options"].get("fidelity") == "released" else "artifact"] = e
    if set(out) != {"artifact", "released"}:
        raise SystemExit(f"projection: bench_revisions.json needs a bit-identical GA entry with and without "
                         f"fidelity=released; it has {sorted(out)}")
    return out


def split_groups(overhead: dict, table: pd.DataFrame, longer_than: float) -> tuple[pd.DataFrame, list]:
    """``table`` with every DQN/DDPG group unit longer than ``longer_than`` replaced by its shards
    at their modelled seconds alone; and what was split."""
    rows, split = [], []
    members = {(m, g["shards"][0], len(g["shards"])): g for m, gm in overhead["group_models"].items()
               for g in gm["groups"] if len(g["members"]) > 1}
    for r in table.to_dict("records"):
        g = members.get((r["method"], r["unit"], r["shards"]))
        if g is None or r["seconds"] <= longer_than:
            rows.append(r)
            continue
        scale = r["seconds"] / g["as_run_seconds"]       # the unit as step 1-2 left it (1.0: as recorded)
        alone = [dict(r, unit=m["shard"], shards=1, seconds=m["projected_seconds_alone"] * scale,
                      as_run_seconds=m["recorded_share_seconds"]) for m in g["members"]]
        split.append(dict(method=r["method"], experiment=r["experiment"], settings=r["settings"],
                          group_seconds=r["seconds"], shard_seconds=[a["seconds"] for a in alone]))
        rows.extend(alone)
    return pd.DataFrame(rows).sort_values("seconds", ascending=False, ignore_index=True), split


def summary(name: str, table: pd.DataFrame, note: str) -> dict:
    rep = S.report(table, split_seconds=SPLIT)
    by_method = table.groupby("method").seconds.sum() / 3600
    crit = rep["critical_path"]
    return dict(step=name, note=note, core_hours=rep["core_hours"],
                wall_hours={w: s["lpt_seconds"] / 3600 for w, s in rep["simulated"].items()},
                longest_unit_hours=rep["critical_path_seconds"] / 3600, longest_unit=crit,
                units_over_split=len(rep["longer_than_split"]),
                units_over_split_by_method=pd.Series([u["method"] for u in rep["longer_than_split"]],
                                                     dtype=object).value_counts().to_dict(),
                core_hours_by_method={m: float(v) for m, v in by_method.sort_values(ascending=False).items()})


def project(table: pd.DataFrame, revisions: dict, l4v_paper: dict, overhead: dict) -> tuple[list, list, dict]:
    """The steps of the module docstring applied to a ``schedule.units`` table: their summaries,
    the groups split, and the GA ratios used."""
    steps = [summary("committed", table, "the committed shards' recorded seconds")]
    ratios = ga_ratios(revisions)
    table = table.copy()
    ga, released = table.method == "ga", table.experiment.str.startswith(RELEASED_GA)
    table.loc[ga & released, "seconds"] /= ratios["released"]["speedup"]
    table.loc[ga & ~released, "seconds"] /= ratios["artifact"]["speedup"]
    table = table.sort_values("seconds", ascending=False, ignore_index=True)
    steps.append(summary("GA exact", table, "GA's exact speed-ups (the same bits)"))

    fast = {u["unit"]: u["projected_fast_seconds"] for u in l4v_paper["projection"]["units"]}
    l4v = (table.method == "l4v") & table.unit.isin(fast)
    table.loc[l4v, "seconds"] = table.loc[l4v, "unit"].map(fast)
    table = table.sort_values("seconds", ascending=False, ignore_index=True)
    steps.append(summary("L4V fast path", table, "L4V's opt-in fast path (another sample)"))

    table, split = split_groups(overhead, table, SPLIT)
    steps.append(summary("groups split", table, f"DQN/DDPG groups over {SPLIT / 3600:.0f} h split into shards (exact)"))
    return steps, split, ratios


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    revisions, l4v_paper, overhead = _load("bench_revisions.json"), _load("bench_l4v_paper.json"), \
        _load("bench_overhead.json")
    steps, split, ratios = project(S.units(), revisions, l4v_paper, overhead)
    payload = dict(targets=TARGETS, split_seconds=SPLIT, steps=steps, split=split,
                   ga_speedup={k: dict(speedup=e["speedup"], budget=e["budget"], world=e["world"], trials=e["trials"],
                                       baseline=e["baseline"], git_commit=e["git_commit"], machine=e["machine"])
                               for k, e in ratios.items()},
                   inputs={name: dict(git_commit=rec["git_commit"], recorded_utc=rec["recorded_utc"],
                                      machine=rec["machine"])
                           for name, rec in (("bench_l4v_paper.json", l4v_paper), ("bench_overhead.json", overhead))},
                   inputs_sha256={name: sha256_file(RESULTS / name) for name in INPUTS},   # the tables' input check
                   **E.inputs_digest("paper", ROOT / "data"), **benchmark_record())
    for s in steps:
        print(f"{s['step']:14} {s['core_hours']:5.1f} core-hours, 16 cores {s['wall_hours']['16']:.2f} h, longest unit "
              f"{s['longest_unit_hours']:.2f} h ({s['longest_unit']['method']} {s['longest_unit']['experiment']}), "
              f"{s['units_over_split']} units over {SPLIT / 3600:.0f} h")
    print(f"wrote {write_json(args.out, payload)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
