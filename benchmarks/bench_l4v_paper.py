"""What L4V's fast path would do to the paper profile: a few committed L4V paper units
recomputed with it (measured), and every L4V unit projected from measured unit costs and its
own counts (a projection, labelled as one).

    PYTHONPATH=. python benchmarks/bench_l4v_paper.py [--quick] [--out FILE]

(a) unit costs of the fast path, measured on this machine: seconds per scenario-slot of the
    training rollout and its gradient (``l4v_fast.rollout_gradient``, 10 untrained scenarios,
    96 slots) for every user count and allocation kind of the paper's L4V shards; seconds per
    update and per scenario-update of everything else in an update (clipping, Adam, the loop;
    on a stochastic channel also the fresh training draw), from solves of one slot per update
    at 1 and 10 scenarios, and a solve's seconds beyond its updates (set-up, evaluation).
(b) calibration: ``CALIBRATION`` units of the committed paper profile (the longest L4V units
    of their kinds, and the default setting) recomputed with ``fast=True`` at the paper
    budget, exactly as the runner would (``shard.run_group``), in memory (nothing is
    written): measured seconds beside the committed eager seconds, the model of (c) applied
    to the fast run's own counts, and the paired completion slots against the committed rows
    (``stats.paired_difference``, per trial; the mean over rollouts under fading).
(c) projection: every L4V paper unit's seconds from those costs and its scenario-slots,
    updates and scenario-updates, counted from its committed artifacts' training history,
    scaled up to the worst ratio of measured to modelled seconds of (b) (the recomputed units
    at their measured seconds); the schedule (core-hours, critical path, the simulated wall
    time on 2 / 16 / 64 workers, ``schedule.simulate``) with those in place of the L4V units'
    recorded times, every other unit as recorded.  The README's schedule block quotes it.

Results: ``benchmarks/results/bench_l4v_paper.json``.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))      # benchmarks/schedule.py

from paper_artifact.runs import experiments as E  # noqa: E402
from paper_artifact.runs import provenance  # noqa: E402
import schedule as S  # noqa: E402
from paper_artifact.claims import stats  # noqa: E402
from paper_artifact.files import ROOT, write_json  # noqa: E402
from paper_artifact.methods import l4v, l4v_fast  # noqa: E402
from paper_artifact.methods.nets import BatchedMLP  # noqa: E402
from paper_artifact.runs.shard import groups, run_group  # noqa: E402
from paper_artifact.world.model import WorldConfig, fading, obs_dim, sample_channel_noise, sample_scenarios  # noqa: E402

METHOD = "l4v"
# (experiment, setting, options) of the recomputed units
CALIBRATION = [
    ("sweep_area", "area_size=10.0", {}),
    ("sweep_density", "num_users=8", {}),
    ("energy_gamma", "base", {}),
    ("attribution", "setting=L=25", {"conv_tol": 0.0}),
    ("attribution", "setting=eta=0.5", {"select": "best", "heading": "vector", "conv_tol": 0.0}),
    ("alloc_paired", "num_users=4", {"train_noise": "fixed", "eval_rollouts": 5}),
    ("alloc_paired", "num_users=8", {"train_noise": "resample", "eval_rollouts": 5, "learn_allocation": True}),
    ("alloc_paired", "num_users=4", {"train_noise": "resample", "eval_rollouts": 5, "learn_allocation": True}),
]
QUICK_CALIBRATION = CALIBRATION[:1]


def _alloc(options) -> str:
    return "learned" if options.get("learn_allocation") else "rule" if options.get("heuristic_allocation") else "equal"


# ---------------------------------------------------------------------------
# (a) unit costs
# ---------------------------------------------------------------------------

def slot_cost(N: int, alloc: str, stochastic: bool, repeats: int, B: int = 10, slots: int = 96) -> float:
    world = WorldConfig(num_users=N, **({"kappa": 1.0, "rician_k": 8.0} if stochastic else {}))
    cfg = replace(l4v.L4VConfig(), train_slots=slots, learn_allocation=alloc == "learned",
                  heuristic_allocation=alloc == "rule")
    sc = sample_scenarios(world, B, seed=0)
    mlp = BatchedMLP(B, obs_dim(N), cfg.head + (N if alloc == "learned" else 0), seed=0)
    xi = None if not stochastic else fading(sample_channel_noise(world, B, slots, 0), world)
    best, rows = float("inf"), 0
    for _ in range(repeats + 1):
        t = time.perf_counter()
        _, executed, _ = l4v_fast.rollout_gradient(list(mlp.weights), list(mlp.biases), sc, world, cfg, xi)
        best = min(best, time.perf_counter() - t)
        rows = float(executed.sum())
    return best / rows


def update_costs(N: int, stochastic: bool, repeats: int, updates: int = 30) -> tuple[float, float, float]:
    """Seconds of an update beyond the rollout: ``(per update, per scenario-update)`` from solves
    of one slot per update at 1 and 10 scenarios, and the solve's own seconds beyond its updates
    (set-up, the evaluation rollouts) at 10 scenarios."""
    world = WorldConfig(num_users=N, **({"kappa": 1.0, "rician_k": 8.0} if stochastic else {}))
    kw = {"train_noise": "resample", "eval_rollouts": 5} if stochastic else {}
    per, fixed = {}, {}
    for B in (1, 10):
        sc = sample_scenarios(world, B, seed=0)
        best = (float("inf"), 0.0)
        for _ in range(repeats):
            t = time.perf_counter()
            sol = l4v.solve(sc, world, seed=0, max_updates=updates, train_slots=1, conv_tol=0.0, fast=True, **kw)
            wall = time.perf_counter() - t
            train = float(sol.metrics.train_seconds.iloc[0]) * B
            best = min(best, (train / updates, wall - train))
        per[B], fixed[B] = best
    row = (per[10] - per[1]) / 9
    return per[1] - row, row, fixed[10]


# ---------------------------------------------------------------------------
# counts, the model, the units
# ---------------------------------------------------------------------------

def _specs() -> dict:
    out = {}
    for exp in E.EXPERIMENTS.values():
        for s in E.shards(exp, "paper"):
            out.setdefault(s.key, s)
    return out


def counts(artifacts: dict) -> tuple[float, int, int] | None:
    """(scenario-slots, scenario-updates, updates) of a training history (None: it trains nothing)."""
    slots = artifacts.get("history", {}).get("train_slots")
    if slots is None:
        return None
    ran = ~slots.isnan()
    return float(slots.nansum()), int(ran.sum()), int(ran.any(0).sum())


class Model:
    """Seconds of a shard on the fast path from its counts and measured unit costs: its
    scenario-slots times the slot cost, its updates times the cost of an update, its
    scenario-updates times the cost of a row in an update, plus a solve's fixed seconds."""

    def __init__(self, slot: dict, update: dict):
        self.slot, self.update = slot, update

    def seconds(self, shard, slots: float, row_updates: int, updates: int) -> float:
        N, stoch = shard.world.num_users, not shard.world.deterministic_channel
        # a stochastic channel's training draw is per update: train_noise="fixed" draws none
        draws = stoch and shard.options.get("train_noise") == "resample"
        per_update, per_row, fixed = self.update[(N, draws)]
        return (slots * self.slot[(N, _alloc(shard.options), stoch)] + updates * per_update + row_updates * per_row
                + fixed)


