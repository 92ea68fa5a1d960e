"""Execution timing for the compute table (claim T4: "Execution is the warmed median of
30 rollouts, scaled to the median mission length").

Three steps:

* ``executor`` rebuilds, from a shard's saved artifacts, the feedback policy a method
  executes (``obs -> {"speed", "heading"}``, for ``world.closed_loop_rollout``): learned
  networks from ``policy_state``, plans (ga, sca, tsp) as a replay of the stored executed
  controls, and MPC as a fresh controller (its execution *is* the online solve).
* ``time_execution`` times closed-loop rollouts of that policy on the world model.
* ``execution_table`` does this for every default-configuration shard that exists and
  puts it next to the shard's own (amortised) solve time.

Why the trained weights' values do not matter for the cost: every executor does the same
fixed-shape arithmetic whatever its numbers are (a dense ``baddbmm`` forward pass, an
argmax or inverse-CDF sample, a table look-up, or MPC's fixed 25 Adam steps on a 15-slot
window), with no branch on the values apart from two small ones (``InArea`` skips the
boundary cut when no move leaves the area; MPC stops solving a mission once it has
finished).  The weights are restored so that the timed rollout is the method's real
trajectory (which the tests check), not because the timing would change with them.
"""
from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import pandas as pd
import torch

from paper_artifact import methods as _methods
from paper_artifact.files import data_folder
from paper_artifact.world.model import Scenarios, WorldConfig, closed_loop_rollout, sample_scenarios

__all__ = ["executor", "time_execution", "execution_table", "repeats_of", "REPEATS", "recorded_execution", "paper_times",
           "compute_table", "formatted", "measure_claims"]


def executor(method: str, artifacts: dict, scenarios: Scenarios, world: WorldConfig, rows=None,
             *, budget: dict | None = None, seed: int = 0, first: int = 0):
    """The policy ``obs -> {"speed", "heading"}`` that ``method`` executes, rebuilt from a
    shard's ``artifacts`` for ``scenarios[rows]`` (``scenarios``: the shard's whole batch,
    row-aligned with the artifacts; ``rows=None``: all of them) by the method's own
    ``execute`` (its description in ``methods``).

    ``budget``: the shard's config overrides (its ``budget`` column; e.g. ``inner_steps``
    for MPC or ``num_headings``), applied to the method's default config.  ``seed`` and
    ``first``: the shard's, used by a method whose execution draws random numbers (A2C
    samples its actions from the per-scenario ``"evaluate"`` stream, as its scoring ran
    it).  Executors are stateful (slot counters, MPC's warm start, A2C's stream): build a
    fresh one for every rollout.
    """
    m = _methods.get(method)
    idx = None if rows is None else torch.as_tensor(rows, dtype=torch.long).reshape(-1)
    return m.execute(artifacts, scenarios, world, idx, budget=dict(budget or {}), seed=seed, first=first)


def time_execution(method: str, artifacts: dict, scenarios: Scenarios, world: WorldConfig, *,
                   slots: int, repeats: int = 30, rows=None, budget: dict | None = None,
                   seed: int = 0, first: int = 0) -> dict:
    """Median wall time of closed-loop rollouts of ``executor(...)`` for exactly ``slots``
    slots on ``scenarios[rows]``, after one untimed warm-up rollout.

    Each rollout gets a fresh executor, built outside the timed region (building it is
    loading, not execution).  The rollouts run with ``stop_when_done=False``: otherwise
    ``closed_loop_rollout`` ends as soon as every mission has succeeded, and a batch
    whose missions are shorter than ``slots`` would be timed for fewer slots.  A finished
    mission is frozen but still costs its policy call and world step (both run on the
    whole batch), so every timed slot is the full per-slot work; only MPC, by design,
    stops solving a finished mission.

    Scaling to the median mission length: the caller passes ``slots`` = that length, so
    the timed rollout *is* one median-length mission (no extrapolation from a per-slot
    figure).  Returns ``seconds`` (median per rollout of the whole batch),
    ``seconds_per_scenario`` (``seconds / B``), ``repeats``, ``slots``, ``batch`` and
    ``torch_threads``.
    """
    if isinstance(slots, bool) or not isinstance(slots, int) or slots < 1:
        raise ValueError(f"time_execution: slots must be a positive int, got {slots!r}")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"time_execution: repeats must be a positive int, got {repeats!r}")
    sub = scenarios if rows is None else scenarios[torch.as_tensor(rows, dtype=torch.long).reshape(-1)]
    run_world = world.replace(horizon=slots)

    def build():  # the executor acts under the shard's own world (e.g. A2C's stream block)
        return executor(method, artifacts, scenarios, world, rows, budget=budget, seed=seed, first=first)

    times = []
    with torch.no_grad():
        for k in range(repeats + 1):                     # k = 0: warm-up, not timed
            policy = build()
            t0 = time.perf_counter()
            closed_loop_rollout(policy, sub, run_world, stop_when_done=False)
            if k:
                times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    return {"seconds": med, "seconds_per_scenario": med / len(sub), "repeats": repeats,
            "slots": slots, "batch": len(sub), "torch_threads": torch.get_num_threads()}


