"""Fig. 6 (c, d, e)'s measures on planted tables: the summaries, the pairing and the verdicts
of R3, R4, R5 and H3 against their pre-registered bands."""
import numpy as np
import pandas as pd
import pytest

from paper_artifact.claims import registry as claims
from paper_artifact.areas.fig_stress import structural as st
from paper_artifact.runs import experiments as ex


def _rows(arm, slots, value=None, **cols):
    n = len(slots)
    return pd.DataFrame({"arm": arm, "value": value, "scenario": np.arange(n) // 5, "rollout": np.arange(n) % 5,
                         "completion_slots": slots, "success": np.asarray(slots) < 500,
                         "lower_bound": 10, "updates": 100, **cols})


def _fleet(one, two, L=10.0):
    a = _rows("M=1", one, L, fleet_distance=14.0, min_separation=np.nan)
    b = _rows("M=2", two, L, fleet_distance=10.0, min_separation=0.7)
    return pd.concat([a, b], ignore_index=True)


def test_fleet_measure_and_verdicts():
    planted = _fleet([500] * 15 + [300] * 10, [50] * 21 + [500] * 4)
    rows = st.fleet_rows(pd.concat([planted, _fleet([60] * 25, [40] * 25, L=20.0)]))
    s = st.fleet_summary(rows).set_index(["L", "arm"])
    assert s.loc[(10.0, "M=1"), "median"] == 500 and s.loc[(10.0, "M=1"), "success %"] == 40
    assert s.loc[(10.0, "M=2"), "success %"] == 84 and s.loc[(10.0, "M=2"), "median fleet distance"] == 10
    p = st.fleet_pairs(rows).set_index("L")
    assert p.loc[10.0, "a faster"] == 21 and p.loc[20.0, "pairs"] == 25
    m = st.measure_R3(rows, [])
    assert m["value"]["median one"] == 500 and m["value"]["success two"] == 84
    assert claims.verdict("R3", m) == "reproduced"       # judged on L = 10 only
    nominal = st.measure_R3(st.fleet_rows(_fleet([60] * 25, [40] * 25)), [])
    assert claims.verdict("R3", nominal) == "not reproduced"   # one AAV far from the cap
    gone = type("S", (), {"arm": "M=2", "setting": "area_size=10.0", "value": 10.0})()
    assert claims.verdict("R3", st.measure_R3(rows, [gone])) == "incomplete"


def test_nofly_measure_and_verdicts():
    unaware = _rows("unaware", [500] * 25, collided=[True] * 20 + [False] * 5, min_clearance=-0.95,
                    completion_raw=[45] * 25)
    unaware.loc[20:, "completion_slots"] = 46
    unaware["success"] = unaware.completion_slots < 500
    aware = _rows("aware", [46] * 25, collided=False, min_clearance=0.48, completion_raw=46)
    t = pd.concat([unaware, aware], ignore_index=True)
    s = st.nofly_summary(t).set_index("arm")
    assert s.loc["unaware", "collision %"] == 80 and s.loc["unaware", "safe completion %"] == 20
    assert s.loc["unaware", "median slots ignoring collisions"] == 45
    m = st.measure_R4(t, [])
    assert m["value"]["clearance unaware"] == -0.95 and claims.verdict("R4", m) == "reproduced"
    t.loc[t.arm == "aware", "collided"] = [True] * 10 + [False] * 15      # 40 % collisions: outside 0 +- 20
    assert claims.verdict("R4", st.measure_R4(t, [])) == "not reproduced"


