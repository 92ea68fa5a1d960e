"""A real multi-process Dask ``LocalCluster`` against the schedule simulation's prediction.

    python benchmarks/bench_schedule.py [--experiment sweep_gain] [--methods ga mpc sca tsp]
                                        [--values 0.5 1.0] [--workers 2] [--out FILE]

A few quick-profile shards are computed twice in one process, each time in a fresh scratch
data root (a temporary folder, never ``data/``): first serially (``experiments.run`` with
one worker: the per-shard wall times the manifest records), then on a ``LocalCluster`` of
``--workers`` single-threaded processes (``experiments.run(..., workers=W)``, the runner's
own Dask path), whose wall time is measured end to end (cluster start-up included).  The
serial shard times are fed to ``schedule.simulate`` for W workers (longest first, and the
runner's submission order); the table compares that prediction with the measured wall time.
On a shared machine the workers also compete with other load for the cores: the load
average is recorded, and the sum of the parallel run's own shard times (against the serial
sum) shows how much each shard slowed down.  The cost of the committed paper-profile shards
(core-hours, critical path, simulated wall time on 2, 16 and 64 workers) is not stored
here: ``paper_artifact.report.tables`` generates it from the manifest into the README's schedule
block, beside this measurement.  Results: ``benchmarks/results/bench_schedule.json``.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))      # benchmarks/schedule.py

from paper_artifact.runs import experiments as E  # noqa: E402
from paper_artifact.runs.provenance import benchmark_record  # noqa: E402
import schedule  # noqa: E402
from paper_artifact.files import write_json  # noqa: E402


def _run(exp, root: Path, workers: int):
    t = time.perf_counter()
    E.run(exp, "quick", data_root=root, workers=workers, progress=False)
    wall = time.perf_counter() - t
    return wall, schedule.units(root, "quick")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", default="sweep_gain", choices=sorted(E.EXPERIMENTS))
    ap.add_argument("--methods", nargs="+", default=["ga", "mpc", "sca", "tsp"])
    ap.add_argument("--values", nargs="+", type=float, default=[0.5, 1.0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_schedule.json"))
    args = ap.parse_args(argv)
    exp = E.get_experiment(args.experiment)
    bad = [v for v in args.values if v not in exp.values]
    if bad:
        ap.error(f"--values {bad} are not values of {exp.name} ({exp.param}: {', '.join(map(str, exp.values))})")
    exp = E.check_run_args(dataclasses.replace(exp, values=tuple(v for v in exp.values if v in args.values)),
                           args.methods, args.workers)
    torch.set_num_threads(1)
    load_before = list(os.getloadavg())
    order = [g[0].key for g in E.groups(E.shards(exp, "quick"))]     # the runner's submission order
    with tempfile.TemporaryDirectory(prefix="bench_schedule_") as tmp:
        serial_wall, serial = _run(exp, Path(tmp) / "serial", 1)
        parallel_wall, parallel = _run(exp, Path(tmp) / "parallel", args.workers)
    given = serial.set_index("unit").loc[order, "seconds"].tolist()
    sim = dict(lpt_seconds=schedule.simulate(serial.seconds, args.workers),
               given_order_seconds=schedule.simulate(given, args.workers, "given"),
               lower_bound_seconds=max(serial.seconds.sum() / args.workers, serial.seconds.max()))
    payload = dict(experiment=exp.name, profile="quick", methods=list(exp.method_names), values=list(exp.values),
                   workers=args.workers, units=len(serial), serial_wall_seconds=serial_wall,
                   serial_shard_seconds_sum=float(serial.seconds.sum()),
                   parallel_wall_seconds=parallel_wall,
                   parallel_shard_seconds_sum=float(parallel.seconds.sum()),
                   simulated=sim, measured_over_predicted=parallel_wall / sim["given_order_seconds"],
                   shard_slowdown_in_parallel=float(parallel.seconds.sum() / serial.seconds.sum()),
                   serial_units=serial[["unit", "method", "settings", "seconds"]].to_dict("records"),
                   **benchmark_record(load_before))
    print(f"{len(serial)} quick shards of {exp.name} ({', '.join(exp.method_names)}): serial {serial_wall:.1f} s "
          f"(shards {serial.seconds.sum():.1f} s); {args.workers} workers measured {parallel_wall:.1f} s, "
          f"simulated {sim['given_order_seconds']:.1f} s (runner's order), {sim['lpt_seconds']:.1f} s (LPT), "
          f"lower bound {sim['lower_bound_seconds']:.1f} s; shards {payload['shard_slowdown_in_parallel']:.2f}x "
          f"slower in parallel; load {load_before} -> {payload['load_average_after']}")
    out = write_json(args.out, payload)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
