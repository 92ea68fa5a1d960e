"""The claims registry: pre-registered bands, and every claim checked against the
committed paper-profile measurements.

A claim without data is skipped (with the reason); a claim measured on incomplete data
(a method or setting missing) is skipped naming what is missing; a claim measured and
outside its band is an expected failure that names the measured value.  The band is
never widened: it comes from ``reference/preregistration.md``.
"""
import json
import os
import re
from pathlib import Path

import pytest

from tests._markdown import squeeze
from paper_artifact.claims import registry as claims, guard, judge
from paper_artifact.report import claims as claims_md, tables as report, run
from paper_artifact.runs import experiments
from paper_artifact.claims.bands import AllWithin, AtMost, Holds, Near, Points, Ratio, Ratios


def test_median_band_is_plus_minus_30_percent_and_cap_rule():
    assert Near(50).check(35) and Near(50).check(65) and not Near(50).check(34.9) and not Near(50).check(65.1)
    assert Near(500).check(450) and not Near(500).check(449)


def test_percentage_bands_are_15_points():
    b = Points({"5": 10.0, "25": 65.0})
    assert b.check({"5": -5.0, "25": 80.0}) and not b.check({"5": 25.1, "25": 65.0})
    assert not b.check({"5": 10.0})                          # a setting absent: not reproduced
    a = AllWithin(14.0, 41.0)
    assert a.check({str(i): x for i, x in enumerate((-1, 0, 20, 40, 56))})
    assert not a.check({str(i): x for i, x in enumerate((-1.5, 0, 20, 40, 56))})
    assert not a.check({"0": 20.0})                          # fewer settings than the sweep has


def test_holds_ratio_and_wall_clock_bands():
    assert Holds().check({"holds": 5, "of": 5}) and not Holds().check({"holds": 4, "of": 5})
    assert not Holds().check({"holds": 0, "of": 0})
    r = Ratio(10.0, ("a2c", "ddpg"))
    assert r.check({"a2c": 5.0, "ddpg": 20.0}) and not r.check({"a2c": 4.9, "ddpg": 10.0})
    assert Ratios({"x": 1.2e3}).check({"x": 2.4e3}) and not Ratios({"x": 1.2e3}).check({"x": 599.0})
    t = AtMost({"l4v solve": 293.0})
    assert t.check({"l4v solve": 293.0}) and not t.check({"l4v solve": 293.5})


def test_a_compound_band_names_the_parts_outside_it():
    r5 = claims.get("R5").band      # median, complete %, two wall-clock times
    v = {"median": 63.0, "complete %": 100.0, "pretrain seconds": 3322.0, "rollout seconds": 0.044,
         "q25": 50.75, "q75": 76.25}
    assert not r5.check(v) and r5.outside(v) == ["pretrain seconds 3322 (paper 453)"]
    assert r5.outside({**v, "pretrain seconds": 400.0}) == [] and r5.check({**v, "pretrain seconds": 400.0})
    r1 = claims.get("R1").band      # per-condition medians and success rates, and the monotone flag
    v = {"median": {"nominal": 63.0, "mild": 36.0, "severe": 500.0},
         "success %": {"nominal": 76.0, "mild": 68.0, "severe": 44.0}}
    assert r1.outside(v) == ["median mild 36 (paper 117)"]
    a1 = claims.get("A1").band      # two reductions, +-15 points each
    assert a1.outside({"K=4": 39.6, "K=8": 36.4}) == ["K=4 39.6 (paper 22)"]
    assert claims.get("A2").band.outside({"improved K=4": 5, "improved K=8": 4, "learned capped K=4": 1,
                                          "regressed K=8": 1}) == ["improved K=4 5 (paper 4)"]
    from paper_artifact.report import evidence as evidence_report
    why = evidence_report.why(claims.get("R5"), "not reproduced", {"second": {}, "stats": {"here": {}}},
                              {"value": {"median": 63.0, "complete %": 100.0, "pretrain seconds": 3322.0,
                                         "rollout seconds": 0.044}})
    assert why.startswith("outside its band: pretrain seconds 3322 (paper 453) (a wall-clock time")


