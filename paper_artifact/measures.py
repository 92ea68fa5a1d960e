"""One function per claim id: the claim's measured value, computed from result rows.

``MEASURES[claim_id](rows) -> {"value", "summary", "complete", "missing"}``, the measurement
that ``claims.verdict`` judges.  Each page's claims are computed from the shards by one
function of ``judge.PAGES``, which calls these and the figure areas' own (the sweeps' S1-S14,
the compute table's T1-T4, Fig. 4's and Fig. 6's); the page's notebook shows what that
function returns, so a figure, a table and a verdict cannot disagree.
What is here are the claims that sit across those (H1, H2), the theory checks (P1-P3), the
default configuration (S15), Fig. 5 (V1) and the attribution study's own claims (X1-X3).

Fig. 5's instance is fixed by a rule on L4V's results alone (``v1_instance``), chosen
before looking at the comparators (``second-half.md`` Sec. 3): the layout with the upper-
median L4V completion, the lowest trial index on ties.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .compute import PAPER_TIMES
from .sweeps import COMPARATORS, PAPER_METHODS, SWEEP_PARAM, reduction, summarize

__all__ = ["MEASURES", "FIG5_ORDER", "claim", "v1_instance", "largest_gap_instance", "mission_lengths", "per_layout"]

MEASURES = {}
FIG5_ORDER = ("l4v", "mpc", "ga", "dqn", "ddpg", "a2c")   # the paper's order in Sec. VI-I


def _measure(claim_id):
    def register(fn):
        MEASURES[claim_id] = fn
        return fn
    return register


def claim(value, summary: str, missing=()) -> dict:
    """A claim record; ``missing`` names what the claim needs and has no result yet."""
    missing = list(missing)
    return {"value": value, "summary": summary, "complete": not missing, "missing": missing}


# ---------------------------------------------------------------------------
# the default configuration and the theory checks (the l4v_default notebook)
# ---------------------------------------------------------------------------

@_measure("S15")
def default_median(table: pd.DataFrame) -> dict:
    """S15 from the ``l4v_default`` rows: L4V's median completion over the layouts."""
    c = table.completion_slots.astype(float)
    med, q25, q75 = np.percentile(c, [50, 25, 75])
    return claim(float(med), f"{med:g} slots (IQR {q25:g}-{q75:g}, {len(c)} layouts)")


@_measure("P1")
def gradient_agreement(checks: pd.DataFrame) -> dict:
    """P1 from ``theory.gradient_checks``: the largest relative differences over the cases."""
    if not len(checks):
        return claim({}, "no gradient check ran", ["gradient checks"])
    v = {"AD vs adjoint": float(checks["max rel. diff AD vs adjoint"].max()),
         "AD vs FD": float(checks["max rel. diff AD vs FD"].max())}
    return claim(v, f"largest relative difference AD vs adjoint {v['AD vs adjoint']:.2g}, AD vs central FD "
                    f"{v['AD vs FD']:.2g} ({len(checks)} cases: {checks.scenario.nunique()} trained policies x "
                    f"{checks.channel.nunique()} channels)")


@_measure("P2")
def growth_order(slopes: pd.DataFrame) -> dict:
    """P2 from ``theory.growth_slopes``: the steepest growth over the missions, and the
    number of slots where the proof's bound is exceeded."""
    if not len(slopes):
        return claim({}, "no mission analysed", ["growth tables"])
    v = {"product slope": float(slopes["product slope"].max()), "co-state slope": float(slopes["co-state slope"].max()),
         "slots above bound": int(slopes["slots above bound"].sum())}
    return claim(v, f"log-log slope at most {v['product slope']:.2f} (product) and {v['co-state slope']:.2f} "
                    f"(co-state) over {len(slopes)} missions; the proof's bounds exceeded at "
                    f"{v['slots above bound']} of {int(slopes.slots.sum())} slots")


