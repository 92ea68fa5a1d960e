"""The claims of the broad sweeps (Fig. 2 and 3, Sec. VI-C, D, E, H) and the headline H1:
each declared with the sweep it reads and what it states (``sweeps.measure_claims``' keys).

``measure_on({sweep: (table, missing shards)})`` measures them all on any set of sweep
tables: the pages' (as run here) and the released-faithful GA's reading (``evidence``).
"""
from __future__ import annotations

import math

import pandas as pd

from paper_artifact.runs import experiments as ex
from paper_artifact.claims.bands import AllWithin, Holds, Percent, Points, Ratio
from paper_artifact.claims.registry import Claim, register
from paper_artifact.claims.judge import measured
from paper_artifact import methods as _methods
from paper_artifact.areas.sweeps.results import (SWEEP_PARAM, measure_claims, reduction,
                                                 summarize)

__all__ = ["CLAIMS", "LOWEST", "REDUCTION", "SWEEP_OF", "NO_GA", "RATE", "HEADLINE", "measure_on",
           "largest_reduction"]

_AREA_NOISE, _DENSITY_GAIN = "fig_area_noise", "fig_density_gain"


def largest_reduction(results: dict) -> dict:
    """H1 ("up to 65 %") from the four broad sweeps, ``{sweep: (table, missing shards)}``:
    the largest reduction of L4V's median against the strongest paper comparator over every
    setting of every sweep."""
    rows, missing, paper = [], [], _methods.names("paper")
    for name in SWEEP_PARAM:
        table, absent = results.get(name, (pd.DataFrame(), None))
        if absent is None:
            missing.append(f"{name} (not loaded)")
            continue
        missing += sorted({f"{s.method} {s.setting}" for s in absent if s.method in paper})
        if len(table):
            r = reduction(summarize(table)).dropna(subset=["reduction_pct"])
            rows += [{"param": SWEEP_PARAM[name], **rec} for rec in r.to_dict("records")]
    if not rows:
        return measured(math.nan, "no sweep result", missing)
    red = pd.DataFrame(rows)
    best = red.loc[red.reduction_pct.idxmax()]
    return measured(float(best.reduction_pct),
                    f"largest {best.reduction_pct:.0f} % at {best.param}={best.value:g} (L4V {best.l4v_median:g} vs "
                    f"{best.strongest.upper()} {best.strongest_median:g} slots) over {len(red)} settings of "
                    f"{red.param.nunique()} sweeps", missing)


def _sweep_claims(table: pd.DataFrame, sweep: str) -> dict:
    if not len(table):
        return {}
    return measure_claims(sweep, table, ex.get_experiment(sweep).values)


def _stated(sweep: str, what: str):
    """The measure of the claim stating ``what`` of ``sweep``."""
    def measure(inputs) -> dict:
        got = inputs.memo(("sweep claims", sweep), lambda: _sweep_claims(inputs.load(sweep)[0], sweep))
        return got.get(what) or measured(None, "no result", [sweep])
    return measure


def _headline(inputs) -> dict:
    return largest_reduction(inputs.loaded(SWEEP_PARAM))


_STATES: dict = {}      # claim id -> (the sweep it reads, what it states)


def _sweep(cid, where, statement, paper, band, sweep, what, *, favours=None):
    _STATES[cid] = (sweep, what)
    page = _AREA_NOISE if sweep in ("sweep_area", "sweep_noise") else _DENSITY_GAIN
    return Claim(cid, where, statement, paper, band, page, page, favours=favours, measure=_stated(sweep, what),
                 reads=(sweep,), ties=sweep if what == "lowest" else None)


