"""Fig. 6 (a, b, f): measures, tables and claims of the deployment stress tests, from the
per-(trial, condition, rollout) rows of ``fig_stress.experiments_stress``.

Every statistic is over rollouts: the paper's 5 seeds x 5 paired channel rollouts = 25 per
condition, capped runs counted at the horizon (500).  Conditions of a panel are paired:
the same trained policies, layouts and channel draws (and faults where used), so success
differences are tested with McNemar's exact test on the discordant (trial, rollout) pairs;
Fisher's exact test on the two success counts (which ignores the pairing) is given beside it.
The 25-seed intervals resample seeds, not rollouts: the five rollouts of one seed share
its trained policy and are not independent.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from paper_artifact.claims.judge import measured as claim
from paper_artifact.areas.fig_stress.experiments_stress import BETAS, MISMATCH, OBSERVATION
from paper_artifact.world.model import WorldConfig

__all__ = ["HORIZON", "PAPER", "load", "missing_text", "panel", "monotone_degradation", "paired_tests",
           "failures", "seed_intervals", "beta_panel", "nominal_medians", "measure_R1", "measure_R2",
           "measure_R6"]

HORIZON = WorldConfig().horizon
AT_USER = 2 * WorldConfig().delta ** 0.5      # within the clamp-disk diameter of an unserved user
# The paper's values of Fig. 6 (a, b, f), Sec. VI-J, by panel, declared here beside the measures
# that compare with them; the claims' bands (``areas.fig_stress.claims``) are built from these.
PAPER = {
    "mismatch": {"median": {"nominal": 63.0, "mild": 117.0, "severe": 500.0},
           "success %": {"nominal": 76.0, "mild": 68.0, "severe": 44.0}},
    "observation": {"median": {"nominal": 57.0, "location bias": 56.0, "masking": 49.0, "both": 49.0},
           "success %": {"nominal": 80.0, "location bias": 84.0, "masking": 88.0, "both": 92.0}},
    "beta": {"median": {"beta=0": 60.0, "beta=0.0025": 67.0, "beta=0.01": 67.0, "beta=0.04": 57.0},
           "success %": {"beta=0": 84.0, "beta=0.0025": 72.0, "beta=0.01": 80.0, "beta=0.04": 92.0},
           "turn variation x1e-3": {"beta=0": 1.43, "beta=0.0025": 1.31, "beta=0.01": 0.97, "beta=0.04": 1.18},
           "change %": {"TV at beta=0.01 vs 0": -32.0}, "slots change": {"beta=0.01 vs 0": 7.0}},
}
PAPER_CONDITIONS = {"mismatch": MISMATCH, "observation": OBSERVATION[:4], "beta": tuple(f"beta={b:g}" for b in BETAS)}


def load(names, profile: str, **kw) -> dict:
    from paper_artifact.areas.sweeps.results import load as _load
    return _load(names, profile, **kw)


def missing_text(missing) -> str:
    return ", ".join(sorted({f"{s.method} {s.arm} trials {s.first}-{s.first + s.n - 1}" for s in missing}))


def _order(table, arms):
    return [a for a in arms if a in set(table.arm)] if len(table) else []


# ---------------------------------------------------------------------------
# panels
# ---------------------------------------------------------------------------

def panel(table: pd.DataFrame, arms) -> pd.DataFrame:
    """Per condition (in ``arms``' order): rollouts, seeds, median completion and IQR,
    success %, capped runs, the median turn variation, and of the capped runs the median
    backlog left."""
    rows = []
    for arm in _order(table, arms):
        g = table[table.arm == arm]
        capped = g[~g.success.astype(bool)]
        rows.append({"condition": arm, "rollouts": len(g), "seeds": g.scenario.nunique(),
                     "median": float(g.completion_slots.median()),
                     "q25": float(g.completion_slots.quantile(0.25)), "q75": float(g.completion_slots.quantile(0.75)),
                     "success %": 100.0 * float(g.success.astype(bool).mean()), "capped": len(capped),
                     "turn variation x1e-3": 1e3 * float(g.turn_variation.median()),
                     "backlog left (capped)": float(capped.backlog_left.median()) if len(capped) else np.nan})
    return pd.DataFrame(rows)


def monotone_degradation(summary: pd.DataFrame, order=MISMATCH) -> dict:
    """Whether the median never falls and the success rate never rises along ``order``."""
    s = summary.set_index("condition").reindex(list(order))
    med, succ = np.diff(s["median"].to_numpy()), np.diff(s["success %"].to_numpy())
    return {"median non-decreasing": bool((med >= 0).all()), "success non-increasing": bool((succ <= 0).all()),
            "monotone": bool((med >= 0).all() and (succ <= 0).all())}


def paired_tests(table: pd.DataFrame, arms, base: str = "nominal") -> pd.DataFrame:
    """Each condition's success against ``base`` on the same (trial, rollout) pairs: the
    discordant counts, McNemar's exact (binomial) p-value and Fisher's exact p-value."""
    rows = []
    key = ["scenario", "rollout"]
    b = table[table.arm == base].set_index(key).success.astype(bool)
    for arm in _order(table, arms):
        if arm == base:
            continue
        a = table[table.arm == arm].set_index(key).success.astype(bool)
        x, y = b.align(a, join="inner")
        lost, gained = int((x & ~y).sum()), int((~x & y).sum())
        mcnemar = stats.binomtest(lost, lost + gained, 0.5).pvalue if lost + gained else 1.0
        fisher = stats.fisher_exact([[int(x.sum()), int((~x).sum())], [int(y.sum()), int((~y).sum())]]).pvalue
        rows.append({"condition": arm, "pairs": len(x), f"success {base}": int(x.sum()), "success": int(y.sum()),
                     "lost": lost, "gained": gained, "McNemar p": float(mcnemar), "Fisher p": float(fisher)})
    return pd.DataFrame(rows)


def failures(table: pd.DataFrame, arms) -> pd.DataFrame:
    """Why rollouts fail, per condition: of the capped runs, the median backlog left, users
    still unserved and hovering fraction, and how many end within ``AT_USER`` of an unserved
    user (served too slowly) rather than away from every one (never got there)."""
    rows = []
    for arm in _order(table, arms):
        g = table[(table.arm == arm) & ~table.success.astype(bool)]
        rows.append({"condition": arm, "capped": len(g),
                     "median backlog left": float(g.backlog_left.median()) if len(g) else np.nan,
                     "median users left": float(g.users_left.median()) if len(g) else np.nan,
                     "median hover fraction": float(g.hover_fraction.median()) if len(g) else np.nan,
                     "median final gap": float(g.final_gap.median()) if len(g) else np.nan,
                     "at an unserved user": int((g.final_gap <= AT_USER).sum()),
                     "away from every unserved user": int((g.final_gap > AT_USER).sum())})
    return pd.DataFrame(rows)


def seed_intervals(table: pd.DataFrame, arms, *, n_resamples: int = 2000, seed: int = 0,
                   paper: dict | None = None) -> pd.DataFrame:
    """Per condition: the median completion and success % with 95 % percentile intervals
    that resample seeds (each drawn seed brings all its rollouts), the same resampled seeds
    for every condition.  ``paper``: ``{condition: success %}`` to mark inside / outside."""
    if not len(table):
        return pd.DataFrame()
    rows = []
    arms = _order(table, arms)
    seeds = np.sort(table.scenario.unique())
    pick = np.random.default_rng(seed).integers(0, len(seeds), (n_resamples, len(seeds)))
    for arm in arms:
        g = table[table.arm == arm]
        piv = g.pivot(index="scenario", columns="rollout", values="completion_slots").reindex(seeds)
        suc = g.pivot(index="scenario", columns="rollout", values="success").reindex(seeds).astype(float)
        slots, ok = piv.to_numpy(float), suc.to_numpy(float)
        med = np.nanmedian(slots[pick].reshape(n_resamples, -1), axis=1)
        rate = 100.0 * np.nanmean(ok[pick].reshape(n_resamples, -1), axis=1)
        row = {"condition": arm, "seeds": len(seeds), "rollouts": int(np.isfinite(slots).sum()),
               "median": float(np.nanmedian(slots)), "median 95 % low": float(np.percentile(med, 2.5)),
               "median 95 % high": float(np.percentile(med, 97.5)), "success %": 100.0 * float(np.nanmean(ok)),
               "success 95 % low": float(np.percentile(rate, 2.5)), "success 95 % high": float(np.percentile(rate, 97.5))}
        if paper and arm in paper:
            row["paper success %"] = paper[arm]
            row["paper inside"] = bool(row["success 95 % low"] <= paper[arm] <= row["success 95 % high"])
        rows.append(row)
    return pd.DataFrame(rows)


def beta_panel(table: pd.DataFrame) -> pd.DataFrame:
    """Per beta: ``panel``'s columns, the median of both turn-variation readings, and the
    changes against beta = 0 of the median turn variation (%) and the median completion
    (slots and %)."""
    arms = PAPER_CONDITIONS["beta"]
    s = panel(table, arms)
    if not len(s):
        return s
    s.insert(1, "beta", [float(a.split("=")[1]) for a in s.condition])
    s["resultant reading x1e-3"] = [1e3 * float(table[table.arm == a].turn_variation_resultant.median())
                                    for a in s.condition]
    base = s[s.beta == 0.0]
    if len(base):
        tv0, m0 = base["turn variation x1e-3"].iloc[0], base["median"].iloc[0]
        s["TV change %"] = 100.0 * (s["turn variation x1e-3"] / tv0 - 1.0)
        s["slots change"] = s["median"] - m0
        s["slots change %"] = 100.0 * (s["median"] / m0 - 1.0)
    return s


def nominal_medians(nominal: pd.DataFrame) -> pd.DataFrame:
    """The one measured nominal condition against the paper's three reports of it (R1: 63,
    R2: 57, R6 at beta = 0.01: 67 slots; success 76 / 80 / 80 %)."""
    m = float(nominal.completion_slots.median()) if len(nominal) else np.nan
    r = 100.0 * float(nominal.success.astype(bool).mean()) if len(nominal) else np.nan
    return pd.DataFrame([{"paper panel": k, "paper median": PAPER[k]["median"][c], "paper success %":
                          PAPER[k]["success %"][c], "measured median": m, "measured success %": r}
                         for k, c in (("mismatch", "nominal"), ("observation", "nominal"), ("beta", "beta=0.01"))])


# ---------------------------------------------------------------------------
# claims
# ---------------------------------------------------------------------------

def _missing(missing, arms):
    return sorted({f"{s.arm} trials {s.first}-{s.first + s.n - 1}" for s in missing if s.arm in arms})


def _medians_rates(s: pd.DataFrame, arms, label=lambda a: a) -> dict:
    s = s.set_index("condition")
    return {"median": {label(a): float(s.loc[a, "median"]) for a in arms if a in s.index},
            "success %": {label(a): float(s.loc[a, "success %"]) for a in arms if a in s.index}}


def _text(v: dict) -> str:
    med = " / ".join(f"{x:g}" for x in v["median"].values())
    suc = " / ".join(f"{x:.0f}" for x in v["success %"].values())
    return f"medians {med} slots; success {suc} %"


def measure_R1(table: pd.DataFrame, missing) -> dict:
    arms = PAPER_CONDITIONS["mismatch"]
    s = panel(table, arms)
    v = _medians_rates(s, arms)
    mono = monotone_degradation(s) if len(s) == len(arms) else {"monotone": None}
    v["monotone"] = mono["monotone"]
    text = _text(v) + ("; monotone" if mono["monotone"] else "; not monotone" if mono["monotone"] is False else "")
    return claim(v, text, _missing(missing, arms) or ([] if len(s) == len(arms) else ["all"]))


def measure_R2(table: pd.DataFrame, missing) -> dict:
    arms = PAPER_CONDITIONS["observation"]
    s = panel(table, arms)
    v = _medians_rates(s, arms)
    return claim(v, _text(v) + " (full / location bias / masking / both)",
                  _missing(missing, arms) or ([] if len(s) == len(arms) else ["all"]))


def measure_R6(table: pd.DataFrame, missing) -> dict:
    arms = PAPER_CONDITIONS["beta"]
    s = beta_panel(table)
    v = _medians_rates(s, arms) if len(s) else {"median": {}, "success %": {}}
    tv = s.set_index("condition") if len(s) else pd.DataFrame()
    v["turn variation x1e-3"] = {a: float(tv.loc[a, "turn variation x1e-3"]) for a in arms if a in tv.index}
    change = tv["TV change %"].get("beta=0.01") if "TV change %" in tv else None
    v["change %"] = {} if change is None or np.isnan(change) else {"TV at beta=0.01 vs 0": float(change)}
    v["slots change"] = {} if change is None else {"beta=0.01 vs 0": float(tv.loc["beta=0.01", "slots change"])}
    if len(tv) == len(arms):      # "the response is not monotone": in beta's order, either way
        for name, col in (("medians", "median"), ("turn variation", "turn variation x1e-3")):
            d = np.diff(tv.loc[list(arms), col].to_numpy(float))
            v[f"{name} monotone in beta"] = bool((d >= 0).all() or (d <= 0).all())
    text = _text(v) + "; turn variation " + " / ".join(f"{x:.3g}" for x in v["turn variation x1e-3"].values()) \
        + " x1e-3" + (f"; beta=0.01 vs 0: TV {change:+.0f} %, {tv.loc['beta=0.01', 'slots change']:+g} slots"
                      if v["change %"] else "")
    return claim(v, text, _missing(missing, arms) or ([] if len(s) == len(arms) else ["all"]))
