"""Every L4V paper shard regenerated with L4V's fast path, beside the committed ones, and what
the claims would read from them: the plan and the trial run of making the fast path L4V's
default (nothing committed changes).

    PYTHONPATH=. python benchmarks/bench_l4v_regenerate.py [--scratch DIR] [--out FILE]

(a) The committed paper data is linked into a scratch data folder (the shard files hard-linked,
    the manifest copied: a write there replaces a file, never changes a committed one), and
    every paper experiment that runs ``l4v`` computes its L4V shards there with the fast path
    (``shard.FAST_ENV``: the option is in the shard's key, so they are new shards beside the
    committed ones), its deployments of the trained policies included, one experiment after
    another on one worker, with the kernels pinned as ``run_all.sh`` pins them.  Wall seconds
    per experiment, and the fast shards' recorded core-hours against the committed L4V
    shards' (each shard once).
(b) Per experiment, arm and setting: the committed and the fast shards' median completion slots
    and their paired per-layout difference (every rollout paired with its own), with how many
    layouts are equal and the Wilcoxon signed-rank p-value (``scipy.stats.wilcoxon``).
(c) Every claim judged twice from the scratch folder (``report.claims.as_json``, each in its own
    process): with the committed L4V shards, and with the fast ones in their place; each claim
    whose verdict or a part's value moves is listed with both readings.

Results: ``benchmarks/results/bench_l4v_regenerate.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.files import ROOT, write_json  # noqa: E402
from paper_artifact.runs import experiments as E  # noqa: E402
from paper_artifact.runs.provenance import benchmark_record  # noqa: E402
from paper_artifact.runs import manifest  # noqa: E402
from paper_artifact.runs.shard import FAST_ENV  # noqa: E402

METHOD, PROFILE = "l4v", "paper"
PINNED = {"PYTHONHASHSEED": "0", "ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2", "OMP_NUM_THREADS": "1"}
KEYS = ("arm", "value", "scenario", "rollout")     # what pairs a row with its committed one


def experiments() -> list[str]:
    """The paper experiments whose shards include L4V's, in the table's order."""
    return [n for n, e in E.EXPERIMENTS.items() if METHOD in e.method_names]


def link_data(scratch: Path) -> Path:
    """The committed paper data under ``scratch``: shard files hard-linked, the manifest copied."""
    src, dst = ROOT / "data" / PROFILE, scratch / PROFILE
    shutil.copytree(src, dst, copy_function=os.link)
    path = manifest.manifest_path(scratch, PROFILE)
    path.unlink()
    shutil.copyfile(manifest.manifest_path(ROOT / "data", PROFILE), path)
    return scratch


def regenerate(scratch: Path) -> list[dict]:
    """(a): each experiment's L4V shards with the fast path, one process per experiment."""
    out = []
    env = {**os.environ, **PINNED, FAST_ENV: "1", "PYTHONPATH": str(ROOT)}
    code = ("import sys; from paper_artifact.runs import experiments as E; "
            "E.run(sys.argv[1], 'paper', data_root=sys.argv[2], methods=['l4v'], progress=False)")
    for name in experiments():
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", code, name, str(scratch)], env=env, check=True)
        out.append(dict(experiment=name, wall_seconds=time.perf_counter() - t))
        print(f"{name}: {out[-1]['wall_seconds']:.1f} s", flush=True)
    return out


def _rows(name: str, scratch: Path, fast: bool) -> pd.DataFrame:
    os.environ.pop(FAST_ENV, None)
    if fast:
        os.environ[FAST_ENV] = "1"
    try:
        t = E.run(name, PROFILE, data_root=scratch, compute=False, progress=False)
    finally:
        os.environ.pop(FAST_ENV, None)
    t = t[t.method == METHOD].copy()
    for k in ("arm", "value"):         # a base world has no value, an experiment without arms no arm
        if k in t:
            t[k] = [("" if pd.isna(v) else str(v)) for v in t[k]]
    return t


