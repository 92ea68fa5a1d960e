"""The attribution study: its experiment reuses the committed shards, its arm table
compares each arm with its method's artifact arm and with L4V, its rollout counts come
from the rows' own columns."""
import json

import numpy as np
import pandas as pd
import pytest

from paper_artifact.areas.attribution import attribution as at
from paper_artifact.runs import experiments as ex


def test_arms_that_equal_an_existing_shard_have_its_key():
    exp = ex.get_experiment("attribution")
    shards = ex.shards(exp, "paper")
    assert len(shards) == len(at.ARMS) * len(at.SETTINGS)            # each arm runs only its method
    assert all(s.method == at.ARMS[s.arm][0] and s.options == at.ARMS[s.arm][1] for s in shards)
    key = {(s.arm, s.value): s.key for s in shards}
    sweep = {(s.method, s.value): s.key for name in ("sweep_area", "sweep_gain") for s in
             ex.shards(ex.get_experiment(name), "paper")}
    for setting, value in (("default", 10.0), ("L=25", 25.0)):
        assert key[("GA", setting)] == sweep[("ga", value)] and key[("L4V", setting)] == sweep[("l4v", value)]
    assert key[("GA", "eta=0.5")] == sweep[("ga", 0.5)] and key[("L4V", "eta=0.5")] == sweep[("l4v", 0.5)]
    released = {s.value: s.key for s in ex.shards(ex.get_experiment("released_ga_area"), "paper")}
    assert key[("GA released", "default")] == released[10.0] and key[("GA released", "L=25")] == released[25.0]
    assert len(set(key.values())) == len(key)                         # no shard computed twice
    assert {s.n for s in ex.shards(exp, "smoke")} == {2}


def _rows(arm, slots, method=None, **extra):
    method = method or at.ARMS[arm][0]
    return [{"arm": arm, "method": method, "scenario": i, "completion_slots": x, "success": x < 500,
             "world.horizon": 500, "train_seconds": 2.0, "exec_seconds": 0.5, "updates": 100,
             "fitness_evaluations": 3000, "budget": "{}", **{k: v[i] for k, v in extra.items()}}
            for i, x in enumerate(slots)]


def test_arm_table_pairs_each_arm_with_its_artifact_arm_and_with_l4v():
    base = np.arange(50.0, 60.0)
    rows = pd.DataFrame(_rows("GA", base) + _rows("GA released", base + 30, released_eval_slots=base + 20)
                        + _rows("L4V", base + 5, diverged=[False] * 10)
                        + _rows("L4V best", base + 5 - (np.arange(10) % 2), diverged=[True] + [False] * 9)
                        + _rows(at.REPAIRED, base - 2)
                        ).sample(frac=1.0, random_state=0)              # order must not matter
    t = at.arm_table(rows).set_index("arm")
    assert list(t.index) == ["GA", "GA released", "L4V", "L4V best", at.REPAIRED, "GA released, released scoring"]
    # the repaired L4V against each comparator arm, never against an L4V arm
    assert t.at["GA", "rep_better"] == 10 and t.at["GA", "rep_verdict"] == "lower"
    assert t.at["GA released", "rep_reduction_pct"] == pytest.approx(100 * (1 - 52.5 / 84.5))
    assert pd.isna(t.at["L4V best", "rep_verdict"]) and t.at[at.REPAIRED, "diff_better"] == 10
    shown = at.display(t.reset_index()).set_index("arm")
    assert shown.at["GA", "L4V repaired better/tie/worse"] == "10/0/0" and shown.at["L4V", "L4V repaired Wilcoxon p"] == "–"
    assert t.at["GA released", "diff_worse"] == 10 and t.at["GA released", "diff_verdict"] == "higher"
    assert pd.isna(t.at["GA", "diff_verdict"])                         # no comparison with itself
    assert t.at["GA", "l4v_worse"] == 10 and t.at["GA released", "l4v_better"] == 10
    assert t.at["GA released", "l4v_reduction_pct"] == pytest.approx(100 * (1 - 59.5 / 84.5))
    # the reading: the same run through the released evaluation column
    assert t.at["GA released, released scoring", "median"] == 74.5
    assert t.at["L4V best", "diff_better"] == 5 and t.at["L4V best", "diff_tie"] == 5
    assert pd.isna(t.at["L4V best", "l4v_verdict"])                    # L4V is not compared with itself
    assert (t.at["L4V best", "diverged"], t.at["L4V", "diverged"]) == (1, 0)
    assert t.at["GA", "rollouts"] == 3001 and t.at["L4V", "rollouts"] == 101 and t.at["GA", "seconds"] == 2.5


def test_rollouts_are_counted_from_each_methods_own_columns():
    rows = pd.DataFrame([
        {"method": "l4v", "updates": 80, "diverged": True},
        {"method": "ga", "fitness_evaluations": 1234},
        {"method": "mpc", "updates": 40, "budget": json.dumps({"inner_steps": 5})},
        {"method": "mpc", "updates": 40, "budget": "{}"},
        {"method": "sca", "updates": 7},
        {"method": "tsp", "updates": 0},
        {"method": "dqn", "episodes": 12},
    ])
    assert at.rollouts(rows).tolist() == [82, 1235, 200, 1000, 8, 1, 13]
    assert set(at.ROLLOUT_KIND) >= set(rows.method)


def test_released_sweep_swaps_only_gas_rows():
    sweep = pd.DataFrame({"method": ["l4v", "ga", "mpc"], "completion_slots": [1, 2, 3]})
    rel = pd.DataFrame({"method": ["ga"], "completion_slots": [9]})
    out = at.released_sweep(sweep, rel)
    assert sorted(zip(out.method, out.completion_slots)) == [("ga", 9), ("l4v", 1), ("mpc", 3)]
    assert list(at.released_sweep(sweep, pd.DataFrame()).method) == ["l4v", "mpc"]


def test_arms_option_names_a_bad_arm(capsys):
    with pytest.raises(SystemExit):
        ex.main(["attribution", "--profile", "smoke", "--arms", "GA", "GA nope"])
    assert "--arms ['GA nope'] are not arms of attribution" in capsys.readouterr().err


def test_a_comparators_released_arm_is_one_line():
    from paper_artifact.areas.attribution.experiments import with_artifact_arms
    arms = with_artifact_arms({"GA": ("ga", {}), "A2C released": ("a2c", {"max_slots": 1000})})
    assert list(arms) == ["GA", "A2C", "A2C released"] and arms["A2C"] == ("a2c", {})
    assert at.artifact_arm("ga") == "GA" and at.artifact_arm("l4v") == "L4V"


def test_seconds_name_the_machines_they_were_measured_on():
    """Shards of one table can come from different machines; the seconds say which."""
    rows = pd.DataFrame(_rows("GA", np.arange(50.0, 60.0), machine=["cpu A"] * 5 + ["cpu B"] * 5)
                        + _rows("L4V", np.arange(40.0, 50.0), machine=["cpu A"] * 10))
    t = at.arm_table(rows).set_index("arm")
    assert t.at["GA", "machine"] == "cpu A; cpu B" and t.at["L4V", "machine"] == "cpu A"
    assert at.display(t.reset_index()).set_index("arm").at["GA", "machine"] == "cpu A; cpu B"
    cost = at.compute_cost(rows).set_index("method")
    assert cost.at["ga", "machine"] == "cpu A; cpu B" and cost.at["l4v", "seconds"] == 2.5
    assert at.machines(rows.drop(columns="machine")) == "not recorded"
