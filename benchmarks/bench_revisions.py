"""One method's solve on this tree against an earlier revision: wall time side by side, and
whether the two give the same bits.

    python benchmarks/bench_revisions.py --baseline REV [--method ga] [--budget max_generations=200]
        [--trials 10] [--world num_users=8] [--option fidelity=released] [--repeats 3] [--out FILE]

For speed-ups meant to be exact (the committed shards stay valid): the baseline revision is
checked out into a temporary ``git worktree``; then, alternately (baseline, this tree, this tree,
baseline, ...) so that both see the same machine load, a fresh single-threaded process of each tree
solves the same ``--trials`` scenarios of the given world with the same seed, budget and
options, and reports its wall time and a digest of everything it returned but the timing
columns (policy, metrics, history, trajectories).  The digests must agree (the exit status
says so); the ratio of the median times is the speed-up.  The worktree is removed afterwards.
Appends to ``benchmarks/results/bench_revisions.json`` (one entry per method, budget and
world; a rerun of the same comparison replaces its entry).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from paper_artifact.files import write_json  # noqa: E402
from paper_artifact.runs.provenance import benchmark_record, speed_probe  # noqa: E402

OUT = Path(__file__).parent / "results" / "bench_revisions.json"

# Run in a process of its own with one tree first on the path: solve, then print the wall time
# and a digest of the result with its timing columns left out.
CHILD = r"""
import hashlib, io, json, sys, time
import torch
torch.set_num_threads(1)
import paper_artifact
from paper_artifact import methods
from paper_artifact.world.model import WorldConfig, sample_scenarios
spec = json.loads(sys.argv[1])
if not paper_artifact.__file__.startswith(spec["tree"]):      # another checkout came first on the path
    raise SystemExit(f"imported {paper_artifact.__file__}, not the tree {spec['tree']}")
world = WorldConfig(**spec["world"])
scenarios = sample_scenarios(world, spec["trials"], seed=spec["seed"])
solve = methods.get(spec["method"]).solve
t = time.perf_counter()
sol = solve(scenarios, world, seed=spec["seed"], **spec["options"], **spec["budget"])
seconds = time.perf_counter() - t
h = hashlib.sha256()
metrics = sol.metrics[[c for c in sol.metrics.columns if not c.endswith("_seconds")]]
h.update(metrics.to_csv(index=False).encode())
for part in (sol.history, sol.trajectories):
    for k in sorted(part or {}):
        h.update(k.encode()); h.update(torch.as_tensor(part[k]).contiguous().numpy().tobytes())
policy = sol.policy.state_dict() if hasattr(sol.policy, "state_dict") else {"policy": sol.policy}
for k in sorted(policy):
    if torch.is_tensor(policy[k]):
        h.update(k.encode()); h.update(policy[k].contiguous().numpy().tobytes())
print(json.dumps({"seconds": seconds, "digest": h.hexdigest(),
                  "completion_slots": [int(x) for x in sol.metrics["completion_slots"]]}))
"""


def _pairs(items: list[str], field: str) -> dict:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"bench_revisions: {field} {item!r} is not key=value")
        try:                 # numbers, true/false, lists as JSON; anything else is a string
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


def _run(tree: Path, spec: dict) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", CHILD, json.dumps(dict(spec, tree=str(tree.resolve())))], env=env,
                          cwd=tree,
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench_revisions: the run in {tree.name} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="the git revision to compare with")
    ap.add_argument("--method", default="ga")
    ap.add_argument("--budget", nargs="*", default=["max_generations=200"])
    ap.add_argument("--option", nargs="*", default=[], help="method options, key=value")
    ap.add_argument("--world", nargs="*", default=[], help="WorldConfig fields, key=value")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    spec = dict(method=args.method, budget=_pairs(args.budget, "--budget"), options=_pairs(args.option, "--option"),
                world=_pairs(args.world, "--world"), trials=args.trials, seed=args.seed)
    rev = subprocess.run(["git", "rev-parse", "--verify", args.baseline + "^{commit}"], cwd=ROOT,
                         capture_output=True, text=True)
    if rev.returncode != 0:
        raise SystemExit(f"bench_revisions: --baseline {args.baseline!r} is not a revision of this repository")
    baseline = rev.stdout.strip()
    started, load_before, speed = time.perf_counter(), list(os.getloadavg()), speed_probe()
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "baseline"
        subprocess.run(["git", "worktree", "prune"], cwd=ROOT, check=False)   # one an earlier, killed run left
        subprocess.run(["git", "worktree", "add", "--detach", "--quiet", str(tree), baseline], cwd=ROOT, check=True)
        try:
            runs = {"baseline": [], "this tree": []}
            trees = {"baseline": tree, "this tree": ROOT}
            for i in range(args.repeats):       # the arms alternate, and so does which goes first
                for arm in (("baseline", "this tree") if i % 2 == 0 else ("this tree", "baseline")):
                    runs[arm].append(_run(trees[arm], spec))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, check=False)
    digests = {r["digest"] for arm in runs.values() for r in arm}
    seconds = {arm: [r["seconds"] for r in rs] for arm, rs in runs.items()}
    median = {arm: statistics.median(s) for arm, s in seconds.items()}
    entry = dict(spec, baseline=baseline, seconds=seconds, median_seconds=median,
                 speedup=median["baseline"] / median["this tree"], bit_identical=len(digests) == 1,
                 completion_slots=runs["this tree"][0]["completion_slots"], machine_speed=speed,
                 **benchmark_record(load_before, started))
    print(f"{args.method} {spec['budget']} {spec['options']} {spec['world']}, {args.trials} trials: baseline "
          f"{baseline[:12]} {median['baseline']:.2f} s, this tree {median['this tree']:.2f} s, "
          f"x{entry['speedup']:.2f}; bit-identical: {entry['bit_identical']}")
    out = Path(args.out)
    same = ("method", "budget", "options", "world", "trials", "seed")
    old = json.loads(out.read_text())["entries"] if out.exists() else []
    kept = [e for e in old if any(e.get(k) != entry[k] for k in same)]
    write_json(out, {"entries": kept + [entry]})
    return 0 if entry["bit_identical"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
