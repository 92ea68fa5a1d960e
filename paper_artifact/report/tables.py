"""The result tables of the README and ``docs/``, generated from the result tables of this code.

    python -m paper_artifact.report [--profile paper]

Each table replaces the text between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->`` in
the file ``BLOCKS`` names (``default`` in ``README.md``, ``sweeps`` and ``compute`` in
``docs/results.md``, ``budget`` and ``overhead`` in ``docs/performance.md``, ``schedule`` and ``pages`` in ``README.md``), so no
number in them is typed by hand: the default-layout comparison and the four sweep tables
come from the finished shards, the compute table from what ``tab_compute`` recorded, the
budget table from ``benchmarks/results/sweep_budget.json``, the schedule from
``benchmarks/results/schedule.json`` (``benchmarks/schedule.py``: the manifest's recorded wall
times) and ``benchmarks/results/bench_schedule.json``, each page's cost from
papermill's record of its last render and the manifest.  ``run_all.sh --profile paper`` calls it after
rendering; ``tests/test_claims.py`` checks that the committed files are current.
"""
from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import pandas as pd

from paper_artifact.areas.tab_compute import compute as cp
from paper_artifact.runs import experiments as ex
from paper_artifact import methods as _methods
from paper_artifact.areas.sweeps import results as sweeps
from paper_artifact.files import ROOT, atomic_write, data_folder, sha256_file
from paper_artifact.world.model import WorldConfig

__all__ = ["BLOCKS", "fast_projection", "targets_table", "revisions_table", "floor_summary", "ga_phases",
           "markdown", "default_table", "sweep_tables", "compute_table", "budget_table", "overhead_table", "schedule_summary",
           "pages_table", "input_problems", "blocks", "update", "files", "write_all"]



def _label(method: str) -> str:
    """A method's display label, from the registry (a name it does not hold as it is)."""
    return _methods.attribute("label").get(method, method)

SWEEP_TITLES = {"sweep_area": ("L", "Service-area side L (Fig. area/noise a, b)"),
                "sweep_noise": ("sigma^2", "Noise power sigma^2 (Fig. area/noise c, d)"),
                "sweep_density": ("K", "Users K (Fig. density/gain a, b)"),
                "sweep_gain": ("eta", "Unit-distance gain eta (Fig. density/gain c, d)")}
# the benchmarks' result files, which the tables read beside the shards
RESULTS = ROOT / "benchmarks" / "results"
# each generated block and the file (relative to the repository) it lives in
BLOCKS = {"default": "README.md", "sweeps": "docs/results.md", "compute": "docs/results.md",
          "budget": "docs/performance.md", "overhead": "docs/performance.md", "schedule": "README.md", "pages": "README.md",
          "targets": "README.md", "revisions": "README.md",
          "floor_summary": "README.md", "ga": "docs/performance.md"}


def markdown(rows: list[list], header: list) -> str:
    """A GitHub-markdown table of ``rows`` under ``header``, every cell as the text given (a
    ``|`` inside a cell escaped, so it stays one cell)."""
    cells = [[str(x).replace("|", "\\|").replace("\n", " ") for x in r] for r in rows]
    head = [str(h).replace("|", "\\|") for h in header]
    return pd.DataFrame(cells, columns=head).to_markdown(index=False, tablefmt="github", disable_numparse=True)


def _g(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:g}"


def default_table(profile: str = "paper", data_root=None) -> str:
    """Every method on the default layouts: median (IQR), success, and the released medians
    of the default setting (the paper released it once per sweep: four separate runs)."""
    table = ex.run("baselines_default", profile, data_root=data_root, compute=False, progress=False)
    if not len(table):
        return "_No finished shard of `baselines_default` yet._"
    # one setting: a constant key (the base world's param/value are empty, and groupby drops NaN)
    s = sweeps.summarize(table.assign(param="base", value=0.0)).set_index("method")
    released = sweeps.released_summary()
    rel = {}
    if released is not None:
        base = WorldConfig()
        at_default = released[[v == getattr(base, p) for p, v in zip(released.param, released.value)]]
        order = {sweeps.SWEEP_PARAM[n]: i for i, n in enumerate(ex.SWEEPS)}
        at_default = at_default.assign(order=at_default.param.map(order)).sort_values("order")
        rel = at_default.groupby("method", sort=False).completion_median.agg(list).to_dict()
    rows, paper = [], _methods.names("paper")
    for m in [m for m in _methods.names() if m in s.index]:
        r = s.loc[m]
        runs = rel.get(m)
        rows.append([_label(m), f"{_g(r.completion_median)} ({_g(r.completion_q25)}-{_g(r.completion_q75)})",
                     f"{round(r.success * r.n)}/{r.n}",
                     " / ".join(_g(v) for v in runs) if runs else
                     ("(not released)" if m in paper else "(not in the paper)")])
    return markdown(rows, ["method", "median (IQR)", "success",
                           "released medians of the default setting (its area / noise / density / gain sweep runs)"])


