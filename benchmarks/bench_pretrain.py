"""The zero-shot pretraining (Fig. 6 e, R5: the paper's 453 s on its GPU) timed alone.

    python benchmarks/bench_pretrain.py [--arm zero-shot] [--out FILE]

A shard records the wall time of the pretraining it ran, but on a shared machine that time
is the machine's load as much as the code's: the committed zero-shot shard's 3322 s ran
beside other work.  This times ``l4v_zeroshot.pretrain`` for the paper-profile shard of
``--arm`` of the ``zeroshot`` experiment, in one single-threaded process, and checks that
it pretrains the committed policy bit for bit (its weights against the shard's
``policy_state``), so the time is of the same computation.  The load average before and
after says what else ran, and ``provenance.speed_probe`` how fast the machine ran that day.  Results: ``benchmarks/results/bench_pretrain.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.runs import experiments as E  # noqa: E402
from paper_artifact.runs import shard as S  # noqa: E402
from paper_artifact.files import ROOT, write_json  # noqa: E402
from paper_artifact.methods import l4v_zeroshot  # noqa: E402
from paper_artifact.runs.provenance import benchmark_record, speed_probe  # noqa: E402

NOT_BUDGET = ("train_noise", "eval_rollouts")   # solve's own arguments, not the pretraining's


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arm", default="zero-shot")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_pretrain.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    exp = E.get_experiment("zeroshot")
    if args.arm not in exp.arms:
        ap.error(f"--arm {args.arm!r} is not an arm of zeroshot ({', '.join(exp.arms)})")
    (s,) = [s for s in S.shards(exp, "paper") if s.arm == args.arm]
    budget = {k: v for k, v in {**s.options, **s.budget}.items() if k not in NOT_BUDGET}
    pre_world, zc, cfg, _ = l4v_zeroshot.configs(s.world, budget)
    path = s.path(ROOT / "data").with_suffix(".pt")
    committed = torch.load(path, weights_only=True)["policy_state"]
    rows = E._read(s, ROOT / "data")
    load_before, speed = list(os.getloadavg()), speed_probe()
    t = time.perf_counter()
    pre = l4v_zeroshot.pretrain(pre_world, zc, cfg)
    seconds = time.perf_counter() - t
    exact = set(pre["state"]) == set(committed) and all(torch.equal(pre["state"][k], committed[k]) for k in committed)
    payload = dict(arm=args.arm, shard=path.name, pretrain_layouts=zc.pretrain_layouts, pretrain_batch=zc.pretrain_batch,
                   updates=zc.pretrain_updates, seconds=seconds, paper_seconds=453.0,
                   committed_shard_pretrain_seconds=float(rows.pretrain_seconds.iloc[0]),
                   mean_training_rollout_slots=float(pre["train_slots"].nanmean()),
                   bit_identical_to_committed=exact, machine_speed=speed, **benchmark_record(load_before))
    print(f"zeroshot {args.arm}: pretraining {zc.pretrain_updates} updates of {zc.pretrain_batch} layout(s) in "
          f"{seconds:.1f} s (paper 453 s on a GPU; the committed shard recorded "
          f"{payload['committed_shard_pretrain_seconds']:.0f} s); bit-identical to the committed policy: {exact}; "
          f"load {load_before} -> {payload['load_average_after']}")
    write_json(args.out, payload)
    return 0 if exact else 1


if __name__ == "__main__":
    raise SystemExit(main())