def test_zeroshot_measures_and_verdicts():
    z = _rows("zero-shot", [65] * 30 + [60] * 15 + [97] * 15, exec_seconds=0.05, pretrain_seconds=400.0,
              train_seconds=0.0, machine="test machine")
    m = st.measure_R5(z, [])
    assert m["value"]["complete %"] == 100 and m["value"]["median"] == 65
    assert claims.verdict("R5", m) == "reproduced" and claims.verdict("H3", st.measure_H3(z, [])) == "reproduced"
    slow = z.assign(pretrain_seconds=500.0)                          # wall-clock above the paper's 453 s
    assert claims.verdict("R5", st.measure_R5(slow, [])) == "not reproduced"
    assert claims.verdict("H3", st.measure_H3(slow, [])) == "reproduced"
    failing = z.copy()
    failing.loc[:14, ["completion_slots", "success"]] = [500, False]  # 45/60 = 75 %: outside 100 +- 20
    assert claims.verdict("H3", st.measure_H3(failing, [])) == "not reproduced"
    ref = _rows("", [50] * 60, exec_seconds=1.0, train_seconds=30.0).assign(method="l4v_fleet")
    rows = st.zeroshot_rows(z, ref)
    assert set(rows.label) == {"zero-shot", "per-layout L4V", "lower bound (certified)"}
    a = st.amortisation(rows).set_index("against")
    assert a.loc["per-layout L4V", "median ratio"] == pytest.approx(65 / 50)
    assert a.loc["lower bound (certified)", "median ratio"] == pytest.approx(6.5)
    summary = st.zeroshot_summary(rows).set_index("arm")
    assert summary.loc["zero-shot", "completed"] == 60 and summary.loc["zero-shot", "pretrain s"] == 400
    assert claims.verdict("R5", st.measure_R5(z.iloc[:0], [])) == "incomplete"

    # the time judged is the shard's (the run that made the policy); a dedicated re-timing stands beside it
    timed = st.measure_R5(slow, [], {"seconds": 300.0, "load": [2.0, 2.0, 2.0], "machine": "test machine"})
    assert timed["value"]["pretrain seconds"] == 500.0 and timed["value"]["pretrain seconds timed alone"] == 300.0
    assert claims.verdict("R5", timed) == "not reproduced" and "timed alone 300 s" in timed["summary"]
    assert [p.holds for p in claims.get("R5").parts(timed["value"]) if p.name == "pretrain seconds"] == [False]
    assert claims.verdict("R5", st.measure_R5(z, [], {"seconds": 900.0})) == claims.verdict("R5", st.measure_R5(z, []))


def test_pretrain_timing_is_used_only_for_the_committed_shard_bit_for_bit(tmp_path):
    import json
    from paper_artifact.runs import shard
    assert st.pretrain_timing("smoke") is None
    assert st.pretrain_timing("paper", root=tmp_path) is None            # no benchmark record
    base = [s for s in shard.shards(ex.get_experiment("zeroshot"), "paper") if s.arm == "zero-shot"][0]
    rec = {"shard": base.path(tmp_path / "data").with_suffix(".pt").name, "seconds": 299.0,
           "bit_identical_to_committed": True, "load_average_before": [1.0, 1.0, 1.0], "machine": "m"}
    path = tmp_path / st.BENCH_PRETRAIN
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(rec))
    assert st.pretrain_timing("paper", root=tmp_path)["seconds"] == 299.0
    path.write_text(json.dumps({**rec, "bit_identical_to_committed": False}))
    assert st.pretrain_timing("paper", root=tmp_path) is None            # another computation
    path.write_text(json.dumps({**rec, "shard": "000000000000__trials0-19.pt"}))
    assert st.pretrain_timing("paper", root=tmp_path) is None            # another shard


def test_several_experiments_run_in_one_process_in_order(monkeypatch):
    from paper_artifact.runs import experiments as ex
    seen = []
    monkeypatch.setattr(ex, "run", lambda exp, profile, **kw: seen.append(exp.name) or pd.DataFrame(
        {"method": ["x"], "arm": [""], "value": [""], "completion_slots": [1]}))
    assert ex.main(["zeroshot", "nofly", "fleet", "--profile", "smoke"]) == 0
    assert seen == ["zeroshot", "nofly", "fleet"]
    with pytest.raises(SystemExit):
        ex.main(["fleet", "nofly", "--values", "10", "--profile", "smoke"])