def sweep_tables(profile: str = "paper", data_root=None) -> str:
    """One table per sweep: median completion per method and value ('-': no shard yet),
    the certified lower bound, and L4V's reduction against the strongest paper comparator."""
    out = []
    for name, (symbol, title) in SWEEP_TITLES.items():
        exp = ex.get_experiment(name)
        table = ex.run(exp, profile, data_root=data_root, compute=False, progress=False)
        out.append(f"{title}:\n")
        if not len(table):
            out.append("_No finished shard yet._\n")
            continue
        s = sweeps.summarize(table)
        piv = sweeps.pivot(s)
        values = list(exp.values)
        rows = [[_label(m)] + [_g(piv.at[v, m]) if m in piv and v in piv.index else "-" for v in values]
                for m in _methods.names()]
        lb = s.drop_duplicates("value").set_index("value").lower_bound_median
        rows.append(["certified lower bound"] + [_g(lb.get(v)) for v in values])
        red = sweeps.reduction(s).set_index("value")
        rows.append(["L4V vs strongest paper comparator"] +
                     [f"{red.at[v, 'reduction_pct']:+.0f} % ({_label(red.at[v, 'strongest'])})"
                      if v in red.index and not math.isnan(red.at[v, "reduction_pct"]) else "-" for v in values])
        out.append(markdown(rows, [symbol] + [_g(v) for v in values]) + "\n")
    return "\n".join(out).rstrip()


def compute_table(profile: str = "paper", data_root=None) -> str:
    """The compute table from the shards (solve times) and the execution record (timings),
    as the claims T1-T4 read it."""
    from paper_artifact.claims.records import read_record
    rec = read_record("execution", profile, data_root)
    if rec is None:
        return "_`tab_compute` has not timed this profile's execution yet._"
    rows = [ex.run(n, profile, data_root=data_root, compute=False, progress=False)
            for n in ("baselines_default", "compute_single")]
    t = cp.formatted(cp.compute_table(*rows, pd.DataFrame(rec["values"]["execution"])))
    t["method"] = t.method.map(_label)
    body = markdown(t.values.tolist(), list(t.columns))
    # Two machines can be behind one table: solve times are the shards' (computed once,
    # committed), execution times the record's (re-measured by whoever renders tab_compute).
    solved_on = sorted({m for r in rows if len(r) for m in r.machine})
    return (f"{body}\n\nsolve columns: from the shards' rows, computed on {', '.join(solved_on) or '-'}; "
            f"execution columns: `data/{profile}/records/execution.json`, timed on {rec['machine']}, torch {rec['torch']}, "
            f"{rec['torch_threads']} thread(s); recorded {rec['recorded_utc']} at commit {rec['git_commit'][:12]}")


def budget_table(path=None) -> str:
    """Each method's share of the broad sweep's budget (``benchmarks/sweep_budget.py``)."""
    path = Path(path) if path is not None else RESULTS / "sweep_budget.json"
    if not path.exists():
        return "_`benchmarks/sweep_budget.py` has not been run yet._"
    rec = json.loads(path.read_text())
    budget_s = rec["budget_hours"] * 3600 * rec["cores"]
    rows = [[_label(r["method"]), r["finished"], r.get("grouped", 0), f"{r['measured_s']:.0f}",
             f"{r['mean_per_setting_s']:.0f}", f"{r['estimated_sweep_s'] / 3600:.2f}",
             f"{r['share_of_budget']:.0%}"] for r in rec["rows"]]
    total = rec["total_one_core_s"]
    rows.append(["all", "", "", "", "", f"{total / 3600:.1f}", f"{total / budget_s:.0%}"])
    body = markdown(rows, ["method", f"settings finished (of {rec['rows'][0]['settings']})",
                           "of them trained in a group", "measured (s)", "mean per setting (s)",
                           "whole sweep, one core (h)",
                           f"share of a {rec['budget_hours']:g}-hour, {rec['cores']}-core budget"])
    # The verdict is derived here so the prose never carries a copied total that goes stale.
    slow = sorted(rec["rows"], key=lambda r: r["estimated_sweep_s"])[-2:]
    slow_s = sum(r["estimated_sweep_s"] for r in slow)
    extrapolated = [_label(r["method"]) for r in rec["rows"] if r["estimate"] != "measured"]
    return (f"{body}\n\nWhole sweep: {total / 3600:.1f} core-hours, {total / rec['cores'] / 3600:.1f} h on "
            f"{rec['cores']} cores, against the {rec['budget_hours']:g}-hour target: "
            f"**{'met' if total <= budget_s else 'not met'}**. "
            f"{' and '.join(_label(r['method']) for r in reversed(slow))}, the two slowest, take "
            f"{slow_s / 3600:.1f} core-hours ({slow_s / total:.0%}). "
            + (f"Extrapolated from finished settings: {', '.join(extrapolated)}." if extrapolated
               else "Every setting of every method is measured."))


OVERHEAD_LABELS = {"dqn": "DQN", "ddpg": "DDPG", "l4v_mission": "L4V, one mission"}


def _span(rows: list[dict], key: str, fmt: str) -> str:
    """``min-max`` of ``key`` over ``rows``, each formatted with ``fmt``."""
    values = [r[key] for r in rows]
    return f"{min(values):{fmt}}-{max(values):{fmt}}"