@_measure("P3")
def descent(rows: pd.DataFrame) -> dict:
    """P3 from ``theory.descent_checks``: in how many (case, small step) pairs the step
    decreased J by at least zeta/2 ||grad||^2."""
    judged = rows[rows.judged] if len(rows) else rows
    if not len(judged):
        return claim({"holds": 0, "of": 0}, "no step checked", ["descent checks"])
    v = {"holds": int(judged.holds.sum()), "of": int(len(judged))}
    large = rows[~rows.judged]
    rs = sorted(judged.r.unique())
    text = (f"decrease >= zeta/2 |grad|^2 in {v['holds']} of {v['of']} steps "
            f"({judged.groupby(['scenario', 'channel']).ngroups} cases x zeta ||grad||^2 / J in "
            f"{{{', '.join(f'{r:g}' for r in rs)}}})")
    if len(large):
        text += "; larger steps: " + ", ".join(f"{r:g}: {int(g.holds.sum())} of {len(g)}"
                                               for r, g in large.groupby("r", sort=False))

    def down_to(g):      # the largest step at which it holds, and at every smaller step
        ok = g.sort_values("r").holds.to_numpy()
        k = len(ok) if ok.all() else int(np.argmin(ok))
        return f"{g.sort_values('r').r.iloc[k - 1]:g}" if k else "none"
    text += "; holds at every step up to r = " + ", ".join(
        f"{down_to(g)} (scenario {i}, {ch})" for (i, ch), g in rows.groupby(["scenario", "channel"]))
    return claim(v, text)


# ---------------------------------------------------------------------------
# the headline claims
# ---------------------------------------------------------------------------

@_measure("H1")
def largest_reduction(results: dict) -> dict:
    """H1 ("up to 65 %") from the four broad sweeps, ``{sweep: (table, missing shards)}``
    as ``sweeps.load`` gives it: the largest reduction of L4V's median against the
    strongest paper comparator over every setting of every sweep."""
    rows, missing = [], []
    for name in SWEEP_PARAM:
        table, absent = results.get(name, (pd.DataFrame(), None))
        if absent is None:
            missing.append(f"{name} (not loaded)")
            continue
        missing += sorted({f"{s.method} {s.setting}" for s in absent if s.method in PAPER_METHODS})
        if len(table):
            r = reduction(summarize(table)).dropna(subset=["reduction_pct"])
            rows += [{"param": SWEEP_PARAM[name], **rec} for rec in r.to_dict("records")]
    if not rows:
        return claim(math.nan, "no sweep result", missing)
    red = pd.DataFrame(rows)
    best = red.loc[red.reduction_pct.idxmax()]
    return claim(float(best.reduction_pct),
                 f"largest {best.reduction_pct:.0f} % at {best.param}={best.value:g} (L4V {best.l4v_median:g} vs "
                 f"{best.strongest.upper()} {best.strongest_median:g} slots) over {len(red)} settings of "
                 f"{red.param.nunique()} sweeps", missing)


@_measure("H2")
def default_execution(table: pd.DataFrame) -> dict:
    """H2 ("a default mission executes in 53 ms") from the compute table
    (``compute.compute_table``): L4V's execution of one default mission alone, as T1."""
    t = table.set_index("method") if len(table) else pd.DataFrame()
    if "l4v" not in t.index or math.isnan(t.at["l4v", "exec_single_s"]):
        return claim({}, "L4V execution not timed", ["l4v exec (alone)"])
    s = float(t.at["l4v", "exec_single_s"])
    paper = PAPER_TIMES["l4v"][1]
    return claim({"l4v exec": s}, f"{s * 1e3:.3g} ms ({s / paper:.2g}x paper), a median-length mission "
                                  f"({t.at['l4v', 'median_slots']:.0f} slots) alone")


# ---------------------------------------------------------------------------
# Fig. 5: one shared instance (the fig_traj notebook)
# ---------------------------------------------------------------------------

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
    others = [m for m in COMPARATORS if m in piv.columns]
    gap = piv[others].min(axis=1) - piv["l4v"]
    return int(gap.index[gap == gap.max()].min())


def mission_lengths(table: pd.DataFrame, trial: int, methods=PAPER_METHODS) -> dict:
    """``{method: completion slots}`` on layout ``trial`` (methods with a result)."""
    piv = per_layout(table)
    return {m: float(piv.at[trial, m]) for m in methods if m in piv.columns and trial in piv.index}


