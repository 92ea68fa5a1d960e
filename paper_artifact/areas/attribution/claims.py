"""The artifact's own hypotheses (X1-X3, the last section of ``reference/preregistration.md``,
bands fixed 2026-12-16, before any of their results), from the ``attribution`` shards and
the sweeps' released-faithful reading (``evidence``).  Not claims of the paper: judged and
guarded like them, reported apart.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from paper_artifact.areas.attribution import evidence
from paper_artifact.claims import stats
from paper_artifact.claims.bands import Holds, Near, Percent
from paper_artifact.claims.registry import Claim, register
from paper_artifact.claims.judge import measured

__all__ = ["CLAIMS", "RELEASED_GA", "AGAINST_RELEASED_GA", "LOWEST_WHERE_DECIDED", "released_ga_as_released", "l4v_against_released_ga", "lowest_where_decided"]

_RELEASED_ARM = "GA released"       # experiments_attribution.ARMS: fidelity="released"


def _at_default(rows: pd.DataFrame, arm: str) -> pd.DataFrame:
    if not len(rows):
        return rows
    return rows[(rows.arm == arm) & (rows.value == "default")]


def released_ga_as_released(rows: pd.DataFrame) -> dict:
    """X1 from the attribution experiment's rows: the released-faithful GA's default median
    by the released GA's own evaluation formula (``released_eval_slots``)."""
    r = _at_default(rows, _RELEASED_ARM)
    if not len(r) or "released_eval_slots" not in r or r.released_eval_slots.isna().any():
        return measured(math.nan, "no released-faithful GA run at the default yet", ["GA released at the default"])
    med, q25, q75 = np.percentile(r.released_eval_slots.astype(float), [50, 25, 75])
    return measured(float(med), f"{med:g} slots by the released evaluation (IQR {q25:g}-{q75:g}, {len(r)} layouts; "
                             f"{r.completion_slots.median():g} on the shared channel)")


def l4v_against_released_ga(rows: pd.DataFrame) -> dict:
    """X2: L4V's paired reduction against the released-faithful GA at the default, both
    scored by ``mission_metrics`` on the shared channel (the one scorer)."""
    ga, l4v = _at_default(rows, _RELEASED_ARM), _at_default(rows, "L4V")
    if not len(ga) or not len(l4v):
        return measured(math.nan, "no paired L4V / released-faithful GA runs at the default yet",
                     [m for m, t in (("GA released", ga), ("L4V", l4v)) if not len(t)])
    a = l4v.set_index("scenario").completion_slots.sort_index()
    b = ga.set_index("scenario").completion_slots.sort_index()
    common = a.index.intersection(b.index)
    c = stats.paired(a[common].to_numpy(), b[common].to_numpy())
    out = measured(c["reduction_pct"], f"{c['reduction_pct']:.0f} % [95 % CI {c['ci_low']:.0f}, {c['ci_high']:.0f}] "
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


def lowest_where_decided(readings: dict) -> dict:
    """X3 from ``evidence.reading_tables``: "L4V lowest" at every setting of the broad sweep
    decided beyond noise, with GA as released."""
    out = evidence.x3_difference(readings)       # the pre-registered wording
    ratio = evidence.x3(readings)
    out["beside"] = [{"name": "decided by the interval of the reduction (ratio of medians)",
                      "value": ratio["value"], "summary": ratio["summary"]}]
    return out


def _rows(fn):
    def measure(inputs) -> dict:
        return fn(inputs.load("attribution")[0])
    return measure


def _x3(inputs) -> dict:
    _, readings = evidence.loaded(inputs.profile, data_root=inputs.data_root)
    return lowest_where_decided(readings)


RELEASED_GA = Claim(
    "X1", "own", "GA with the released fitness channel and elitism, scored by the released GA's own evaluation "
    "formula: default (K=4, L=10) median within +-30 % of the released GA's 76.5 slots",
    "76.5 slots", Near(76.5), "attribution",   # two-sided: no side favours a conclusion
    measure=_rows(released_ga_as_released), reads=("attribution",))
AGAINST_RELEASED_GA = Claim(
    "X2", "own", "Against that released-faithful GA, L4V's default reduction lies within 35 % +-15 pp",
    "35 %", Percent(35.0), "attribution", favours="higher", measure=_rows(l4v_against_released_ga),
    reads=("attribution",))
LOWEST_WHERE_DECIDED = Claim(
    "X3", "own", "Against the released-faithful GA over the broad sweep, \"L4V lowest\" holds at every setting where "
    "L4V's paired difference to every other paper comparator is not within noise (95 % bootstrap interval of the "
    "paired median difference excludes 0)", "every such setting",
    Holds("holds at every setting decided beyond noise"), "attribution", measure=_x3,
    reads=("sweep_area", "sweep_noise", "sweep_density", "sweep_gain", "attribution"))
CLAIMS = register(RELEASED_GA, AGAINST_RELEASED_GA, LOWEST_WHERE_DECIDED)
