"""DQN and DDPG training cost per agent-update: one setting alone against several settings
trained together, with and without flushing subnormals.

    python benchmarks/bench_rl.py [--episodes 40] [--group 4] [--methods dqn ddpg] [--out FILE]

For each method, the same ``group`` sweep settings (the default and the area sweep's next
values) are trained for ``episodes`` episodes (10 paired trials each): once setting by
setting and once all together (``solve_settings``), each both with subnormals flushed
(``rl_env.FLUSH_DENORMALS``, the default) and with IEEE subnormals.  The four runs of a
method alternate in one process so that they see the same machine load; their results are
identical (the benchmark checks it), only their time differs.  The cost is reported per
agent-update (one environment step plus one minibatch update of one agent), so runs of
different lengths compare.  Late in a paper-budget run more Adam moments are subnormal than
after a few dozen episodes, so the flush matters more there than measured here.  Results go
to ``benchmarks/results/bench_rl.json``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.experiments import atomic_write, provenance  # noqa: E402
from paper_artifact.methods import ddpg, dqn, rl_env  # noqa: E402
from paper_artifact.world import WorldConfig, sample_scenarios  # noqa: E402

METHODS = {"dqn": dqn, "ddpg": ddpg}


def _run(module, settings, episodes, *, together: bool, flush: bool):
    rl_env.FLUSH_DENORMALS = flush
    t0 = time.perf_counter()
    if together:
        sols = module.solve_settings(settings, seed=0, max_episodes=episodes)
    else:
        sols = [module.solve(s, w, seed=0, max_episodes=episodes) for s, w in settings]
    seconds = time.perf_counter() - t0
    rl_env.FLUSH_DENORMALS = True
    updates = sum(int(sol.metrics.updates.sum()) for sol in sols)
    return seconds, updates, sols


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--group", type=int, default=4)
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_rl.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    base = WorldConfig()
    worlds = [base.replace(area_size=a) for a in (10.0, 15.0, 20.0, 25.0, 5.0)[:args.group]]
    settings = [(sample_scenarios(w, 10, seed=0), w) for w in worlds]
    rows = []
    for name in args.methods:
        runs = {}
        for together in (False, True):
            for flush in (False, True):
                seconds, updates, sols = _run(METHODS[name], settings, args.episodes, together=together,
                                              flush=flush)
                runs[(together, flush)] = sols
                rows.append({"method": name, "together": together, "flush_subnormals": flush,
                             "seconds": seconds, "agent_updates": updates,
                             "ms_per_agent_update": 1e3 * seconds / updates})
                print(f"{name:5} {'together' if together else 'one by one':10} flush={flush!s:5} "
                      f"{seconds:7.1f} s  {rows[-1]['ms_per_agent_update']:.3f} ms per agent-update", flush=True)
        ref = runs[(False, False)]
        for sols in runs.values():        # every way of running gives the same agents
            for a, b in zip(sols, ref):
                assert torch.equal(a.trajectories["positions"], b.trajectories["positions"])
    base_cost = {r["method"]: r["ms_per_agent_update"] for r in rows
                 if not r["together"] and not r["flush_subnormals"]}
    for r in rows:
        r["speedup_vs_one_by_one_ieee"] = base_cost[r["method"]] / r["ms_per_agent_update"]
    payload = {"episodes": args.episodes, "settings": [w.area_size for w in worlds], "trials": 10,
               "rows": rows, **provenance()}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, lambda tmp: Path(tmp).write_text(json.dumps(payload, indent=2)))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
