"""L4V compute benchmark: batched training throughput, the 200 x 2000 training time and
the execution time of one mission, on this machine's CPU.

    PYTHONPATH=. python benchmarks/bench_l4v.py            # full run (several minutes)
    PYTHONPATH=. python benchmarks/bench_l4v.py --quick    # < 1 minute, extrapolated

(a) throughput: scenario-updates per second of the batched solver (``l4v.solve`` on B
    scenarios at once, convergence disabled so every scenario is updated every time)
    against the plain single-scenario loop ``l4v.train_one_eager`` (torch.nn, AdamW),
    measured alternately in the same process so both see the same machine load.
(b) the real default job, ``solve`` on ``sample_scenarios(WorldConfig(), 200, seed=0)``
    with the default 2000-update budget and the convergence rule on, so rollouts shrink
    and scenarios stop as policies learn.  ``--train-updates K < 2000`` runs K updates
    and extrapolates linearly, an upper bound (early updates are the dearest ones).
(c) execution of one default mission: a trained policy of (b) (the scenario with the
    median completion time), batch of 1, no grad, ``closed_loop_rollout`` for its
    mission length; warmed, median of 30 rollouts (the paper's protocol, Table compute).

Timings on a shared machine are noisy: every figure is a median over repeats, the load
average is recorded, and CPU time of the main thread is reported next to wall time for
the single-threaded mission rollout (it excludes time spent descheduled).
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.runs.experiments import cpu_model  # noqa: E402
from paper_artifact.runs.experiments import provenance  # noqa: E402
from paper_artifact.files import write_json  # noqa: E402
from paper_artifact.methods import l4v  # noqa: E402
from paper_artifact.methods.nets import BatchedMLP, Tape  # noqa: E402
from paper_artifact.world.model import WorldConfig, closed_loop_rollout, obs_dim, sample_scenarios

PAPER_EXEC_MS = 53.0  # Table compute, on the paper's GPU


def load() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


# ---------------------------------------------------------------------------
# (a) throughput, batched vs eager
# ---------------------------------------------------------------------------

def batched_rate(scen, world, updates):
    """Scenario-updates/s and useful scenario-slots/s of one ``solve`` call."""
    t = time.perf_counter()
    sol = l4v.solve(scen, world, seed=0, max_updates=updates, conv_tol=0.0)
    wall = time.perf_counter() - t
    train = float(sol.metrics.train_seconds.iloc[0]) * len(scen)  # the update loop only
    slots = sol.history["train_slots"]  # [B, updates]
    return dict(train_s=train, solve_wall_s=wall, scenario_updates_per_s=len(scen) * updates / train,
                scenario_slots_per_s=float(slots.sum()) / train,
                rollout_slots=slots.max(0).values.tolist()), slots


def eager_rate(scen, world, n_scen, updates, slots):
    """The same scenarios and updates through ``train_one_eager``.  It follows the same
    trajectory as the batched solver (tests/test_l4v.py), so its rollout lengths are the
    batched ones of the same scenario and update."""
    t = time.perf_counter()
    for i in range(n_scen):
        l4v.train_one_eager(scen.users[i], scen.demand[i], world, seed=0, index=i,
                            max_updates=updates, conv_tol=0.0)
    sec = time.perf_counter() - t
    return dict(train_s=sec, scenario_updates_per_s=n_scen * updates / sec,
                scenario_slots_per_s=float(slots[:n_scen, :updates].sum()) / sec)


def throughput(args, world):
    scen = sample_scenarios(world, args.scenarios, seed=0)
    out = {}
    for threads in args.threads:
        torch.set_num_threads(threads)
        batched_rate(scen[:4], world, 1)  # warm up allocator and kernels
        reps = []
        for _ in range(args.repeats):  # alternate, so both see the same load
            b, slots = batched_rate(scen, world, args.throughput_updates)
            e = eager_rate(scen, world, args.eager_scenarios, args.eager_updates, slots)
            reps.append((b, e))
        med = lambda side, key: statistics.median(r[side][key] for r in reps)  # noqa: E731
        out[str(threads)] = dict(
            scenarios=args.scenarios, batched_updates=args.throughput_updates,
            eager_scenarios=args.eager_scenarios, eager_updates=args.eager_updates,
            batched_scenario_updates_per_s=med(0, "scenario_updates_per_s"),
            eager_scenario_updates_per_s=med(1, "scenario_updates_per_s"),
            batched_scenario_slots_per_s=med(0, "scenario_slots_per_s"),
            eager_scenario_slots_per_s=med(1, "scenario_slots_per_s"),
            ratio=statistics.median(b["scenario_updates_per_s"] / e["scenario_updates_per_s"]
                                    for b, e in reps),
            slot_ratio=statistics.median(b["scenario_slots_per_s"] / e["scenario_slots_per_s"]
                                         for b, e in reps),
            batched_ms_per_slot=statistics.median(
                1e3 * b["train_s"] / sum(b["rollout_slots"]) for b, _ in reps),
            rollout_slots=reps[0][0]["rollout_slots"],
            repeats=[dict(batched=b, eager=e) for b, e in reps])
    torch.set_num_threads(args.threads[0])
    return out


# ---------------------------------------------------------------------------
# (b) the default 200-scenario job
# ---------------------------------------------------------------------------

def _shard(first, n, updates, threads):
    """``solve`` on scenarios ``first .. first+n-1`` of the default sample (the same
    scenarios and initial networks as inside the whole batch)."""
    torch.set_num_threads(threads)
    world = WorldConfig()
    scen = sample_scenarios(world, n, seed=0, first=first)
    t = time.perf_counter()
    sol = l4v.solve(scen, world, seed=0, first=first, max_updates=updates)
    wall = time.perf_counter() - t
    mlp = sol.policy.mlp
    return dict(wall=wall, train=float(sol.metrics.train_seconds.iloc[0]) * n, metrics=sol.metrics,
                slots=sol.history["train_slots"], W=[W.detach() for W in mlp.weights],
                b=[b.detach() for b in mlp.biases])


def default_job(args, world):
    """With ``--shards N > 1`` the scenarios are split over N processes of one thread each
    (scenarios are independent, so this changes only float rounding); the time is then
    the wall time of the whole, process start-up included."""
    import pandas as pd
    B, k = args.scenarios, args.shards
    t = time.perf_counter()
    if k == 1:
        shards = [_shard(0, B, args.train_updates, args.threads[0])]
    else:
        import multiprocessing as mp
        cuts = [B * j // k for j in range(k + 1)]
        with mp.get_context("spawn").Pool(k) as pool:
            shards = pool.starmap(_shard, [(cuts[j], cuts[j + 1] - cuts[j], args.train_updates, 1)
                                           for j in range(k)])
    wall = time.perf_counter() - t
    metrics = pd.concat([s["metrics"] for s in shards], ignore_index=True)
    U = max(s["slots"].shape[1] for s in shards)
    slots = torch.cat([torch.nn.functional.pad(s["slots"], (0, U - s["slots"].shape[1]), value=math.nan)
                       for s in shards])
    weights = ([torch.cat(w) for w in zip(*(s["W"] for s in shards))],
               [torch.cat(b) for b in zip(*(s["b"] for s in shards))])
    done = int(metrics.updates.max())
    active = (~slots.isnan()).sum(0)
    full = 2000
    # solve stops early only when every scenario has converged: then the run is complete
    complete = args.train_updates >= full or done < args.train_updates
    took = wall if k > 1 else shards[0]["train"]  # one process: the update loop alone
    res = dict(scenarios=B, shards=k, threads_per_process=1 if k > 1 else args.threads[0],
               budget=args.train_updates, updates_run=done, seconds=took, solve_wall_s=wall,
               shard_train_s=[s["train"] for s in shards], measured_complete=complete,
               estimate_200x2000_s=took if complete else took * full / done,
               scenario_updates=int(metrics.updates.sum()), scenario_slots=float(slots.nansum()),
               median_completion_slots=float(metrics.completion_slots.median()),
               success_rate=float(metrics.success.mean()),
               converged=int((metrics.converged_at >= 0).sum()),
               active_every_100=active[::100].tolist(),
               rollout_slots_every_100=slots.nan_to_num(0).max(0).values[::100].tolist())
    return res, metrics, weights


# ---------------------------------------------------------------------------
# (c) one mission
# ---------------------------------------------------------------------------

def mission(args, world, metrics, weights):
    T = torch.tensor(metrics.completion_slots.tolist())
    i = int((T.double() - T.double().median()).abs().argmin())  # the median mission
    slots = int(T[i])
    mlp = BatchedMLP(1, obs_dim(world.num_users), 2, seed=0)
    with torch.no_grad():
        for p, w in zip((*mlp.weights, *mlp.biases), (*weights[0], *weights[1])):
            p.copy_(w[i:i + 1])
    policy = l4v.L4VPolicy(mlp, world, False)
    one = sample_scenarios(world, 1, seed=0, first=i)
    wall, cpu = [], []
    with torch.no_grad():
        for _ in range(5):
            closed_loop_rollout(policy, one, world, slots=slots)
        for _ in range(args.exec_runs):
            t, c = time.perf_counter(), time.thread_time()
            closed_loop_rollout(policy, one, world, slots=slots)
            cpu.append(time.thread_time() - c)
            wall.append(time.perf_counter() - t)
    ms = 1e3 * statistics.median(wall)
    return dict(scenario=i, mission_slots=slots, success=bool(metrics.success.iloc[i]),
                runs=args.exec_runs, median_ms=ms, median_cpu_ms=1e3 * statistics.median(cpu),
                min_ms=1e3 * min(wall), ms_per_slot=ms / slots, paper_gpu_ms=PAPER_EXEC_MS)


# ---------------------------------------------------------------------------
# exactness of the taped gradients (what is being timed computes the right thing)
# ---------------------------------------------------------------------------

def exactness(world):
    """``training_loss`` with ``Tape`` vs plain autograd through ``BatchedMLP.forward``,
    float64: largest loss difference and relative gradient difference."""
    from dataclasses import replace
    scen = sample_scenarios(world, 4, seed=1, dtype=torch.float64)
    mlp = BatchedMLP(4, obs_dim(world.num_users), 2, seed=0, dtype=torch.float64)
    policy = l4v.L4VPolicy(mlp, world, False)
    cfg = replace(l4v.L4VConfig(), train_slots=150)
    ref, _ = l4v.training_loss(policy, None, scen, world, cfg)
    params = [p for pair in zip(mlp.weights, mlp.biases) for p in pair]
    ref_g = torch.autograd.grad(ref.sum(), params)
    Ws = [W.detach().clone().requires_grad_() for W in mlp.weights]
    bs = [b.detach().clone().requires_grad_() for b in mlp.biases]
    tape = Tape(Ws, bs)
    loss, _ = l4v.training_loss(policy, tape.forward, scen, world, cfg)
    loss.sum().backward()
    dW, db = tape.grads()
    g = [x for pair in zip(dW, db) for x in pair]
    return dict(loss_abs=float((loss - ref).detach().abs().max()),
                grad_rel=max(float((a - b).abs().max() / b.abs().max()) for a, b in zip(g, ref_g)))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="a < 1 minute run (extrapolated (b))")
    p.add_argument("--scenarios", type=int, default=200)
    p.add_argument("--threads", default=str(torch.get_num_threads()),
                   help="torch thread count(s) for (a), comma separated; the first is used for (b), (c)")
    p.add_argument("--throughput-updates", type=int, default=None, help="batched updates per repeat in (a)")
    p.add_argument("--eager-scenarios", type=int, default=None, help="scenarios of the eager loop per repeat")
    p.add_argument("--eager-updates", type=int, default=None, help="eager updates per scenario per repeat")
    p.add_argument("--repeats", type=int, default=None, help="alternating repeats in (a)")
    p.add_argument("--train-updates", type=int, default=None,
                   help="update budget of (b); below 2000 the 2000-update time is extrapolated")
    p.add_argument("--shards", type=int, default=1,
                   help="(b) in this many processes of one thread each (default: one process)")
    p.add_argument("--exec-runs", type=int, default=30)
    p.add_argument("--out", default="benchmarks/results/bench_l4v.json")
    args = p.parse_args(argv)
    q = args.quick
    args.threads = [int(t) for t in args.threads.split(",")]
    for name, full, quick in (("throughput_updates", 3, 1), ("eager_scenarios", 3, 1),
                              ("eager_updates", 1, 1), ("repeats", 5, 2), ("train_updates", 2000, 15)):
        if getattr(args, name) is None:
            setattr(args, name, quick if q else full)
    torch.set_num_threads(args.threads[0])
    world = WorldConfig()

    # the commit, versions and machine the numbers belong to, beside this run's own fields
    info = dict(torch=torch.__version__, threads=args.threads, cpu=cpu_model(),
                cpu_count=os.cpu_count(), python=platform.python_version(), quick=q,
                load_before=load(), **{k: v for k, v in provenance().items() if k not in ("torch", "python")})
    t0 = time.perf_counter()
    info["exactness_float64"] = exactness(world)
    info["throughput"] = throughput(args, world)
    info["train_default"], metrics, weights = default_job(args, world)
    info["mission"] = mission(args, world, metrics, weights)
    info["load_after"] = load()
    info["bench_wall_s"] = time.perf_counter() - t0

    tp, tr, mi = info["throughput"], info["train_default"], info["mission"]
    print(f"torch {info['torch']}  |  {info['cpu']}  |  load {info['load_before']} -> {info['load_after']}")
    ex = info["exactness_float64"]
    print(f"taped vs autograd gradients (float64): loss diff {ex['loss_abs']:.1e}, grad rel diff {ex['grad_rel']:.1e}")
    print(f"{'threads':>7} {'batched upd/s':>14} {'eager upd/s':>12} {'ratio':>7} {'slot ratio':>10} {'ms/slot (B)':>11}")
    for th, r in tp.items():
        print(f"{th:>7} {r['batched_scenario_updates_per_s']:14.1f} {r['eager_scenario_updates_per_s']:12.2f} "
              f"{r['ratio']:6.1f}x {r['slot_ratio']:9.1f}x {r['batched_ms_per_slot']:11.3f}")
    kind = "measured" if tr["measured_complete"] else f"extrapolated from {tr['updates_run']} updates (upper bound)"
    how = (f"{tr['shards']} processes x 1 thread" if tr["shards"] > 1
           else f"1 process x {tr['threads_per_process']} threads")
    print(f"{tr['scenarios']} scenarios x 2000 updates, {how}: {tr['estimate_200x2000_s']:.0f} s = "
          f"{tr['estimate_200x2000_s'] / 60:.2f} min ({kind}; target <= 5 min); "
          f"median mission {tr['median_completion_slots']:.0f} slots, success {tr['success_rate']:.0%}")
    print(f"one mission ({mi['mission_slots']} slots, batch 1, no grad): median {mi['median_ms']:.2f} ms "
          f"(CPU {mi['median_cpu_ms']:.2f} ms, {1e3 * mi['ms_per_slot']:.0f} us/slot; target <= 5 ms; "
          f"paper {PAPER_EXEC_MS:.0f} ms on GPU)")
    out = write_json(args.out, info)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