# warmed rollouts per execution timing: the paper's 30, except the smoke profile's CI-time
# plumbing check and the quick profile's first look (T4 then says the protocol was not followed)
REPEATS = {"smoke": 3, "quick": 3}


def repeats_of(profile: str) -> int:
    """The execution timing's repeats for ``profile`` (``REPEATS``, else the paper's 30)."""
    return REPEATS.get(profile, 30)


def execution_table(profile: str = "paper", data_root=None, repeats: int = 30) -> pd.DataFrame:
    """The compute table: one row per method whose default-configuration shard
    (experiment ``baselines_default``) exists under ``data_root`` (missing ones are left
    out).  Columns: ``method``, ``median_slots`` (median mission length of the shard,
    rounded half up, at least 1), ``exec_single_seconds`` (scenario 0 alone),
    ``exec_batch_seconds_per_scenario`` (the whole batch, time / B), ``repeats``,
    ``solve_batch_seconds_per_scenario`` (the shard's amortised solve time: median
    ``train_seconds`` of trained methods, median ``exec_seconds`` of the online / planning
    methods, whose ``train_seconds`` is 0) and ``torch_threads``."""
    from paper_artifact.runs import experiments as ex

    data_root = data_folder(data_root)
    out = []
    # baselines_default has one shard (all trials) per method
    for s in ex.shards(ex.get_experiment("baselines_default"), profile):
        path = s.path(data_root)
        if ex._manifest.check(s, data_root) != "finished":   # a damaged shard raises
            continue
        table = ex._manifest.verified_table(s, data_root)
        artifacts = torch.load(path.with_suffix(".pt"), weights_only=True)
        scen = sample_scenarios(s.world, s.n, s.seed, first=s.first)
        slots = max(1, math.floor(float(table.completion_slots.median()) + 0.5))
        kw = dict(slots=slots, repeats=repeats, budget=s.budget, seed=s.seed, first=s.first)
        single = time_execution(s.method, artifacts, scen, s.world, rows=[0], **kw)
        batch = time_execution(s.method, artifacts, scen, s.world, **kw)
        solve = _solve(table).median()          # the same rule as the compute table
        out.append({"method": s.method, "median_slots": slots, "exec_single_seconds": single["seconds"],
                    "exec_batch_seconds_per_scenario": batch["seconds_per_scenario"], "repeats": repeats,
                    "solve_batch_seconds_per_scenario": float(solve),
                    "torch_threads": batch["torch_threads"]})
    cols = ["method", "median_slots", "exec_single_seconds", "exec_batch_seconds_per_scenario",
            "repeats", "solve_batch_seconds_per_scenario", "torch_threads"]
    return pd.DataFrame(out, columns=cols)


def recorded_execution(profile: str = "paper", data_root=None) -> tuple[pd.DataFrame, dict] | None:
    """The execution times of ``profile``'s committed benchmark record (``records.read_record``,
    as ``execution_table``'s columns that ``compute_table`` reads) and that record, or None.
    A ``--no-compute`` render shows these instead of timing again: a timing is a
    computation, and one taken on a busy machine would replace a careful one."""
    from paper_artifact.claims.records import read_record
    rec = read_record("execution", profile, data_root)
    if rec is None:
        return None
    execution = pd.DataFrame(rec["values"]["execution"])
    return execution[["method", "median_slots", "exec_single_seconds", "exec_batch_seconds_per_scenario"]], rec


def write_execution_record(execution: pd.DataFrame, profile: str, *, repeats: int, data_root=None):
    """Store a fresh timing as ``profile``'s execution record, with this machine's speed probe
    (the same CPU model runs several times slower on some days)."""
    from paper_artifact.runs import provenance
    from paper_artifact.claims.records import write_record
    cols = ["method", "median_slots", "exec_single_seconds", "exec_batch_seconds_per_scenario"]
    return write_record("execution", profile, {"execution": execution[cols].to_dict("records"),
                                                     "repeats": repeats, "machine_speed": provenance.speed_probe()},
                              data_root=data_root)


# ---------------------------------------------------------------------------
# the compute table and its claims (what tab_compute.ipynb shows)
# ---------------------------------------------------------------------------

def paper_times() -> dict:
    """The paper's compute table, ``{method: (solve, execution)}`` seconds per scenario on its
    own GPU machine, from each registered method's description (``paper_times``)."""
    return _methods.attribute("paper_times")


def _solve(rows: pd.DataFrame) -> pd.Series:
    """Per-scenario solve time of result rows: training for the trained methods, the
    online or planning time for the others."""
    trained = [m.name for m in _methods.registered() if m.trained]
    return rows.train_seconds.where(rows.method.isin(trained), rows.exec_seconds)


