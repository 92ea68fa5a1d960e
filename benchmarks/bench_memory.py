"""Peak memory of the largest committed DQN and DDPG groups, measured on a short budget.

Each group (the committed paper-profile group with the most agents: its shards' ``.pt`` name
it) is trained in a process of its own for ``--episodes`` episodes instead of its budget, with
every replay memory written in full before training: the memories are allocated zeroed, so
the pages of a memory become resident only as it fills, and the memories and episode traces
are what grows with training (the networks and Adam moments are allocated up front).  The peak
resident size of that process (``ru_maxrss``) is then the group's peak with full memories,
short of the episode traces a full run adds: 2000 episodes x agents x a few float64s, computed
and printed beside it.  Writes ``benchmarks/results/bench_memory.json``.

    python benchmarks/bench_memory.py --episodes 2
"""
import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
OUT = ROOT / "benchmarks" / "results" / "bench_memory.json"
TRACES = 8     # float64 episode traces per agent (loss, return, length, ...): an upper bound


def largest_group(method: str) -> list:
    """The shard files of the committed ``method`` group with the most agents."""
    from paper_artifact.report import audit
    best = max((u for u in audit.units() if u.shards[0].method == method),
               key=lambda u: (sum(s.n for s in u.shards), u.name))
    return [str(s.path(Path("."))) for s in best.shards]


def train(files: list, episodes: int) -> dict:
    """Train the group of shard ``files`` for ``episodes`` (in this process, which reads
    nothing else, so that its peak is the group's)."""
    import torch
    from paper_artifact.runs import experiments as ex
    from paper_artifact.methods.rl import replay
    from paper_artifact.runs.shard import run_group
    torch.set_num_threads(1)
    by_path = {str(s.path(Path("."))): s for e in ex.EXPERIMENTS for s in ex.shards(ex.get_experiment(e), "paper")}
    shards = [by_path[f] for f in files]
    init = replay.ReplayBuffer.__init__
    sizes = []

    def touched(self, *args, **kw):      # the memories resident in full, as after they fill
        init(self, *args, **kw)
        self.data.fill_(1.0).zero_()
        sizes.append(self.data.numel() * self.data.element_size())
    replay.ReplayBuffer.__init__ = touched
    group = [dataclasses.replace(s, budget={**s.budget, "max_episodes": episodes}) for s in shards]
    t0 = time.perf_counter()
    run_group(group)
    agents = sum(s.n for s in shards)
    return {"method": shards[0].method, "shards": [Path(f).name for f in files], "agents": agents,
            "episodes": episodes, "seconds": time.perf_counter() - t0,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "replay_memory_mb": sum(sizes) / 2 ** 20,
            "full_run_traces_mb": 2000 * agents * TRACES * 8 / 2 ** 20}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--methods", nargs="+", default=["dqn", "ddpg"])
    ap.add_argument("--child", nargs="+", default=None, help=argparse.SUPPRESS)   # the shard files to train
    args = ap.parse_args()
    if args.child:
        print(json.dumps(train(args.child, args.episodes)))
        return 0
    from paper_artifact.runs.provenance import record
    rows = []
    for m in args.methods:
        out = subprocess.run([sys.executable, __file__, "--episodes", str(args.episodes), "--child", *largest_group(m)],
                             capture_output=True, text=True, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"{m}: {r['agents']} agents ({len(r['shards'])} shards), peak {r['peak_rss_mb']:.0f} MB with "
              f"{r['replay_memory_mb']:.0f} MB of replay memory resident; a full run adds at most "
              f"{r['full_run_traces_mb']:.0f} MB of episode traces ({r['seconds']:.0f} s for {args.episodes} episodes)")
    OUT.write_text(json.dumps({"rows": rows, "load_average_after": list(os.getloadavg()), **record()}, indent=2))
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
