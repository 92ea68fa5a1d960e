"""Fig. 5's claim V1: every paper method's mission length on one shared instance of the
``baselines_default`` shards.

The instance is fixed by a rule on L4V's results alone (``v1_instance``), chosen before
looking at the comparators (``second-half.md`` Sec. 3): the layout with the upper-median L4V
completion, the lowest trial index on ties.
"""
from __future__ import annotations

import pandas as pd

from paper_artifact.claims.bands import NearEach
from paper_artifact.claims.registry import Claim, register
from paper_artifact.claims.judge import measured
from paper_artifact import methods as _methods

__all__ = ["CLAIMS", "FIG5_ORDER", "v1_instance", "largest_gap_instance", "mission_lengths", "per_layout",
           "shared_instance"]

FIG5_ORDER = ("l4v", "mpc", "ga", "dqn", "ddpg", "a2c")   # the paper's order in Sec. VI-I


def per_layout(table: pd.DataFrame) -> pd.DataFrame:
    """``scenario x method`` completion slots of a ``baselines_default`` table."""
    return table.pivot(index="scenario", columns="method", values="completion_slots").sort_index()


def v1_instance(table: pd.DataFrame) -> int:
    """The pre-registered instance: the layout with the upper-median L4V completion
    (the ``n // 2``-th of the sorted completions), the lowest trial index on ties.  It
    reads L4V's rows only, so the comparators cannot influence the choice."""
    l4v = table[table.method == "l4v"].set_index("scenario").completion_slots.sort_index()
    if not len(l4v):
        raise ValueError("v1_instance: the table has no l4v rows")
    target = sorted(l4v)[len(l4v) // 2]
    return int(l4v.index[l4v == target].min())


def largest_gap_instance(table: pd.DataFrame) -> int:
    """The layout where L4V is furthest ahead of the best paper comparator (best
    comparator's slots minus L4V's; lowest trial index on ties): the supplement's second
    instance, which by construction is the most favourable one."""
    piv = per_layout(table)
    others = [m for m in _methods.names("comparators") if m in piv.columns]
    gap = piv[others].min(axis=1) - piv["l4v"]
    return int(gap.index[gap == gap.max()].min())


def mission_lengths(table: pd.DataFrame, trial: int, methods=None) -> dict:
    """``{method: completion slots}`` on layout ``trial`` (of ``methods``, None: the paper's;
    those with a result)."""
    methods = _methods.names("paper") if methods is None else methods
    piv = per_layout(table)
    return {m: float(piv.at[trial, m]) for m in methods if m in piv.columns and trial in piv.index}


def shared_instance(table: pd.DataFrame) -> dict:
    """V1 from the ``baselines_default`` rows: each paper method's mission length on the
    pre-registered instance (``v1_instance``)."""
    trial = v1_instance(table)
    v = mission_lengths(table, trial, FIG5_ORDER)
    text = ", ".join(f"{m.upper()} {x:.0f}" + (" (cap)" if x >= 500 else "") for m, x in v.items())
    return measured(v, f"layout {trial}: {text} slots", [m for m in _methods.names("paper") if m not in v])


def _v1(inputs) -> dict:
    return shared_instance(inputs.load("baselines_default")[0])


CLAIMS = register(
    Claim("V1", "VI-I", "Mission lengths on one shared instance: L4V 51, MPC 56, GA 118, DQN 201, DDPG 229, A2C 274",
          "51/56/118/201/229/274",
          NearEach({"l4v": 51.0, "mpc": 56.0, "ga": 118.0, "dqn": 201.0, "ddpg": 229.0, "a2c": 274.0}),
          "fig_traj", "fig_traj", favours={"": "higher", "l4v": "lower"},     # L4V short, its comparators long
          measure=_v1, reads=("baselines_default",)),
)
