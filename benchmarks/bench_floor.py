"""The compute floor of one paper-profile shard per method, beside what the code achieves.

    python benchmarks/bench_floor.py [--quick] [--methods l4v dqn ...] [--out FILE] [--docs [FILE]]

For each method, the arithmetic one paper-profile shard needs is counted (the base setting
of the broad sweep, trials 0-9: its committed table and artifact say how many agent-updates,
environment steps, rollout slots or fitness evaluations it really did; the network shapes
and per-update work come from the method's config, imported, not restated):

* learners (L4V, DQN, A2C, DDPG): multiply-adds of every matrix product of the forward and
  backward passes at the method's network shapes (``nets.HIDDEN`` trunk), plus the
  optimiser's elementwise work (parameters x steps).  L4V: rollout slots x (policy forward
  + input-gradient backward) + per update the stacked weight gradients; DQN: per agent-update
  one acting forward, the target forward and the online forward/backward of a minibatch;
  DDPG: the same for actor and critic (the actor step backpropagates through the critic);
  A2C: acting forwards per step, one forward/backward over the episode per update.
  The world model's own work (L4V's backprop through ``world.step``, the RL environments)
  is not in these floors: they are the networks' arithmetic alone.
* GA and MPC have no network: their work is world-model slots (GA: plan-slots of its
  fitness rollouts, counted by instrumenting its channel in the short run and scaled to the
  shard's fitness evaluations; MPC: executed slots x inner steps x window, forward and
  backward).  Their floor is ``world.step`` on that many rows in one call.
* TSP and SCA have neither (a tour search on a few points, a convex solver): no floor.

``floor_seconds``: the same products as plain ``torch.bmm`` (``out=`` preallocated) and the
optimiser as five elementwise kernels, timed on this machine at the batch the runner uses
(the shard's 10 trials; for DQN/DDPG the group of ``experiments.GROUP`` settings trained
together), best of ``--repeats``; ``floor_seconds_largest_batch``: at the largest batch the
method could use (every paper shard of it with one observation size, config and world
structure in one batch).  The floor assumes the whole batch stays in lockstep to the end.
``achieved_seconds``: the method itself, in this run, on the same shard's scenarios with a
shortened budget (``SHORT``), scaled linearly to the shard's counts (per agent-update, slot,
evaluation or update as stated); the committed shard's own recorded wall time (another
time, another load) is given beside it.  ``floor_ratio = achieved_seconds / floor_seconds``.  The row ``l4v-fast`` is L4V with its
opt-in fast path (``fast=True``) on the same shard, against the same floor; its committed
shard is the eager one (no fast shard is committed).
One thread; the load average is recorded.  Results: ``benchmarks/results/bench_floor.json``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.runs import experiments as E  # noqa: E402
from paper_artifact.runs.provenance import benchmark_record  # noqa: E402
from paper_artifact.files import ROOT, write_json  # noqa: E402
from paper_artifact.methods import a2c, ddpg, dqn, ga_fitness, get, l4v  # noqa: E402
from paper_artifact.methods.nets import HIDDEN  # noqa: E402
from paper_artifact.world.model import RowWorld, WorldConfig, obs_dim, sample_scenarios, step  # noqa: E402

METHODS = ("l4v", "l4v-fast", "ga", "dqn", "a2c", "ddpg", "mpc", "tsp", "sca")
# rows that run a method with an opt-in option, on the same shard and against the same floor
VARIANTS = {"l4v-fast": ("l4v", {"fast": True})}
# the shortened budgets of the achieved runs (quick: shorter still)
SHORT = {"l4v": {"max_updates": 20}, "ga": {"max_generations": 60}, "dqn": {"max_episodes": 2},
         "a2c": {"max_episodes": 20}, "ddpg": {"max_episodes": 2}, "mpc": {}, "tsp": {}, "sca": {}}
QUICK = {"l4v": {"max_updates": 4}, "ga": {"max_generations": 10}, "dqn": {"max_episodes": 1},
         "a2c": {"max_episodes": 3}, "ddpg": {"max_episodes": 1}, "mpc": {"inner_steps": 3},
         "tsp": {}, "sca": {}}


def method_of(name: str) -> tuple[str, dict]:
    """The method a row runs and the budget options it adds."""
    return VARIANTS.get(name, (name, {}))


# ---------------------------------------------------------------------------
# counting: a product is (batch, m, k, n), one [m, k] x [k, n] per batch row
# ---------------------------------------------------------------------------

def layers(dims) -> list[tuple[int, int]]:
    return list(zip(dims[:-1], dims[1:]))


def forward(dims, m: int, batch: int = 1) -> list[tuple]:
    """The products of an MLP forward pass on ``m`` inputs per network."""
    return [(batch, m, a, b) for a, b in layers(dims)]


def backward(dims, m: int, batch: int = 1, *, weights: bool = True, input_grad: bool = False) -> list[tuple]:
    """The products of its backward pass: weight gradients ``h^T g`` of every layer (``weights``),
    and input gradients ``g W^T`` of every layer but the first (``input_grad``: the first too)."""
    out = [(batch, a, m, b) for a, b in layers(dims)] if weights else []
    return out + [(batch, m, b, a) for k, (a, b) in enumerate(layers(dims)) if k > 0 or input_grad]


def weight_grads(dims, m: int, batch: int = 1) -> list[tuple]:
    """The weight-gradient products alone (L4V forms them once per update over the stacked slots)."""
    return backward(dims, m, batch)[:len(layers(dims))]


def macs(products) -> int:
    return sum(B * m * k * n for B, m, k, n in products)


def params(dims) -> int:
    return sum(a * b + b for a, b in layers(dims))


def shapes(method: str, world: WorldConfig) -> dict:
    """Per unit of work, the products for one network row (batch 1) and the optimiser's
    parameters: ``step`` per agent-update / environment step / slot, ``update`` per update."""
    S = obs_dim(world.num_users)
    if method == "dqn":
        cfg, q = dqn.DQNConfig(), (S, *HIDDEN, dqn.DQNConfig().num_headings)
        mb = cfg.batch_size
        return dict(unit="agent-update", step=forward(q, 1) + forward(q, mb) + forward(q, mb) + backward(q, mb),
                    params=params(q), update=[])
    if method == "ddpg":
        cfg = ddpg.DDPGConfig()
        act, cri, mb = (S, *HIDDEN, 2), (S + 2, *HIDDEN, 1), cfg.batch_size
        target = forward(act, mb) + forward(cri, mb)
        critic = forward(cri, mb) + backward(cri, mb)
        actor = forward(act, mb) + forward(cri, mb) + backward(cri, mb, weights=False, input_grad=True) \
            + backward(act, mb)
        return dict(unit="agent-update", step=forward(act, 1) + target + critic + actor,
                    params=params(act) + params(cri), update=[])
    if method == "a2c":
        net = (S, *HIDDEN, a2c.A2CConfig().num_headings + 1)
        return dict(unit="environment step", step=forward(net, 1), params=params(net), net=net)
    if method == "l4v":
        net = (S, *HIDDEN, l4v.L4VConfig().head)
        # per slot: the policy forward and the input gradient (the observation depends on
        # the previous slot's action); the weight gradients are one stacked product per update
        return dict(unit="rollout slot", step=forward(net, 1) + backward(net, 1, weights=False, input_grad=True),
                    params=params(net), net=net)
    return {}


# ---------------------------------------------------------------------------
# timing
# ---------------------------------------------------------------------------

def best_of(fn, repeats: int) -> float:
    fn()                                   # warm: allocator, kernels
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out)


INNER = 20            # passes per timing (--quick: fewer)
# Elementwise work is bandwidth-bound beyond a few hundred thousand rows (its time per row is
# flat there): a world step of more rows than this is timed at this many.
WORLD_ROWS = 2 ** 19


def time_products(products, batch: int, repeats: int) -> float:
    """Seconds of one pass over ``products`` (each at ``batch`` rows) as plain ``torch.bmm``."""
    if not products:
        return 0.0
    ops = [(torch.randn(batch, m, k), torch.randn(batch, k, n), torch.empty(batch, m, n)) for _, m, k, n in products]

    def run():
        for _ in range(INNER):
            for a, b, c in ops:
                torch.bmm(a, b, out=c)
    return best_of(run, repeats) / INNER


def time_adam(batch: int, n: int, repeats: int) -> float:
    """Seconds of one Adam step of ``batch`` rows of ``n`` parameters: five elementwise kernels."""
    p, g, m, v, d = (torch.randn(batch, n) for _ in range(5))
    v.abs_()

    def run():
        for _ in range(INNER):
            m.lerp_(g, 0.1)
            v.mul_(0.999).addcmul_(g, g, value=0.001)
            torch.sqrt(v, out=d)
            d.add_(1e-8)
            p.addcdiv_(m, d, value=-1e-3)
    return best_of(run, repeats) / INNER


def time_world_step(world: WorldConfig, rows: int, repeats: int, grad: bool) -> float:
    """Seconds per row of one ``world.step`` on ``rows`` rows in one call (with ``grad``:
    and its backward); at most ``WORLD_ROWS`` rows."""
    rows, inner = min(rows, WORLD_ROWS), max(1, INNER // 4)
    scen = sample_scenarios(world, min(rows, 64), seed=0)
    reps = -(-rows // len(scen))
    users, d0 = scen.users.repeat(reps, 1, 1)[:rows], scen.demand.repeat(reps, 1)[:rows]
    q0 = scen.start.repeat(reps, 1)[:rows]
    speed, heading = torch.full((rows,), world.v_max), torch.rand(rows) * 6.28

    def run():
        for _ in range(inner):
            q = q0.clone().requires_grad_(grad)
            _, d, _, _ = step(q, d0, users, speed, heading, world)
            if grad:
                d.sum().backward()
    with torch.set_grad_enabled(True):
        return best_of(run, repeats) / inner / rows


# ---------------------------------------------------------------------------
# the paper shard, its counts, and the batches
# ---------------------------------------------------------------------------

def paper_shard(method: str):
    """The committed paper-profile shard of ``method`` at the base setting of the area sweep."""
    s = next(s for s in E.shards(E.get_experiment("sweep_area"), "paper") if s.method == method and s.value == 10.0)
    path = s.path(ROOT / "data")
    if not path.exists():
        raise FileNotFoundError(f"the paper shard {path.name} of {method} is not committed")
    return s, pd.read_csv(path), path


def largest_batch(method: str) -> int:
    """Trials of the largest set of paper shards of ``method`` that could train in one batch:
    one observation size, one budget and options, one world apart from the per-row fields."""
    seen, size = set(), {}
    for exp in E.EXPERIMENTS.values():
        if method not in exp.method_names:
            continue
        for s in E.shards(exp, "paper"):
            if s.method != method or s.key in seen:
                continue
            seen.add(s.key)
            shared = {k: v for k, v in dataclasses.asdict(s.world).items() if k not in RowWorld.ROW_FIELDS}
            spec = json.dumps([s.budget, s.options, shared], sort_keys=True, default=str)
            size[spec] = size.get(spec, 0) + s.n
    return max(size.values())


def runner_batch(method: str, trials: int) -> int:
    """The rows the runner trains together: a group of ``GROUP`` settings for a method that
    groups over settings (DQN, DDPG); the shard's own trials otherwise (L4V groups blocks of
    at most ``group_rows`` trials, and a shard of 10 trials is above that)."""
    m = get(method)
    grouped = m.solve_settings is not None and (m.group_over == "settings" or trials <= (m.group_rows or 0))
    return trials * (E.GROUP if grouped else 1)


def counts(method: str, table: pd.DataFrame, path: Path, sh: dict) -> dict:
    """What the shard did (from its table and artifact) and the arithmetic that needs."""
    n = len(table)
    if method in ("dqn", "ddpg"):
        u = int(table.updates.sum())
        return dict(agent_updates=u, env_steps=int(table.env_steps.sum()), units=u,
                    macs=u * macs(sh["step"]), optimiser_elements=u * sh["params"])
    if method == "a2c":
        steps, upd = int(table.env_steps.sum()), int(table.updates.sum())
        ep = steps / upd                   # mean episode length
        per_update = forward(sh["net"], 1) + backward(sh["net"], 1)  # per episode slot
        return dict(updates=upd, env_steps=steps, mean_episode_slots=ep, units=steps,
                    macs=steps * (macs(sh["step"]) + macs(per_update)), optimiser_elements=upd * sh["params"])
    if method == "l4v":
        slots = float(torch.load(path.with_suffix(".pt"), weights_only=True)["history"]["train_slots"].nansum())
        upd = int(table.updates.sum())
        return dict(updates=upd, rollout_slots=int(slots), mean_rollout_slots=slots / upd, units=int(slots),
                    macs=int(slots * (macs(sh["step"]) + macs(weight_grads(sh["net"], 1)))),
                    optimiser_elements=upd * sh["params"])
    if method == "ga":
        # every evaluated plan is rolled in blocks of _CHUNK slots until it finishes, and none
        # finishes before the trial's best plan: a lower bound on the plan-slots
        blocks = -(-torch.tensor(table.completion_slots.values) // ga_fitness._CHUNK) * ga_fitness._CHUNK
        evals = torch.tensor(table.fitness_evaluations.values)
        return dict(generations=int(table.updates.max()), fitness_evaluations=int(evals.sum()), trials=n,
                    plan_slots=int((evals * blocks).sum()))
    if method == "mpc":
        cfg = get("mpc").config()
        slots = int(table.completion_slots.sum())
        return dict(executed_slots=slots, inner_steps=cfg.inner_steps, window=cfg.horizon,
                    world_slot_evaluations=slots * cfg.inner_steps * cfg.horizon)
    return {}


def floor_time(method: str, sh: dict, c: dict, world: WorldConfig, batch: int, repeats: int) -> float | None:
    """Seconds the shard's arithmetic takes as plain products at ``batch`` rows."""
    if method in ("dqn", "ddpg"):
        per = (time_products(sh["step"], batch, repeats) + time_adam(batch, sh["params"], repeats)) / batch
        return c["agent_updates"] * per
    if method == "a2c":
        ep = max(1, round(c["mean_episode_slots"]))
        update = forward(sh["net"], ep) + backward(sh["net"], ep)
        per_step = time_products(sh["step"], batch, repeats) / batch
        per_update = (time_products(update, batch, repeats) + time_adam(batch, sh["params"], repeats)) / batch
        return c["env_steps"] * per_step + c["updates"] * per_update
    if method == "l4v":
        T = max(1, round(c["mean_rollout_slots"]))
        per_slot = time_products(sh["step"], batch, repeats) / batch
        per_update = (time_products(weight_grads(sh["net"], T), batch, repeats) + time_adam(batch, sh["params"], repeats)) / batch
        return c["rollout_slots"] * per_slot + c["updates"] * per_update
    if method == "ga":
        P = get("ga").config().population
        rows = batch * P * ga_fitness._CHUNK        # one fitness block: plans x 32 slots in one call
        return c["plan_slots"] * time_world_step(world, rows, repeats, grad=False)
    if method == "mpc":
        return c["world_slot_evaluations"] * time_world_step(world, batch, repeats, grad=True)
    return None


