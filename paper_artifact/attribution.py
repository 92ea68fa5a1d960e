"""The attribution study: which of the released code's deviations make the paper's
comparative claims hold there and fail here.

Measured on the shared channel, L4V's own numbers reproduce, but GA and MPC match or beat
it almost everywhere.  The released GA optimised a different channel from the one it was
scored on (released-code notes, Sec. 3).  Each released deviation is an option of GA
(``methods.ga``, "Released-faithful options"); an *arm* is GA with some of them on:

* ``artifact``: GA as this artifact runs it (the broad sweep's shards);
* one arm per switch alone: ``log2``, ``no_sigma2``, ``distance_clamp``, ``premove``,
  ``per_user_done``, ``elitism_best``;
* ``released``: every switch on (``fidelity="released"``), which also records the released
  GA's own evaluation of its plan (``released_eval_slots``), i.e. "released-faithful with the
  released scoring" is the same run read through that column.

Each arm is scored by ``mission_metrics`` on the shared world model, like every method;
``arm_table`` compares every arm with the artifact's arm and with L4V, paired by layout
(``stats.paired``).  ``released_sweep`` swaps the broad sweep's GA rows for the released
GA's, so every S-claim can be judged a second time, against GA as the paper ran it.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from . import stats

__all__ = ["GA_ARMS", "SETTINGS", "arm_of", "arm_table", "released_sweep", "released_scored"]

GA_ARMS = {
    "artifact": {},
    "log2": {"fitness_log2": True},
    "no_sigma2": {"fitness_sigma2": False},
    "distance_clamp": {"fitness_distance_clamp": 1e-3},
    "premove": {"fitness_premove": True},
    "per_user_done": {"fitness_per_user_done": True},
    "elitism_best": {"elitism": "best"},
    "released": {"fidelity": "released", "released_scoring": True},
}
# The default, eta = 0.5 (the same physical setting as sigma^2 = 0.2: the rate depends on
# eta / sigma^2 only; the paper reports 41 % and 64 % there) and the largest area.
SETTINGS = {"default": {}, "eta=0.5": {"eta": 0.5}, "L=25": {"area_size": 25.0}}


def arm_of(options) -> str:
    """The GA arm whose options a row carries (its ``options`` column, JSON or a dict)."""
    opts = json.loads(options) if isinstance(options, str) else dict(options or {})
    for name, arm in GA_ARMS.items():
        if opts == arm:
            return name
    raise ValueError(f"options {opts!r} are not a GA arm of the attribution study; arms: {', '.join(GA_ARMS)}")


def released_scored(table: pd.DataFrame) -> pd.DataFrame:
    """The released arm's rows with ``completion_slots`` replaced by the released GA's own
    evaluation of the same plan (``released_eval_slots``): the like-for-like reading of the
    paper's GA numbers."""
    t = table.copy()
    t["completion_slots"] = t["released_eval_slots"]
    return t


def arm_table(ga_rows: pd.DataFrame, l4v_rows: pd.DataFrame) -> pd.DataFrame:
    """One setting: one row per GA arm present (plus ``released scoring``), with median and
    IQR of completion, success, the paired comparison with the artifact's arm
    (``diff_*``: the arm against the artifact's GA; positive reduction = the arm is faster)
    and L4V's paired reduction against the arm (``l4v_*``)."""
    rows = ga_rows.assign(arm=[arm_of(o) for o in ga_rows["options"]])
    arms = {a: rows[rows.arm == a] for a in GA_ARMS if (rows.arm == a).any()}
    if "released" in arms and "released_eval_slots" in arms["released"]:
        arms["released scoring"] = released_scored(arms["released"])
    l4v = l4v_rows.set_index("scenario").completion_slots.sort_index()
    base = arms["artifact"].set_index("scenario").completion_slots.sort_index() if "artifact" in arms else None
    out = []
    for name, r in arms.items():
        s = r.set_index("scenario").completion_slots.sort_index()
        q25, med, q75 = np.percentile(s, [25, 50, 75])
        row = {"arm": name, "n": len(s), "median": med, "q25": q25, "q75": q75,
               "success": float(r.success.mean()) if name != "released scoring" else float((s < r["world.horizon"].iloc[0]).mean())}
        if base is not None and name != "artifact" and list(s.index) == list(base.index):
            c = stats.paired(s.to_numpy(), base.to_numpy())
            row.update({f"diff_{k}": c[k] for k in ("reduction_pct", "ci_low", "ci_high", "better", "tie",
                                                      "worse", "wilcoxon_p")}, diff_verdict=stats.verdict(c))
        if list(s.index) == list(l4v.index):
            c = stats.paired(l4v.to_numpy(), s.to_numpy())
            row.update({f"l4v_{k}": c[k] for k in ("reduction_pct", "ci_low", "ci_high", "better", "tie",
                                                     "worse", "wilcoxon_p")}, l4v_verdict=stats.verdict(c))
        out.append(row)
    return pd.DataFrame(out)


def released_sweep(sweep_table: pd.DataFrame, released_ga_table: pd.DataFrame) -> pd.DataFrame:
    """The broad sweep's rows with GA's replaced by the released GA's (scored on the shared
    channel, as every other method), for judging each S-claim against GA as released."""
    keep = sweep_table[sweep_table.method != "ga"]
    rel = released_ga_table[released_ga_table.method == "ga"]
    return pd.concat([keep, rel], ignore_index=True)
