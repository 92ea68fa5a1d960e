"""The claims are computed from the committed shards, and a planted change in any of the
things a claim rests on fails the guard naming the claim: its measure, a shard row forged
with its checksum, a benchmark record re-timed, a paper value or band edited (pinned to
``reference/preregistration.md``)."""
import csv
import json
import os
import re
import shutil
from pathlib import Path

import pytest

from paper_artifact.areas.l4v_default import claims as area_l4v_default
from paper_artifact.claims import registry as claims, guard, judge
from paper_artifact.report import claims as claims_md
from paper_artifact.runs import experiments
from paper_artifact.claims.bands import Part
from paper_artifact.files import ROOT, sha256_file

PREREG = (ROOT / "reference" / "preregistration.md").read_text()


def test_claims_need_no_notebook_record(tmp_path):
    """With every ``measured/`` record gone the claims judge the same: they are computed from
    the shards and records, not from what a notebook wrote."""
    data = _linked_copy(tmp_path)
    shutil.rmtree(data / "paper" / "measured")
    assert guard.problems("paper", data_root=data) == []


def _linked_copy(tmp_path) -> Path:
    """``data/`` as a tree of symbolic links (cheap), so a test can replace one file."""
    dst = tmp_path / "data"
    shutil.copytree(ROOT / "data", dst, copy_function=os.symlink, ignore=shutil.ignore_patterns("smoke", "quick"))
    (tmp_path / "benchmarks").symlink_to(ROOT / "benchmarks")     # the benchmark records beside data/
    return dst


def _replace(path: Path, text: str) -> None:
    path.unlink()
    path.write_text(text)


def test_a_changed_measure_fails_naming_its_claim(monkeypatch):
    real = area_l4v_default.default_median
    monkeypatch.setattr(area_l4v_default, "default_median",
                        lambda table: {**real(table), "value": real(table)["value"] + 25})
    judge._CACHE.clear()
    try:
        found = guard.problems("paper", ids=["S15"])
    finally:
        judge._CACHE.clear()
    assert len(found) == 1 and found[0].startswith("S15: verdict changed from reproduced to not reproduced")


def test_a_consistent_forgery_of_a_shard_row_fails(tmp_path):
    """A row edited and its manifest checksum updated: the claims computed from it move (or the
    read refuses the row against its trajectories); either way the suite fails by name."""
    data = _linked_copy(tmp_path)
    (s,) = experiments.shards(experiments.get_experiment("l4v_default"), "paper")
    path = s.path(data)
    rows = list(csv.DictReader(path.open()))
    for r in rows[:6]:
        r["completion_slots"] = "99"
    text = ",".join(rows[0]) + "\n" + "".join(",".join(r.values()) + "\n" for r in rows)
    old = sha256_file(path)
    _replace(path, text)
    man = data / "paper" / "manifest.csv"
    _replace(man, man.read_text().replace(old, sha256_file(path)))
    try:
        found = guard.problems("paper", data_root=data, ids=["S15"])
    except Exception as err:      # the read refused the forged row: it names the shard
        assert path.name.split("__")[0] in str(err)
        return
    assert found and found[0].startswith("S15:"), found


def test_a_retimed_record_leaving_its_band_fails(tmp_path):
    data = _linked_copy(tmp_path)
    rec_path = data / "paper" / "records" / "execution.json"
    rec = json.loads(rec_path.read_text())
    for row in rec["values"]["execution"]:
        if row["method"] == "l4v":
            row["exec_single_seconds"] = 0.5          # T1's band: execution <= 53 ms
    _replace(rec_path, json.dumps(rec))
    found = guard.problems("paper", data_root=data, ids=["T1", "H2"])
    assert sorted(f.split(":")[0] for f in found) == ["H2", "T1"]
    assert all("verdict changed from reproduced to not reproduced" in f for f in found)


# ---------------------------------------------------------------------------
# the paper's numbers and the bands, pinned to the pre-registration record
# ---------------------------------------------------------------------------

def _record_of(cid: str) -> str:
    """The bullet of ``cid`` in the pre-registration record, continuation lines included."""
    m = re.search(rf"^- {cid} (.*?)(?=^- [A-Z]\d+ |^#|\Z)", PREREG, flags=re.M | re.S)
    assert m, f"{cid}: no bullet in reference/preregistration.md"
    return " ".join(m.group(1).split())


# numbers the record writes in words or in another unit
_WORDS = {1.0: ("one",), 100.0: ("all", "100"), 10.0: ("order of magnitude",)}


def _spellings(p: float) -> set:
    mantissa, exp = f"{p:.2g}e+0".split("e")[:2] if "e" not in f"{p:.2g}" else f"{p:.2g}".split("e")
    out = {f"{p:g}", f"{abs(p):g}", f"{p:,.0f}", f"{p:.3f}", f"{mantissa}e{int(exp)}"}
    if 0 < abs(p) < 1:
        out |= {f"{p * 1e3:g} ms"}
    return out | set(_WORDS.get(float(p), ()))