# ---------------------------------------------------------------------------
# achieved: the method itself on the shard's scenarios, shortened and scaled
# ---------------------------------------------------------------------------

class _CountPlanSlots:
    """Counts the plan-slots GA's fitness rollouts evaluate (its channel's ``rate`` calls)."""

    def __enter__(self):
        self.n, self.rate = 0, ga_fitness.FitnessChannel.rate
        counter = self

        def rate(channel, rel, world):
            counter.n += rel.shape[0] * rel.shape[1]
            return counter.rate(channel, rel, world)
        ga_fitness.FitnessChannel.rate = rate
        return self

    def __exit__(self, *exc):
        ga_fitness.FitnessChannel.rate = self.rate


def achieved(method: str, shard, c: dict, budget: dict, repeats: int) -> dict:
    """The method on the shard's scenarios (the runner's batch) with the short ``budget``: its
    training time per unit, scaled to the shard's units, plus the rest of the run (set-up and
    scoring, which do not grow with the budget) once.  ``scaled_by`` names the unit (None:
    the run is taken as it is)."""
    m = get(method)
    settings = [(sample_scenarios(shard.world, shard.n, shard.seed, first=shard.first), shard.world)]
    if m.solve_settings is not None and m.group_over == "settings":   # the runner's group: the area sweep's next settings
        areas = [v for v in E.get_experiment("sweep_area").values if v != shard.value][:E.GROUP - 1]
        settings += [(sample_scenarios(w, shard.n, shard.seed, first=shard.first), w)
                     for w in (shard.world.replace(area_size=a) for a in areas)]
    scale = {"dqn": "agent_updates", "ddpg": "agent_updates", "l4v": "rollout_slots", "a2c": "updates",
             "ga": "plan_slots"}.get(method)
    best = None
    for _ in range(repeats):
        with _CountPlanSlots() as counter:
            t = time.perf_counter()
            if len(settings) > 1:
                sols = m.solve_settings(settings, seed=shard.seed, first=shard.first, **budget)
            else:
                sols = [m.solve(*settings[0], seed=shard.seed, first=shard.first, **budget)]
            sec = (time.perf_counter() - t) / len(settings)      # per shard
        met = sols[0].metrics
        train = float(met.train_seconds.iloc[0]) * len(met) if scale else sec   # this shard's share
        done = {"agent_updates": sum(int(s.metrics.updates.sum()) for s in sols) / len(sols),
                "rollout_slots": float(sols[0].history["train_slots"].nansum()) if method == "l4v" else 0,
                "updates": int(met.updates.sum()), "plan_slots": counter.n / len(sols), None: 1}[scale]
        if best is None or train / done < best[0]:
            best = (train / done, sec, train, done)
    per, sec, train, done = best
    return dict(achieved_seconds=per * c.get(scale, 1) + (sec - train), short_run_seconds=sec,
                short_run_train_seconds=train, short_run_units=done, short_budget=budget, scaled_by=scale)


