"""Each method's share of the broad sweep's compute budget, from the real shards.

    python benchmarks/sweep_budget.py [--profile paper] [--budget-hours 2] [--out FILE]

The broad sweep is 4 sweeps x 5 values with the default shared, i.e. 17 distinct
settings x 10 trials per method.  For every method this reads the wall time of each
finished paper-profile shard of the sweeps (``shard_wall_seconds``, recorded by the run
that made it; for a shard trained in a group of several settings, its share of the
group's wall time) and estimates the method's whole-sweep time as its mean per finished
setting x 17 (the default setting alone where nothing else is finished yet; settings differ
in cost, so the estimate is marked as such).  Results go to
``benchmarks/results/sweep_budget.json``; the README quotes them.  No timing is made here:
the numbers are those of the runs that produced the committed results, on whatever load
that machine had (recorded in each shard's provenance).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact import methods  # noqa: E402
from paper_artifact.runs import experiments as ex  # noqa: E402
from paper_artifact.runs import manifest  # noqa: E402
from paper_artifact.files import atomic_write  # noqa: E402


def budget_table(profile: str = "paper", data_root=None, budget_hours: float = 2.0, cores: int = 2) -> pd.DataFrame:
    """One row per method; ``share_of_budget`` is of ``budget_hours`` on ``cores`` cores."""
    data_root = Path(data_root) if data_root is not None else ex.ROOT / "data"
    seen = {}
    for name in ex.SWEEPS:
        for s in ex.shards(ex.get_experiment(name), profile):
            seen.setdefault((s.method, s.key), s)
    distinct = len({k for _, k in seen}) // len(methods.names("all"))
    rows = []
    for m in methods.names("all"):
        mine = [s for (mm, _), s in seen.items() if mm == m]
        finished = [s for s in mine if manifest.check(s, data_root) == "finished"]   # verified
        done = [manifest.verified_table(s, data_root).shard_wall_seconds.iloc[0] for s in finished]
        # a shard trained in a group (DQN/DDPG) records its share of the group's wall time
        grouped = sum("group" in torch.load(s.path(data_root).with_suffix(".pt"), weights_only=True)
                      for s in finished)
        per = sum(done) / len(done) if done else float("nan")
        total = per * len(mine)
        rows.append({"method": m, "settings": len(mine), "finished": len(done), "grouped": grouped,
                     "measured_s": sum(done),
                     "mean_per_setting_s": per, "estimated_sweep_s": total,
                     "share_of_budget": total / (budget_hours * 3600 * cores),
                     "estimate": "measured" if len(done) == len(mine) else f"extrapolated from {len(done)}"})
    assert all(r["settings"] == distinct for r in rows)
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="paper", choices=list(ex.PROFILES))
    ap.add_argument("--budget-hours", type=float, default=2.0)
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "sweep_budget.json"))
    args = ap.parse_args(argv)
    t = budget_table(args.profile, budget_hours=args.budget_hours, cores=args.cores)
    total = t.estimated_sweep_s.sum()
    print(t.round(3).to_string(index=False))
    print(f"all methods, one core: {total / 3600:.1f} h; on {args.cores} cores (--workers {args.cores}): "
          f"{total / 3600 / args.cores:.1f} h; budget {args.budget_hours:g} h")
    payload = {"profile": args.profile, "budget_hours": args.budget_hours, "cores": args.cores,
               "rows": t.to_dict("records"),
               "total_one_core_s": total, **ex.provenance()}
    atomic_write(Path(args.out), lambda tmp: Path(tmp).write_text(json.dumps(payload, indent=2, default=float)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
