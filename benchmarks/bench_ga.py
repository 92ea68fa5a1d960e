"""Where a GA generation's time goes, and the two reductions GA's exact speed-ups replaced.

    python benchmarks/bench_ga.py [--generations 300] [--out FILE]

(a) phases: GA on 10 default scenarios (the base shard's shape: 300 plans of 500 genes per
    trial), and on the released channel at L = 25 (the attribution study's slowest GA arms),
    for ``--generations`` generations after a warm-up, with a wall-clock timer around each phase
    of a generation (``offspring``: selection and crossover; ``draw``: the per-trial random
    numbers; ``mutate``; ``evaluate``: the fitness rollout; the rest of the loop), in ms per
    generation.
(b) the reductions, at GA's sizes, each the median of 30 after a warm-up, one thread: the squared
    distance over a last dimension of 2 (``(rel * rel).sum(-1)`` against adding the two halves,
    ``world.squared_norm``), and the every-user done test over N users (``all(-1)`` against a
    chain of ``&``, ``ga_fitness._every_user``).  The pairs are checked to agree bit for bit.

Results: ``benchmarks/results/bench_ga.json``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.files import write_json  # noqa: E402
from paper_artifact.methods import ga, ga_fitness  # noqa: E402
from paper_artifact.runs.provenance import benchmark_record, speed_probe  # noqa: E402
from paper_artifact.world import model  # noqa: E402
from paper_artifact.world.model import WorldConfig, sample_scenarios  # noqa: E402

PHASES = ("offspring", "draw", "mutate", "_evaluate")   # functions of ga that solve calls
CHANNELS = {"world model": ({}, {}), "released, L = 25": ({"area_size": 25.0},
                                                         {"fidelity": "released", "released_scoring": True})}


def phases(world_fields: dict, options: dict, generations: int) -> dict:
    """ms per generation of each phase of ``ga.solve`` (the loop's own work is the rest)."""
    world = WorldConfig(**world_fields)
    scenarios = sample_scenarios(world, 10, seed=0)
    spent = dict.fromkeys(PHASES, 0.0)
    saved = {name: getattr(ga, name) for name in PHASES}

    def timed(name, fn):
        def run(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[name] += time.perf_counter() - t
        return run
    try:
        for name in PHASES:
            setattr(ga, name, timed(name, saved[name]))
        ga.solve(scenarios, world, seed=0, max_generations=5, **options)          # warm-up
        spent.update(dict.fromkeys(PHASES, 0.0))
        t = time.perf_counter()
        ga.solve(scenarios, world, seed=0, max_generations=generations, **options)
        total = time.perf_counter() - t
    finally:
        for name in PHASES:
            setattr(ga, name, saved[name])
    out = {name.lstrip("_"): 1e3 * s / generations for name, s in spent.items()}
    out["rest"] = 1e3 * total / generations - sum(out.values())
    return dict(ms_per_generation=1e3 * total / generations, phases_ms=out,
                shares={k: v / (1e3 * total / generations) for k, v in out.items()})


def _median_us(fn, n: int = 30) -> float:
    fn()
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e6 * statistics.median(times)


def reductions() -> list[dict]:
    gen = torch.Generator().manual_seed(0)
    rel = torch.randn(2289, 32, 4, 2, generator=gen) * 5
    assert rel.numel() >= model._TWO_TERM_SUM and torch.equal((rel * rel).sum(-1), model.squared_norm(rel))
    rows = [dict(what="squared distance [2289, 32, 4, 2]", reduction_us=_median_us(lambda: (rel * rel).sum(-1)),
                 replacement_us=_median_us(lambda: model.squared_norm(rel)))]
    for n in (2, 4, 8, 10):
        ok = torch.rand(2333, 32, n, generator=gen) <= 0.7
        assert torch.equal(ok.all(-1), ga_fitness._every_user(ok))
        rows.append(dict(what=f"every user done [2333, 32, {n}]", reduction_us=_median_us(lambda: ok.all(-1)),
                         replacement_us=_median_us(lambda: ga_fitness._every_user(ok))))
    for r in rows:
        r["ratio"] = r["reduction_us"] / r["replacement_us"]
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=300)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_ga.json"))
    args = ap.parse_args(argv)
    if args.generations < 1:
        ap.error(f"--generations must be at least 1, got {args.generations}")
    torch.set_num_threads(1)
    t0, load_before, speed = time.perf_counter(), list(os.getloadavg()), speed_probe()
    by_channel = {name: phases(w, o, args.generations) for name, (w, o) in CHANNELS.items()}
    red = reductions()
    for name, p in by_channel.items():
        print(f"{name}: {p['ms_per_generation']:.1f} ms per generation; "
              + ", ".join(f"{k} {v:.1f} ms ({p['shares'][k]:.0%})" for k, v in p["phases_ms"].items()))
    for r in red:
        print(f"{r['what']}: {r['reduction_us']:.0f} us reduced, {r['replacement_us']:.0f} us replaced "
              f"(x{r['ratio']:.1f})")
    write_json(args.out, dict(generations=args.generations, trials=10, channels=by_channel, reductions=red,
                              machine_speed=speed, **benchmark_record(load_before, t0)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