def test_verdicts():
    c = claims.get("S15")
    assert claims.verdict(c, None) == "no data"
    assert claims.verdict(c, {"value": 48.0, "complete": True}) == "reproduced"
    assert claims.verdict(c, {"value": 70.0, "complete": True}) == "not reproduced"
    assert claims.verdict(c, {"value": 48.0, "complete": False, "missing": ["dqn"]}) == "incomplete"
    # partial data that already refute the claim: a counterexample among what exists
    low = claims.get("S1")
    assert claims.verdict(low, {"value": {"holds": 4, "of": 5}, "complete": False}) == "not reproduced"
    assert claims.verdict(low, {"value": {"holds": 5, "of": 5}, "complete": False}) == "incomplete"
    red = claims.get("S2")   # band 5: -5..25, 25: 50..80; more comparators only lower a reduction
    assert claims.verdict(red, {"value": {"5": -6.0, "25": 60.0}, "complete": False}) == "not reproduced"
    assert claims.verdict(red, {"value": {"5": 30.0, "25": 90.0}, "complete": False}) == "incomplete"
    assert claims.verdict(claims.get("S15"), {"value": 90.0, "complete": False}) == "incomplete"
    with pytest.raises(ValueError, match="unknown claim 'S99'; valid: S1, S2"):
        claims.get("S99")


def test_registry_holds_every_claim_of_paper_claims_md():
    ids = [c.id for c in claims.CLAIMS]
    assert len(ids) == len(set(ids))
    for i in [f"S{k}" for k in range(1, 16)] + ["T1", "T2", "T3", "T4"]:
        c = claims.get(i)
        assert c.notebook in run.NOTEBOOKS, f"{i}: its notebook {c.notebook!r} is not rendered"
    # every claim of the pre-registration record is in the registry, and nothing else is;
    # its last section, the artifact's own hypotheses (X1-X3), is not a claim of the paper
    text = (experiments.ROOT / "reference" / "preregistration.md").read_text()
    paper_part, own = text.split("## The artifact's own hypotheses")
    listed = set(re.findall(r"^- ([A-Z]\d+) ", paper_part, flags=re.M))
    assert len(listed) == 38 and listed == set(ids)
    assert set(re.findall(r"^- ([A-Z]\d+) ", own, flags=re.M)) == {"X1", "X2", "X3"}


def _measured(claim_id):
    return judge.measurement(claim_id, "paper", data_root=DATA)


# the committed data, or a copy with a planted change (test_a_planted_change_fails_the_suite)
DATA = Path(os.environ.get("L4V_TEST_DATA_ROOT", experiments.ROOT / "data"))


def test_own_hypotheses_are_registered_apart_with_their_preregistered_bands():
    from paper_artifact.claims.bands import Percent
    assert [c.id for c in claims.OWN] == ["X1", "X2", "X3"]
    assert not {c.id for c in claims.OWN} & {c.id for c in claims.CLAIMS}
    assert claims.get("X1").band == Near(76.5) and claims.get("X2").band == Percent(35.0)
    assert isinstance(claims.get("X3").band, Holds) and {c.notebook for c in claims.OWN} == {"attribution"}
    assert claims.get("X1").band.check(99.4) and not claims.get("X1").band.check(99.5)
    assert claims.get("X2").band.check(20.0) and not claims.get("X2").band.check(19.9)
    # the claims report lists them in their own section, not in the paper's table
    text = squeeze((experiments.ROOT / "CLAIMS.md").read_text())
    head, own = text.split("## The artifact's own hypotheses (X1-X3)")
    assert "| X1 |" not in head and "| X1 |" in own and "| S1 |" not in own.split("## Claim by claim")[0]


# The committed verdicts: 38 claims of the paper and the artifact's 3, of which these many are
# not reproduced (xfail below).  Changing either is a changed result: update with the baseline.
N_CLAIMS, N_OWN, N_NOT_REPRODUCED = 38, 3, 24


