"""The statistics behind the comparative claims, for the claims report and the attribution
notebook.

Layouts are paired across methods (trial ``i`` of a setting is one layout for all), so
every comparison here is paired (``stats.paired``): L4V's reduction against the strongest
paper comparator with a 95 % bootstrap interval over layouts, the better / tie / worse
layout counts and the Wilcoxon signed-rank p-value, at every setting of the broad sweeps.
Each is read twice:

* ``"here"``: against the comparators as this artifact runs them (the claims' verdicts);
* ``"released"``: with GA replaced by the released-faithful GA (``released_ga_*``,
  ``attribution.released_sweep``), as the paper ran it; where those shards are missing the
  reading is incomplete, and it completes itself once they are computed.

A "lowest at every setting" claim is read setting by setting (``lowest``): ``lowest``
(every comparator's interval excludes 0), ``lowest, within noise`` (L4V's median is the
lowest but some interval includes 0), ``not lowest, within noise`` (a tie, not a
reversal), ``reversal`` (some comparator is lower beyond noise).  The power experiments'
50 layouts give the same reading with more data (``power_table``); the claims keep their
paper-protocol (10-layout) verdicts.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from paper_artifact import methods as _methods
from paper_artifact.areas.sweeps import claims as area_sweeps, results as sweeps
from paper_artifact.areas.attribution import attribution
from paper_artifact.claims import stats
from paper_artifact.claims.judge import cache_key

__all__ = ["LOWEST", "REDUCTION", "READINGS", "load", "loaded", "reading_tables", "common_layouts", "setting_stats",
           "lowest", "second_measurements", "x3", "same_setting", "power_table", "PAPER_REDUCTIONS",
           "ATTRIBUTION_IN_SWEEP", "REPAIRED_READINGS", "repaired_table"]

# the sweep claims this module reads, by sweep: their ids
LOWEST = {s: c.id for s, c in area_sweeps.LOWEST.items()}
REDUCTION = {s: c.id for s, c in area_sweeps.REDUCTION.items()}
READINGS = {"here": "as run here", "released": "against the released-faithful GA"}
_SAME = ("completion_slots", "success", "delivered", "avg_rate", "energy", "path_length")
# the paper's two reductions at the one physical setting eta / sigma^2 = 5 (Sec. VI-H and VI-D)
PAPER_REDUCTIONS = {"eta=0.5 (gain sweep)": ("sweep_gain", 0.5, REDUCTION["sweep_gain"], 64.0),
                    "sigma^2=0.2 (noise sweep)": ("sweep_noise", 0.2, REDUCTION["sweep_noise"], None)}


def load(profile: str = "paper", *, data_root=None) -> dict:
    """The finished shards of every experiment the statistics read (any subset): per
    sweep, ``(table, missing shards)`` of the sweep itself, of the released-faithful GA
    on it and of its power experiment, and the attribution experiment's rows."""
    from paper_artifact.runs import experiments as ex

    def get(name):
        t = ex.run(name, profile, data_root=data_root, compute=False, progress=False)
        return t, ex.missing_shards(name, profile, data_root=data_root)
    return {"sweeps": {n: get(n) for n in ex.SWEEPS},
            "released": {n: get(r) for n, r in zip(ex.SWEEPS, ex.RELEASED_GA_SWEEPS)},
            "power": {n: get(p) for n, p in zip(ex.SWEEPS, ex.POWER)},
            "attribution": get("attribution")[0]}


_LOADED: dict = {}


def loaded(profile: str = "paper", *, data_root=None) -> tuple[dict, dict]:
    """``(load(...), reading_tables(...))``, once per profile and state of the data (keyed like
    ``judge.measure_all``): X3's measure and the claims report's statistics read the same."""
    key = cache_key(profile, data_root)
    if key not in _LOADED:
        _LOADED.clear()
        data = load(profile, data_root=data_root)
        _LOADED[key] = (data, reading_tables(data))
    return _LOADED[key]