def unit_members(manifest_entries: dict, specs: dict) -> dict:
    """``{unit key: [(shard, artifact path)]}``: the committed shards of every unit of the method
    (its group, or itself)."""
    out = {}
    for file, e in manifest_entries.items():
        if e["method"] != METHOD:
            continue
        pt = ROOT / "data" / "paper" / "shards" / Path(file).with_suffix(".pt")
        group = torch.load(pt, weights_only=True, mmap=True).get("group")
        out.setdefault(group[0] if group else e["key"], []).append((specs[e["key"]], pt))
    return out


# ---------------------------------------------------------------------------
# (b) calibration
# ---------------------------------------------------------------------------

def calibrate(units, model: Model, members_of: dict) -> list[dict]:
    rows = []
    for exp_name, setting, options in units:
        # the unit that holds the experiment's shard(s) of this setting and options (a shard
        # shared by several experiments is recorded under the first that computed it)
        keys = {s.key for s in E.shards(E.get_experiment(exp_name), "paper")
                if s.method == METHOD and s.setting == setting and s.options == options}
        found = [(u, members_of[u.unit]) for _, u in units_table[units_table.method == METHOD].iterrows()
                 if keys & {s.key for s, _ in members_of.get(u.unit, [])}]
        if not found:
            raise LookupError(f"no committed {METHOD} unit of {exp_name} at {setting} with {options}")
        u, members = found[0]
        shards = [dataclasses.replace(s, budget={**s.budget, "fast": True}) for s, _ in members]
        (group,) = groups(shards)
        t = time.perf_counter()
        results = run_group(group)
        wall = time.perf_counter() - t
        fast_slots = sum(counts(a)[0] for _, a in results)
        fast_updates = sum(counts(a)[1] for _, a in results)     # scenario-updates
        eager = [counts(torch.load(pt, weights_only=True)) for _, pt in members]
        committed = [E._manifest.verified_table(s, ROOT / "data") for s, _ in members]
        a = np.concatenate([t.groupby("scenario").completion_slots.mean().to_numpy() for t, _ in results])
        b = np.concatenate([t.groupby("scenario").completion_slots.mean().to_numpy() for t in committed])
        diff = stats.paired_difference(a, b)
        row = dict(unit=u.unit, experiment=exp_name, setting=setting, options=options, shards=len(members),
                   trials=int(sum(s.n for s, _ in members)), committed_eager_seconds=float(u.seconds),
                   fast_seconds=wall, speedup_vs_recorded=float(u.seconds) / wall,
                   model_on_fast_counts_seconds=sum(model.seconds(s, *c) for s, c in
                                                    zip(shards, [counts(a) for _, a in results])),
                   model_on_eager_counts_seconds=sum(model.seconds(s, *c) for (s, _), c in zip(members, eager)),
                   fast_scenario_slots=fast_slots, fast_scenario_updates=fast_updates,
                   eager_scenario_slots=sum(c[0] for c in eager), eager_scenario_updates=sum(c[1] for c in eager),
                   completion_fast=a.tolist(), completion_eager=b.tolist(), **diff,
                   median_fast=float(np.median(a)), median_eager=float(np.median(b)))
        rows.append(row)
        print(f"{exp_name:14} {setting:18} {str(options)[:60]:60} eager {u.seconds:7.0f} s  fast {wall:6.1f} s "
              f"(x{row['speedup_vs_recorded']:.0f} the recorded; model {row['model_on_fast_counts_seconds']:.1f} s)  "
              f"completion diff "
              f"{diff['median_difference']:+.1f} [{diff['ci_low']:+.1f}, {diff['ci_high']:+.1f}]", flush=True)
    return rows


