"""Fig. 4's measures on planted tables: the pairing, the counts, the fit and the verdicts."""
import math
import numpy as np
import pandas as pd
import pytest

from paper_artifact.areas.fig_alloc_energy import alloc_energy as ae
from paper_artifact.claims import registry as claims
from paper_artifact.runs import experiments as ex


def _alloc_table(learned, equal, K=4, rollouts=1):
    rows = []
    for arm, slots in (("learned", learned), ("equal", equal)):
        for i, s in enumerate(slots):
            for r in range(rollouts):
                rows.append(dict(arm=arm, value=K, scenario=i, rollout=r, completion_slots=s + r,
                                 energy=16.85 * (s + r), success=s < 500, lower_bound=5))
    return pd.DataFrame(rows)


def test_pairs_and_counts():
    t = pd.concat([_alloc_table([30, 40, 500, 20, 60], [50, 50, 60, 30, 55], K=4),
                   _alloc_table([10, 10, 10, 10, 10], [20, 20, 20, 20, 20], K=8, rollouts=2)])
    p = ae.pairs(t)
    assert len(p) == 10 and set(p.rollout) == {0}
    s = ae.pair_summary(p).set_index("K")
    assert s.loc[4, ["improved", "regressed", "tied", "capped a"]].tolist() == [3, 2, 0, 1]
    assert s.loc[4, "reduction %"] == pytest.approx(100 * (1 - 40 / 50))
    assert len(ae.pairs(t, rollouts=range(2))) == 5 + 10
    a1, a2 = ae.measure_A1(t, []), ae.measure_A2(t, [])
    assert a1["value"] == pytest.approx({"K=4": 20.0, "K=8": 50.0})
    assert claims.verdict("A1", a1) == "not reproduced"          # 50 % is outside 29 +- 15
    assert a2["value"]["improved K=4"] == 3 and a2["value"]["learned capped K=4"] == 1
    assert claims.verdict("A2", a2) == "not reproduced"
    planted = {"improved K=4": 4, "improved K=8": 4, "learned capped K=4": 1, "regressed K=8": 1}
    assert claims.verdict("A2", {"value": planted}) == "reproduced"
    b = ae.bootstrap_reduction(p).set_index("K")
    assert b.loc[8, "95 % low"] == b.loc[8, "95 % high"] == pytest.approx(50.0)   # no spread, no interval
    assert b.loc[4, "95 % low"] < 20 < b.loc[4, "95 % high"]


def test_incomplete_allocation_claims_have_no_verdict():
    t = _alloc_table([30, 40, 50, 20, 60], [50, 50, 60, 30, 55], K=4)
    m = ae.measure_A1(t, [type("S", (), {"arm": "learned", "setting": "num_users=8"})()])
    assert not m["complete"] and claims.verdict("A1", m) == "incomplete"   # K=4's 20 % is in band


def _energy_table(slots_by_gamma):
    rows = []
    for arm, slots in slots_by_gamma.items():
        for i, s in enumerate(slots):
            rows.append(dict(arm=arm, scenario=i, completion_slots=s, energy=16.849 * s + 0.001 * i,
                             success=True, updates=2000 if "conv_tol" in arm else 500, converged_at=-1))
    return pd.DataFrame(rows)


