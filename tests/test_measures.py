"""The claim measures of the areas' claims modules (S15, P1-P3, H1, H2, V1), the theory
rows they read (``theory``), and Fig. 5 (``areas.fig_traj.figure``).

Each measure is checked on small hand-made rows whose answer is known (including rows
that must give "not reproduced" or "incomplete"), and V1's instance rule and mission
lengths on the committed ``baselines_default`` shards.
"""
import math

import matplotlib
import numpy as np
import pandas as pd
import pytest

from paper_artifact.areas.fig_traj import claims as area_fig_traj
from paper_artifact.areas.l4v_default import claims as area_l4v_default
from paper_artifact.areas.sweeps import claims as area_sweeps
from paper_artifact.areas.tab_compute import claims as area_tab_compute
from paper_artifact.claims import registry as claims
from paper_artifact.areas.fig_traj import claims as M
from paper_artifact.runs import experiments as ex
from paper_artifact.report import run
from paper_artifact.areas.l4v_default import theory
from paper_artifact.areas.fig_traj import figure as trajfig
from paper_artifact.claims.bands import Below, NearEach, Percent
from paper_artifact.world.model import sample_scenarios

matplotlib.use("Agg")


# the measures of this file's claims, by id
MEASURES = {"S15": area_l4v_default.default_median, "P1": area_l4v_default.gradient_agreement,
            "P2": area_l4v_default.growth_order, "P3": area_l4v_default.descent,
            "H1": area_sweeps.largest_reduction, "H2": area_tab_compute.default_execution,
            "V1": area_fig_traj.shared_instance}


def test_every_claim_has_a_measure_and_a_rendered_notebook():
    for c in claims.CLAIMS + claims.OWN:
        assert c.measure is not None, f"{c.id} has no measure"
        assert c.notebook in run.NOTEBOOKS, f"{c.id}: notebook {c.notebook!r} is not rendered"
        assert hasattr(c.band, "parts") and c.band.parts(None), f"{c.id} is measured but its band has no parts"


# ---------------------------------------------------------------------------
# the new bands
# ---------------------------------------------------------------------------

def test_near_each_percent_and_below_bands():
    b = NearEach({"l4v": 51.0, "ga": 118.0})
    assert b.check({"l4v": 66.2, "ga": 82.7}) and not b.check({"l4v": 66.4, "ga": 118.0})
    assert not b.check({"l4v": 51.0})                        # a method absent
    assert b.fails_already({"ga": 56.0}) and not b.fails_already({"ga": 118.0})
    p = Percent(65.0)
    assert p.check(50.0) and p.check(80.0) and not p.check(49.9)
    assert not hasattr(p, "fails_already")       # a largest reduction can still grow
    lim = Below({"product slope": 1.0, "slots above bound": 0}, "growth order")
    assert lim.check({"product slope": 1.0, "slots above bound": 0})
    assert not lim.check({"product slope": 1.01, "slots above bound": 0})
    assert not lim.check({"product slope": 0.5, "slots above bound": 1})
    assert not lim.check({"product slope": 0.5})


# ---------------------------------------------------------------------------
# S15, P1-P3 (l4v_default)
# ---------------------------------------------------------------------------

def test_s15_is_the_median_with_iqr():
    m = MEASURES["S15"](pd.DataFrame({"completion_slots": [40, 50, 60, 500]}))
    assert m["value"] == 55.0 and m["complete"] and "55 slots" in m["summary"] and "4 layouts" in m["summary"]


def _checks(ad_adj, ad_fd):
    return pd.DataFrame({"scenario": [0] * len(ad_adj), "channel": ["a", "b"][:len(ad_adj)],
                         "max rel. diff AD vs adjoint": ad_adj, "max rel. diff AD vs FD": ad_fd})


def test_p1_takes_the_largest_difference_and_fails_on_disagreement():
    m = MEASURES["P1"](_checks([1e-15, 2e-15], [1e-8, 3e-8]))
    assert m["value"] == {"AD vs adjoint": 2e-15, "AD vs FD": 3e-8}
    assert claims.verdict("P1", m) == "reproduced"
    assert claims.verdict("P1", MEASURES["P1"](_checks([1e-15, 2e-15], [1e-8, 0.01]))) == "not reproduced"
    assert claims.verdict("P1", MEASURES["P1"](_checks([], []))) == "incomplete"


