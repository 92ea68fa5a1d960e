"""Paired statistics (``paper_artifact.claims.stats``): the interval, the counts, the test, the verdict."""
import numpy as np
import pandas as pd
import pytest

from paper_artifact.claims import stats


def test_paired_counts_reduction_and_a_clear_difference():
    b = np.array([50, 60, 70, 80, 90, 100, 110, 120, 130, 140], dtype=float)
    a = b - 20                                     # every layout 20 slots shorter
    c = stats.paired(a, b)
    assert (c["better"], c["tie"], c["worse"]) == (10, 0, 0)
    assert c["reduction_pct"] == pytest.approx(100 * (1 - 75 / 95))
    assert 0 < c["ci_low"] <= c["reduction_pct"] <= c["ci_high"]
    assert c["wilcoxon_p"] < 0.01 and stats.verdict(c) == "lower"
    assert stats.verdict(stats.paired(b, a)) == "higher"


def test_noise_of_a_few_slots_is_a_tie_and_identical_samples_are_degenerate():
    rng = np.random.default_rng(0)
    b = rng.integers(40, 60, 10).astype(float)
    a = b + np.array([3.0, -3.0] * 5)              # +-3 slots, half each way
    assert stats.verdict(stats.paired(a, b)) == "tie"
    same = stats.paired(b, b)
    assert same["ci_low"] == same["ci_high"] == same["reduction_pct"] == 0.0
    assert same["wilcoxon_p"] == 1.0 and same["tie"] == 10


def test_paired_is_reproducible_and_refuses_bad_input():
    a, b = np.arange(10.0) + 1, np.arange(10.0)[::-1] + 3
    assert stats.paired(a, b) == stats.paired(a, b)
    with pytest.raises(ValueError, match="equal-length"):
        stats.paired(a, b[:5])
    with pytest.raises(ValueError, match="NaN"):
        stats.paired(np.r_[a[:-1], np.nan], b)


def test_comparisons_pair_by_scenario_and_pick_the_strongest():
    rows = []
    for s in range(6):
        for m, slots in (("l4v", 40 + s), ("ga", 50 + s), ("mpc", 45 + s), ("dqn", 200)):
            rows.append({"method": m, "value": 1.0, "scenario": s, "completion_slots": slots})
    table = pd.DataFrame(rows).sample(frac=1.0, random_state=1)      # order must not matter
    c = stats.comparisons(table, against=("ga", "dqn", "mpc"))
    strongest = c[c.vs == "strongest"].iloc[0]
    assert strongest.against == "mpc" and strongest.better == 6
    assert strongest.reduction_pct == pytest.approx(100 * (1 - 42.5 / 47.5))
    assert set(c.vs) == {"strongest", "ga", "dqn", "mpc"}


def test_wilcoxon_p_is_scipys_exact_permutation_value():
    from scipy import stats as st
    rng = np.random.default_rng(3)
    cases = [rng.integers(-6, 7, 10).astype(float) for _ in range(6)]        # ties and zeros
    cases += [rng.normal(size=n) for n in (5, 10, 13)]                        # no ties: scipy's exact
    cases += [np.r_[np.zeros(9), 4.0], np.arange(1.0, 11.0), rng.integers(-3, 4, 30).astype(float)]
    for d in cases:
        assert stats.wilcoxon_p(d) == pytest.approx(st.wilcoxon(d, zero_method="zsplit").pvalue, rel=1e-12), d