def test_energy_measures():
    t = _energy_table({"gamma=0": [40, 50, 30, 45, 38], "gamma=1e-05": [41, 50, 30, 45, 38],
                       "gamma=0.0001": [36, 45, 31, 40, 35], "gamma=0.0003": [39, 52, 30, 45, 38],
                       "gamma=0.001": [42, 50, 33, 45, 38], "gamma=0, conv_tol=0": [30, 30, 30, 30, 30]})
    pts = ae.energy_points(t)
    assert ae.measure_E1(pts, [])["value"] == {"improved at 1e-4": 4, "of": 5}
    assert claims.verdict("E1", ae.measure_E1(pts, [])) == "reproduced"
    e2 = ae.measure_E2(pts, [])["value"]
    assert e2["slots gamma=0"] == 40 and e2["slots gamma=1e-4"] == 36
    e3 = ae.measure_E3(pts, [])
    assert e3["value"] == pytest.approx(1.0, abs=1e-6) and "25 points" in e3["summary"]  # control excluded
    e4 = ae.measure_E4(pts, [])
    assert e4["value"]["monotone"] is False and claims.verdict("E4", e4) == "reproduced"
    c = ae.control_arm(pts)
    assert c[("updates", "gamma=0, conv_tol=0")].eq(2000).all()
    # no mission finished (a short smoke training): one x value, no line; said, not a crash
    capped = ae.energy_points(_energy_table({g: [500] * 5 for g in ("gamma=0", "gamma=1e-05", "gamma=0.0001",
                                                                      "gamma=0.0003", "gamma=0.001")}))
    e3 = ae.measure_E3(capped, [])
    assert math.isnan(e3["value"]) and "no line to fit" in e3["summary"] and "500 slots" in e3["summary"]
    assert claims.verdict("E3", e3) == "not reproduced"


def test_power_facts_match_the_precomputed_ones():
    f = ae.power_facts()
    assert f["energy/slot min"] == pytest.approx(16.8436, abs=1e-3)
    assert f["energy/slot max"] == pytest.approx(16.8490, abs=1e-3)
    assert f["range %"] < 0.05
    cal = ae.power_facts(c_v=ae.C_V_CALIBRATED)
    assert cal["range %"] > 10                    # at the calibrated scale power varies
    s = ae.characteristic_speeds()
    assert 5 < s["max-endurance m/s"] < s["max-range m/s"] < 30


def test_fig4_experiments_are_paired_and_keep_keys():
    for name in ("alloc_paired", "alloc_power", "energy_gamma", "energy_calibrated"):
        sh = ex.shards(ex.get_experiment(name), "paper")
        assert all(s.seed == 0 and s.first % 5 == 0 for s in sh)
    paired = {s.key for s in ex.shards(ex.get_experiment("alloc_paired"), "paper")}
    power = ex.shards(ex.get_experiment("alloc_power"), "paper")
    assert {s.key for s in power if s.first == 0} <= paired      # the first 5 layouts are shared
    assert len(power) == 2 * 2 * 5
    gamma0 = [s for s in ex.shards(ex.get_experiment("energy_gamma"), "paper") if s.arm == "gamma=0"]
    cal0 = [s for s in ex.shards(ex.get_experiment("energy_calibrated"), "paper") if s.arm == "gamma=0"]
    assert gamma0[0].key == cal0[0].key                           # gamma = 0 computed once
    arms = {s.arm: s.options for s in ex.shards(ex.get_experiment("alloc_paired"), "paper")}
    assert arms["learned"]["learn_allocation"] and "learn_allocation" not in arms["equal"]
    assert arms["equal"]["train_noise"] == "resample" and arms["equal, fixed draw"]["train_noise"] == "fixed"
    assert np.isclose(0.2 * ae.C_V_CALIBRATED, 20.0)


def test_no_finished_shard_is_reported_not_guessed():
    gone = [type("S", (), {"arm": a, "setting": "num_users=4"})() for a in ("learned", "gamma=0")]
    empty = pd.DataFrame()
    points = ae.energy_points(empty)
    claims_ = {"A1": ae.measure_A1(empty, gone), "A2": ae.measure_A2(empty, gone), "E1": ae.measure_E1(points, gone),
               "E2": ae.measure_E2(points, gone), "E3": ae.measure_E3(points, gone), "E4": ae.measure_E4(points, gone)}
    assert all(not m["complete"] and claims.verdict(k, m) == "incomplete" for k, m in claims_.items())
    assert ae.pair_summary(ae.pairs(empty)).empty and ae.control_arm(empty).empty