def overhead_table(path=None) -> str:
    """Where the time goes beyond the floor (``benchmarks/bench_overhead.py``): the steady slot
    against its floor, its dispatched ops, and the lockstep-group model of DQN and DDPG."""
    path = Path(path) if path is not None else RESULTS / "bench_overhead.json"
    if not path.exists():
        return "_`benchmarks/bench_overhead.py` has not been run yet._"
    rec = json.loads(path.read_text())
    rows = [[OVERHEAD_LABELS[r["method"]], r["batch"], f"{r['mean_batch']:.1f}", r["unit"],
             f"{r['steady_ms_per_unit']:.3f}", f"{r['floor_ms_per_unit']:.3f}", f"{r['steady_floor_ratio']:.2f}",
             f"{r['ops_per_slot']:.0f}", f"{r['excess_us_per_op']:.1f}", f"{r['small_op_dispatch_us']:.1f}",
             f"{r['ops_per_slot_within_1_5x']:.0f}"] for r in rec["results"]]
    body = markdown(rows, ["method", "batch", "mean active", "unit", "steady ms per unit", "floor ms per unit",
                           "steady / floor", "ops per slot", "us per op beyond the floor", "one small op (us)",
                           "ops per slot that 1.5x the floor allows"])
    lines = []
    for m, g in rec.get("group_models", {}).items():
        big = [x for x in g["groups"] if x["agents"] > 10]
        ten = [x for x in g["groups"] if x["agents"] == 10]
        one = {x["num_users"]: x for x in g["one_group_per_observation_size"]}
        pts = "; ".join(f"{x['steady_slot_ms']:.2f} ms at {x['mean_active_agents']:.0f} active agents "
                        f"({x['steady_slot_ms'] / x['mean_active_agents'] / x['floor_ms_per_agent_update']:.2f}x)"
                        for x in g["measured"])
        lines.append(
            f"* **{OVERHEAD_LABELS[m]}**: one steady lockstep slot takes {pts}. Applied to the "
            f"{len(g['groups'])} committed lockstep groups at their mean active agents: "
            f"**{g['model_floor_ratio']:.2f}x** the floor in all; "
            + (f"the groups of {'-'.join(str(n) for n in sorted({min(x['agents'] for x in big), max(x['agents'] for x in big)}))} agents "
               f"(mean active {_span(big, 'mean_active_agents', '.1f')}) {_span(big, 'model_floor_ratio', '.2f')}x; "
               if big else "")
            + (f"the 10-agent shards (mean active {_span(ten, 'mean_active_agents', '.1f')}) "
               f"{_span(ten, 'model_floor_ratio', '.2f')}x. " if ten else "")
            + (f"Every K = 4 shard in one group ({one[4]['agents']} agents, mean active "
               f"{one[4]['mean_active_agents']:.1f}): **{one[4]['model_floor_ratio']:.2f}x**, a group that would run "
               f"{one[4]['model_seconds'] / 3600:.1f} h on one core." if 4 in one else ""))
    again = rec.get("group_models_reanalysed")
    return (f"{body}\n\n" + "\n".join(lines) + f"\n\n{rec['machine']}, torch {rec['torch']}, 1 thread, load average "
            f"{rec['load_average_before'][0]:.1f} -> {rec['load_average_after'][0]:.1f}, commit {rec['git_commit'][:12]}, "
            f"{rec['recorded_utc']}"
            + (f"; the group models recomputed from these measurements and the committed shards at commit "
               f"{again['git_commit'][:12]}, {again['recorded_utc']}" if again else ""))


# the runners that are not methods of the registry (Fig. 6's fleet and zero-shot policy)
UNIT_LABELS = {"l4v_fleet": "L4V fleet", "l4v_zeroshot": "L4V zero-shot"}


def _unit_label(method: str) -> str:
    """A unit of work's method as the schedule names it (a structural variant by its short name)."""
    return UNIT_LABELS.get(method, _label(method))


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h"


SCHEDULE = RESULTS / "schedule.json"


def schedule_summary(profile: str = "paper", path=None, cluster_path=None) -> str:
    """The cost of the committed shards beyond one machine, from ``benchmarks/schedule.py``'s
    record (core-hours, critical path, units over 30 minutes, the simulated wall time on
    2/16/64 workers, what is not computed yet and its projection), and the real
    ``LocalCluster`` measurement of ``benchmarks/bench_schedule.py`` against its simulation."""
    path = Path(path) if path is not None else SCHEDULE
    if not path.exists():
        return "_`benchmarks/schedule.py` has not been run yet._"
    rep = json.loads(path.read_text())
    if rep.get("profile") != profile:
        return f"_`{path.name}` is of the {rep.get('profile')} profile, not {profile}._"
    if not rep["units"]:
        return f"_No finished shard of the {profile} profile yet._"
    crit, sims = rep["critical_path"], rep["simulated"]
    long = pd.DataFrame(rep["longer_than_split"])
    by_method = ", ".join(f"{_unit_label(m)} {n}" for m, n in long.method.value_counts().items()) if len(long) else ""
    decided = [w for w, s in sims.items() if math.isclose(s["lpt_seconds"], rep["critical_path_seconds"])]
    missing = rep["unmeasured_shards"]
    text = (f"The committed {profile}-profile shards (`python benchmarks/schedule.py --profile {profile}`, "
            f"from the manifest's recorded wall times; {rep['recorded_utc']}): {rep['shards']} shards in "
            f"{rep['units']} units of work "
            f"(a DQN/DDPG group, or L4V blocks trained as one batch, is one unit), "
            f"**{rep['core_hours']:.1f} core-hours**. The critical path is the longest unit, {_unit_label(crit['method'])} "
            f"of `{crit['experiment']}` ({crit['settings']}), **{_hours(rep['critical_path_seconds'])}**; "
            f"{len(long)} units exceed {rep['split_seconds'] / 60:.0f} minutes on one core"
            + (f" ({by_method})" if by_method else "") + ". A greedy longest-first schedule of these measured "
            "times (a simulation, not a run) gives "
            + ", ".join(f"**{_hours(s['lpt_seconds'])} on {w} cores**" for w, s in sims.items())
            + (f"; from {decided[0]} workers on, the critical path alone decides" if decided else "") + ". "
            + ("`run_all.sh --workers N` (or `--scheduler`) submits every page's units at once "
               "(`experiments.run_many`; an experiment another needs goes first); computing one experiment at a "
               "time, each waiting for its own longest unit, would take "
               + ", ".join(f"{_hours(s['one_experiment_at_a_time_seconds'])} on {w} workers" for w, s in sims.items())
               + ". "
               if all("one_experiment_at_a_time_seconds" in s for s in sims.values()) else "")
            + (f"{sum(missing.values())} shards of the {profile} profile are not computed yet ("
               + ", ".join(f"{e} {n}" for e, n in missing.items()) + "): their time is in none of these numbers. "
               + _projection(rep) if missing else f"Every shard of the {profile} profile is computed."))
    text += fast_projection()
    path = Path(cluster_path) if cluster_path is not None else RESULTS / "bench_schedule.json"
    if not path.exists():
        return text + "\n\n_`benchmarks/bench_schedule.py` has not been run yet._"
    rec = json.loads(path.read_text())
    sim = rec["simulated"]["given_order_seconds"]
    slowed = sim * rec["shard_slowdown_in_parallel"]
    return (text + f"\n\nA real {rec['workers']}-worker `LocalCluster` on {rec['units']} {rec['profile']} shards of "
            f"`{rec['experiment']}` (`benchmarks/bench_schedule.py`) took **{rec['parallel_wall_seconds']:.1f} s** "
            f"against {sim:.1f} s simulated from the same shards' serial times ({rec['serial_wall_seconds']:.1f} s "
            f"serial). Inside the cluster each shard ran {rec['shard_slowdown_in_parallel']:.2f}x slower than alone "
            f"(the processes share this machine's cores and memory bandwidth), which accounts for {slowed:.1f} s; "
            f"the rest is the cluster's start-up. The simulation assumes independent cores: on real cluster nodes "
            f"it predicts the wall time, here it is a lower bound. {rec['machine']}, load average "
            f"{rec['load_average_before'][0]:.1f} -> {rec['load_average_after'][0]:.1f}, commit "
            f"{rec['git_commit'][:12]}, {rec['recorded_utc']}")