def test_p2_steepest_slope_and_bound_violations():
    rows = pd.DataFrame({"scenario": [0, 1], "slots": [20, 30], "product slope": [0.4, 0.9],
                         "co-state slope": [1.9, 1.2], "slots above bound": [0, 0]})
    m = MEASURES["P2"](rows)
    assert m["value"] == {"product slope": 0.9, "co-state slope": 1.9, "slots above bound": 0}
    assert claims.verdict("P2", m) == "reproduced"
    geometric = rows.assign(**{"co-state slope": [2.5, 1.2]})
    assert claims.verdict("P2", MEASURES["P2"](geometric)) == "not reproduced"
    over = rows.assign(**{"slots above bound": [0, 3]})
    assert claims.verdict("P2", MEASURES["P2"](over)) == "not reproduced"


def test_growth_slopes_count_slots_above_the_proofs_bound():
    k = np.arange(1, 21, dtype=float)
    g = pd.DataFrame({"k": k, "prod_norm": k, "prod_bound": k, "costate_norm": k ** 2, "costate_bound": k ** 2})
    s = theory.growth_slopes({0: g, 1: g.assign(prod_norm=np.where(k > 18, 2 * k, k))})
    assert s["product slope"].iloc[0] == pytest.approx(1.0) and s["co-state slope"].iloc[0] == pytest.approx(2.0)
    assert list(s["slots above bound"]) == [0, 2]


def _steps(holds):
    return pd.DataFrame([{"scenario": 0, "channel": "d", "r": r, "holds": h, "judged": r <= theory.JUDGED_RATIO}
                         for r, h in zip(theory.STEP_RATIOS, holds)])


def test_p3_judges_only_the_small_steps():
    # a large step breaking the inequality is expected (zeta > 1/L_g) and not judged
    m = MEASURES["P3"](_steps([False, False, True, True, True, True]))
    assert m["value"] == {"holds": 4, "of": 4} and claims.verdict("P3", m) == "reproduced"
    assert "up to r = 0.001" in m["summary"]
    m = MEASURES["P3"](_steps([False, True, False, True, True, True]))
    assert m["value"] == {"holds": 3, "of": 4} and claims.verdict("P3", m) == "not reproduced"
    assert "up to r = 0.0001" in m["summary"]


def test_descent_checks_rows_follow_the_inequality():
    """On a committed trained policy (a short objective, to stay quick): one row per
    channel and step, ``holds`` exactly the inequality, and the smallest step's decrease
    close to first order (twice the guaranteed amount)."""
    exp = ex.get_experiment("l4v_default")
    art = ex.load_artifacts(exp, "paper")[("l4v", None)]
    world = ex.shards(exp, "paper")[0].world
    rows = theory.descent_checks(art["policy_state"], sample_scenarios(world, 1, exp.seed), world,
                                 cases=1, slots=12, ratios=(1e-1, 1e-5))
    assert len(rows) == 2 * len(theory.CHANNELS)
    assert (rows.holds == (rows["J after"] <= rows["J before"] - rows["zeta/2 |grad|^2"])).all()
    small = rows[rows.r == 1e-5]
    assert small.holds.all()
    assert (small.decrease / small["zeta/2 |grad|^2"]).to_numpy() == pytest.approx(2.0, abs=0.05)


# ---------------------------------------------------------------------------
# H1, H2 (headline)
# ---------------------------------------------------------------------------

def _sweep(value_medians, param="num_users"):
    """A sweep table with one layout per setting: ``{value: {method: slots}}``."""
    rows = [{"method": m, "param": param, "value": v, "scenario": 0, "completion_slots": c, "avg_rate": 1.0 / c,
             "success": c < 500, "lower_bound": 10} for v, meds in value_medians.items() for m, c in meds.items()]
    return pd.DataFrame(rows)


def test_h1_is_the_largest_reduction_against_the_strongest_comparator():
    full = {"l4v": 50, "ga": 60, "dqn": 200, "a2c": 300, "ddpg": 250, "mpc": 55}
    results = {"sweep_density": (_sweep({2: full, 4: {**full, "l4v": 20}}), []),
               "sweep_area": (_sweep({5: {**full, "mpc": 100, "ga": 100}}, "area_size"), []),
               "sweep_noise": (_sweep({0.1: full}, "sigma2"), []), "sweep_gain": (_sweep({1.0: full}, "eta"), [])}
    m = MEASURES["H1"](results)
    # K=4: strongest is MPC 55, 100 (1 - 20/55) = 63.6 %; L=5: 100 (1 - 50/100) = 50 %
    assert m["value"] == pytest.approx(100 * (1 - 20 / 55)) and m["complete"]
    assert "num_users=4" in m["summary"] and "MPC 55" in m["summary"]
    assert claims.verdict("H1", m) == "reproduced"
    # a missing sweep leaves it incomplete, even below the band (the maximum may still grow)
    low = {k: v for k, v in results.items() if k != "sweep_density"}
    m = MEASURES["H1"](low)
    assert m["value"] == pytest.approx(50.0) and m["missing"] == ["sweep_density (not loaded)"]
    m = MEASURES["H1"]({**low, "sweep_area": (_sweep({5: full}, "area_size"), [])})
    assert claims.verdict("H1", m) == "incomplete"


