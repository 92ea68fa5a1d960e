"""Paired statistics for method comparisons.

Every method sees the same layouts (trial ``i`` of a setting is one layout for all), so a
comparison of two methods is a comparison of paired samples.  With the paper's 10 layouts
per setting, a difference of a few slots may be noise; these helpers say how much:

* ``paired``: one comparison (method ``a`` against ``b`` on the same layouts): the medians,
  the reduction ``100 (1 - median a / median b)`` with a paired bootstrap 95 % interval
  (layouts resampled with replacement, both methods together: ``scipy.stats.bootstrap`` with
  ``paired=True``, percentile method), the worse / tie / better layout counts, and the
  Wilcoxon signed-rank p-value of the per-layout differences (``scipy.stats.wilcoxon``,
  zeros split between the ranks, ``zero_method="zsplit"``; 1.0 when every layout ties).
* ``verdict``: "lower" or "higher" when the interval excludes 0, otherwise "tie": the
  reading a claim of "lowest at every setting" needs (a tie is not a reversal).
* ``comparisons``: the per-setting table of a sweep, against the strongest comparator (the
  lowest median, as ``sweeps.reduction`` picks it) and against each comparator.

The bootstrap is seeded (``SEED``) so that a report is reproducible to the digit.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats as _st

__all__ = ["SEED", "RESAMPLES", "paired", "paired_difference", "wilcoxon_p", "verdict", "comparisons"]

SEED = 20261212          # the date the bands were fixed: any fixed number would do
RESAMPLES = 10_000
LEVEL = 0.95


def _reduction(a, b, axis=-1):
    return 100.0 * (1.0 - np.median(a, axis=axis) / np.median(b, axis=axis))


def paired(a, b, *, resamples: int = RESAMPLES, seed: int = SEED) -> dict:
    """``a`` against ``b`` on the same layouts (equal-length arrays, layout ``i`` at index
    ``i``): medians, reduction with its paired bootstrap interval, sign counts, Wilcoxon p.
    ``better`` counts layouts where ``a`` is lower (shorter missions are better)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1 or len(a) == 0:
        raise ValueError(f"paired samples must be two equal-length 1-d arrays, got shapes {a.shape}, {b.shape}")
    if np.isnan(a).any() or np.isnan(b).any():
        raise ValueError("paired samples contain NaN: a diverged or missing run must be flagged, not averaged")
    diff = a - b
    red = float(_reduction(a, b))
    if np.all(a == a[0]) and np.all(b == b[0]):    # degenerate: every resample gives the same value
        lo = hi = red
    else:
        res = _st.bootstrap((a, b), _reduction, paired=True, vectorized=True, n_resamples=resamples,
                            confidence_level=LEVEL, method="percentile", random_state=np.random.default_rng(seed))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    p = 1.0 if np.all(diff == 0) else wilcoxon_p(diff)
    return {"n": len(a), "median_a": float(np.median(a)), "median_b": float(np.median(b)),
            "reduction_pct": red, "ci_low": lo, "ci_high": hi,
            "better": int((diff < 0).sum()), "tie": int((diff == 0).sum()), "worse": int((diff > 0).sum()),
            "wilcoxon_p": p}


def paired_difference(a, b, *, resamples: int = RESAMPLES, seed: int = SEED) -> dict:
    """The median of the per-layout differences ``a - b`` (slots) with its paired bootstrap
    95 % interval (percentile method, layouts resampled), the reading of "the paired median
    difference" in a claim's wording."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if d.ndim != 1 or len(d) == 0 or np.isnan(d).any():
        raise ValueError(f"paired differences must be a non-empty 1-d array without NaN, got shape {d.shape}")
    if np.all(d == d[0]):
        lo = hi = float(d[0])
    else:
        res = _st.bootstrap((d,), np.median, vectorized=True, n_resamples=resamples, confidence_level=LEVEL,
                            method="percentile", random_state=np.random.default_rng(seed))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return {"n": len(d), "median_difference": float(np.median(d)), "ci_low": lo, "ci_high": hi}


_EXACT_MAX = 13    # up to 2^13 sign patterns: scipy's own limit for its exact permutation p-value


def wilcoxon_p(diff) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired differences, zeros split between
    the ranks: ``scipy.stats.wilcoxon(diff, zero_method="zsplit")`` with its default
    method.  For ``n <= 13`` scipy computes it exactly from all ``2^n`` sign patterns (a
    permutation test, exact with ties and zeros too), at about 0.6 s a call; the same
    enumeration is done here in one vectorised step (tested equal to scipy's)."""
    d = np.asarray(diff, dtype=float)
    n = len(d)
    if n > _EXACT_MAX:
        return float(_st.wilcoxon(d, zero_method="zsplit").pvalue)
    ranks = _st.rankdata(np.abs(d))
    zero = ranks[d == 0].sum() / 2
    signs = (np.arange(2 ** n)[:, None] >> np.arange(n)) & 1       # every sign pattern, [2^n, n]
    null = np.where(signs == 1, ranks * (d != 0), 0.0).sum(1) + zero
    obs = ranks[d > 0].sum() + zero
    gamma = abs(obs) * 100 * np.finfo(float).eps                     # scipy's tolerance for equal values
    less, greater = np.mean(null <= obs + gamma), np.mean(null >= obs - gamma)
    return float(min(1.0, 2 * min(less, greater)))


def verdict(c: dict) -> str:
    """"lower" / "higher" (``a`` against ``b``) when the reduction's interval excludes 0,
    else "tie"."""
    if c["ci_low"] > 0:
        return "lower"
    if c["ci_high"] < 0:
        return "higher"
    return "tie"


def comparisons(table: pd.DataFrame, method: str = "l4v", against=None, *,
                resamples: int = RESAMPLES, seed: int = SEED) -> pd.DataFrame:
    """Per setting (``value``) of a tidy result table: ``method`` against each method of
    ``against`` (default: the paper's comparators) and against the strongest of them
    (``vs = "strongest"``, the lowest median), paired by ``scenario``.  Columns: value,
    vs, against, n, medians, reduction_pct, ci_low, ci_high, better/tie/worse,
    wilcoxon_p, verdict."""
    from paper_artifact.methods import names
    against = tuple(against) if against is not None else names("comparators")
    rows = []
    for value, t in table.groupby("value", sort=True):
        wide = t.pivot_table(index="scenario", columns="method", values="completion_slots", aggfunc="first")
        if method not in wide:
            continue
        others = [m for m in against if m in wide and wide[m].notna().all()]
        if not others:
            continue
        strongest = min(others, key=lambda m: (float(wide[m].median()), others.index(m)))
        for vs, m in [("strongest", strongest)] + [(m, m) for m in others]:
            c = paired(wide[method].to_numpy(), wide[m].to_numpy(), resamples=resamples, seed=seed)
            rows.append({"value": value, "vs": vs, "against": m, **c, "verdict": verdict(c)})
    return pd.DataFrame(rows)
