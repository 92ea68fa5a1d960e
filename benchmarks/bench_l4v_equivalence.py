"""L4V's fast path against the eager path on the same layouts: paired completion slots.

    PYTHONPATH=. python benchmarks/bench_l4v_equivalence.py [--layouts N] [--updates U] [--out FILE]

The fast path (``L4VConfig.fast``) optimises the same objective with the same gradient, but
rounds differently, so two trainings of one layout drift apart in the last bits and may end
a slot or more apart.  Whether that changes what the method achieves is a statistical
question: for each setting, ``N`` layouts held out from every committed shard (trial indices
from ``FIRST`` on) are trained twice, eager and fast, from the same initial weights with the
same budget, and the per-layout differences of the completion slots (fast - eager) are
summarised as in the claims: the paired median difference with its paired bootstrap 95 %
interval (``stats.paired_difference``) and the Wilcoxon signed-rank p-value.  Equivalent
paths give an interval that spans zero.  Beside it, each path's training seconds.

Settings: the default world and one value from each broad sweep that the fast path covers
(area, noise, user density), plus the fading channel (training draws resampled per update,
scored on the held-out evaluation draws).  Results: ``benchmarks/results/bench_l4v_equivalence.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.runs.provenance import benchmark_record  # noqa: E402
from paper_artifact.claims import stats  # noqa: E402
from paper_artifact.files import write_json  # noqa: E402
from paper_artifact.methods import l4v  # noqa: E402
from paper_artifact.world.model import WorldConfig, sample_scenarios  # noqa: E402

FIRST = 1000          # trial indices of the held-out layouts (committed shards use 0-29)
SEED = 0
SETTINGS = {
    "default": (WorldConfig(), {}),
    "area L=15": (WorldConfig(area_size=15.0), {}),
    "noise sigma2=0.5": (WorldConfig(sigma2=0.5), {}),
    "density K=8": (WorldConfig(num_users=8), {}),
    "fading kappa=1, K_r=8": (WorldConfig(kappa=1.0, rician_k=8.0), {"train_noise": "resample"}),
}


def run_setting(name, layouts, updates, block):
    world, options = SETTINGS[name]
    out = {"eager": [], "fast": []}
    seconds = {"eager": 0.0, "fast": 0.0}
    for lo in range(0, layouts, block):
        n = min(block, layouts - lo)
        sc = sample_scenarios(world, n, SEED, first=FIRST + lo)
        for path in ("eager", "fast"):
            t = time.perf_counter()
            sol = l4v.solve(sc, world, seed=SEED, first=FIRST + lo, max_updates=updates, fast=path == "fast",
                            **options)
            seconds[path] += time.perf_counter() - t
            # one row per scenario (per rollout under fading: their mean is the layout's value)
            per = sol.metrics.groupby("scenario").completion_slots.mean()
            out[path] += per.tolist()
    a, b = np.array(out["fast"]), np.array(out["eager"])
    diff = stats.paired_difference(a, b)
    res = dict(setting=name, world={k: v for k, v in vars(world).items()}, options=options, layouts=layouts,
               updates=updates, **diff, wilcoxon_p=stats.wilcoxon_p(a - b),
               identical=int((a == b).sum()), max_abs_difference=float(np.abs(a - b).max()),
               median_eager=float(np.median(b)), median_fast=float(np.median(a)),
               eager_seconds=seconds["eager"], fast_seconds=seconds["fast"],
               completion_eager=b.tolist(), completion_fast=a.tolist())
    print(f"{name:24} n={layouts} median diff {diff['median_difference']:+.1f} slots, 95% CI "
          f"[{diff['ci_low']:+.1f}, {diff['ci_high']:+.1f}], Wilcoxon p {res['wilcoxon_p']:.2f}, identical "
          f"{res['identical']}/{layouts}, medians {res['median_eager']:.1f} / {res['median_fast']:.1f}; "
          f"{seconds['eager']:.0f} s eager, {seconds['fast']:.0f} s fast", flush=True)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layouts", type=int, default=40, help="held-out layouts per setting")
    ap.add_argument("--updates", type=int, default=80, help="update budget (the quick profile's)")
    ap.add_argument("--block", type=int, default=10, help="layouts per solve (the shards' trials)")
    ap.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_l4v_equivalence.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0, load_before = time.perf_counter(), list(os.getloadavg())
    rows = [run_setting(s, args.layouts, args.updates, args.block) for s in args.settings]
    payload = dict(rows=rows, first_trial=FIRST, seed=SEED, **benchmark_record(load_before, t0))
    print(f"wrote {write_json(args.out, payload)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