def test_claim_and_expected_failure_counts():
    """Every claim is judged from the shards; the counts are the committed ones, so a verdict
    that moves (a re-timed record leaving its band included) changes a count and fails here."""
    assert (len(claims.CLAIMS), len(claims.OWN)) == (N_CLAIMS, N_OWN)
    got = [c.id for c in claims.CLAIMS + claims.OWN if claims.verdict(c, _measured(c.id)) == "not reproduced"]
    assert len(got) == N_NOT_REPRODUCED, f"{len(got)} not reproduced ({', '.join(got)}), committed {N_NOT_REPRODUCED}"
    base = json.loads(guard.baseline_path("paper", DATA).read_text())["claims"]
    assert sorted(got) == sorted(i for i, b in base.items() if b["verdict"] == "not reproduced")


@pytest.mark.parametrize("claim_id", [c.id for c in claims.CLAIMS + claims.OWN])
def test_claim(claim_id):
    """A claim's verdict and value, computed here from the committed shards and benchmark
    records, must be the committed baseline's (guard.py): a claim that leaves its band, or
    whose value moves, fails here by name.  Then a claim that is not reproduced is reported as
    such (xfail), never as a pass."""
    moved = guard.problems("paper", data_root=DATA, ids=[claim_id])
    assert not moved, "\n".join(moved)
    c = claims.get(claim_id)
    m = _measured(claim_id)
    if m is None:
        pytest.skip(f"{claim_id}: no data in the committed paper-profile results")
    if claims.verdict(c, m) == "incomplete":
        pytest.skip(f"{claim_id}: incomplete, missing {', '.join(m['missing'])} (provisional: {m['summary']})")
    if claims.verdict(c, m) == "not reproduced":
        partial = f" (on partial data; missing {', '.join(m['missing'])})" if m["missing"] else ""
        pytest.xfail(f"{claim_id} not reproduced: measured {m['summary']}{partial}; band {c.band.describe()}")
    assert c.band.check(m["value"])
    assert claims.verdict(c, m) == "reproduced"


def test_committed_report_is_current():
    """CLAIMS.md is generated from the committed measurements; a stale copy fails."""
    path = experiments.ROOT / "CLAIMS.md"
    assert path.exists(), "CLAIMS.md missing: run python -m paper_artifact.claims --profile paper"
    assert path.read_text() == "# Claims\n\n" + claims_md.report("paper"), \
        "CLAIMS.md is stale: run python -m paper_artifact.claims --profile paper"


def test_report_for_another_profile_never_touches_the_committed_one(tmp_path):
    (tmp_path / "smoke" / "measured").mkdir(parents=True)
    out = claims_md.write_report("smoke", data_root=tmp_path, root=tmp_path)
    assert out == [tmp_path / "smoke" / "CLAIMS.md"] and not (tmp_path / "CLAIMS.md").exists()
    assert "| S1 |" in squeeze(out[0].read_text())


def test_readme_result_tables_are_current():
    """The result tables of the README and docs/ are generated (``python -m
    paper_artifact.report.tables``) from the committed shards and measurements; a hand-edited or
    stale table fails, and so does a block that went missing from its file."""
    assert {p.relative_to(experiments.ROOT).as_posix() for p in report.files("paper")} == \
        {"README.md", "docs/results.md", "docs/performance.md"}
    for path, text in report.files("paper").items():
        assert text == path.read_text(), f"{path.name}: result tables are stale: run python -m paper_artifact.report"


def test_readme_claims_tally_is_current():
    text = (experiments.ROOT / "README.md").read_text()
    assert f"<!-- claims:start -->\n{claims_md.tally('paper')}<!-- claims:end -->" in text, \
        "README claims tally is stale: run python -m paper_artifact.claims --profile paper"
    counts = re.findall(r"^\| \*\*[a-z ]+\*\* \| (\d+) \|", squeeze(claims_md.tally("paper")), flags=re.M)
    assert sum(map(int, counts)) == len(claims.CLAIMS)