FLOOR_OF = {"l4v": "MLP fwd + bwd per rollout slot", "ga": "world.step per plan-slot (reference)",
            "dqn": "Q-net act, minibatch fwd/bwd, target, Adam", "a2c": "act fwd per step, episode fwd/bwd, Adam",
            "ddpg": "actor + critic, targets, Adam", "mpc": "world.step fwd+bwd per window slot",
            "tsp": "none (tour search)", "sca": "none (convex solver)"}
LABELS = {"l4v": "L4V", "l4v-fast": "L4V, fast path (opt-in)", "ga": "GA", "dqn": "DQN", "a2c": "A2C",
          "ddpg": "DDPG", "mpc": "MPC", "tsp": "TSP", "sca": "SCA"}


def table(payload: dict) -> str:
    """The markdown table of a result file (docs/performance.md's floor block)."""
    f = lambda x, p=1: "-" if x is None else f"{x:.{p}f}"  # noqa: E731
    lines = ["| method | floor of | batch / largest | floor s | floor s, largest batch | achieved s (this run) "
             "| floor_ratio | committed shard s | committed / floor |", "|" + "---|" * 9]
    for r in payload["rows"]:
        method = method_of(r["method"])[0]
        lines.append(f"| {LABELS.get(r['method'], r['method'])} | {FLOOR_OF.get(method, '')} | {r['batch']} / "
                     f"{r['largest_batch']} | {f(r['floor_seconds'])} | {f(r['floor_seconds_largest_batch'])} | "
                     f"{f(r['achieved_seconds'])} | {f(r['floor_ratio'], 2)} | {f(r['committed_shard_seconds'])} | "
                     f"{f(r['committed_floor_ratio'], 2)} |")
    p = payload
    lines += ["", f"machine {p['machine']}, torch {p['torch']}, {p['torch_threads']} thread, load average "
              f"{p['load_average_before'][0]:.1f} -> {p['load_average_after'][0]:.1f}, commit {p['git_commit'][:12]}, "
              f"{p['recorded_utc']}"]
    return "\n".join(lines)