S = [
    _sweep("S1", "VI-C", "Area L in {5..25}: L4V has the lowest median completion time at every L",
           "5 of 5", Holds(), "sweep_area", "lowest"),
    _sweep("S2", "VI-C", "Area: reduction vs the strongest comparator grows from 10 % (L=5) to 65 % (L=25)",
           "10 % / 65 %", Points({"5": 10.0, "25": 65.0}), "sweep_area", "reduction", favours="higher"),
    _sweep("S3", "VI-C", "Area: A2C and DDPG completion times grow by roughly an order of magnitude, L=5 to 25",
           "x10", Ratio(10.0, ("a2c", "ddpg")), "sweep_area", "growth", favours="higher"),
    _sweep("S4", "VI-C", "Area: the average collection rate preserves the ordering of methods",
           "every L", Holds(), "sweep_area", "ordering"),
    _sweep("S5", "VI-D", "Noise sigma^2 in {0.05..0.25}: L4V lowest median at every level",
           "5 of 5", Holds(), "sweep_noise", "lowest"),
    _sweep("S6", "VI-D", "Noise: reduction vs the strongest comparator between 14 % and 41 % at every level",
           "14-41 %", AllWithin(14.0, 41.0), "sweep_noise", "reduction", favours="higher"),
    _sweep("S7", "VI-D", "Noise: higher noise lengthens every method's mission (monotone)",
           "monotone", Holds(), "sweep_noise", "monotone"),
    _sweep("S8", "VI-E", "Density K in {2..10}: L4V lowest median at every K",
           "5 of 5", Holds(), "sweep_density", "lowest"),
    _sweep("S9", "VI-E", "Density: reduction 35 %-46 % vs the strongest comparator",
           "35-46 %", AllWithin(35.0, 46.0), "sweep_density", "reduction", favours="higher"),
    _sweep("S10", "VI-E", "Density: average collection rate rises with K for all methods",
           "monotone", Holds(), "sweep_density", "rate"),
    _sweep("S11", "VI-H", "Gain eta in {0.5..2.5}: every method's completion time decreases monotonically",
           "monotone", Holds(), "sweep_gain", "monotone"),
    _sweep("S12", "VI-H", "Gain: L4V lowest median at every eta", "5 of 5", Holds(), "sweep_gain", "lowest"),
    _sweep("S13", "VI-H", "Gain: reduction 64 % at eta=0.5 narrowing to 13 % at eta=2.5",
           "64 % / 13 %", Points({"0.5": 64.0, "2.5": 13.0}), "sweep_gain", "reduction", favours="higher"),
    _sweep("S14", "VI-H", "Gain: average collection rate rises with eta for every method",
           "monotone", Holds(), "sweep_gain", "rate"),
]
HEADLINE = Claim("H1", "abstract", "Mission time reduced by up to 65 % against the baselines", "65 %",
                 Percent(65.0), _DENSITY_GAIN, favours="higher", measure=_headline, reads=tuple(SWEEP_PARAM))
CLAIMS = register(*S, HEADLINE)

SWEEP_OF = {c.id: c.reads[0] for c in S}                      # claim id -> the sweep it reads
_BY = {_STATES[c.id]: c for c in S}                            # (sweep, what it states) -> claim
LOWEST = {s: c for (s, what), c in _BY.items() if what == "lowest"}          # sweep -> "L4V lowest" claim
REDUCTION = {s: c for (s, what), c in _BY.items() if what == "reduction"}    # sweep -> its reduction claim
NO_GA = {c.id for (s, what), c in _BY.items() if what == "growth"}           # A2C and DDPG only
RATE = {c.id for (s, what), c in _BY.items() if what in ("rate", "ordering")}    # on the collection rate


def measure_on(tables: dict) -> dict:
    """``{claim id: measurement}`` of the sweep claims and H1 on ``{sweep: (table, missing)}``
    (a sweep absent or without rows measures nothing)."""
    out = {}
    for sweep, (table, _) in tables.items():
        got = _sweep_claims(table, sweep)
        out.update({_BY[(sweep, what)].id: m for what, m in got.items()})
    out[HEADLINE.id] = largest_reduction(tables)
    return out