def reading_tables(data: dict) -> dict:
    """``{reading: {sweep: (table, missing)}}``: the sweeps as run here, and with GA's rows
    replaced by the released-faithful GA's (missing: its absent shards and the sweep's own,
    except the GA shards it no longer reads)."""
    here = data["sweeps"]
    released = {}
    for name, (table, missing) in here.items():
        rel, rel_missing = data["released"][name]
        t = attribution.released_sweep(table, rel) if len(table) else table
        released[name] = (t, [s for s in missing if s.method != "ga"] + list(rel_missing))
    return {"here": here, "released": released}


def common_layouts(table: pd.DataFrame, methods) -> pd.DataFrame:
    """Per setting, only the layouts that every one of ``methods`` present there has run:
    the pairs a paired comparison may use (a partial power run has unequal counts)."""
    out = []
    for _, t in table[table.method.isin(methods)].groupby("value", sort=True):
        sets = [set(g.scenario) for _, g in t.groupby("method")]
        keep = set.intersection(*sets) if sets else set()
        out.append(t[t.scenario.isin(keep)])
    return pd.concat(out, ignore_index=True) if out else table.iloc[:0]


def lowest(strongest: pd.Series, each: pd.DataFrame) -> str:
    """How "L4V lowest" reads at one setting, from L4V's comparison with the strongest
    comparator and with each (``stats.comparisons`` rows)."""
    higher = each[each.verdict == "higher"]
    if len(higher):
        return "reversal (" + ", ".join(m.upper() for m in higher.against) + " lower beyond noise)"
    if strongest.median_a < strongest.median_b:
        return "lowest" if (each.verdict == "lower").all() else "lowest, within noise"
    return "not lowest, within noise"


def setting_stats(table: pd.DataFrame, against=None) -> pd.DataFrame:
    """Per setting of a sweep table: L4V against the strongest of ``against`` (None: the
    paper's comparators) present
    (reduction, interval, counts, p, verdict), the reading of "L4V lowest" there, and which
    of ``against`` have no row yet."""
    against = _methods.names("comparators") if against is None else against
    if not len(table) or "l4v" not in set(table.method):
        return pd.DataFrame()
    c = stats.comparisons(common_layouts(table, ("l4v", *against)), against=against)
    if not len(c):        # L4V's rows without a comparator's yet: nothing to compare
        return pd.DataFrame()
    rows = []
    for value, g in c.groupby("value", sort=True):
        s = g[g.vs == "strongest"].iloc[0]
        each = g[g.vs != "strongest"]
        rows.append({"value": value, **s.drop(["value", "vs"]).to_dict(), "lowest": lowest(s, each),
                     "decided": bool((each.verdict != "tie").all()),
                     "missing": [m for m in against if m not in set(each.against)]})
    return pd.DataFrame(rows)


def second_measurements(readings: dict) -> dict:
    """The sweep claims and H1 measured on the ``"released"`` reading: the claims' second
    verdict, against GA as the paper ran it."""
    return area_sweeps.measure_on(readings["released"])


def x3_difference(readings: dict) -> dict:
    """X3 in its pre-registered wording: against the released-faithful GA, over the broad sweep,
    "L4V lowest" at every setting where the 95 % bootstrap interval of the paired median
    difference (L4V minus each other paper comparator, in slots) excludes 0 for every one of them."""
    decided, failing, ties, missing, where = 0, [], 0, [], []
    paper, comparators = _methods.names("paper"), _methods.names("comparators")
    for name, (table, absent) in readings["released"].items():
        missing += sorted({f"{s.method} {s.setting}" for s in absent if s.method in paper})
        if not len(table) or "l4v" not in set(table.method):
            continue
        t = common_layouts(table, ("l4v", *comparators))
        for value, g in t.groupby("value", sort=True):
            wide = g.pivot_table(index="scenario", columns="method", values="completion_slots", aggfunc="first")
            if any(m not in wide for m in comparators):
                continue        # judged only with every comparator, as the ratio reading is
            d = [stats.paired_difference(wide["l4v"], wide[m]) for m in comparators]
            if not all(x["ci_high"] < 0 or x["ci_low"] > 0 for x in d):
                ties += 1
                continue
            decided += 1
            label = f"{sweeps.SWEEP_PARAM[name]}={value:g}"
            where.append(label)
            if not all(x["ci_high"] < 0 for x in d):
                failing.append(label + ": " + ", ".join(m.upper() for m, x in zip(comparators, d)
                                                        if x["ci_low"] > 0) + " lower")
    value = {"holds": decided - len(failing), "of": decided, "ties": ties, "failing": failing, "decided": where}
    text = (f"L4V lowest at {value['holds']} of the {decided} settings decided beyond noise by the paired median "
            f"difference ({', '.join(where) or 'none'}; {ties} within noise)"
            + (f"; fails: {'; '.join(failing)}" if failing else ""))
    return {"value": value, "summary": text, "complete": not missing, "missing": sorted(set(missing))}


