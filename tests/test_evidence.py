"""The claims' statistics (``evidence``, ``report.evidence``), the X claims' measures and
the forest plot's scaling, on small tables built by hand."""
import math

import numpy as np
import pandas as pd
import pytest

from tests._markdown import squeeze
from paper_artifact.areas.attribution import claims as area_attribution, evidence
from paper_artifact.claims import bands, registry as claims, stats
from paper_artifact.report import evidence as evidence_report, forest


def _sweep(settings: dict, param="eta") -> pd.DataFrame:
    """``{value: {method: per-layout slots}}`` as a tidy sweep table."""
    rows = []
    for value, by_method in settings.items():
        for m, slots in by_method.items():
            rows += [{"method": m, "param": param, "value": value, "scenario": i, "completion_slots": float(x),
                      "success": True, "delivered": 10.0, "avg_rate": 10.0 / x, "energy": 5.0 * x,
                      "path_length": 1.0} for i, x in enumerate(slots)]
    return pd.DataFrame(rows)


BASE = np.arange(50.0, 60.0)
FAR = {m: BASE + 100 for m in ("dqn", "a2c", "ddpg")}


def test_lowest_reads_a_clear_lead_a_tie_and_a_reversal():
    t = _sweep({1.0: {"l4v": BASE - 20, "ga": BASE, "mpc": BASE + 5, **FAR},            # lower beyond noise
                2.0: {"l4v": BASE + np.tile([3.0, -3.0], 5), "ga": BASE, "mpc": BASE + 9, **FAR},   # a tie
                3.0: {"l4v": BASE, "ga": BASE + 30, "mpc": BASE - 20, **FAR}})            # MPC lower
    st = evidence.setting_stats(t).set_index("value")
    assert st.at[1.0, "lowest"] == "lowest" and st.at[1.0, "decided"]
    assert st.at[2.0, "lowest"] in ("not lowest, within noise", "lowest, within noise") and not st.at[2.0, "decided"]
    assert st.at[3.0, "lowest"] == "reversal (MPC lower beyond noise)" and st.at[3.0, "against"] == "mpc"
    assert st.at[1.0, "better"] == 10 and st.at[1.0, "reduction_pct"] == pytest.approx(100 * (1 - 34.5 / 54.5))
    assert all(m == [] for m in st.missing)


def test_partial_runs_are_paired_on_their_common_layouts():
    t = _sweep({1.0: {"l4v": BASE[:4], "ga": BASE, "mpc": BASE[:6]}})
    kept = evidence.common_layouts(t, ("l4v", "ga", "mpc"))
    assert sorted(set(kept.scenario)) == [0, 1, 2, 3] and len(kept) == 12
    st = evidence.setting_stats(t)
    assert st.n.iloc[0] == 4 and set(st.missing.iloc[0]) == {"dqn", "a2c", "ddpg"}


def test_x3_counts_only_settings_decided_with_every_comparator():
    decided = _sweep({1.0: {"l4v": BASE - 20, "ga": BASE, "mpc": BASE + 5, **FAR},
                      2.0: {"l4v": BASE, "ga": BASE + 30, "mpc": BASE - 20, **FAR},
                      3.0: {"l4v": BASE + np.tile([3.0, -3.0], 5), "ga": BASE, "mpc": BASE + 9, **FAR},
                      4.0: {"l4v": BASE - 20, "mpc": BASE, **FAR}})       # no GA: not judged
    readings = {"released": {"sweep_gain": (decided, [])}}
    x = evidence.x3(readings)
    assert x["value"] == {"holds": 1, "of": 2, "ties": 1, "failing": ["eta=2: reversal (MPC lower beyond noise)"]}
    assert x["complete"] and claims.verdict("X3", x) == "not reproduced"


def test_the_shared_physical_setting_is_checked_row_by_row():
    gain = _sweep({0.5: {"l4v": BASE, "ga": BASE + 1}}, "eta")
    noise = _sweep({0.2: {"l4v": BASE, "ga": BASE + 2}}, "sigma2")        # GA differs on every layout
    empty = (pd.DataFrame(), [])
    data = {"sweeps": {"sweep_gain": (gain, []), "sweep_noise": (noise, [])},
            "released": {"sweep_gain": empty, "sweep_noise": empty}}
    t = evidence.same_setting(data).set_index("method")
    assert t.at["l4v", "identical"] == 10 and t.at["ga", "identical"] == 0
    assert t.at["l4v", "median_eta_0.5"] == t.at["l4v", "median_sigma2_0.2"] == 54.5