def _met(value: float, target: float) -> str:
    return "met" if value <= target else "**not met**"


def targets_table(root=None) -> str:
    """The performance targets, each beside what is measured on the default path (the committed
    shards), what the measured speed-ups give, and why a target is missed and what it would
    take: from ``bench_floor.json``, ``bench_l4v_fast.json``, ``bench_overhead.json`` and
    ``projection.json`` (``benchmarks/projection.py``), nothing restated by hand."""
    res = Path(root) / "benchmarks" / "results" if root is not None else RESULTS
    try:
        floor = {r["method"]: r for r in json.loads((res / "bench_floor.json").read_text())["rows"]}
        fast = json.loads((res / "bench_l4v_fast.json").read_text())
        overhead = json.loads((res / "bench_overhead.json").read_text())
        moved = len(json.loads((res / "bench_l4v_regenerate.json").read_text())["moved"])
        proj = json.loads((res / "projection.json").read_text())
    except FileNotFoundError as err:
        return f"_{Path(err.filename).name} is missing: run benchmarks/{Path(err.filename).stem}.py._"
    steps = {st["step"]: st for st in proj["steps"]}
    done, ga, l4v, split = (steps[k] for k in ("committed", "GA exact", "L4V fast path", "groups split"))
    by = done["core_hours_by_method"]
    job = {j["path"]: j for j in fast["job"]}
    mission = fast["mission"]
    t = proj["targets"]
    over = overhead["group_models"]
    grouped = {m: [g for g in over[m]["groups"] if g["agents"] > 10] for m in ("dqn", "ddpg")}   # not the 10-agent shards
    # ops per slot at the runner's group of 40 agents (DQN, DDPG) and of the L4V mission
    ops = {r["method"]: r["ops_per_slot"] for r in overhead["results"] if r["batch"] in (1, 40)}
    k4 = {m: next(x for x in over[m]["one_group_per_observation_size"] if x["num_users"] == 4) for m in ("dqn", "ddpg")}
    # the largest saving of a merge of two committed groups that is no longer than the critical path
    merge = {m: max([(sum(p["as_run_seconds"]) - p["merged_projected_seconds"]) / 3600 for p in over[m]["merged_pairs"]
                     if p["merged_projected_seconds"] <= 3600 * done["longest_unit_hours"]] or [0.0])
             for m in ("dqn", "ddpg")}
    longest = split["longest_unit"]
    cfg = _methods.get(longest["method"]).config()
    cap = (getattr(cfg, "max_episodes", 0), getattr(cfg, "max_slots", 0))
    alone = next((x for g in over.get(longest["method"], {}).get("groups", []) for x in g["members"]
                  if x["shard"] == longest["unit"]), None)
    fast_row = floor["l4v-fast"]["floor_ratio"]
    rows = [
        [f"L4V training within {t['l4v_floor_ratio']:g}x of its floor",
         f"{floor['l4v']['floor_ratio']:.0f}x: {_met(floor['l4v']['floor_ratio'], t['l4v_floor_ratio'])}",
         f"fast path {fast_row:.2f}x: {_met(fast_row, t['l4v_floor_ratio'])} (opt-in)",
         "dispatch: every op of a lockstep slot costs microseconds whatever the batch; the fast path is another "
         f"sample of every L4V shard, so it stays opt-in (all of them regenerated: {moved} claims change a value)"],
        [f"one default mission <= {t['mission_ms']:g} ms",
         f"{mission['eager_median_ms']:.1f} ms: {_met(mission['eager_median_ms'], t['mission_ms'])}",
         f"fast path {mission['fast_median_ms']:.2f} ms: {_met(mission['fast_median_ms'], t['mission_ms'])} (opt-in)",
         f"{ops['l4v_mission']:.0f} dispatched ops per slot, at microseconds each, for little arithmetic"],
        [f"200 scenarios x 2000 updates <= {t['job_seconds']:g} s",
         f"{job['eager']['seconds']:.0f} s: {_met(job['eager']['seconds'], t['job_seconds'])}",
         f"fast path {job['fast']['seconds']:.0f} s: {_met(job['fast']['seconds'], t['job_seconds'])} (opt-in)",
         "each rollout lasts as long as its slowest scenario; cutting it there changes the rounding"],
        *[[f"{_label(m)} within {t[m + '_floor_ratio']:g}x of its floor",
           f"{over[m]['model_floor_ratio']:.2f}x in the committed groups (the overhead model), "
           f"{floor[m]['floor_ratio']:.2f}x as benchmarked: {_met(over[m]['model_floor_ratio'], t[m + '_floor_ratio'])}",
           "-",
           f"about {ops[m]:.0f} ops per lockstep slot whatever the agents active, and few are active (agents stop at "
           f"different episodes: {_span(grouped[m], 'mean_active_agents', '.0f')} "
           f"on average in the committed groups of {_span(grouped[m], 'agents', 'd')} "
           f"agents). One group of every K = 4 shard would be {k4[m]['model_floor_ratio']:.2f}x, "
           f"a {k4[m]['model_seconds'] / 3600:.1f} h unit against the {t['longest_unit_hours']:g} h target; of two "
           f"committed groups merged across experiments, the best within the committed critical path saves "
           f"{merge[m]:.1f} core-hours (not built); a fused update rounds differently: every {_label(m)} shard "
           f"regenerated ({by[m]:.1f} core-hours)"] for m in ("dqn", "ddpg")],
        [f"A2C within {t['a2c_floor_ratio']:g}x of its floor",
         f"{floor['a2c']['floor_ratio']:.0f}x as benchmarked: {_met(floor['a2c']['floor_ratio'], t['a2c_floor_ratio'])}",
         "-",
         f"the update runs over episodes padded to {WorldConfig().horizon} slots (mean "
         f"{floor['a2c']['counts']['mean_episode_slots']:.0f}), so that a trial's bits do not depend "
         f"on its batch, and acting is one input per step; unpadded: every A2C shard regenerated ({by['a2c']:.1f} "
         "core-hours)"],
        [f"paper profile <= {t['core_hours']:g} core-hours",
         f"{done['core_hours']:.1f}: {_met(done['core_hours'], t['core_hours'])}",
         f"GA exact {ga['core_hours']:.1f}; with L4V's fast path {l4v['core_hours']:.1f}: "
         f"{_met(l4v['core_hours'], t['core_hours'])}",
         "beyond L4V: " + ", ".join(f"{_unit_label(m)} {v:.1f}" for m, v in l4v["core_hours_by_method"].items()
                                    if v >= 1.0) + " core-hours; splitting the long groups adds "
         f"{split['core_hours'] - l4v['core_hours']:.1f}"],
        [f"<= {t['wall_16_cores_hours']:g} h on 16 cores (simulated)",
         f"{done['wall_hours']['16']:.1f} h: {_met(done['wall_hours']['16'], t['wall_16_cores_hours'])}",
         f"GA exact {ga['wall_hours']['16']:.1f} h; with L4V's fast path {l4v['wall_hours']['16']:.1f} h; groups split "
         f"{split['wall_hours']['16']:.1f} h: {_met(min(l4v['wall_hours']['16'], split['wall_hours']['16']), t['wall_16_cores_hours'])}",
         f"16 cores take at least the core-hours / 16 and at least the longest unit: with L4V's fast path "
         f"{l4v['core_hours'] / 16:.1f} h and {l4v['longest_unit_hours']:.1f} h ({_unit_label(l4v['longest_unit']['method'])} "
         f"of `{l4v['longest_unit']['experiment']}`); splitting the groups shortens the longest unit but adds "
         f"core-hours. {t['wall_16_cores_hours']:g} h needs at most {16 * t['wall_16_cores_hours']:.0f} core-hours"],
        [f"no unit over {t['longest_unit_hours']:g} h", f"{done['units_over_split']} units, the longest "
         f"{done['longest_unit_hours']:.1f} h: {_met(done['longest_unit_hours'], t['longest_unit_hours'])}",
         f"{l4v['units_over_split']} with L4V's fast path; groups split: {split['units_over_split']}, the longest "
         f"{split['longest_unit_hours']:.1f} h: {_met(split['longest_unit_hours'], t['longest_unit_hours'])}",
         f"{_unit_label(longest['method'])} of `{longest['experiment']}` ({longest['settings']}), one shard alone: "
         + (f"{alone['lockstep_slots'] / 1e6:.1f} M lockstep slots"
            + (f", every one of its {cap[0]} episodes run to the {cap[1]}-slot cap by some agent"
               if alone["lockstep_slots"] == cap[0] * cap[1] else "")
            + f" ({alone['agent_slots'] / alone['lockstep_slots']:.1f} of its agents active on average); "
            if alone else "")
         + "its trials would have to be split (each part as long as its slowest agent, more core-hours) or its "
         "slot made faster"],
    ]
    body = markdown(rows, ["target", "default path, as committed", "with the measured speed-ups (a projection)",
                           "why, and what it would take"])
    inputs = "; ".join(f"`{k}` of {v['git_commit'][:12]}, {v['recorded_utc']}" for k, v in proj["inputs"].items())
    gs = proj["ga_speedup"]
    return (f"{body}\n\nProjection steps (`python benchmarks/projection.py`, cumulative; nothing recomputed): GA's exact "
            f"speed-ups, measured x{gs['artifact']['speedup']:.2f} on the world model's channel and "
            f"x{gs['released']['speedup']:.2f} on the released one (applied to every GA arm that turns a released "
            f"switch on) against {gs['artifact']['baseline'][:12]}, the revision before them "
            f"(`benchmarks/bench_revisions.py`, bit-identical); L4V's fast path at its projected unit seconds; "
            f"DQN/DDPG groups over {proj['split_seconds'] / 3600:.0f} h split into shards by the overhead model. "
            f"Inputs: {inputs}. {proj['machine']}, commit {proj['git_commit'][:12]}, {proj['recorded_utc']}.")