# ---------------------------------------------------------------------------
# (c) projection
# ---------------------------------------------------------------------------

def project(model: Model, members_of: dict, calibration: list[dict]) -> dict:
    """Each unit of the method at its fast-path seconds: measured for the recomputed units, and
    for the others the model on its committed counts times the largest ratio of measured to
    modelled seconds among the recomputed units (the model leaves out some per-row work, so
    it is scaled up to the worst case seen); a unit that trains nothing (a deployment of
    trained policies) at its recorded seconds."""
    factor = max(c["fast_seconds"] / c["model_on_fast_counts_seconds"] for c in calibration)
    measured = {c["unit"]: c["fast_seconds"] for c in calibration}
    table = units_table.copy()
    projected = []
    for i, u in table.iterrows():
        if u.method != METHOD:
            continue
        arts = [(s, counts(torch.load(pt, weights_only=True))) for s, pt in members_of[u.unit]]
        if any(c is None for _, c in arts):
            continue
        modelled = sum(model.seconds(s, *c) for s, c in arts)
        sec = measured.get(u.unit, modelled * factor)
        projected.append(dict(unit=u.unit, experiment=u.experiment, settings=u.settings, eager_seconds=float(u.seconds),
                              modelled_seconds=modelled, projected_fast_seconds=sec, measured=u.unit in measured))
        table.at[i, "seconds"] = sec
    table = table.sort_values("seconds", ascending=False, ignore_index=True)
    rep = S.report(table)
    before = S.report(units_table)
    l4v_before = float(units_table[units_table.method == METHOD].seconds.sum())
    kept = float(units_table[(units_table.method == METHOD) & ~units_table.unit.isin([p["unit"] for p in projected])]
                 .seconds.sum())          # units that train nothing, at their recorded seconds
    l4v_after = sum(p["projected_fast_seconds"] for p in projected) + kept
    out = dict(model_scale=factor, core_hours=rep["core_hours"], critical_path=rep["critical_path"],
               critical_path_seconds=rep["critical_path_seconds"],
               simulated={str(w): s["lpt_seconds"] for w, s in rep["simulated"].items()},
               recorded=dict(core_hours=before["core_hours"], critical_path_seconds=before["critical_path_seconds"],
                             critical_path=before["critical_path"],
                             simulated={str(w): s["lpt_seconds"] for w, s in before["simulated"].items()}),
               method_core_hours_recorded=l4v_before / 3600, method_core_hours_projected=l4v_after / 3600,
               by_method_core_hours={m: float(v) / 3600 for m, v in table.groupby("method").seconds.sum().items()},
               units=sorted(projected, key=lambda p: -p["eager_seconds"]))
    print(f"projection: {METHOD} {out['method_core_hours_recorded']:.1f} -> {out['method_core_hours_projected']:.2f} "
          f"core-hours; profile {before['core_hours']:.1f} -> {rep['core_hours']:.1f} core-hours; critical path "
          f"{before['critical_path_seconds'] / 3600:.2f} -> {rep['critical_path_seconds'] / 3600:.2f} h "
          f"({rep['critical_path']['method']} {rep['critical_path']['experiment']}); simulated "
          + ", ".join(f"{w}: {s / 3600:.1f} h" for w, s in out["simulated"].items()), flush=True)
    return out


