"""Every method batched against a straightforward per-trial loop of the same method.

    python benchmarks/bench_methods.py [--trials 10] [--methods ga mpc ...] [--out FILE]

For each method: one ``solve`` on ``trials`` default scenarios at once, then a loop of
``trials`` single-scenario solves (``first=i``, so each loop iteration solves exactly
the same trial as row ``i`` of the batch), alternated in one process so both see the same
machine load.  Budgets are short slices of the paper's (they are printed); the ratio is
what is reported.  Results go to ``benchmarks/results/bench_methods.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.runs.experiments import provenance  # noqa: E402
from paper_artifact.files import atomic_write  # noqa: E402
from paper_artifact.methods import get  # noqa: E402
from paper_artifact.world.model import WorldConfig, sample_scenarios  # noqa: E402

# Short slices of the paper budgets: enough work per call that timing is not noise.
BUDGETS = {
    "l4v": {"max_updates": 20},
    "ga": {"max_generations": 30},
    "dqn": {"max_episodes": 3},
    "a2c": {"max_episodes": 10},
    "ddpg": {"max_episodes": 3},
    "mpc": {"inner_steps": 10},
    "tsp": {},
    "sca": {"max_iters": 3},
}


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--methods", nargs="+", default=list(BUDGETS), choices=list(BUDGETS))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_methods.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    world = WorldConfig()
    scen = sample_scenarios(world, args.trials, seed=0)
    rows = []
    print(f"{'method':6} {'budget':28} {'batched s':>10} {'loop s':>10} {'ratio':>7}")
    for name in args.methods:
        solve = get(name).solve
        budget = BUDGETS[name]
        batched = _time(lambda: solve(scen, world, seed=0, **budget))
        loop = _time(lambda: [solve(scen[i], world, seed=0, first=i, **budget) for i in range(len(scen))])
        rows.append({"method": name, "budget": budget, "trials": args.trials, "batched_s": batched,
                     "loop_s": loop, "ratio": loop / batched})
        print(f"{name:6} {json.dumps(budget):28} {batched:10.2f} {loop:10.2f} {loop / batched:7.2f}")
    out = Path(args.out)
    payload = {"rows": rows, "threads": args.threads, "load_average": list(os.getloadavg()),
               **provenance()}
    atomic_write(out, lambda tmp: Path(tmp).write_text(json.dumps(payload, indent=1)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