@_measure("V1")
def shared_instance(table: pd.DataFrame) -> dict:
    """V1 from the ``baselines_default`` rows: each paper method's mission length on the
    pre-registered instance (``v1_instance``)."""
    trial = v1_instance(table)
    v = mission_lengths(table, trial, FIG5_ORDER)
    text = ", ".join(f"{m.upper()} {x:.0f}" + (" (cap)" if x >= 500 else "") for m, x in v.items())
    return claim(v, f"layout {trial}: {text} slots", [m for m in PAPER_METHODS if m not in v])


# ---------------------------------------------------------------------------
# the artifact's own hypotheses (X1-X3), from the attribution notebook
# ---------------------------------------------------------------------------

_RELEASED_ARM = "GA released"       # experiments_attribution.ARMS: fidelity="released"


def _at_default(rows: pd.DataFrame, arm: str) -> pd.DataFrame:
    if not len(rows):
        return rows
    return rows[(rows.arm == arm) & (rows.value == "default")]


@_measure("X1")
def released_ga_as_released(rows: pd.DataFrame) -> dict:
    """X1 from the attribution experiment's rows: the released-faithful GA's default median
    by the released GA's own evaluation formula (``released_eval_slots``)."""
    r = _at_default(rows, _RELEASED_ARM)
    if not len(r) or "released_eval_slots" not in r or r.released_eval_slots.isna().any():
        return claim(math.nan, "no released-faithful GA run at the default yet", ["GA released at the default"])
    med, q25, q75 = np.percentile(r.released_eval_slots.astype(float), [50, 25, 75])
    return claim(float(med), f"{med:g} slots by the released evaluation (IQR {q25:g}-{q75:g}, {len(r)} layouts; "
                             f"{r.completion_slots.median():g} on the shared channel)")


@_measure("X2")
def l4v_against_released_ga(rows: pd.DataFrame) -> dict:
    """X2: L4V's paired reduction against the released-faithful GA at the default, both
    scored by ``mission_metrics`` on the shared channel (the one scorer)."""
    from . import stats
    ga, l4v = _at_default(rows, _RELEASED_ARM), _at_default(rows, "L4V")
    if not len(ga) or not len(l4v):
        return claim(math.nan, "no paired L4V / released-faithful GA runs at the default yet",
                     [m for m, t in (("GA released", ga), ("L4V", l4v)) if not len(t)])
    a = l4v.set_index("scenario").completion_slots.sort_index()
    b = ga.set_index("scenario").completion_slots.sort_index()
    common = a.index.intersection(b.index)
    c = stats.paired(a[common].to_numpy(), b[common].to_numpy())
    out = claim(c["reduction_pct"], f"{c['reduction_pct']:.0f} % [95 % CI {c['ci_low']:.0f}, {c['ci_high']:.0f}] "
                f"(both scored on the shared channel: L4V {c['median_a']:g} vs released-faithful GA "
                f"{c['median_b']:g} slots, {c['n']} paired layouts; L4V better / tie / worse "
                f"{c['better']}/{c['tie']}/{c['worse']}, Wilcoxon p {c['wilcoxon_p']:.2g})")
    if "released_eval_slots" in ga and ga.released_eval_slots.notna().all():
        e = ga.set_index("scenario").released_eval_slots.sort_index()
        r = stats.paired(a[common].to_numpy(), e[common].to_numpy())
        out["beside"] = [{"name": "GA scored by the released evaluation formula", "value": r["reduction_pct"],
                          "summary": f"{r['reduction_pct']:.1f} % [95 % CI {r['ci_low']:.0f}, {r['ci_high']:.0f}] "
                                     f"(GA {r['median_b']:g} slots by its own evaluation, L4V {r['median_a']:g})"}]
    return out


@_measure("X3")
def lowest_where_decided(readings: dict) -> dict:
    """X3 from ``evidence.reading_tables``: "L4V lowest" at every setting of the broad sweep
    decided beyond noise, with GA as released."""
    from . import evidence
    out = evidence.x3_difference(readings)       # the pre-registered wording
    ratio = evidence.x3(readings)
    out["beside"] = [{"name": "decided by the interval of the reduction (ratio of medians)",
                      "value": ratio["value"], "summary": ratio["summary"]}]
    return out