def x3(readings: dict) -> dict:
    """X3: against the released-faithful GA, over the broad sweep, "L4V lowest" at every
    setting where L4V's paired difference to every paper comparator is beyond noise (each
    interval excludes 0).  ``holds`` of ``of`` such settings, and the settings that are ties."""
    decided, failing, ties, missing = 0, [], 0, []
    paper = _methods.names("paper")
    for name, (table, absent) in readings["released"].items():
        missing += sorted({f"{s.method} {s.setting}" for s in absent if s.method in paper})
        st = setting_stats(table)
        for r in st.itertuples() if len(st) else ():
            if r.missing:   # judged only with every comparator: one more may turn it into a tie
                continue
            if not r.decided:
                ties += 1
                continue
            decided += 1
            if r.lowest != "lowest":
                failing.append(f"{sweeps.SWEEP_PARAM[name]}={r.value:g}: {r.lowest}")
    value = {"holds": decided - len(failing), "of": decided, "ties": ties, "failing": failing}
    text = (f"L4V lowest at {value['holds']} of the {decided} settings decided beyond noise "
            f"({ties} within noise)" + (f"; fails: {'; '.join(failing)}" if failing else ""))
    return {"value": value, "summary": text, "complete": not missing, "missing": sorted(set(missing))}


def same_setting(data: dict) -> pd.DataFrame:
    """eta = 0.5 (gain sweep) and sigma^2 = 0.2 (noise sweep) are one physical setting: the
    rate depends on eta / sigma^2 only.  Per method: whether its rows there are identical
    (every layout, every outcome column), and its medians at both.  The released-faithful
    GA's fitness drops sigma^2, so for it the two are different problems."""
    rows = []
    pairs = [("here", data["sweeps"]), ("released GA", data["released"])]
    for reading, tables in pairs:
        a, b = tables["sweep_gain"][0], tables["sweep_noise"][0]
        if not len(a) or not len(b):
            continue
        a, b = a[a.value == 0.5], b[b.value == 0.2]
        for m in [m for m in _methods.names("paper") + _methods.names("extra") if m in set(a.method) & set(b.method)]:
            if reading == "released GA" and m != "ga":
                continue
            x = a[a.method == m].set_index("scenario").sort_index()
            y = b[b.method == m].set_index("scenario").sort_index()
            common = x.index.intersection(y.index)
            same = (x.loc[common, list(_SAME)] == y.loc[common, list(_SAME)]).all(axis=1)
            rows.append({"method": m if reading == "here" else "ga (released-faithful)", "layouts": len(common),
                         "identical": int(same.sum()), "median_eta_0.5": float(x.completion_slots.median()),
                         "median_sigma2_0.2": float(y.completion_slots.median())})
    return pd.DataFrame(rows)


# the attribution study's settings as points of the broad sweep (the same worlds and seed, so the
# same 10 layouts), and the paper's stated reduction of L4V there
ATTRIBUTION_IN_SWEEP = {"default": ("sweep_density", 4, "35 % (X2's target; S9: 35-46 % over K)"),
                        "eta=0.5": ("sweep_gain", 0.5, "64 % (S13)"),
                        "L=25": ("sweep_area", 25.0, "65 % (S2)")}