def ga_phases(path=None) -> str:
    """``benchmarks/bench_ga.py``'s record: a GA generation's phases per channel, and each reduction
    the exact speed-ups replaced against its replacement."""
    path = Path(path) if path is not None else RESULTS / "bench_ga.json"
    if not path.exists():
        return "_`benchmarks/bench_ga.py` has not been run yet._"
    rec = json.loads(path.read_text())
    names = list(next(iter(rec["channels"].values()))["phases_ms"])
    rows = [[name, f"{c['ms_per_generation']:.1f}"] + [f"{c['phases_ms'][k]:.1f} ({c['shares'][k]:.0%})" for k in names]
            for name, c in rec["channels"].items()]
    phases = markdown(rows, ["channel", "ms per generation"] + [f"{k} ms" for k in names])
    red = markdown([[r["what"], f"{r['reduction_us']:.0f}", f"{r['replacement_us']:.0f}", f"x{r['ratio']:.1f}"]
                    for r in rec["reductions"]], ["what", "reduction us", "replacement us", "ratio"])
    return (f"{phases}\n\n{red}\n\n{rec['trials']} trials, {rec['generations']} generations; {rec['machine']}, "
            f"1 thread, load average {rec['load_average_before'][0]:.1f} -> {rec['load_average_after'][0]:.1f}, "
            f"commit {rec['git_commit'][:12]}, {rec['recorded_utc']}")


