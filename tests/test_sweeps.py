"""The sweep analysis behind Figs. area/noise and density/gain, on hand-made tables."""
import itertools

import pandas as pd
import pytest

from paper_artifact import methods
from paper_artifact.areas.sweeps import results as sweeps


def _table(medians: dict, param="area_size", rates=None):
    """One row per (method, value, scenario) with completion = the given median for all
    3 scenarios (so the median is exact), avg_rate = 1 / completion unless given."""
    rows = []
    for (m, v), t in medians.items():
        for i in range(3):
            rows.append({"method": m, "param": param, "value": v, "scenario": i, "completion_slots": t,
                         "avg_rate": (rates or {}).get((m, v), 1.0 / t), "success": t < 500,
                         "lower_bound": 10.0 + i})
    return pd.DataFrame(rows)


VALUES = (5.0, 10.0, 15.0, 20.0, 25.0)


def _full(l4v=lambda v: 2 * v, others=lambda m, v: 4 * v + 10 * (1 + methods.names("paper").index(m))):
    med = {}
    for m, v in itertools.product(methods.names("paper") + methods.names("extra"), VALUES):
        med[(m, v)] = l4v(v) if m == "l4v" else others(m, v) if m in methods.names("paper") else v
    return med


def test_summary_medians_quartiles_and_shared_lower_bound():
    s = sweeps.summarize(_table({("l4v", 5.0): 20, ("ga", 5.0): 30}))
    row = s[s.method == "l4v"].iloc[0]
    assert (row.n, row.completion_median, row.success) == (3, 20, 1.0)
    assert row.lower_bound_median == 11.0 and row.lower_bound_q25 == 10.5  # one bound per layout


def test_reduction_uses_only_the_paper_comparators():
    s = sweeps.summarize(_table(_full()))
    red = sweeps.reduction(s).set_index("value")
    # TSP (median = v) beats L4V (2v) but is not a paper comparator; GA (4v + 20) is strongest
    assert (red.strongest == "ga").all()
    assert red.at[5.0, "reduction_pct"] == pytest.approx(100 * (1 - 10 / 40))


def test_lowest_everywhere_names_the_failing_setting():
    med = _full()
    med[("l4v", 15.0)] = 100.0                    # above GA's 80 there
    low = sweeps.lowest_everywhere(sweeps.summarize(_table(med)))
    assert (low["holds"], low["of"]) == (4, 5)
    assert low["failing"] == ["area_size=15: l4v 100 vs ga 80"]


def test_a_tie_is_not_lowest():
    med = _full()
    med[("l4v", 5.0)] = med[("ga", 5.0)]
    assert sweeps.lowest_everywhere(sweeps.summarize(_table(med)))["holds"] == 4


def test_monotone_is_strict_and_counts_every_neighbouring_pair():
    med = _full()
    s = sweeps.summarize(_table(med))
    assert sweeps.monotone(s, "completion_median", increasing=True) == {"holds": 24, "of": 24, "failing": []}
    med[("dqn", 20.0)] = med[("dqn", 15.0)]       # a flat step fails "rises"
    m = sweeps.monotone(sweeps.summarize(_table(med)), "completion_median", increasing=True)
    assert (m["holds"], m["of"]) == (23, 24)
    assert m["failing"] == ["dqn: 90 at 15 -> 90 at 20"]   # 4 * 15 + 30
    assert sweeps.monotone(s, "completion_median", increasing=False)["holds"] == 0


def test_same_ordering_detects_a_swap_in_rates():
    med = _full()
    assert sweeps.same_ordering(sweeps.summarize(_table(med)))["holds"] == 5
    rates = {(m, v): 1.0 / t for (m, v), t in med.items()}
    rates[("ga", 10.0)] = 10.0                        # GA now has the highest rate at L = 10
    order = sweeps.same_ordering(sweeps.summarize(_table(med, rates=rates)))
    assert (order["holds"], len(order["failing"])) == (4, 1) and order["failing"][0].startswith("10:")