_COLS = ["method", "value", "scenario", "completion_slots"]
# repaired_table's readings: name -> (the reading its tables come from, the comparators left
# out of the paper's (read from the registry when used), label); the last is what the released
# code itself contains (it has no MPC)
REPAIRED_READINGS = {"here": ("here", (), READINGS["here"]),
                     "released": ("released", (), READINGS["released"]),
                     "released, no MPC": ("released", ("mpc",), "against the released code's comparators (no MPC)")}


def repaired_table(data: dict, readings: dict) -> pd.DataFrame:
    """Does repairing L4V restore the paper's comparison?  At each attribution setting, in
    each of ``REPAIRED_READINGS``: the paper's L4V and the repaired L4V (``attribution.REPAIRED``,
    every repair on) against the strongest of those comparators in the broad sweep there, on the
    same layouts
    (``setting_stats``: reduction, interval, counts, p, "L4V lowest?").  The pairing is checked,
    not assumed: the study's setting must be the sweep's world with the sweep's seed (layout ``i``
    depends only on them), else the setting is refused."""
    from paper_artifact.runs import experiments as ex
    attr = data["attribution"]
    study = ex.get_experiment("attribution")
    rows = []
    for setting, (sweep, value, paper) in ATTRIBUTION_IN_SWEEP.items():
        exp = ex.get_experiment(sweep)
        if dict(study.settings())[setting] != dict(exp.settings()).get(value) or study.seed != exp.seed:
            raise ValueError(f"attribution setting {setting!r} is not {sweep} at {value:g} (world or seed "
                             "differ): its layouts are not the sweep's, so no paired comparison")
        arms = attr[attr.value == setting] if len(attr) else attr
        for reading, (source, left_out, _) in REPAIRED_READINGS.items():
            against = tuple(m for m in _methods.names("comparators") if m not in left_out)
            table = readings[source][sweep][0]
            if not len(table):
                continue
            t = table[np.isclose(table.value.astype(float), value)]
            for arm, l4v in (("L4V", t[t.method == "l4v"]),
                             (attribution.REPAIRED, arms[arms.arm == attribution.REPAIRED] if len(arms) else arms)):
                if not len(l4v):
                    continue
                both = pd.concat([t[t.method != "l4v"][_COLS], l4v.assign(method="l4v")[_COLS]],
                                 ignore_index=True)
                st = setting_stats(both.assign(value=value), against)
                for r in st.to_dict("records") if len(st) else ():
                    rows.append({"setting": setting, "reading": reading, "arm": arm, "paper": paper, **r})
    return pd.DataFrame(rows)


def power_table(data: dict, against=("ga", "mpc")) -> pd.DataFrame:
    """At the power experiments' settings: L4V against the strongest of ``against`` (the
    paper comparators they run) on the paper protocol's 10 layouts and on every layout the
    power experiment has so far (up to 50), side by side."""
    rows = []
    for name, (table, _) in data["power"].items():
        if not len(table):
            continue
        for n_label, t in (("10", table[table.scenario < 10]), ("all", table)):
            st = setting_stats(t, against)
            for r in st.to_dict("records") if len(st) else ():
                rows.append({"sweep": name, "value": r["value"], "layouts": n_label, **r})
    if not rows:
        return pd.DataFrame()
    t = pd.DataFrame(rows)
    ten = t[t.layouts == "10"].set_index(["sweep", "value"])
    full = t[t.layouts == "all"].set_index(["sweep", "value"])
    cols = ["n", "against", "reduction_pct", "ci_low", "ci_high", "better", "tie", "worse", "wilcoxon_p", "lowest"]
    return ten[cols].add_suffix("_10").join(full[cols].add_suffix("_all")).reset_index()


def paper_reduction_released(released: pd.DataFrame | None, param: str, value: float) -> float | None:
    """The reduction the paper's released medians give at one setting: L4V against the
    lowest median of the paper comparators released there."""
    if released is None:
        return None
    r = released[(released.param == param) & np.isclose(released.value, value)].set_index("method")
    others = [m for m in _methods.names("comparators") if m in r.index]
    if "l4v" not in r.index or not others:
        return None
    return float(100 * (1 - r.at["l4v", "completion_median"] / r.loc[others, "completion_median"].min()))