def write_docs(payload: dict, path: Path) -> Path:
    """Replace the ``floor`` block of ``path`` (docs/performance.md) with ``table(payload)``."""
    sys.path.insert(0, str(ROOT))
    from paper_artifact.report.tables import update
    path.write_text(update(path.read_text(), {"floor": table(payload)}))
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a sub-minute check (shorter runs, one repeat)")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    ap.add_argument("--repeats", type=int, default=None, help="timings per figure, the best kept")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_floor.json"))
    ap.add_argument("--docs", nargs="?", const=str(ROOT / "docs" / "performance.md"), default=None,
                    help="also rewrite this file's floor block from the results (default docs/performance.md); "
                         "with --from, only that")
    ap.add_argument("--from", dest="source", default=None, help="a result file to write --docs from (no run)")
    args = ap.parse_args(argv)
    if args.source is not None:
        if args.docs is None:
            ap.error("--from needs --docs")
        print(f"wrote {write_docs(json.loads(Path(args.source).read_text()), Path(args.docs))}")
        return 0
    if args.repeats is not None and args.repeats < 1:
        ap.error(f"--repeats must be at least 1, got {args.repeats}")
    repeats = args.repeats or (1 if args.quick else 3)
    global INNER
    INNER = 3 if args.quick else INNER
    torch.set_num_threads(1)
    t0, load_before = time.perf_counter(), list(os.getloadavg())
    rows = []
    print(f"{'method':6} {'batch':>5} {'largest':>7} {'floor s':>9} {'floor@L s':>9} {'achieved s':>10} "
          f"{'ratio':>7} {'committed s':>11}")
    floors = {}
    for name in args.methods:
        method, extra = method_of(name)
        shard, table, path = paper_shard(method)
        sh = shapes(method, shard.world)
        c = counts(method, table, path, sh)
        batch, largest = runner_batch(method, shard.n), largest_batch(method)
        budget = {**(QUICK if args.quick else SHORT)[method], **extra}
        got = achieved(method, shard, c, budget, 1 if args.quick else min(repeats, 2))
        if method not in floors:            # a variant is measured against its method's floor
            floors[method] = (floor_time(method, sh, c, shard.world, batch, repeats),
                              floor_time(method, sh, c, shard.world, largest, repeats))
        floor, floor_l = floors[method]
        committed = float(table.shard_wall_seconds.iloc[0])
        row = dict(method=name, shard=path.name, unit=sh.get("unit"), counts=c, batch=batch, largest_batch=largest,
                   floor_seconds=floor, floor_seconds_largest_batch=floor_l, **got,
                   floor_ratio=None if floor is None else got["achieved_seconds"] / floor,
                   committed_shard_seconds=committed,
                   committed_floor_ratio=None if floor is None else committed / floor)
        rows.append(row)
        f = lambda x: "-" if x is None else f"{x:.3g}"  # noqa: E731
        print(f"{name:6} {batch:5d} {largest:7d} {f(floor):>9} {f(floor_l):>9} {got['achieved_seconds']:10.3g} "
              f"{f(row['floor_ratio']):>7} {committed:11.1f}", flush=True)
    payload = {"rows": rows, "quick": args.quick, "repeats": repeats, **benchmark_record(load_before, t0)}
    out = write_json(args.out, payload)
    print(f"wrote {out}")
    if args.docs is not None:
        print(f"wrote {write_docs(payload, Path(args.docs))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