INTERVAL = re.compile(r"-?\d+(?:\.\d+)? % \[-?\d+(?:\.\d+)?, -?\d+(?:\.\d+)?\]")


def test_prose_intervals_are_the_generated_ones():
    """The README's outcome paragraph and docs/ prose quote paired intervals by hand; each one
    quoted must be one the generated claims report or a rendered page's output states, so prose
    cannot outlive the result it quotes (a changed shard regenerates both, and a stale quote then
    fails here)."""
    generated = (experiments.ROOT / "CLAIMS.md").read_text() + "".join(   # + the rendered pages' outputs
        json.dumps(c.get("outputs", [])) for nb in sorted((experiments.ROOT / "notebooks" / "executed" / "paper")
                                                         .glob("*.ipynb"))
        for c in json.loads(nb.read_text())["cells"])
    quoted = {rel: INTERVAL.findall((experiments.ROOT / rel).read_text())
              for rel in ("README.md", "docs/findings.md", "docs/results.md", "docs/performance.md", "docs/methods.md")}
    assert quoted["docs/findings.md"], "the findings page quotes no interval: the pattern broke"
    stale = {rel: [q for q in qs if q not in generated] for rel, qs in quoted.items()}
    assert not any(stale.values()), f"quoted intervals neither the claims report nor a rendered page states: {stale}"
    assert "99 % [98, 99]" not in generated and INTERVAL.findall("x 99 % [98, 99] y")     # can fail


def test_result_blocks_move_with_their_files(tmp_path):
    (tmp_path / "docs").mkdir()
    for rel in set(report.BLOCKS.values()):
        names = [n for n, r in report.BLOCKS.items() if r == rel]
        (tmp_path / rel).write_text("".join(f"x\n<!-- {n}:start -->\nold\n<!-- {n}:end -->\n" for n in names))
    written = report.write_all("paper", root=tmp_path)
    assert len(written) == 3 and "old" not in (tmp_path / "docs" / "results.md").read_text()
    assert "| L4V | 48 (41.25-55.75) | 10/10 |" in squeeze((tmp_path / "README.md").read_text())
    (tmp_path / "docs" / "performance.md").write_text("no block here\n")
    before = (tmp_path / "README.md").read_text()
    with pytest.raises(ValueError, match="docs/performance.md: no <!-- budget:start -->"):
        report.write_all("paper", root=tmp_path)
    assert (tmp_path / "README.md").read_text() == before     # all or nothing


def test_report_blocks_are_replaced_and_required():
    text = "a\n<!-- default:start -->\nold\n<!-- default:end -->\nb"
    assert report.update(text, {"default": "new"}) == "a\n<!-- default:start -->\nnew\n<!-- default:end -->\nb"
    with pytest.raises(ValueError, match="no <!-- budget:start -->"):
        report.update(text, {"budget": "x"})


def test_budget_block_states_its_own_verdict(tmp_path):
    """The 'met / not met' line is derived from the budget record, never typed in the prose."""
    def rec(l4v_s, ddpg_estimate):
        rows = [dict(method=m, settings=17, finished=f, grouped=0, measured_s=s, mean_per_setting_s=s / f,
                     estimated_sweep_s=s, share_of_budget=s / 14400, estimate=e)
                for m, f, s, e in [("l4v", 17, l4v_s, "measured"), ("ga", 17, 100.0, "measured"),
                                   ("ddpg", 16, 3600.0, ddpg_estimate)]]
        path = tmp_path / "budget.json"
        path.write_text(json.dumps(dict(budget_hours=2.0, cores=2, rows=rows,
                                        total_one_core_s=sum(r["estimated_sweep_s"] for r in rows))))
        return report.budget_table(path)

    under = rec(3500.0, "measured")
    assert "**met**" in under and "DDPG and L4V, the two slowest, take 2.0 core-hours (99%)" in under
    assert "Every setting of every method is measured." in under
    over = rec(14400.0, "extrapolated from 16")
    assert "**not met**" in over and "Extrapolated from finished settings: DDPG." in over
