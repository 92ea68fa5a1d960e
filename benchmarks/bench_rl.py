"""DQN and DDPG training cost per agent-update, before and after each exact speedup.

    python benchmarks/bench_rl.py [--episodes 20] [--group 4] [--methods dqn ddpg] [--out FILE]

For each method the same ``group`` sweep settings (the default and the area sweep's next
values; 10 paired trials each) are trained for ``episodes`` episodes five ways, each
adding one change to the one before:

1. ``before``: each setting alone, the replay gather as two-tensor advanced indexing,
   Adam's sqrt on the raw second moment, IEEE subnormals (the code before these changes);
2. ``+ flat gather``: the replay minibatch as one ``index_select`` (``ReplayBuffer.gather``);
3. ``+ Adam floor``: sqrt of the second moment floored at the smallest normal float
   (``RowAdam``: it changes no bit, and sqrt is much slower on zeros and subnormals);
4. ``+ flush subnormals``: FTZ/DAZ during training (``rl.loop.FLUSH_DENORMALS``);
5. ``+ settings together``: all settings in one vector environment (``solve_settings``).

The runs of a method follow each other in one process, so that they see the same machine
load, and they must all give the same agents (checked: identical trajectories and weights,
except that the flush may leave a parameter smaller than 1e-24 at another tiny value, e.g.
0 for -1.5e-30; such parameters are counted); only their time differs.  Cost is
per agent-update (one environment step plus one minibatch update of one agent), so runs of
different lengths compare.  Late in a paper-budget run more Adam moments are subnormal
than after a few dozen episodes, so the flush matters more there than measured here.
Results go to ``benchmarks/results/bench_rl.json``.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.runs.experiments import provenance  # noqa: E402
from paper_artifact.files import atomic_write  # noqa: E402
from paper_artifact.methods import nets  # noqa: E402
from paper_artifact.methods import ddpg, dqn  # noqa: E402
from paper_artifact.methods.rl import loop, replay  # noqa: E402
from paper_artifact.world.model import WorldConfig, sample_scenarios  # noqa: E402

METHODS = {"dqn": dqn, "ddpg": ddpg}


def _advanced_index_gather(self, idx):
    """``ReplayBuffer.gather`` as it was: the same rows, by two-tensor advanced indexing."""
    return self.data[torch.arange(self.data.shape[0]).unsqueeze(1), idx]


ARMS = [  # (name, flat gather, Adam floor, flush subnormals, settings together)
    ("before", False, False, False, False),
    ("+ flat gather", True, False, False, False),
    ("+ Adam floor", True, True, False, False),
    ("+ flush subnormals", True, True, True, False),
    ("+ settings together", True, True, True, True),
]


@contextlib.contextmanager
def _arm(gather: bool, floor: bool, flush: bool):
    gather_, init, flag = replay.ReplayBuffer.gather, nets.RowAdam.__init__, loop.FLUSH_DENORMALS

    def init_without_floor(self, *a, **kw):
        init(self, *a, **kw)
        self._v_floor = 0.0
    if not gather:
        replay.ReplayBuffer.gather = _advanced_index_gather
    if not floor:
        nets.RowAdam.__init__ = init_without_floor
    loop.FLUSH_DENORMALS = flush
    try:
        yield
    finally:
        replay.ReplayBuffer.gather, nets.RowAdam.__init__, loop.FLUSH_DENORMALS = gather_, init, flag


def _run(module, settings, episodes, arm):
    _, gather, floor, flush, together = arm
    with _arm(gather, floor, flush):
        t0 = time.perf_counter()
        if together:
            sols = module.solve_settings(settings, seed=0, max_episodes=episodes)
        else:
            sols = [module.solve(s, w, seed=0, max_episodes=episodes) for s, w in settings]
        seconds = time.perf_counter() - t0
    updates = sum(int(sol.metrics.updates.sum()) for sol in sols)
    return seconds, updates, sols


def _same_agents(sols, ref, arm) -> int:
    """Every way of running gives the same agents: identical trajectories and weights, except
    that the flush may leave a parameter below ``loop.FLUSH_EXACT_ABOVE`` in magnitude at
    another tiny value (the bound argued at ``loop.FLUSH_DENORMALS``).  Returns how many
    parameters differ that way."""
    flush, tiny = arm[3], 0
    for a, b in zip(sols, ref):
        for k in a.trajectories:
            assert torch.equal(a.trajectories[k], b.trajectories[k]), (arm[0], k)
        for x, y in zip(a.policy.mlp.parameters(), b.policy.mlp.parameters()):
            d = x != y
            if d.any():
                small = torch.maximum(x[d].abs(), y[d].abs()) < loop.FLUSH_EXACT_ABOVE
                assert flush and bool(small.all()), (arm[0], x[d][~small], y[d][~small])
                tiny += int(d.sum())
    return tiny


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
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
        ref = None
        for arm in ARMS:
            seconds, updates, sols = _run(METHODS[name], settings, args.episodes, arm)
            ref = ref or sols
            rows.append({"method": name, "arm": arm[0], "seconds": seconds, "agent_updates": updates,
                         "ms_per_agent_update": 1e3 * seconds / updates,
                         "tiny_parameters_differing": _same_agents(sols, ref, arm)})
            print(f"{name:5} {arm[0]:22} {seconds:7.1f} s  {rows[-1]['ms_per_agent_update']:.3f} ms "
                  f"per agent-update  ({rows[-1]['tiny_parameters_differing']} tiny parameters "
                  f"differ)", flush=True)
    before = {r["method"]: r["ms_per_agent_update"] for r in rows if r["arm"] == "before"}
    for r in rows:
        r["speedup_vs_before"] = before[r["method"]] / r["ms_per_agent_update"]
    payload = {"episodes": args.episodes, "settings": [w.area_size for w in worlds], "trials": 10,
               "rows": rows, **provenance()}
    out = Path(args.out)
    atomic_write(out, lambda tmp: Path(tmp).write_text(json.dumps(payload, indent=2)))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