def floor_summary(path=None) -> str:
    """The README's floor table: ``benchmarks/bench_floor.py``'s record, one row per method."""
    path = Path(path) if path is not None else RESULTS / "bench_floor.json"
    if not path.exists():
        return "_`benchmarks/bench_floor.py` has not been run yet._"
    rec = json.loads(path.read_text())
    f = lambda x, fmt: "-" if x is None else f"{x:{fmt}}"  # noqa: E731
    rows = [["L4V, fast path (opt-in `--fast`)" if r["method"] == "l4v-fast" else _label(r["method"]),
             f(r["floor_seconds"], ".1f"), f(r["achieved_seconds"], ".1f"), f(r["floor_ratio"], ".2f"),
             "- (no fast shard committed)" if r["method"] == "l4v-fast" else f(r["committed_floor_ratio"], ".2f")]
            for r in rec["rows"]]
    body = markdown(rows, ["method", "floor s", "achieved s", "floor_ratio", "committed shard s / floor"])
    return (f"{body}\n\n{rec['machine']}, load average {rec['load_average_before'][0]:.1f} -> "
            f"{rec['load_average_after'][0]:.1f}, commit {rec['git_commit'][:12]}, {rec['recorded_utc']}")


def revisions_table(path=None) -> str:
    """``benchmarks/bench_revisions.py``'s comparisons (a method on this tree against an earlier
    revision, alternately, with the digests of their results), as lines of a README list item."""
    path = Path(path) if path is not None else RESULTS / "bench_revisions.json"
    if not path.exists():
        return "  _`benchmarks/bench_revisions.py` has not been run yet._"
    rows = []
    for e in json.loads(path.read_text())["entries"]:
        what = ", ".join(f"{k}={v}" for k, v in {**e["options"], **e["world"]}.items()) or "defaults"
        rows.append([_label(e["method"]), what, e["trials"], ", ".join(f"{k} {v}" for k, v in e["budget"].items()),
                     e["baseline"][:12], f"{e['median_seconds']['baseline']:.1f}",
                     f"{e['median_seconds']['this tree']:.1f}", f"x{e['speedup']:.2f}",
                     "yes" if e["bit_identical"] else "**no**",
                     f"{e['git_commit'][:12]}{' (uncommitted changes)' if e['git_commit'].endswith('-dirty') else ''}, "
                     f"{e['machine']}"])
    body = markdown(rows, ["method", "options, world", "trials", "budget", "baseline", "baseline s", "now s",
                           "speed-up", "same bits", "measured at"])
    return "\n".join("  " + line for line in body.splitlines())


def fast_projection(path=None) -> str:
    """The paragraph on what a method's opt-in fast path would change (``benchmarks/
    bench_l4v_paper.py``'s record: every unit of the method projected from measured unit costs
    and its own counts, a few recomputed), labelled a projection; "" without the record."""
    path = Path(path) if path is not None else RESULTS / "bench_l4v_paper.json"
    if not path.exists():
        return ""
    rec = json.loads(path.read_text())
    p, cal = rec["projection"], rec["calibration"]
    label = _label(rec["method"])
    crit = p["critical_path"]
    speed = [c["speedup_vs_recorded"] for c in cal]
    ratio = [c["fast_seconds"] / c["model_on_fast_counts_seconds"] for c in cal]
    return (f"\n\n**A projection, not a measurement: {label}'s opt-in fast path** (`--fast`; no shard of it is "
            f"committed, and every number above is the committed path's). From its measured unit costs times each "
            f"{label} unit's own scenario-slots and scenario-updates (counted from its committed training history; "
            f"`benchmarks/bench_l4v_paper.py`), {label}'s units would take **{p['method_core_hours_projected']:.1f} "
            f"core-hours** instead of the {p['method_core_hours_recorded']:.1f} recorded ({len(cal)} of them "
            f"recomputed with it at the paper budget, in {min(c['fast_seconds'] for c in cal):.0f}-"
            f"{max(c['fast_seconds'] for c in cal):.0f} s each, {min(speed):.0f}-{max(speed):.0f}x less than their "
            f"recorded times, which were taken on other days and loads; the model, {min(ratio):.1f}-{max(ratio):.1f}x "
            f"below their measured times, is scaled up by {max(ratio):.1f} for the others). With every other unit as "
            f"recorded, "
            f"the profile would be about **{p['core_hours']:.1f} core-hours**, its critical path "
            f"{_unit_label(crit['method'])} of `{crit['experiment']}` "
            f"({crit['settings']}), {_hours(p['critical_path_seconds'])}, simulated at "
            + ", ".join(f"{_hours(s)} on {w} cores" for w, s in p["simulated"].items())
            + f". {rec['machine']}, load average {rec['load_average_before'][0]:.1f} -> "
            f"{rec['load_average_after'][0]:.1f}, commit {rec['git_commit'][:12]}, {rec['recorded_utc']}.")


