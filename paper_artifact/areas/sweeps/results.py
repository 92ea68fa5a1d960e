"""The broad sweeps (paper Sec. VI-C, D, E, H): summaries and claim measurements (their
figures: ``sweeps.page``).

One parameter is varied at a time around the default (``experiments.SWEEPS``); every
method sees the same 10 paired layouts per setting.  Everything here works from the
tidy per-trial tables of ``experiments.run``, so a figure or a claim verdict is always a
function of committed result rows.

Claims about "the strongest comparator" use the paper's comparators (``methods.names("comparators")``,
read when used, so a registered comparator is among them);
TSP and SCA are not in the paper, and how L4V stands against them is reported separately
(``extra_evidence``).  A claim measured on an incomplete sweep (a method or a setting has
no finished shard) is marked ``complete: False`` with what is missing, and its value is
provisional: the claims report never gives it a verdict.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from paper_artifact import methods as _methods
from paper_artifact.claims.judge import measured
from paper_artifact.files import ROOT

__all__ = ["SWEEP_PARAM", "PARAM_LABELS",
           "summarize", "pivot", "reduction", "lowest_everywhere", "monotone", "same_ordering",
           "measure_claims", "extra_evidence", "released_summary", "reference_dir",
           "load", "median_table", "extra_table"]

SWEEP_PARAM = {"sweep_area": "area_size", "sweep_noise": "sigma2", "sweep_density": "num_users",
               "sweep_gain": "eta"}
PARAM_LABELS = {"area_size": "service-area side $L$", "sigma2": r"noise power $\sigma^2$",
                "num_users": "users $K$", "eta": r"unit-distance gain $\eta$"}
# the released code's names (reference/README.md: sigma is sigma^2, h_unit is eta; a
# method's is its ``released_name``, e.g. dso for L4V)
_RELEASED_PARAM = {"area_size": "area_size", "sigma": "sigma2", "num_users": "num_users", "h_unit": "eta"}


# ---------------------------------------------------------------------------
# summaries
# ---------------------------------------------------------------------------

def _q(p):
    return lambda x: float(np.percentile(x, p))


def summarize(table: pd.DataFrame) -> pd.DataFrame:
    """Median and quartiles of completion time and average collection rate per
    ``(method, value)``, plus success rate and the certified lower bound's quartiles
    (one per layout, the same for every method, since the layouts are paired)."""
    g = table.groupby(["method", "param", "value"])
    out = g.agg(n=("completion_slots", "size"),
                completion_median=("completion_slots", "median"),
                completion_q25=("completion_slots", _q(25)), completion_q75=("completion_slots", _q(75)),
                rate_median=("avg_rate", "median"),
                rate_q25=("avg_rate", _q(25)), rate_q75=("avg_rate", _q(75)),
                success=("success", "mean")).reset_index()
    lb = (table.drop_duplicates(["value", "scenario"]).groupby("value").lower_bound
          .agg(lower_bound_median="median", lower_bound_q25=_q(25), lower_bound_q75=_q(75)).reset_index())
    return out.merge(lb, on="value").sort_values(["method", "value"], ignore_index=True)


def pivot(summary: pd.DataFrame, metric: str = "completion_median") -> pd.DataFrame:
    """``value x method`` table of one summary column."""
    return summary.pivot(index="value", columns="method", values=metric).sort_index()


def _key(v) -> str:
    return f"{v:g}"


def reduction(summary: pd.DataFrame, against=None, method: str = "l4v") -> pd.DataFrame:
    """Per setting: the strongest of ``against`` (lowest median completion time; None: the
    paper's comparators), its median, ``method``'s median, and the reduction
    ``100 (1 - method / strongest)`` in %."""
    against = _methods.names("comparators") if against is None else against
    piv = pivot(summary)
    others = [m for m in against if m in piv.columns]
    if method not in piv.columns or not others:
        return pd.DataFrame(columns=["value", "strongest", "strongest_median", f"{method}_median", "reduction_pct"])
    piv = piv[piv[others].notna().any(axis=1)]      # settings with no comparator result yet
    best = piv[others].idxmin(axis=1)
    best_med = piv[others].min(axis=1)
    return pd.DataFrame({"value": piv.index, "strongest": best.values, "strongest_median": best_med.values,
                         f"{method}_median": piv[method].values,
                         "reduction_pct": (100 * (1 - piv[method] / best_med)).values})


def lowest_everywhere(summary: pd.DataFrame, method: str = "l4v", others=None) -> dict:
    """Does ``method`` have a strictly lower median completion time than every one of
    ``others`` (None: the paper's comparators) at each setting?  ``holds`` of ``of``
    settings, and where it fails."""
    others = _methods.names("comparators") if others is None else others
    piv = pivot(summary)
    others = [m for m in others if m in piv.columns]
    if not others or method not in piv:
        return {"holds": 0, "of": 0, "failing": []}
    # only settings where the method and some comparator have results: an absent shard is
    # neither a success nor a counterexample
    piv = piv[piv[method].notna() & piv[others].notna().any(axis=1)]
    ok = piv[method].lt(piv[others].min(axis=1))
    return {"holds": int(ok.sum()), "of": int(len(ok)),
            "failing": [f"{summary.param.iloc[0]}={_key(v)}: {method} {piv.at[v, method]:g} vs "
                        f"{piv.loc[v, others].idxmin()} {piv.loc[v, others].min():g}"
                        for v in ok.index[~ok.values]]}


def monotone(summary: pd.DataFrame, metric: str, increasing: bool, methods=None) -> dict:
    """Strict monotonicity of each method's median ``metric`` between every pair of
    neighbouring settings (of ``methods``, None: the paper's; the pre-registered reading of
    "rises"/"decreases").  Ties
    count as failures: the paper's wording claims a change at every step."""
    methods = _methods.names("paper") if methods is None else methods
    piv = pivot(summary, metric)
    pairs, failing = 0, []
    for m in [m for m in methods if m in piv.columns]:
        col = piv[m].dropna()     # neighbours among the settings that have results
        for (v0, a), (v1, b) in zip(col.items(), list(col.items())[1:]):
            pairs += 1
            if not (b > a if increasing else b < a):
                failing.append(f"{m}: {a:.3g} at {_key(v0)} -> {b:.3g} at {_key(v1)}")
    return {"holds": pairs - len(failing), "of": pairs, "failing": failing}


def same_ordering(summary: pd.DataFrame, methods=None) -> dict:
    """At each setting, is the ranking of methods (None: the paper's) by median collection
    rate (high to low) the same as by median completion time (low to high)?"""
    methods = _methods.names("paper") if methods is None else methods
    t, r = pivot(summary), pivot(summary, "rate_median")
    ms = [m for m in methods if m in t.columns]
    failing = []
    for v in t.index:
        by_time = list(t.loc[v, ms].dropna().sort_values(kind="stable").index)
        by_rate = list(r.loc[v, ms].dropna().sort_values(ascending=False, kind="stable").index)
        if by_time != by_rate:
            failing.append(f"{_key(v)}: time {'<'.join(by_time)} but rate {'>'.join(by_rate)}")
    return {"holds": len(t.index) - len(failing), "of": int(len(t.index)), "failing": failing}


# ---------------------------------------------------------------------------
# the claims of each sweep
# ---------------------------------------------------------------------------

def _missing(summary: pd.DataFrame, values, methods) -> list[str]:
    have = set(zip(summary.method, summary.value))
    out = []
    for m in methods:
        absent = [v for v in values if (m, v) not in have]
        if absent:
            out.append(f"{m} at {len(absent)} of {len(values)} settings" if len(absent) > 1
                       else f"{m} at {_key(absent[0])}")
    return out


def measure_claims(sweep: str, table: pd.DataFrame, values) -> dict:
    """The measured value of each claim of ``sweep``, by what it states: ``lowest`` (L4V
    lowest at every setting), ``reduction`` (against the strongest comparator), ``growth``
    (A2C's and DDPG's growth over the area), ``ordering``, ``monotone`` (completion) and
    ``rate`` (the collection rate's trend); ``areas.sweeps.claims`` names the claim of each.
    ``values``: the sweep's settings (to detect absent shards)."""
    s = summarize(table)
    values = list(values)
    missing = _missing(s, values, _methods.names("paper"))
    red = reduction(s).set_index("value")

    def red_at(vs):
        return {_key(v): float(red.at[v, "reduction_pct"]) for v in vs
                if v in red.index and not np.isnan(red.at[v, "reduction_pct"])}

    def red_text(d):
        return ", ".join(f"{k}: {x:.0f} %" for k, x in d.items())

    def holds_text(h, what):
        return f"{what} at {h['holds']} of {h['of']}" + (f" (fails: {'; '.join(h['failing'])})" if h["failing"] else "")

    out = {}
    if sweep == "sweep_area":
        low = lowest_everywhere(s)
        out["lowest"] = measured(low, holds_text(low, "L4V lowest"), missing)
        ends = red_at([values[0], values[-1]])
        out["reduction"] = measured(ends, "reduction vs strongest comparator " + red_text(ends), missing)
        piv = pivot(s)
        ends = piv.reindex([values[0], values[-1]])
        ratios = {m: float(ends[m].iloc[1] / ends[m].iloc[0]) for m in ("a2c", "ddpg")
                  if m in ends.columns and ends[m].notna().all()}
        out["growth"] = measured(ratios, ", ".join(f"{m} x{r:.1f}" for m, r in ratios.items()),
                           _missing(s, [values[0], values[-1]], ("a2c", "ddpg")))
        order = same_ordering(s)
        out["ordering"] = measured(order, holds_text(order, "same ordering"), missing)
    elif sweep == "sweep_noise":
        low = lowest_everywhere(s)
        out["lowest"] = measured(low, holds_text(low, "L4V lowest"), missing)
        every = red_at(values)
        out["reduction"] = measured(every, red_text(every), missing)
        mono = monotone(s, "completion_median", increasing=True)
        out["monotone"] = measured(mono, holds_text(mono, "longer with noise"), missing)
    elif sweep == "sweep_density":
        low = lowest_everywhere(s)
        out["lowest"] = measured(low, holds_text(low, "L4V lowest"), missing)
        every = red_at(values)
        out["reduction"] = measured(every, red_text(every), missing)
        mono = monotone(s, "rate_median", increasing=True)
        out["rate"] = measured(mono, holds_text(mono, "rate rises"), missing)
    elif sweep == "sweep_gain":
        mono = monotone(s, "completion_median", increasing=False)
        out["monotone"] = measured(mono, holds_text(mono, "shorter with gain"), missing)
        low = lowest_everywhere(s)
        out["lowest"] = measured(low, holds_text(low, "L4V lowest"), missing)
        ends = red_at([values[0], values[-1]])
        out["reduction"] = measured(ends, "reduction vs strongest comparator " + red_text(ends), missing)
        mono = monotone(s, "rate_median", increasing=True)
        out["rate"] = measured(mono, holds_text(mono, "rate rises"), missing)
    else:
        raise ValueError(f"unknown sweep {sweep!r}; valid: {', '.join(SWEEP_PARAM)}")
    return out


def extra_evidence(table: pd.DataFrame) -> pd.DataFrame:
    """How L4V stands against the classical planners the paper leaves out (TSP, SCA):
    per setting, each one's median and L4V's reduction against it (negative: L4V slower)."""
    s = summarize(table)
    piv = pivot(s)
    rows = []
    for m in [m for m in _methods.names("extra") if m in piv.columns]:
        if "l4v" not in piv.columns:
            break
        for v in piv.index:
            rows.append({"method": m, "value": v, "median": piv.at[v, m], "l4v_median": piv.at[v, "l4v"],
                         "l4v_reduction_pct": 100 * (1 - piv.at[v, "l4v"] / piv.at[v, m]),
                         "l4v_lower": bool(piv.at[v, "l4v"] < piv.at[v, m])})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------
# the paper's released results: their per-setting medians and quartiles, shipped with
# attribution in reference/ (the per-trial files are not copied: no licence)
# ---------------------------------------------------------------------------

def reference_dir() -> Path:
    """The repository's ``reference/`` folder (released medians, pre-registration record)."""
    return ROOT / "reference"


def released_summary(path: Path | str | None = None) -> pd.DataFrame | None:
    """The paper's released medians per method and setting, in this project's names
    (``reference/released_summary.csv``), or None when ``path`` is absent (the figures then
    say the overlay is skipped)."""
    path = Path(path) if path is not None else reference_dir() / "released_summary.csv"
    if not path.exists():
        return None
    r = pd.read_csv(path)
    ours = {m.released_name: m.name for m in _methods.registered() if m.released_name}
    r = r[r.method.isin(ours) & r.param.isin(_RELEASED_PARAM)].copy()
    r["method"] = r.method.map(ours)
    r["param"] = r.param.map(_RELEASED_PARAM)
    return r.rename(columns={"ts_median": "completion_median", "ts_q25": "completion_q25",
                             "ts_q75": "completion_q75"}).reset_index(drop=True)


# ---------------------------------------------------------------------------
# what a sweep notebook does (kept here so the notebooks stay thin)
# ---------------------------------------------------------------------------

def load(names, profile: str, *, scheduler=None, compute: bool = True, workers: int = 1) -> dict:
    """``{sweep: (table, missing shards)}``; ``compute=False`` renders what is finished."""
    from paper_artifact.runs import experiments as ex
    out = {}
    for name in names:
        exp = ex.get_experiment(name)
        table = ex.run(exp, profile, scheduler=scheduler, compute=compute, workers=workers)
        out[name] = (table, ex.missing_shards(exp, profile))
    return out


def median_table(table: pd.DataFrame, metric: str = "completion") -> pd.DataFrame:
    """``method x value`` cells "median [q25, q75]" for display."""
    s = summarize(table)
    # {:g}: a median of 24.5 slots is 24.5, not 24
    fmt = "{:g} [{:g}, {:g}]" if metric == "completion" else "{:.3f} [{:.3f}, {:.3f}]"
    s["cell"] = [fmt.format(a, b, c) for a, b, c in zip(s[f"{metric}_median"], s[f"{metric}_q25"], s[f"{metric}_q75"])]
    order = [m for m in _methods.names() if m in set(s.method)]
    return s.pivot(index="method", columns="value", values="cell").loc[order]


def extra_table(results: dict) -> pd.DataFrame:
    """The TSP/SCA evidence of each sweep in ``results`` (``extra_evidence``), one table."""
    extra = []
    for name, (table, _) in results.items():
        if len(table):
            e = extra_evidence(table)
            e.insert(0, "sweep", name)
            extra.append(e)
    return pd.concat(extra, ignore_index=True) if extra else pd.DataFrame()
