"""Where the time goes beyond the compute floor: DQN's and DDPG's lockstep training slot and
one L4V mission, phase by phase (the measured explanation of the gaps bench_floor shows).

    python benchmarks/bench_overhead.py [--quick] [--methods dqn ddpg l4v_mission] [--out FILE] [--reanalyse]

``bench_floor.py`` puts each method's achieved time beside the floor of its arithmetic (its
matrix products as plain ``torch.bmm``, Adam as five elementwise kernels).  This says what
the rest of the time is.  Each method runs unchanged, in one single-threaded process:

* DQN, DDPG: the runner's lockstep group (the base shard of the area sweep and the next
  ``experiments.GROUP - 1`` area settings, 10 trials each: 40 agents) for a short budget
  (``EPISODES``).  L4V mission: the committed default shard's median mission, batch 1, warmed.
* **Phase times**: a wall-clock timer around each phase (the class methods and module
  functions the loop calls, patched for the run; ``PHASES``).  DQN/DDPG: acting, the
  environment step, replay add and sample, the random streams, the update without Adam, Adam,
  the working-set compaction when agents stop, and the loop's own bookkeeping (the rest).
  A paper run compacts once per agent over up to 2000 episodes, this short run once per agent
  over one or two, so compaction is left out of the steady slot.  L4V mission: observation,
  policy, world step, and the closed loop's own work.
* **Op counts**: the same run under ``torch.profiler``, counting the torch operations each
  phase dispatches (top-level ``aten::`` calls, from Python or from autograd's engine; an op
  called inside another op is part of it), per call of the phase.
* **Dispatch time**: this run's cost of one small torch op: an allocating ``torch.add`` of
  two ``[B, 32]`` tensors at the phase's batch ``B``, best of 5 x 2000 calls.
* **Floors**: the phase's own products (and Adam) timed as in bench_floor at the same batch,
  three times (before, between and after the runs), the fastest kept.

For each phase: measured ms per slot, ops per slot, ``ops x dispatch``, and the floor.  Where
``floor + ops x dispatch`` is close to the measured time, per-operation dispatch is what stands
between the method and its floor.  Results: ``benchmarks/results/bench_overhead.json``.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

import pandas as pd
import torch
from torch.profiler import ProfilerActivity, profile, record_function

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_floor as BF  # noqa: E402
from paper_artifact.runs import experiments as E  # noqa: E402
from paper_artifact.runs import manifest  # noqa: E402
from paper_artifact.world import model as W  # noqa: E402
from paper_artifact.files import ROOT, write_json  # noqa: E402
from paper_artifact.methods import ddpg, dqn, get, l4v  # noqa: E402
from paper_artifact.methods.rl import loop, replay  # noqa: E402
from paper_artifact.methods.nets import HIDDEN, RowAdam  # noqa: E402
from paper_artifact.runs.provenance import benchmark_record, speed_probe  # noqa: E402

EPISODES = {"full": 2, "quick": 1}      # DQN/DDPG training episodes per agent
MISSION_RUNS = {"full": 30, "quick": 5}

# phase name -> (owner, attribute): what the timer wraps.  Each phase is reported exclusive
# of the phases inside it (``NESTED``, else inside the method's ``CONTAINER``); the container's
# own remainder is the loop's own work.
def phases_of(method: str) -> dict:
    if method == "l4v_mission":
        return {"closed loop": (W, "feedback_loop"), "observation": (W, "observe"), "world step": (W, "step"),
                "policy": (l4v.L4VPolicy, "__call__")}
    mod, learner = LEARNERS[method]
    return {"training loop": (mod, "train_off_policy"), "act": (learner, "act"), "environment step": (loop, "step"),
            "replay add": (replay.ReplayBuffer, "add"), "replay sample": (replay.ReplayBuffer, "sample"),
            "random streams": (replay.ScenarioStreams, "next"), "update": (learner, "update"),
            "Adam": (RowAdam, "step"),
            # when agents stop, the working set shrinks: the learner's tensors and the loop's
            "compaction": (learner, "keep"), "compaction (loop)": (loop, "keep_rows")}


LEARNERS = {"dqn": (dqn, dqn.DQNLearner), "ddpg": (ddpg, ddpg.DDPGLearner)}
CONTAINER = {"dqn": "training loop", "ddpg": "training loop", "l4v_mission": "closed loop"}
NESTED = {"Adam": "update"}                  # phase -> the phase it runs inside (else: the container)
PER_UPDATE = ("update", "Adam", "replay sample")   # phases that run once per update, not once per slot
# A paper run compacts once per agent over up to 2000 episodes, the short run over one or two;
# set-up (networks, streams) and the final scoring are once per run.  Neither is per slot.
NOT_STEADY = ("compaction", "compaction (loop)", "set-up and scoring")


class Timed:
    """Patch every phase's callable with a wrapper that adds its wall time and calls to
    ``seconds[name]``/``calls[name]`` and opens a ``record_function(name)`` range (which
    costs nothing unless a profiler is running); restored on exit."""

    def __init__(self, phases: dict):
        self.phases, self.seconds, self.calls, self._saved = phases, Counter(), Counter(), []

    def __enter__(self):
        for name, (owner, attr) in self.phases.items():
            orig = owner.__dict__[attr] if isinstance(owner, type) else getattr(owner, attr)
            self._saved.append((owner, attr, orig))
            setattr(owner, attr, self._wrap(name, orig))
        return self

    def _wrap(self, name, fn):
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            t = time.perf_counter()
            with record_function(name):
                out = fn(*args, **kwargs)
            self.seconds[name] += time.perf_counter() - t
            self.calls[name] += 1
            return out
        return timed

    def __exit__(self, *exc):
        for owner, attr, orig in reversed(self._saved):
            setattr(owner, attr, orig)


def count_ops(prof, names) -> tuple[Counter, dict]:
    """Top-level torch ops (``aten::`` events not inside another ``aten::`` event) by their
    innermost enclosing phase range (``None``: outside every phase), and by op name per phase."""
    ops, kinds = Counter(), {}
    for ev in prof.events():
        if not ev.name.startswith("aten::"):
            continue
        p = ev.cpu_parent
        if p is not None and p.name.startswith("aten::"):
            continue
        while p is not None and p.name not in names:
            p = p.cpu_parent
        phase = None if p is None else p.name
        ops[phase] += 1
        kinds.setdefault(phase, Counter())[ev.name] += 1
    return ops, kinds


def dispatch_seconds(batch: int, repeats: int = 5, n: int = 2000) -> float:
    """One small allocating torch op (``torch.add`` of two ``[batch, 32]`` tensors)."""
    x, y = torch.randn(batch, 32), torch.randn(batch, 32)
    best = float("inf")
    for _ in range(repeats + 1):
        t = time.perf_counter()
        for _ in range(n):
            torch.add(x, y)
        best = min(best, (time.perf_counter() - t) / n)
    return best


# ---------------------------------------------------------------------------
# the runs
# ---------------------------------------------------------------------------

# the K = 4 broad-sweep settings, in the order the runner groups them (area, then noise, gain)
SWEEP_WORLDS = (("sweep_area", "area_size"), ("sweep_noise", "sigma2"), ("sweep_gain", "eta"))
LARGEST = 13          # every K = 4 setting of the broad sweeps: the largest lockstep batch, 130 agents


def rl_run(method: str, episodes: int, settings: int):
    """A lockstep group of ``settings`` K = 4 broad-sweep settings of ``method`` (the base shard
    first, then the area sweep's other settings, as the runner's group of ``experiments.GROUP``,
    then the noise and gain sweeps') for ``episodes`` episodes: returns a function that runs it,
    the number of agents and the base shard."""
    mod, _ = LEARNERS[method]
    shard, _, _ = BF.paper_shard(method)
    worlds = [shard.world]
    for name, field in SWEEP_WORLDS:
        for v in E.get_experiment(name).values:
            w = shard.world.replace(**{field: v})
            if w not in worlds:
                worlds.append(w)
    if settings > len(worlds):
        raise ValueError(f"settings must be at most {len(worlds)}, got {settings}")
    blocks = [(W.sample_scenarios(w, shard.n, shard.seed, first=shard.first), w) for w in worlds[:settings]]

    def run():
        return mod.solve_settings(blocks, seed=shard.seed, first=shard.first, max_episodes=episodes)
    return run, sum(len(s) for s, _ in blocks), shard


def mission_run(runs: int):
    """The committed default L4V shard's median mission (batch 1), as bench_l4v times it."""
    shard, table, path = BF.paper_shard("l4v")
    arts = torch.load(path.with_suffix(".pt"), weights_only=True)
    T = torch.tensor(table.completion_slots.tolist()).double()
    i = int((T - T.median()).abs().argmin())
    one = W.sample_scenarios(shard.world, 1, shard.seed, first=shard.first + i)
    policy = get("l4v").execute(arts, one, shard.world, [i], budget=shard.budget)
    slots = int(table.completion_slots.iloc[i])

    def run():
        with torch.no_grad():
            for _ in range(runs):
                W.closed_loop_rollout(policy, one, shard.world, slots=slots)
    return run, slots, shard, i


def floors(method: str, world, batch: int, repeats: int) -> dict:
    """Seconds per call of each phase's own products (and Adam) as plain kernels at ``batch``."""
    if method == "l4v_mission":
        net = (W.obs_dim(world.num_users), *HIDDEN, l4v.L4VConfig().head)
        return {"policy": BF.time_products(BF.forward(net, 1), batch, repeats)}
    sh = BF.shapes(method, world)
    act, upd = sh["step"][:4], sh["step"][4:]          # the acting forward is the first 4 products
    return {"act": BF.time_products(act, batch, repeats), "update": BF.time_products(upd, batch, repeats),
            "Adam": BF.time_adam(batch, sh["params"], repeats)}


def measure(method: str, quick: bool, repeats: int, settings: int = E.GROUP) -> dict:
    mode = "quick" if quick else "full"
    phases, box = phases_of(method), CONTAINER[method]
    if method == "l4v_mission":
        run, slots, shard, i = mission_run(MISSION_RUNS[mode])
        batch, extra = 1, dict(scenario=i, mission_slots=slots, runs=MISSION_RUNS[mode])
        run()                                            # warm
    else:
        run, batch, shard = rl_run(method, EPISODES[mode], settings)
        extra = dict(agents=batch, episodes=EPISODES[mode])
    # the floors are timed before, between and after the runs, and the fastest kept: on a shared
    # machine a product's time varies from minute to minute (other jobs' memory traffic), and
    # the fastest is the nearest to what the hardware allows
    fl = [floors(method, shard.world, batch, repeats)]
    t_op = dispatch_seconds(batch)
    with Timed(phases) as timed:
        t = time.perf_counter()
        out = run()
        total = time.perf_counter() - t
    # the same run again, profiled, for the op counts (not its times: the profiler slows every op)
    with Timed(phases), profile(activities=[ProfilerActivity.CPU]) as prof:
        run()
    fl.append(floors(method, shard.world, batch, repeats))
    ops, kinds = count_ops(prof, set(phases))
    kinds["set-up and scoring"] = kinds.get(None, Counter())
    t_op = min(t_op, dispatch_seconds(batch))
    sec = {k: timed.seconds[k] - sum(timed.seconds[c] for c in phases if c != k and NESTED.get(c, box) == k)
           for k in phases}
    sec["set-up and scoring"], ops["set-up and scoring"] = total - timed.seconds[box], ops[None]
    fl.append(floors(method, shard.world, batch, repeats))
    fl = {k: min(f[k] for f in fl) for k in fl[0]}
    if method == "l4v_mission":
        slots_run = extra["mission_slots"] * extra["runs"]
        basis, units, unit, mean_batch = (lambda name: slots_run), slots_run, "slot", 1.0
    else:
        # a steady slot is a lockstep slot with an update (all but the replay warm-up's first
        # ``learning_starts``): the per-update phases per update, the rest per slot, the random
        # streams per call (two per steady slot: exploration and replay)
        slots_run, agent_updates = timed.calls["update"], sum(int(s.metrics.updates.sum()) for s in out)
        env_slots = timed.calls["environment step"]

        def basis(name):
            return (timed.calls[name] / 2 if name == "random streams" else
                    timed.calls[name] if name in PER_UPDATE else env_slots)
        units, unit = agent_updates, "agent-update"
        mean_batch = agent_updates / slots_run      # agents stop during the short run
        extra.update(lockstep_slots=env_slots, steady_slots=slots_run, agent_updates=agent_updates)
    rows = []
    for name in (*[k for k in phases if k != box], box, "set-up and scoring"):
        n = basis(name) if name in phases else slots_run
        f = None if name not in fl else fl[name] * timed.calls[name]
        excess = sec[name] - (f or 0.0)
        rows.append(dict(phase=name if name != box else f"{box} (its own work)", steady=name not in NOT_STEADY,
                         calls=timed.calls.get(name, 1), seconds=sec[name], ms_per_slot=1e3 * sec[name] / n,
                         floor_ms_per_slot=None if f is None else 1e3 * f / n,
                         ops_per_slot=ops[name] / n,
                         excess_us_per_op=1e6 * excess / ops[name] if ops[name] else None,
                         top_ops_per_slot={k: v / n for k, v in kinds.get(name, Counter()).most_common(8)}))
    steady = [r for r in rows if r["steady"]]
    slot_s = sum(r["ms_per_slot"] for r in steady) / 1e3              # one steady slot
    floor_slot = sum(r["floor_ms_per_slot"] or 0.0 for r in steady) / 1e3
    n_ops = sum(r["ops_per_slot"] for r in steady)
    per_op = (slot_s - floor_slot) / n_ops
    allowed = 0.5 * floor_slot / per_op       # at this cost per op, the ops per slot 1.5x the floor leaves room for
    per_unit = slots_run / units
    return dict(method=method, batch=batch, mean_batch=mean_batch, unit=unit, units=units, slots=slots_run,
                total_seconds=total, steady_slot_ms=1e3 * slot_s, steady_ms_per_unit=1e3 * slot_s * per_unit,
                floor_slot_ms=1e3 * floor_slot, floor_ms_per_unit=1e3 * floor_slot * per_unit,
                steady_floor_ratio=slot_s / floor_slot, ops_per_slot=n_ops, excess_us_per_op=1e6 * per_op,
                small_op_dispatch_us=1e6 * t_op, ops_per_slot_within_1_5x=allowed, phases=rows, **extra)


# ---------------------------------------------------------------------------
# from the steady slot to a whole paper group
# ---------------------------------------------------------------------------

def committed_groups(method: str) -> list[dict]:
    """Every committed paper lockstep group of ``method`` (from its shards' artifacts, key
    ``group``): agents, lockstep slots (the largest ``env_steps``: a row that stops at slot e
    stepped e slots), agent-slots and agent-updates, and its wall time as it ran."""
    files = _shard_files(method)
    seen, out = set(), []
    for key, csv in sorted(files.items()):
        group = torch.load(csv.with_suffix(".pt"), weights_only=True, mmap=True).get("group") or [key]
        if tuple(group) in seen or not all(k in files for k in group):
            continue
        seen.add(tuple(group))
        tables = [_rows(method, k) for k in group]
        t = pd.concat(tables)
        out.append(dict(shards=list(group), num_users=int(t["world.num_users"].iloc[0]), agents=len(t),
                        **_counts(t),
                        # each shard records its share of the group's wall time
                        as_run_seconds=float(sum(x.shard_wall_seconds.iloc[0] for x in tables)),
                        # a member's recorded seconds: its share of the group's wall time
                        members=[dict(shard=k, **_counts(x), recorded_share_seconds=float(x.shard_wall_seconds.iloc[0]))
                                 for k, x in zip(group, tables)]))
    return out


def _counts(t: pd.DataFrame) -> dict:
    """Lockstep slots (the largest ``env_steps``: a row that stops at slot e stepped e slots),
    agent-slots and agent-updates of the rows ``t`` trained as one lockstep group."""
    return dict(lockstep_slots=int(t.env_steps.max()), agent_slots=int(t.env_steps.sum()),
                agent_updates=int(t.updates.sum()))


def interpolate(points, x: float) -> float:
    """Piecewise-linear through ``points`` ``[(x, y)]``, extended linearly beyond both ends."""
    pts = sorted(points)
    segments = list(zip(pts, pts[1:]))
    (x1, y1), (x2, y2) = next((seg for seg in segments if x <= seg[1][0]), segments[-1])
    return y1 + (y2 - y1) * (x - x1) / (x2 - x1)


def group_model(runs: list[dict]) -> dict:
    """The steady lockstep slot ``T(B)`` and the floor per agent-update ``f(B)`` measured at
    several batches (piecewise-linear in the mean number of active agents ``B``), applied to
    every committed group: ``lockstep slots x T(mean active)`` against ``agent-updates x
    f(mean active)``.  Agents stop at different episodes, so a group's batch shrinks as it runs,
    and the per-slot cost that does not shrink with it (dispatch) weighs more."""
    T = [(r["mean_batch"], r["steady_slot_ms"] / 1e3) for r in runs]
    F = [(r["mean_batch"], r["floor_ms_per_unit"] / 1e3) for r in runs]

    def model(S, A, U):
        B = A / S
        return dict(mean_active_agents=B, model_seconds=S * interpolate(T, B), floor_seconds=U * interpolate(F, B),
                    model_floor_ratio=S * interpolate(T, B) / (U * interpolate(F, B)))
    groups = [dict(g, **model(g["lockstep_slots"], g["agent_slots"], g["agent_updates"]))
              for g in committed_groups(runs[0]["method"])]
    # The group split into its shards (``--group 1``; exact, tested): each shard alone at the
    # model's seconds for its own counts, scaled by the group's recorded over modelled seconds
    # (the model was measured on one day; the ratio carries the group's own day and machine).
    for g in groups:
        for m in g["members"]:
            m["model_seconds_alone"] = model(m["lockstep_slots"], m["agent_slots"], m["agent_updates"])["model_seconds"]
            m["projected_seconds_alone"] = g["as_run_seconds"] * m["model_seconds_alone"] / g["model_seconds"]
    total = sum(g["model_seconds"] for g in groups)
    floor = sum(g["floor_seconds"] for g in groups)
    # A lockstep group of every committed shard with one observation size (as the runner's
    # ``--group`` can make: exact, tested); an agent's own slot count does not depend on its
    # group, so its stop slot is read off the committed rows.  Shards that time one agent
    # alone (a group of one trial) are left out.
    regrouped = []
    for k in sorted({g["num_users"] for g in groups}):
        keys = sorted({key for g in groups if g["num_users"] == k and g["agents"] > 1 for key in g["shards"]})
        t = pd.concat([_rows(runs[0]["method"], key) for key in keys])
        c = _counts(t)
        regrouped.append(dict(num_users=k, shards=len(keys), agents=len(t), **c,
                              **model(c["lockstep_slots"], c["agent_slots"], c["agent_updates"])))
    # Two committed groups of one observation size merged into one lockstep group (across
    # experiments; exact, tested): their agents' own stop slots, the model's seconds, scaled by the
    # pair's recorded over modelled seconds; beside the two as they ran.
    pairs = []
    multi = [g for g in groups if g["agents"] > 1]     # not the shards that time one agent alone
    # (a shard can be listed twice: alone, where its own artifact names no group, and in the
    # group of another shard's artifact; a pair sharing a shard is not a merge)
    for i, a in enumerate(multi):
        for b in multi[i + 1:]:
            if a["num_users"] != b["num_users"] or set(a["shards"]) & set(b["shards"]):
                continue
            S, A, U = (max(a["lockstep_slots"], b["lockstep_slots"]), a["agent_slots"] + b["agent_slots"],
                       a["agent_updates"] + b["agent_updates"])
            merged = model(S, A, U)["model_seconds"]
            scale = (a["as_run_seconds"] + b["as_run_seconds"]) / (a["model_seconds"] + b["model_seconds"])
            pairs.append(dict(shards=[a["shards"], b["shards"]], num_users=a["num_users"],
                              as_run_seconds=[a["as_run_seconds"], b["as_run_seconds"]],
                              merged_projected_seconds=merged * scale))
    return dict(measured=[dict(mean_active_agents=b, steady_slot_ms=1e3 * t, floor_ms_per_agent_update=1e3 * f)
                          for (b, t), (_, f) in zip(T, F)],
                groups=groups, model_seconds=total, floor_seconds=floor,
                model_floor_ratio=None if not floor else total / floor, one_group_per_observation_size=regrouped,
                merged_pairs=pairs)


def _shard_files(method: str) -> dict:
    """``{shard key: table path}`` of ``method``'s committed paper shards (the manifest)."""
    shards = ROOT / "data" / "paper" / "shards"
    return {e["key"]: shards / f for f, e in manifest.entries(ROOT / "data", "paper").items() if e["method"] == method}


def _rows(method: str, key: str) -> pd.DataFrame:
    return pd.read_csv(_shard_files(method)[key])


def report(r: dict) -> None:
    print(f"\n{r['method']}: batch {r['batch']}, {r['units']} {r['unit']}s, steady {r['steady_ms_per_unit']:.4f} ms "
          f"per {r['unit']}, floor {r['floor_ms_per_unit']:.4f} ms ({r['steady_floor_ratio']:.2f}x); "
          f"{r['ops_per_slot']:.0f} ops per slot, {r['excess_us_per_op']:.1f} us each beyond the floor "
          f"(a small op: {r['small_op_dispatch_us']:.1f} us); 1.5x the floor allows "
          f"{r['ops_per_slot_within_1_5x']:.0f} ops per slot")
    print(f"  {'phase':28} {'ms/slot':>8} {'floor':>8} {'ops/slot':>8} {'us/op beyond floor':>18}")
    for p in r["phases"]:
        fl = "-" if p["floor_ms_per_slot"] is None else f"{p['floor_ms_per_slot']:.3f}"
        ex = "-" if p["excess_us_per_op"] is None else f"{p['excess_us_per_op']:.1f}"
        print(f"  {p['phase']:28} {p['ms_per_slot']:8.3f} {fl:>8} {p['ops_per_slot']:8.1f} "
              f"{ex:>18}{'' if p['steady'] else '  (not steady)'}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a short check (one episode, 5 missions)")
    ap.add_argument("--methods", nargs="+", default=["dqn", "ddpg", "l4v_mission"],
                    choices=["dqn", "ddpg", "l4v_mission"])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_overhead.json"))
    ap.add_argument("--reanalyse", action="store_true",
                    help="recompute the group models of --out from its measurements and the committed shards (no timing)")
    args = ap.parse_args(argv)
    if args.reanalyse:
        rec = json.loads(Path(args.out).read_text())
        runs = {}
        for r in rec["results"]:
            runs.setdefault(r["method"], []).append(r)
        rec["group_models"] = {m: group_model(rs) for m, rs in runs.items() if m in LEARNERS}
        rec["group_models_reanalysed"] = {k: v for k, v in benchmark_record().items()
                                          if k in ("git_commit", "recorded_utc")}
        print(f"wrote {write_json(args.out, rec)}")
        return 0
    torch.set_num_threads(1)
    t0, load_before, speed = time.perf_counter(), list(os.getloadavg()), speed_probe()
    results, models = [], {}
    for m in args.methods:
        with loop._flushing_denormals(loop.FLUSH_DENORMALS):   # as the loop runs (timing a kernel on subnormals says little)
            runs = [measure(m, args.quick, 1 if args.quick else 3, settings=k)
                    for k in ((1, E.GROUP, LARGEST) if m in LEARNERS else (None,))]
        for r in runs:
            results.append(r)
            report(r)
        if m in LEARNERS:
            models[m] = g = group_model(runs)
            print("  steady slot: " + "; ".join(f"{x['steady_slot_ms']:.2f} ms at {x['mean_active_agents']:.1f} active"
                                                for x in g["measured"])
                  + f"; the {len(g['groups'])} committed groups: model / floor = {g['model_floor_ratio']:.2f}")
            for x in g["groups"]:
                print(f"    {x['agents']:3d} agents, mean active {x['mean_active_agents']:5.1f}: model {x['model_seconds']:7.0f} s, "
                      f"floor {x['floor_seconds']:7.0f} s ({x['model_floor_ratio']:.2f}x), as run {x['as_run_seconds']:7.0f} s")
            for x in g["one_group_per_observation_size"]:
                print(f"    all K = {x['num_users']} shards in one group: {x['agents']} agents, mean active "
                      f"{x['mean_active_agents']:.1f}: model / floor {x['model_floor_ratio']:.2f}x")
    payload = {"results": results, "group_models": models, "quick": args.quick, "machine_speed": speed,
               **benchmark_record(load_before, t0)}
    print(f"wrote {write_json(args.out, payload)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