units_table = None


def main(argv=None) -> int:
    global units_table
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one calibration unit, one repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_l4v_paper.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    repeats = 1 if args.quick else args.repeats
    t0, load_before, probe = time.perf_counter(), list(os.getloadavg()), provenance.speed_probe()
    units_table = S.units()
    entries = E._manifest.entries(ROOT / "data", "paper")
    specs = _specs()
    kinds = {(s.world.num_users, _alloc(s.options), not s.world.deterministic_channel)
             for e in entries.values() if e["method"] == METHOD for s in [specs[e["key"]]]}
    slot = {k: slot_cost(*k, repeats) for k in sorted(kinds)}
    update = {(N, d): update_costs(N, d, repeats) for N in sorted({k[0] for k in kinds}) for d in (False, True)}
    for k, v in slot.items():
        print(f"slot cost N={k[0]} {k[1]:7} {'stochastic' if k[2] else 'deterministic'}: {1e6 * v:.2f} us", flush=True)
    for k, v in update.items():
        print(f"update cost N={k[0]} {'with a training draw' if k[1] else 'no draw'}: {1e6 * v[0]:.0f} us per update, "
              f"{1e6 * v[1]:.0f} us per scenario, solve {v[2]:.2f} s beyond its updates", flush=True)
    model = Model(slot, update)
    members_of = unit_members(entries, specs)
    calibration = calibrate(QUICK_CALIBRATION if args.quick else CALIBRATION, model, members_of)
    projection = project(model, members_of, calibration)
    kind = lambda k: f"N={k[0]} {k[1]} {'stochastic' if k[2] else 'deterministic'}"  # noqa: E731
    payload = dict(method=METHOD, quick=args.quick, slot_seconds={kind(k): v for k, v in slot.items()},
                   update_seconds={f"N={k[0]} {'draw' if k[1] else 'no draw'}":
                                   dict(zip(("per_update", "per_scenario", "solve_fixed"), v))
                                   for k, v in update.items()},
                   calibration=calibration, projection=projection, speed_probe_before=probe,
                   speed_probe_after=provenance.speed_probe(), **provenance.benchmark_record(load_before, t0))
    print(f"wrote {write_json(args.out, payload)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