def test_h2_is_l4v_single_execution():
    t = pd.DataFrame({"method": ["l4v", "mpc"], "exec_single_s": [0.00612, 9.6], "median_slots": [48.0, 58.0]})
    m = MEASURES["H2"](t)
    assert m["value"] == {"l4v exec": 0.00612} and claims.verdict("H2", m) == "reproduced"
    assert claims.verdict("H2", MEASURES["H2"](t.assign(exec_single_s=[0.06, 9.6]))) == "not reproduced"
    m = MEASURES["H2"](t.assign(exec_single_s=[math.nan, 9.6]))
    assert not m["complete"] and m["missing"] == ["l4v exec (alone)"]


# ---------------------------------------------------------------------------
# V1 and Fig. 5
# ---------------------------------------------------------------------------

def _layouts(l4v, ga=None):
    ga = ga or [100] * len(l4v)
    return pd.DataFrame([{"method": m, "scenario": i, "completion_slots": c}
                         for m, cs in (("l4v", l4v), ("ga", ga)) for i, c in enumerate(cs)])


def test_v1_instance_is_the_upper_median_lowest_index_on_ties():
    assert M.v1_instance(_layouts([87, 29, 42, 41, 57, 57, 45, 51, 52, 27])) == 7
    assert M.v1_instance(_layouts([10, 30, 20])) == 2                 # odd: the median
    assert M.v1_instance(_layouts([5, 9, 9, 1])) == 1                 # upper median 9, first of the tie
    # the comparators cannot move the choice
    assert M.v1_instance(_layouts([10, 30, 20], ga=[1, 1, 900])) == 2
    with pytest.raises(ValueError, match="no l4v rows"):
        M.v1_instance(pd.DataFrame({"method": ["ga"], "scenario": [0], "completion_slots": [50]}))


def test_largest_gap_instance():
    assert M.largest_gap_instance(_layouts([50, 40, 60], ga=[55, 50, 70])) == 1   # leads 5, 10, 10


@pytest.fixture(scope="module")
def default_rows():
    return ex.run("baselines_default", "paper", compute=False)


def test_v1_on_committed_shards_is_layout_7_and_reads_the_shards(default_rows):
    assert M.v1_instance(default_rows) == 7
    m = MEASURES["V1"](default_rows)
    assert list(m["value"]) == ["l4v", "mpc", "ga", "dqn", "ddpg", "a2c"] and m["complete"]
    assert m["value"]["l4v"] == 51.0
    on_7 = default_rows[default_rows.scenario == 7].set_index("method").completion_slots
    assert m["value"] == {k: float(on_7[k]) for k in m["value"]}
    assert m["summary"].startswith("layout 7: L4V 51, MPC ")


def test_fig5_labels_each_path_with_its_mission_length(default_rows):
    import matplotlib.pyplot as plt
    exp = ex.get_experiment("baselines_default")
    world = ex.shards(exp, "paper")[0].world
    fig = trajfig.figure(7, default_rows, ex.load_artifacts(exp, "paper"), sample_scenarios(world, 10, exp.seed), world)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert labels[0].startswith("L4V: 51 slots") and len(labels) == len(trajfig.drawn_methods()) + 1
    assert all("not in the paper" in lab for lab in labels if lab.startswith(("TSP", "SCA")))
    plt.close(fig)
    assert trajfig.path_label("a2c", 500, 500) == "A2C: 500 slots (cap)"
    assert trajfig.path_label("tsp", 68, 500, 13.31) == "TSP: 68 slots, flies 13.3 [not in the paper]"


def test_p3_band_states_the_judged_steps():
    assert theory.JUDGED_RATIO == 1e-3 and "<= 1e-3 J" in claims.get("P3").band.describe()
