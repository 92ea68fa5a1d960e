"""The attribution study: which of the released code's deviations make the paper's
comparative claims hold there and fail here.

Measured on the shared channel, L4V's own numbers reproduce, but GA and MPC match or beat
it almost everywhere.  The released GA optimised a different channel from the one it was
scored on (released-code notes, Sec. 3).  Each released deviation is an option of its
method, and each L4V repair one of L4V's; an *arm* is one method with some of them on
(``experiments_attribution.ARMS``).  Every arm is scored by ``mission_metrics`` on the
shared world model, like every method; ``READINGS`` add the released code's own scoring of
an arm's run as a further row.

* ``arm_table``: one setting, one row per arm: median (IQR), success, diverged runs, the
  simulator rollouts and seconds per scenario, the paired comparison with the method's
  artifact arm (``diff_*``: positive reduction = the arm is faster) and, for a comparator's
  arm, L4V's paired reduction against it (``l4v_*``, the paper's L4V: its artifact arm) and
  the repaired L4V's (``rep_*``, the arm ``REPAIRED``: every L4V repair on);
* ``rollouts``: how many rollouts of the world model each method's row cost (compute is not
  equal across methods; ``ROLLOUT_KIND`` says what one is);
* ``released_sweep``: the broad sweep's rows with GA's replaced by the released GA's, so
  every S-claim can be judged a second time, against GA as the paper ran it.

A diverged L4V run (``methods.l4v``: a non-finite loss or gradient) is stopped and scored
on its last finite policy; its row carries ``diverged``, and the tables count it.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from paper_artifact.claims import stats
from paper_artifact.runs.provenance import machines
from paper_artifact.areas.attribution.experiments import ALL_ARMS as ARMS, READINGS, SETTINGS

__all__ = ["ARMS", "READINGS", "SETTINGS", "REPAIRED", "ROLLOUT_KIND", "artifact_arm", "with_readings", "rollouts",
           "machines", "arm_table", "tables", "display", "compute_cost", "released_sweep"]

# what one counted rollout of each method is (they are not equally expensive)
ROLLOUT_KIND = {
    "l4v": "closed-loop training rollout to completion, with its backward pass; then one evaluation",
    "ga": "open-loop rollout of one plan (fitness evaluation), up to 500 slots; then the executed plan",
    "mpc": "window rollout of H_p = 15 slots with its backward pass (inner steps x executed slots)",
    "sca": "rollout of one SCA iterate (after its convex solve), plus the TSP start",
    "tsp": "the one executed tour",
    "dqn": "training episode (up to 500 slots, one update per slot); then one evaluation",
    "a2c": "training episode (up to 500 slots); then one evaluation",
    "ddpg": "training episode (up to 500 slots, one update per slot); then one evaluation",
}
REPAIRED = "L4V repaired"    # the L4V arm with every repair on, compared with each comparator arm too
_STAT = ("reduction_pct", "ci_low", "ci_high", "better", "tie", "worse", "wilcoxon_p")


def artifact_arm(method: str) -> str | None:
    """The arm that is ``method`` as this artifact runs it (its first arm with no options)."""
    return next((a for a, (m, o) in ARMS.items() if m == method and not o), None)


def with_readings(rows: pd.DataFrame) -> pd.DataFrame:
    """``rows`` plus, for each ``READINGS`` entry whose arm and column are present, that
    arm's rows once more under the reading's name, with ``completion_slots`` read from the
    column (and ``success`` = below the horizon, as the released evaluation decides it)."""
    extra = []
    for name, (arm, column) in READINGS.items():
        r = rows[rows.arm == arm]
        if len(r) and column in r and r[column].notna().all():
            extra.append(r.assign(arm=name, completion_slots=r[column],
                                  success=r[column] < r["world.horizon"]))
    return pd.concat([rows, *extra], ignore_index=True) if extra else rows


def rollouts(rows: pd.DataFrame) -> pd.Series:
    """Simulator rollouts per row (``ROLLOUT_KIND``), from the row's own columns: L4V's
    training updates (a diverged one included) plus its evaluation, GA's fitness evaluations
    plus the executed plan, the RL methods' episodes plus evaluation, MPC's inner steps per
    executed slot (its budget, else ``MPCConfig``'s), SCA's iterates plus its start, TSP's one."""
    from paper_artifact.methods import get
    out = pd.Series(np.nan, index=rows.index, dtype=float)
    for method, r in rows.groupby("method"):
        if method == "l4v":
            n = r.updates + r.get("diverged", pd.Series(False, index=r.index)).fillna(False).astype(int) + 1
        elif method == "ga":
            n = r.fitness_evaluations + 1
        elif method in ("dqn", "a2c", "ddpg"):
            n = r.episodes + 1
        elif method == "mpc":
            default = get("mpc").config().inner_steps
            steps = r.budget.map(lambda b: json.loads(b or "{}").get("inner_steps", default))
            n = r.updates * steps
        elif method == "sca":
            n = r.updates + 1
        elif method == "tsp":
            n = pd.Series(1, index=r.index)
        else:
            continue
        out[r.index] = n.astype(float)
    return out


def _by_scenario(r: pd.DataFrame) -> pd.Series:
    return r.set_index("scenario").completion_slots.sort_index().astype(float)


def _compare(prefix: str, a: pd.Series, b: pd.Series) -> dict:
    if list(a.index) != list(b.index):      # not the same layouts: no paired comparison
        return {}
    c = stats.paired(a.to_numpy(), b.to_numpy())
    return {**{f"{prefix}_{k}": c[k] for k in _STAT}, f"{prefix}_verdict": stats.verdict(c)}


def arm_table(rows: pd.DataFrame) -> pd.DataFrame:
    """One setting's rows (with their ``arm`` column, readings added by ``with_readings``):
    one row per arm present, in ``ARMS`` / ``READINGS`` order."""
    rows = with_readings(rows)
    rows = rows.assign(rollouts=rollouts(rows))
    present = [a for a in (*ARMS, *READINGS) if (rows.arm == a).any()]
    l4v_arm = artifact_arm("l4v")
    l4v = _by_scenario(rows[rows.arm == l4v_arm]) if l4v_arm in present else None
    # L4V with all its repairs against the same comparator arms: does repairing L4V restore the
    # paper's comparison?
    repaired = _by_scenario(rows[rows.arm == REPAIRED]) if REPAIRED in present else None
    out = []
    for name in present:
        r = rows[rows.arm == name]
        method = r.method.iloc[0]
        s = _by_scenario(r)
        q25, med, q75 = np.percentile(s, [25, 50, 75])
        row = {"arm": name, "method": method, "n": len(s), "median": med, "q25": q25, "q75": q75,
               "success": float(r.success.astype(bool).mean()),
               "diverged": int(r.diverged.fillna(False).astype(bool).sum()) if "diverged" in r else 0,
               "rollouts": float(r.rollouts.median()),
               "seconds": float((r.train_seconds + r.exec_seconds).median()), "machine": machines(r)}
        base = artifact_arm(method)
        if base in present and base != name:
            row.update(_compare("diff", s, _by_scenario(rows[rows.arm == base])))
        if l4v is not None and method != "l4v":
            row.update(_compare("l4v", l4v, s))
        if repaired is not None and method != "l4v":
            row.update(_compare("rep", repaired, s))
        out.append(row)
    return pd.DataFrame(out)


def tables(rows: pd.DataFrame) -> dict:
    """``{setting: arm_table}`` of the attribution experiment's rows, in ``SETTINGS`` order."""
    return {v: arm_table(rows[rows.value == v]) for v in SETTINGS if (rows.value == v).any()}


def display(t: pd.DataFrame) -> pd.DataFrame:
    """An ``arm_table`` as the cells a reader sees: median (IQR), success, diverged runs,
    rollouts and seconds per scenario, the comparison with the method's artifact arm,
    L4V's reduction against the arm (reduction [95 % CI], better/tie/worse, Wilcoxon p) and the
    repaired L4V's (``REPAIRED``)."""
    def cmp(r, p):
        if pd.isna(r.get(f"{p}_reduction_pct", np.nan)):
            return "–", "–", "–"
        return (f"{r[f'{p}_reduction_pct']:.0f} % [{r[f'{p}_ci_low']:.0f}, {r[f'{p}_ci_high']:.0f}]",
                f"{int(r[f'{p}_better'])}/{int(r[f'{p}_tie'])}/{int(r[f'{p}_worse'])}",
                f"{r[f'{p}_wilcoxon_p']:.2g} ({r[f'{p}_verdict']})")
    rows = []
    for r in t.to_dict("records"):
        d, l4v, rep = cmp(r, "diff"), cmp(r, "l4v"), cmp(r, "rep")
        rows.append({"arm": r["arm"], "median (IQR)": f"{r['median']:g} ({r['q25']:g}-{r['q75']:g})",
                     "success": f"{round(r['success'] * r['n'])}/{r['n']}", "diverged": r["diverged"],
                     "rollouts / scenario": f"{r['rollouts']:.4g}", "seconds / scenario": f"{r['seconds']:.3g}",
                     "machine": r["machine"], "vs artifact arm: reduction [95 % CI]": d[0], "better/tie/worse": d[1], "Wilcoxon p": d[2],
                     "L4V vs arm: reduction [95 % CI]": l4v[0], "L4V better/tie/worse": l4v[1],
                     "L4V Wilcoxon p": l4v[2], "L4V repaired vs arm: reduction [95 % CI]": rep[0],
                     "L4V repaired better/tie/worse": rep[1], "L4V repaired Wilcoxon p": rep[2]})
    return pd.DataFrame(rows)


def compute_cost(rows: pd.DataFrame, by: str = "method") -> pd.DataFrame:
    """Per ``by`` (method or arm): median simulator rollouts and seconds per scenario
    (training + execution, one core) and the machines they were measured on, beside what a
    rollout is."""
    t = rows.assign(rollouts=rollouts(rows), seconds=rows.train_seconds + rows.exec_seconds)
    g = t.groupby(by, sort=False).agg(method=("method", "first"), n=("scenario", "size"),
                                      rollouts=("rollouts", "median"), seconds=("seconds", "median"))
    g["machine"] = [machines(part) for _, part in t.groupby(by, sort=False)]     # g's order
    g["rollout"] = g.method.map(ROLLOUT_KIND)
    return g.reset_index() if by != "method" else g.drop(columns="method").reset_index()


def released_sweep(sweep_table: pd.DataFrame, released_ga_table: pd.DataFrame) -> pd.DataFrame:
    """The broad sweep's rows with GA's replaced by the released GA's (scored on the shared
    channel, as every other method), for judging each S-claim against GA as released.  GA's
    rows are replaced only at the settings the released GA has: elsewhere GA is absent, and
    a claim that needs it is incomplete there."""
    keep = sweep_table[sweep_table.method != "ga"]
    rel = released_ga_table[released_ga_table.method == "ga"] if len(released_ga_table) else released_ga_table
    return pd.concat([keep, rel], ignore_index=True)