def _numbers(part: Part):
    if isinstance(part.paper, bool) or part.paper is None or not part.judged:
        return []
    if isinstance(part.paper, str):
        return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", part.paper)]
    return [float(part.paper)]


@pytest.mark.parametrize("claim_id", [c.id for c in claims.CLAIMS + claims.OWN])
def test_paper_numbers_are_the_preregistered_ones(claim_id):
    """Every number a claim's band compares with is written in that claim's bullet of the
    pre-registration record, so an edited paper value fails here (P1-P3's limits are the
    statements' own orders and tolerances, not numbers the paper states: skipped)."""
    c = claims.get(claim_id)
    text = _record_of(claim_id)
    if claim_id in ("P1", "P2"):
        return
    for part in c.parts(None):
        for p in _numbers(part):
            assert any(sp.lower() in text.lower() for sp in _spellings(p)), \
                f"{claim_id}: part {part.name!r} compares with {p:g}, which its pre-registered record does not state: {text}"


def test_band_widths_are_the_preregistered_ones():
    """The bands' widths, against the record's table of band kinds."""
    table = PREREG.split("## Bands (pre-registered)")[1].split("##")[0]
    assert "within +-30 % of the paper's value" in table and "measured median >= 450" in table
    assert "+-15 percentage points" in table and "+-20 percentage points" in table
    assert "within a factor 2" in table and "within 0.02" in table
    from paper_artifact.claims import (bands, fig4 as claims_fig4, stress as claims_stress, structural as
                                       claims_structural)
    seen = set()
    for c in claims.CLAIMS + claims.OWN:
        b = c.band
        for name, want in (("rel", 0.30), ("pp", {bands.Points: 15.0, bands.AllWithin: 15.0, bands.Percent: 15.0,
                                                  claims_structural.Stress: 20.0}), ("factor", 2.0), ("tol", 0.02)):
            if hasattr(b, name):
                w = want.get(type(b)) if isinstance(want, dict) else want
                assert w is not None and getattr(b, name) == w, f"{c.id}: band {name} = {getattr(b, name)}, record {w}"
                seen.add(name)
    assert (claims_stress.RATE_PP, claims_stress.CHANGE_PP, claims_stress.OPEN_REL) == (20.0, 15.0, 0.30)
    assert bands.Near(500).check(450) and not bands.Near(500).check(449.9)
    assert seen == {"rel", "pp", "factor", "tol"}


def test_json_lists_every_claim_with_its_parts():
    out = claims_md.as_json("paper")
    assert [o["id"] for o in out] == [c.id for c in claims.CLAIMS + claims.OWN]
    by = {o["id"]: o for o in out}
    assert all(set(o) >= {"id", "verdict", "reading", "direction", "parts"} for o in out)
    names = {i: {p["statement"] for p in by[i]["parts"]} for i in by}
    assert {"turn variation x1e-3 beta=0", "slots change beta=0.01 vs 0", "medians monotone in beta",
            "turn variation monotone in beta"} <= names["R6"]
    assert {"fleet distance one", "fleet distance two", "two fly less"} <= names["R3"]
    assert {"clearance unaware", "clearance aware"} <= names["R4"]
    assert {"q25", "q75", "pretrain seconds", "pretrain seconds timed alone"} <= names["R5"]
    r5 = {p["statement"]: p for p in by["R5"]["parts"]}
    assert r5["pretrain seconds"]["measured"] > 3000 and r5["pretrain seconds"]["holds"] is False
    assert r5["pretrain seconds timed alone"]["judged"] is False
    json.dumps(out)          # plain JSON


def test_readings_follow_the_declared_side():
    """A1 cuts more than stated (stronger); S13 less (weaker); R3's 'two AAVs fly less' is
    measured the other way round (fails)."""
    readings = {o["id"]: o["reading"] for o in claims_md.as_json("paper")}
    assert readings["A1"] == "stronger than stated" and readings["S13"] == "weaker than stated"
    assert readings["R3"] == "fails" and readings["S15"] == "reproduced"
    assert set(readings.values()) <= set(claims.READINGS)


def test_every_claim_is_measured_by_its_own_measure():
    """Each claim has a measure, and its page shows what measure_all computes for it."""
    measured = judge.measure_all("paper")
    for c in claims.CLAIMS + claims.OWN:
        assert callable(c.measure) and c.reads, c.id
        assert measured[c.id]["page"] == c.notebook, c.id
    assert set(measured) == {c.id for c in claims.CLAIMS + claims.OWN}


def test_a_missing_input_is_named_before_a_report_drops_it(tmp_path):
    """A benchmark record (or shard) gone: the claims it fed are named as no longer judged, and
    ``python -m paper_artifact.claims`` writes nothing (its main checks ``guard.lost`` first)."""
    data = _linked_copy(tmp_path)
    (data / "paper" / "records" / "execution.json").unlink()
    gone = guard.lost("paper", data_root=data)
    assert [g.split(":")[0] for g in gone] == ["H2", "T1", "T2", "T3", "T4"]
    assert "now no data" in gone[0]
    assert guard.lost("paper") == []