def test_paper_reductions_come_from_the_released_medians():
    from paper_artifact.areas.sweeps import results as sweeps
    released = sweeps.released_summary()
    if released is None:
        pytest.skip("no released_summary.csv")
    assert evidence.paper_reduction_released(released, "eta", 0.5) == pytest.approx(100 * (1 - 68.5 / 189))
    assert evidence.paper_reduction_released(released, "sigma2", 0.2) == pytest.approx(100 * (1 - 80.5 / 136))


def _attribution_rows():
    rows = []
    for arm, slots, rel in (("GA released", BASE + 40, BASE + 20), ("L4V", BASE, None)):
        for i, x in enumerate(slots):
            rows.append({"arm": arm, "value": "default", "scenario": i, "completion_slots": x,
                         **({"released_eval_slots": rel[i]} if rel is not None else {})})
    return pd.DataFrame(rows)


def test_x1_and_x2_are_measured_from_the_released_arm():
    rows = _attribution_rows()
    x1 = area_attribution.released_ga_as_released(rows)
    assert x1["value"] == 74.5 and x1["complete"] and claims.verdict("X1", x1) == "reproduced"
    x2 = area_attribution.l4v_against_released_ga(rows)
    assert x2["value"] == pytest.approx(100 * (1 - 54.5 / 94.5)) and claims.verdict("X2", x2) == "reproduced"
    assert "10/0/0" in x2["summary"]
    none = area_attribution.released_ga_as_released(rows[rows.arm == "L4V"])
    assert not none["complete"] and claims.verdict("X1", none) == "incomplete"


def test_why_is_empty_for_a_reproduced_claim_and_unknown_without_evidence():
    ctx = {"stats": {"here": {}, "released": {}}, "second": {}, "attribution": {}}
    assert evidence_report.why(claims.get("S15"), "reproduced", ctx) == ""
    assert evidence_report.why(claims.get("T3"), "not reproduced", ctx) == "unknown"
    m = {"value": {"holds": 5, "of": 5, "failing": []}, "summary": "L4V lowest at 5 of 5", "complete": True,
         "missing": []}
    ctx["second"]["S12"] = m
    assert evidence_report.second_verdict(claims.get("S12"), ctx) == "reproduced"
    assert evidence_report.why(claims.get("S12"), "not reproduced", ctx).startswith(
        "reproduced against the released-faithful GA: L4V lowest at 5 of 5")
    assert evidence_report.second_verdict(claims.get("S3"), ctx) == ""          # no GA in it


def test_forest_items_scale_each_band_to_minus_one_one(monkeypatch):
    recorded = {"S2": {"value": {"5": 10.0, "25": 80.0}}, "S15": {"value": 65.0},
                "S3": {"value": {"a2c": 20.0, "ddpg": 10.0}}, "T1": {"value": {"l4v solve": 146.5, "l4v exec": 0.053}}}
    monkeypatch.setattr(forest, "measurement", lambda c, profile, data_root=None: {
        **recorded[c.id], "complete": True, "missing": []} if c.id in recorded else None)
    empty = (pd.DataFrame(), [])
    ctx = {"stats": {"here": {}}, "attribution": {}, "data": {
        "power": {}, "sweeps": {"sweep_area": empty}, "attribution": pd.DataFrame()}}
    it = forest.items("paper", ctx).set_index("label")
    assert it.at["S2 5", "x"] == 0.0 and it.at["S2 25", "x"] == 1.0              # 80 = 65 + 15
    assert it.at["S15", "x"] == pytest.approx(1.0)                                 # 65 = 50 + 30 %
    assert it.at["S3 a2c", "x"] == pytest.approx(1.0) and it.at["S3 ddpg", "x"] == 0.0   # x20 = x10 * 2
    assert it.at["T1 l4v solve", "x"] == pytest.approx(-1.0) and it.at["T1 l4v solve", "band_lo"] == -math.inf
    assert set(it.verdict) == {"reproduced"}
    assert isinstance(claims.get("S6").band, bands.AllWithin)