def test_claims_of_the_area_sweep_and_incompleteness():
    med = _full()
    claims = sweeps.measure_claims("sweep_area", _table(med), VALUES)
    assert set(claims) == {"lowest", "reduction", "growth", "ordering"}
    assert claims["lowest"]["complete"] and claims["lowest"]["value"]["holds"] == 5
    assert claims["reduction"]["value"] == pytest.approx({"5": 75.0, "25": 100 * (1 - 50 / 120)})
    assert claims["growth"]["value"]["a2c"] == pytest.approx((4 * 25 + 40) / (4 * 5 + 40))
    # DQN absent at two settings: every claim that needs all paper methods is incomplete
    partial = {k: t for k, t in med.items() if not (k[0] == "dqn" and k[1] in (5.0, 10.0))}
    claims = sweeps.measure_claims("sweep_area", _table(partial), VALUES)
    assert not claims["lowest"]["complete"] and claims["lowest"]["missing"] == ["dqn at 2 of 5 settings"]
    assert claims["growth"]["complete"]                   # needs A2C and DDPG only
    # L4V absent at one setting: that setting is neither a success nor a counterexample
    partial = {k: t for k, t in med.items() if k != ("l4v", 15.0)}
    claims = sweeps.measure_claims("sweep_area", _table(partial), VALUES)
    assert claims["lowest"]["value"]["holds"] == claims["lowest"]["value"]["of"] == 4
    assert claims["lowest"]["missing"] == ["l4v at 15"] and claims["ordering"]["value"]["failing"] == []
    mono = sweeps.monotone(sweeps.summarize(_table(partial)), "completion_median", increasing=True)
    # no comparator at all at two settings (only L4V ran there): reductions exist elsewhere only
    only_l4v = {k: t for k, t in med.items() if k[0] == "l4v" or k[1] not in (20.0, 25.0)}
    red = sweeps.reduction(sweeps.summarize(_table(only_l4v)))
    assert red.value.tolist() == [5.0, 10.0, 15.0]
    claims = sweeps.measure_claims("sweep_area", _table(only_l4v), VALUES)
    assert set(claims["reduction"]["value"]) == {"5"} and claims["growth"]["value"] == {}
    assert mono["failing"] == [] and mono["of"] == 23


def test_every_sweep_measures_its_claims():
    ids = {}
    for sweep, param in sweeps.SWEEP_PARAM.items():
        ids[sweep] = set(sweeps.measure_claims(sweep, _table(_full(), param=param), VALUES))
    assert ids == {"sweep_area": {"lowest", "reduction", "growth", "ordering"},
                   "sweep_noise": {"lowest", "reduction", "monotone"}, "sweep_density": {"lowest", "reduction", "rate"},
                   "sweep_gain": {"monotone", "lowest", "reduction", "rate"}}
    # each declared sweep claim names one of them
    from paper_artifact.areas.sweeps import claims as area_sweeps
    assert {(c.reads[0], w) for c in area_sweeps.S for w in [area_sweeps._STATES[c.id][1]]} == \
        {(s, w) for s, ws in ids.items() for w in ws}
    with pytest.raises(ValueError, match="unknown sweep 'sweep_x'; valid: sweep_area"):
        sweeps.measure_claims("sweep_x", _table(_full()), VALUES)


def test_extra_evidence_against_tsp_and_sca():
    e = sweeps.extra_evidence(_table(_full()))
    assert set(e.method) == {"tsp", "sca"} and not e.l4v_lower.any()   # medians v < 2v
    assert e.l4v_reduction_pct.iloc[0] == pytest.approx(-100.0)


def test_released_overlay_degrades_gracefully(tmp_path):
    assert sweeps.released_summary(tmp_path / "absent.csv") is None
    (tmp_path / "r.csv").write_text("method,param,value,n,ts_median,ts_q25,ts_q75,rate_median\n"
                                    "dso,sigma,0.1,10,50,40,60,0.2\nga,h_unit,1.0,10,80,70,90,0.1\n")
    r = sweeps.released_summary(tmp_path / "r.csv")
    assert list(zip(r.method, r.param)) == [("l4v", "sigma2"), ("ga", "eta")]
    assert r.completion_median.tolist() == [50, 80]