def _projection(rep: dict) -> str:
    """The sentence on the shards not computed yet, from a schedule record's ``projected``:
    their projected core-hours by basis and the whole profile's simulated wall time with them."""
    p = rep["projected"]
    text = ("Projected as the median seconds per trial of the committed shards nearest in spec, times their "
            "trials (`schedule.projected`; " + "; ".join(f"{r['shards']} from {r['basis']}, {r['core_hours']:.1f} "
                                                      f"core-hours" for r in p["by_basis"])
            + f"), they would add about {p['core_hours']:.1f} core-hours: the whole profile about "
            f"**{p['profile_core_hours']:.1f} core-hours**, simulated at "
            + ", ".join(f"{_hours(s)} on {w} cores" for w, s in p["simulated"].items())
            + ". These are projections, not measurements.")
    if any(r["basis"] == rep["plain_basis"] for r in p["by_basis"]):
        text += (f" Those from {rep['plain_basis']} are likely low: an option that makes the missions longer (a "
                 "harsher fitness channel, no early stop) makes every simulated rollout longer.")
    if p["without_basis"]:
        text += f" {p['without_basis']} shards have no committed shard of their method to project from."
    return text


def _page_shards(profile: str) -> dict:
    """``{page: [shard keys]}``: what the runner computes before each page (with what its
    experiments need first), a shard shared by several pages counted once, for the first."""
    from paper_artifact.runs import pages
    seen, out = set(), {}
    for name in pages.NOTEBOOKS:
        out[name] = []
        for exp in ex.with_needs(pages.experiments_of(name, profile)):
            for s in ex.shards(exp, profile):
                if s.key not in seen:
                    seen.add(s.key)
                    out[name].append(s.key)
    return out


def pages_table(profile: str = "paper", data_root=None, executed=None) -> str:
    """Per rendered page: its last render's execution time (papermill's own record in the
    executed notebook), and its share of recomputing the profile: the committed shards'
    recorded core-hours and how many of its shards are not computed yet."""
    from paper_artifact.runs import manifest
    executed = Path(executed) if executed is not None else ROOT / "notebooks" / "executed" / profile
    root = data_folder(data_root)
    wall = {e["key"]: float(e["wall_seconds"]) for e in manifest.entries(root, profile).values()}
    rows, total_h, total_missing, total_render = [], 0.0, 0, 0.0
    for name, keys in _page_shards(profile).items():
        nb = executed / f"{name}.ipynb"
        meta = json.loads(nb.read_text())["metadata"].get("papermill", {}) if nb.exists() else {}
        render = meta.get("duration")
        hours = sum(wall[k] for k in keys if k in wall) / 3600
        missing = sum(k not in wall for k in keys)
        total_h, total_missing, total_render = total_h + hours, total_missing + missing, total_render + (render or 0)
        rows.append([f"`{name}`", "-" if render is None else f"{render:.0f} s ({meta['end_time'][:10]})",
                     len(keys), f"{hours:.1f}", missing or "-"])
    rows.append(["all", f"{total_render:.0f} s", sum(r[2] for r in rows), f"{total_h:.1f}", total_missing or "-"])
    return (markdown(rows, ["page", "last render (execution, date)", "shards it computes first",
                            "their core-hours (committed, recorded)", "not computed yet"])
            + f"\n\nRender: papermill's execution time in `notebooks/executed/{profile}/NAME.ipynb` (kernel start and "
            "HTML export not included), on the machine as loaded that day. Core-hours: the committed shards' "
            "recorded wall times, one core each (`data/" + profile + "/manifest.csv`); a shard several pages read "
            "counts for the first.")


# what the tables read besides the shards: the benchmarks' result files and the execution record
BENCHMARKS = ("sweep_budget.json", "bench_overhead.json", "bench_schedule.json", "schedule.json", "projection.json",
              "bench_floor.json", "bench_l4v_fast.json", "bench_l4v_paper.json", "bench_l4v_regenerate.json",
              "bench_revisions.json", "bench_ga.json")
TABLE_EXPERIMENTS = ("baselines_default", *SWEEP_TITLES, "compute_single")