def test_the_forest_figure_draws_one_row_per_item():
    it = pd.DataFrame([{"claim": "S2", "label": "S2 5", "verdict": "not reproduced", "x": -7.0, "lo": -8.0,
                        "hi": -1.0, "plo": math.nan, "phi": math.nan, "band_lo": -1.0, "band_hi": 1.0}])
    fig = forest.figure(it)
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ["S2 5"]


def test_the_repaired_l4v_is_compared_on_the_sweeps_layouts_and_the_pairing_is_checked(monkeypatch):
    """The repaired L4V replaces the sweep's L4V at the attribution setting, against the same
    comparators and layouts; a setting whose world is not the sweep's is refused."""
    sweep = _sweep({4: {"l4v": BASE, "ga": BASE + 5, "mpc": BASE + 2, **FAR}}, "num_users")
    released = _sweep({4: {"l4v": BASE, "ga": BASE + 40, "mpc": BASE + 2, **FAR}}, "num_users")
    attr = pd.DataFrame([{"arm": arm, "method": "l4v", "value": "default", "scenario": i, "completion_slots": x}
                         for arm, slots in (("L4V", BASE), ("L4V repaired", BASE - 20)) for i, x in enumerate(slots)])
    empty = (pd.DataFrame(), [])
    readings = {"here": {"sweep_density": (sweep, []), "sweep_gain": empty, "sweep_area": empty},
                "released": {"sweep_density": (released, []), "sweep_gain": empty, "sweep_area": empty}}
    t = evidence.repaired_table({"attribution": attr}, readings).set_index(["reading", "arm"])
    assert len(t) == 6 and (t.setting == "default").all()
    no_mpc = t.loc[("released, no MPC", "L4V")]                       # the released code has no MPC
    assert no_mpc.against == "ga" and no_mpc.reduction_pct == pytest.approx(100 * (1 - 54.5 / 94.5))
    assert t.loc[("here", "L4V"), "against"] == "mpc" and t.loc[("here", "L4V"), "median_a"] == 54.5
    rep = t.loc[("released", "L4V repaired")]
    assert rep.against == "mpc" and rep.median_a == 34.5 and rep.lowest == "lowest" and rep.better == 10
    assert rep.reduction_pct == pytest.approx(100 * (1 - 34.5 / 56.5))
    text = squeeze(evidence_report._repaired({"repaired": t.reset_index()}))
    assert "| default | against the released-faithful GA | L4V repaired | 34.5 | MPC 56.5 |" in text
    assert "the strongest paper comparator left against the repaired L4V is MPC at default" in text
    assert "Against the comparators the released code contains, L4V's reduction there is default: 42 %" in text
    monkeypatch.setitem(evidence.ATTRIBUTION_IN_SWEEP, "default", ("sweep_density", 6, "x"))  # another world
    with pytest.raises(ValueError, match="attribution setting 'default' is not sweep_density at 6"):
        evidence.repaired_table({"attribution": attr}, readings)


def test_the_power_view_pairs_ten_and_all_layouts_and_reports_the_wilcoxon_p():
    rng = np.random.default_rng(0)
    base = rng.integers(40, 80, 50).astype(float)
    # L4V one slot longer than GA on 40 of 50 layouts, much shorter on the other 10; the
    # 10-layout side reads only layouts 0-9
    l4v = base + np.where(np.arange(50) % 5 == 0, -15.0, 1.0)
    t = _sweep({2.5: {"l4v": l4v, "ga": base, "mpc": base + 20}})
    data = {"power": {"sweep_gain": (t, None)}}
    row = evidence.power_table(data).iloc[0]
    assert row.n_10 == 10 and row.n_all == 50 and row.against_all == "ga"
    full = stats.paired(l4v, base)
    assert (row.better_all, row.tie_all, row.worse_all) == (full["better"], full["tie"], full["worse"]) == (10, 0, 40)
    assert row.wilcoxon_p_all == pytest.approx(full["wilcoxon_p"])
    assert row.wilcoxon_p_10 == pytest.approx(stats.paired(l4v[:10], base[:10])["wilcoxon_p"])
    text = squeeze(evidence_report._power({"data": data}))
    line = next(x for x in text.splitlines() if x.startswith("| sweep_gain"))
    assert f"| 10/0/40 | {full['wilcoxon_p']:.2g} |" in line