def compute_table(default: pd.DataFrame, single: pd.DataFrame, execution: pd.DataFrame) -> pd.DataFrame:
    """One row per method: solve time alone (``compute_single``) and amortised over the
    batch (``baselines_default``), execution alone and amortised, the median mission
    length, and the paper's values.  NaN where a shard has not been computed."""
    def med(t):
        return (t.assign(solve=_solve(t)).groupby("method").solve.median() if len(t)
                else pd.Series(dtype=float))
    solo, batch = med(single), med(default)
    ex_ = execution.set_index("method") if len(execution) else pd.DataFrame()
    rows = []
    for m in _methods.names():
        if m not in batch.index and m not in solo.index:
            continue
        paper_solve, paper_exec = paper_times().get(m, (None, None))
        get = (lambda c: float(ex_.at[m, c]) if m in ex_.index else math.nan)
        rows.append({"method": m, "median_slots": get("median_slots"),
                     "solve_single_s": float(solo.get(m, math.nan)), "solve_batch_s": float(batch.get(m, math.nan)),
                     "exec_single_s": get("exec_single_seconds"), "exec_batch_s": get("exec_batch_seconds_per_scenario"),
                     "paper_solve_s": paper_solve if paper_solve is not None else math.nan,
                     "paper_exec_s": paper_exec if paper_exec is not None else math.nan})
    return pd.DataFrame(rows)


def _fmt(s: float) -> str:
    if s is None or (isinstance(s, float) and math.isnan(s)):
        return "-"
    return f"{s * 1e3:.3g} ms" if s < 1 else f"{s:.4g} s"


def formatted(table: pd.DataFrame) -> pd.DataFrame:
    """The compute table for display (times with units, '-' where absent)."""
    out = table.copy()
    for c in [c for c in out.columns if c.endswith("_s")]:
        out[c] = out[c].map(_fmt)
    out["median_slots"] = out.median_slots.map(lambda x: "-" if math.isnan(x) else f"{x:.0f}")
    return out.rename(columns={"solve_single_s": "solve (alone)", "solve_batch_s": "solve (batch of 10, per scenario)",
                               "exec_single_s": "execution (alone)", "exec_batch_s": "execution (batch, per scenario)",
                               "paper_solve_s": "paper solve", "paper_exec_s": "paper execution"})


def measure_claims(table: pd.DataFrame, *, repeats: int) -> dict:
    """The compute table's claims, by what they time: ``l4v`` (its solve and execution),
    ``baselines`` (the others'), ``ratios`` (L4V's execution against MPC's and GA's solves)
    and ``protocol`` (how execution was timed); ``areas.tab_compute.claims`` names them.  The paper solved and executed one scenario at a
    time, so its times are compared with ours for a single scenario alone; the amortised
    numbers are in the table beside them.  Ratios to the paper's values are hardware
    dependent (its GPU, our 2-core CPU) and are stated, never judged on their own."""
    t = table.set_index("method") if len(table) else pd.DataFrame()

    def val(m, col):
        return float(t.at[m, col]) if m in t.index and not math.isnan(t.at[m, col]) else math.nan

    def measured(keys):
        value, missing = {}, []
        for k in keys:
            m, what = k.split(" ")
            v = val(m, "solve_single_s" if what == "solve" else "exec_single_s")
            (missing.append(f"{m} {what} (alone)") if math.isnan(v) else value.__setitem__(k, v))
        return value, missing

    def text(value, paper):
        return "; ".join(f"{k} {_fmt(v)} ({v / paper[k]:.2g}x paper)" for k, v in value.items())

    out = {}
    for what, keys in (("l4v", ("l4v solve", "l4v exec")),
                       ("baselines", ("ga solve", "dqn solve", "dqn exec", "a2c solve", "a2c exec", "ddpg solve",
                                     "ddpg exec", "mpc solve"))):
        paper = {f"{m} {w}": paper_times()[m][0 if w == "solve" else 1] for m, w in (k.split(" ") for k in keys)}
        value, missing = measured(keys)
        out[what] = {"value": value, "summary": text(value, paper), "complete": not missing, "missing": missing}
    l4v_exec, ratios, missing = val("l4v", "exec_single_s"), {}, []
    for m, paper in (("mpc", 1.2e3), ("ga", 4.5e4)):
        s = val(m, "solve_single_s")
        if math.isnan(s) or math.isnan(l4v_exec):
            missing.append(f"{m} solve / l4v exec")
        else:
            ratios[f"{m} solve / l4v exec"] = s / l4v_exec
    out["ratios"] = {"value": ratios, "summary": "; ".join(f"{k} = {v:.3g}" for k, v in ratios.items()),
                 "complete": not missing, "missing": missing}
    timed = [m for m in _methods.names() if not math.isnan(val(m, "exec_single_s"))]
    absent = [m for m in _methods.names() if m not in timed]
    out["protocol"] = {"value": {"followed": repeats == 30, "repeats": repeats, "methods": timed},
                 "summary": f"warmed median of {repeats} rollouts of the median mission length, {len(timed)} methods",
                 "complete": not absent, "missing": absent}
    return out