def paired(scratch: Path) -> list[dict]:
    """(b): committed against fast, per experiment, arm and setting."""
    out = []
    for name in experiments():
        a, b = _rows(name, scratch, False), _rows(name, scratch, True)
        keys = [k for k in KEYS if k in a.columns]
        m = a.merge(b, on=keys, suffixes=("_committed", "_fast"), validate="one_to_one")
        by = [k for k in keys if k not in ("scenario", "rollout")]
        for group, g in m.groupby(by):
            d = g.completion_slots_fast - g.completion_slots_committed
            out.append(dict(experiment=name, **dict(zip(by, group)), rows=len(g),
                            committed_median=float(g.completion_slots_committed.median()),
                            fast_median=float(g.completion_slots_fast.median()),
                            paired_median_difference=float(d.median()), equal=int((d == 0).sum()),
                            committed_successes=int(g.success_committed.sum()), fast_successes=int(g.success_fast.sum()),
                            wilcoxon_p=float(stats.wilcoxon(d).pvalue) if (d != 0).any() else 1.0))
    return out


def core_hours(scratch: Path) -> dict:
    """The recorded core-hours of the committed L4V shards and of the fast ones (the scratch
    manifest's new entries), each shard counted once however many experiments read it."""
    committed = manifest.entries(ROOT / "data", PROFILE)
    new = {f: e for f, e in manifest.entries(scratch, PROFILE).items() if f not in committed}
    hours = lambda es: sum(float(e["wall_seconds"]) for e in es if e["method"] == METHOD) / 3600   # noqa: E731
    return dict(committed_core_hours=hours(committed.values()), fast_core_hours=hours(new.values()),
                fast_shards=sum(e["method"] == METHOD for e in new.values()),
                committed_shards=sum(e["method"] == METHOD for e in committed.values()))


def judged(scratch: Path, fast: bool) -> dict:
    """(c): every claim's ``as_json`` entry, by id, judged in a fresh process."""
    env = {**os.environ, **PINNED, "PYTHONPATH": str(ROOT)}
    env.pop(FAST_ENV, None)
    if fast:
        env[FAST_ENV] = "1"
    code = ("import json, sys; from paper_artifact.report.claims import as_json; "
            "print(json.dumps(as_json('paper', data_root=sys.argv[1]), default=str))")
    res = subprocess.run([sys.executable, "-c", code, str(scratch)], env=env, check=True, capture_output=True, text=True)
    return {c["id"]: c for c in json.loads(res.stdout)}


def moves(before: dict, after: dict) -> list[dict]:
    out = []
    for cid, a in before.items():
        b = after[cid]
        parts = [dict(statement=pa["statement"], committed=pa.get("measured"), fast=pb.get("measured"),
                      holds_committed=pa.get("holds"), holds_fast=pb.get("holds"))
                 for pa, pb in zip(a["parts"], b["parts"])
                 if pa.get("measured") != pb.get("measured") or pa.get("holds") != pb.get("holds")]
        if parts or a["verdict"] != b["verdict"]:
            out.append(dict(id=cid, verdict_committed=a["verdict"], verdict_fast=b["verdict"],
                            direction_committed=a.get("direction"), direction_fast=b.get("direction"), parts=parts))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scratch", default=None, help="the scratch data folder (default: a temporary one)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_l4v_regenerate.json"))
    args = ap.parse_args(argv)
    load_before = list(os.getloadavg())
    with tempfile.TemporaryDirectory(prefix="l4v-regenerate-") as tmp:
        scratch = link_data(Path(args.scratch) if args.scratch else Path(tmp) / "data")
        t = time.perf_counter()
        runs = regenerate(scratch)
        wall = time.perf_counter() - t
        pairs, hours = paired(scratch), core_hours(scratch)
        before, after = judged(scratch, False), judged(scratch, True)
    moved = moves(before, after)
    tally = {k: pd.Series([c["verdict"] for c in d.values()]).value_counts().to_dict()
             for k, d in (("committed", before), ("fast", after))}
    payload = dict(method=METHOD, profile=PROFILE, experiments=runs, regeneration_wall_seconds=wall,
                   **hours,
                   paired=pairs, verdicts=tally, moved=moved, pinned=PINNED,
                   **benchmark_record(load_before))
    print(f"{len(runs)} experiments regenerated in {wall:.0f} s; verdicts {tally}; {len(moved)} claims move")
    for c in moved:
        print(f"  {c['id']}: {c['verdict_committed']} -> {c['verdict_fast']}")
    print(f"wrote {write_json(args.out, payload)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