def input_problems(profile: str = "paper", data_root=None, root=None) -> list[str]:
    """One line per input of the tables that is missing, damaged or stale (empty: every
    table can be written from complete, current inputs).  A damaged shard raises
    ``manifest.ShardError`` (reading verifies it); a missing shard, an absent or unreadable
    benchmark file or record, a record rendered from other shards, or a page never rendered
    is a line here."""
    from paper_artifact.runs import manifest
    from paper_artifact.claims.registry import records
    root = Path(root) if root is not None else ROOT
    data_root = Path(data_root) if data_root is not None else root / "data"
    out = []
    if not (data_root / profile / "manifest.csv").exists():
        return [f"no data for the {profile} profile: {data_root / profile / 'manifest.csv'} does not exist "
                f"(compute it: ./run_all.sh --profile {profile})"]
    for name in TABLE_EXPERIMENTS:
        missing = ex.missing_shards(name, profile, data_root=data_root)
        if missing:
            out.append(f"{name}: {len(missing)} shard(s) not computed, e.g. "
                       f"{missing[0].path(data_root).relative_to(data_root)} (./run_all.sh --profile {profile})")
    records = {}
    for name in BENCHMARKS:
        path = root / "benchmarks" / "results" / name
        try:
            records[name] = json.loads(path.read_text())
        except FileNotFoundError:
            out.append(f"benchmarks/results/{name}: missing (run benchmarks/{name[:-5]}.py)")
        except (ValueError, UnicodeDecodeError) as err:
            out.append(f"benchmarks/results/{name}: not valid JSON ({' '.join(str(err).split())[:80]})")
    now = ex.inputs_digest(profile, data_root) if profile == "paper" else {}
    for name in ("schedule.json", "projection.json"):
        rec = records.get(name)
        if now and rec is not None and any(rec.get(k) != v for k, v in now.items()):
            out.append(f"benchmarks/results/{name}: made from other shards or experiments than these "
                       f"(run python benchmarks/{name[:-5]}.py)")
    proj = records.get("projection.json")
    for name, digest in (proj or {}).get("inputs_sha256", {}).items():
        path = root / "benchmarks" / "results" / name
        if path.exists() and sha256_file(path) != digest:
            out.append(f"benchmarks/results/projection.json: made from another {name} (run python "
                       "benchmarks/projection.py)")
    from paper_artifact.claims.records import read_record
    if read_record("execution", profile, data_root) is None:      # a damaged record raises
        out.append(f"data/{profile}/records/execution.json: missing (./run_all.sh --profile {profile} "
                   f"--only tab_compute)")
    executed = root / "notebooks" / "executed" / profile
    unrendered = [n for n in _page_shards(profile) if not (executed / f"{n}.ipynb").exists()]
    if unrendered:
        out.append(f"notebooks/executed/{profile}: {len(unrendered)} page(s) never rendered, e.g. "
                   f"{unrendered[0]} (./run_all.sh --profile {profile} --only {unrendered[0]})")
    return out


def blocks(profile: str = "paper", data_root=None) -> dict:
    return {"default": default_table(profile, data_root), "sweeps": sweep_tables(profile, data_root),
            "compute": compute_table(profile, data_root), "budget": budget_table(),
            "overhead": overhead_table(), "schedule": schedule_summary(profile), "targets": targets_table(),
            "revisions": revisions_table(), "floor_summary": floor_summary(),
            "ga": ga_phases(),
            "pages": pages_table(profile, data_root)}


def update(text: str, generated: dict) -> str:
    """``text`` with each ``<!-- NAME:start -->...<!-- NAME:end -->`` block replaced."""
    for name, body in generated.items():
        pattern = re.compile(rf"(<!-- {name}:start -->\n).*?(<!-- {name}:end -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"no <!-- {name}:start --> ... <!-- {name}:end --> block in the file")
        text = pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)
    return text


def write_readme(profile: str = "paper", readme=None, generated: dict | None = None, data_root=None) -> Path:
    """Replace every generated block in one file (``readme``; ``generated``: from
    ``blocks``, computed earlier; every shard they read is verified, so a damaged one
    writes nothing)."""
    readme = Path(readme) if readme is not None else ROOT / "README.md"
    new = update(readme.read_text(), generated if generated is not None else blocks(profile, data_root))
    atomic_write(readme, lambda tmp: Path(tmp).write_text(new))
    return readme


def files(profile: str = "paper", root=None, generated: dict | None = None) -> dict:
    """``{path: its text with every generated block current}`` for the files of ``BLOCKS``
    (``generated``: from ``blocks``, computed earlier)."""
    root = Path(root) if root is not None else ROOT
    generated = generated if generated is not None else blocks(profile)
    out = {}
    for name, rel in BLOCKS.items():
        path = root / rel
        try:
            out[path] = update(out.get(path) or path.read_text(), {name: generated[name]})
        except ValueError as err:
            raise ValueError(f"{rel}: {err}") from None
    return out


def write_all(profile: str = "paper", root=None, generated: dict | None = None) -> list[Path]:
    """Rewrite the generated blocks of ``README.md`` and ``docs/`` (all or nothing: every
    block is built, and every shard it reads verified, before any file is written)."""
    new = files(profile, root, generated)
    for path, text in new.items():
        atomic_write(path, lambda tmp, text=text: Path(tmp).write_text(text))
    return list(new)


def main(argv=None) -> int:
    from paper_artifact.runs.cli import Parser
    ap = Parser(prog="python -m paper_artifact.report")
    ap.add_argument("--profile", default="paper", choices=["paper"],
                    help="the README reports the paper profile only")
    args = ap.parse_args(argv)
    try:
        problems = input_problems(args.profile)
        if problems:                 # a table from missing or stale inputs would mislead: none is written
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise ValueError(f"nothing written: {problems[0]}{more}")
        paths = write_all(args.profile)
    except (ValueError, KeyError, OSError, RuntimeError) as err:
        # a damaged shard (manifest.ShardError), record or benchmark file: nothing written
        what = str(err) if isinstance(err, ValueError) else f"{type(err).__name__}: {err}"
        ap.exit(1, f"{ap.prog}: error: {' '.join(what.split())}\n")
    for path in paths:
        print(path.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
