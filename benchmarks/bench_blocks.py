"""L4V blocks of trials trained together (``l4v.solve_blocks``) against each block alone.

    python benchmarks/bench_blocks.py [--blocks 4] [--trials 5] [--users 8] [--updates 40] [--out FILE]

The paper's Fig. 4 beyond-paper experiment (``alloc_power``: learned allocation under
fading, kappa = 0.15, K_r = 6) has blocks of five trials per shard.  In one run and one
process: ``--blocks`` blocks of ``--trials`` trials are trained one after the other with
``l4v.solve`` (what ``--group 1`` does), then together with ``l4v.solve_blocks`` (the
runner's default groups), at ``--updates`` updates each.  The two must agree bit for bit
(checked here on the trained weights and every metric but the timing columns), and the
ratio of their wall times is the speed-up.  A training slot costs about the same at any
of these batch sizes, so the grouped run costs about as much as its slowest block.
Results: ``benchmarks/results/bench_blocks.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.areas.fig_alloc_energy.experiments import FADING  # noqa: E402
from paper_artifact.files import write_json  # noqa: E402
from paper_artifact.methods import l4v  # noqa: E402
from paper_artifact.runs.provenance import benchmark_record, speed_probe  # noqa: E402
from paper_artifact.world.model import WorldConfig, sample_scenarios  # noqa: E402

TIMING = ("train_seconds", "exec_seconds")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=4)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--users", type=int, default=8)
    ap.add_argument("--updates", type=int, default=40)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_blocks.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    world = WorldConfig(num_users=args.users, **FADING)
    kw = dict(seed=0, train_noise="resample", eval_rollouts=5, learn_allocation=True, max_updates=args.updates)
    firsts = [b * args.trials for b in range(args.blocks)]
    blocks = [(sample_scenarios(world, args.trials, 0, first=f), world) for f in firsts]
    load_before, speed = list(os.getloadavg()), speed_probe()
    t = time.perf_counter()
    alone = [l4v.solve(sc, w, first=f, **kw) for (sc, w), f in zip(blocks, firsts)]
    alone_s = time.perf_counter() - t
    t = time.perf_counter()
    together = l4v.solve_blocks(blocks, firsts=firsts, **kw)
    together_s = time.perf_counter() - t
    cols = [c for c in alone[0].metrics.columns if c not in TIMING]
    exact = all(a.metrics[cols].equals(g.metrics[cols]) and all(
        torch.equal(x, y) for x, y in zip(a.policy.mlp.state_dict().values(), g.policy.mlp.state_dict().values()))
        for a, g in zip(alone, together))
    slots = [float(s.history["train_slots"].nanmean()) for s in alone]
    payload = dict(world=dict(num_users=args.users, **FADING), blocks=args.blocks, trials_per_block=args.trials,
                   updates=args.updates, alone_seconds=alone_s, together_seconds=together_s,
                   speedup=alone_s / together_s, bit_identical=exact, mean_training_rollout_slots_per_block=slots,
                   machine_speed=speed, **benchmark_record(load_before))
    print(f"{args.blocks} blocks x {args.trials} trials, K={args.users}, {args.updates} updates: alone {alone_s:.1f} s, "
          f"together {together_s:.1f} s, x{alone_s / together_s:.2f}; bit-identical: {exact}; "
          f"load {load_before} -> {payload['load_average_after']}")
    write_json(args.out, payload)
    return 0 if exact else 1


if __name__ == "__main__":
    raise SystemExit(main())
