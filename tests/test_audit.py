"""``./run_all.sh --audit``: the seeded sample (the same for a seed, within its budget, every
page represented), the re-computation in worker processes under the kernels a shard recorded,
and the report; paper shards are never re-computed here (smoke shards stand in)."""
import random
import shutil
from pathlib import Path

import pandas as pd
import pytest
import torch

from tests._markdown import squeeze
from paper_artifact.report import audit
from paper_artifact.runs import experiments as ex, pages

torch.set_num_threads(1)


class _Shard:
    """What the sampler reads of a shard: its file name."""

    def __init__(self, name):
        self.name = name

    def path(self, root):
        return Path(root) / f"{self.name}.csv"


def _unit(name, cost, *on):
    return audit.Unit((_Shard(name),), on, float(cost), "cpu A", 1)


def _fleet(seed=0):
    """Units like the committed ones: one costly page with a single unit, one whose cheapest
    unit is costly, two with many short ones (some on both)."""
    rng = random.Random(seed)
    out = [_unit("default", 444, "l4v_default")]
    out += [_unit(f"alloc{i}", c, "fig_alloc_energy") for i, c in enumerate((542, 749, 1272, 4349))]
    out += [_unit(f"sweep{i}", rng.uniform(0.1, 60), "fig_area_noise", "attribution") for i in range(40)]
    out += [_unit(f"stress{i}", rng.uniform(0.1, 5), "fig_stress") for i in range(20)]
    return out


def _est(units, scale=1.0):
    return [scale * u.cost + audit.OVERHEAD for u in units]


def test_makespan_packs_longest_first_on_the_least_loaded_worker():
    assert audit.makespan([3, 3], 2) == 3 and audit.makespan([1, 1, 1], 1) == 3
    assert audit.makespan([5, 4, 3, 3, 3], 2) == 10 and audit.makespan([], 2) == 0


def test_the_sample_is_the_seeds_fits_its_budget_and_covers_every_page():
    units = _fleet()
    sample = audit.draw(units, 11, 600, 2, lambda u: 1.0)
    names = [Path(u.name).stem for u in sample]
    assert names == [Path(u.name).stem for u in audit.draw(list(reversed(units)), 11, 600, 2, lambda u: 1.0)]
    assert names != [Path(u.name).stem for u in audit.draw(units, 12, 600, 2, lambda u: 1.0)]
    assert audit.makespan(_est(sample), 2) <= 600
    assert {p for u in sample for p in u.pages} == {p for u in units for p in u.pages}
    # the costly pages by their cheapest unit, on a worker each; the short ones fill the rest
    assert {"default", "alloc0"} <= set(names) and not {"alloc1", "alloc2", "alloc3"} & set(names)
    # and nothing left out would still fit: the leftover time is too short for any unit
    left = [u for u in units if u not in sample]
    assert left and all(audit.makespan(_est(sample + [u]), 2) > 600 for u in left)


def test_the_order_depends_on_the_seed_only():
    units = _fleet()
    shuffled = units[:]
    random.Random(3).shuffle(shuffled)
    assert [u.name for u in audit.order(units, 5)] == [u.name for u in audit.order(shuffled, 5)]
    assert [u.name for u in audit.order(units, 5)] != [u.name for u in audit.order(units, 6)]


def test_a_slower_machine_never_exceeds_the_budget():
    units = _fleet()
    fast, slow = (audit.draw(units, 11, 600, 2, lambda u, f=f: f) for f in (1.0, 1.3))
    assert audit.makespan(_est(slow, 1.3), 2) <= 600
    assert "fig_alloc_energy" not in {p for u in slow for p in u.pages}       # 542 s * 1.3 > 600 s
    assert "l4v_default" in {p for u in slow for p in u.pages}
    assert units[0] in fast and units[0] not in audit.draw(units, 11, 600, 2, lambda u: 1.0, exclude=[units[0]])


def test_the_committed_units_cover_every_page_at_ten_minutes_on_two_workers():
    units = audit.units()
    assert sum(len(u.shards) for u in units) == len(pd.read_csv(ex.ROOT / "data/paper/manifest.csv"))
    assert all(u.cost >= 0 and u.pages for u in units)
    cal = audit.calibration_units(units)
    assert len({u.machine for u in cal}) == len(cal) >= 1
    sample = audit.draw(units, 11, 600, 2, lambda u: 1.0, exclude=cal)
    assert [u.name for u in sample] == [u.name for u in audit.draw(units, 11, 600, 2, lambda u: 1.0, exclude=cal)]
    assert audit.makespan(_est(sample), 2) <= 600
    assert {p for u in sample for p in u.pages} == set(pages.NOTEBOOKS)
    # a shard trained in a group is re-computed with its group, at the group's cost
    grouped = [u for u in units if len(u.shards) > 1]
    assert grouped and all(len({s.method for s in u.shards}) == 1 for u in grouped)


@pytest.fixture(scope="module")
def committed(tmp_path_factory):
    """A stand-in for the committed data folder: TSP's smoke shard of the default setting."""
    root = tmp_path_factory.mktemp("committed")
    ex.run("baselines_default", "smoke", data_root=root, methods=["tsp"], progress=False)
    return root


def _smoke_unit(root):
    s = next(s for s in ex.shards(ex.get_experiment("baselines_default"), "smoke") if s.method == "tsp")
    return audit.Unit((s,), ("fig_traj",), 0.1, pd.read_csv(s.path(root)).machine.iloc[0], 1)


def _plant(committed, tmp_path, **cols):
    shutil.copytree(committed, tmp_path / "data")
    path = _smoke_unit(tmp_path / "data").shards[0].path(tmp_path / "data")
    t = pd.read_csv(path)
    for c, v in cols.items():
        t[c] = v(t[c]) if callable(v) else v
    t.to_csv(path, index=False)
    return tmp_path / "data"


def test_a_re_computed_shard_is_equal_where_bits_were_promised(committed, tmp_path):
    lines = []
    out = audit.run_units([(_smoke_unit(committed), "sample", 1.0)], 1, committed, tmp_path / "scratch", lines.append)
    (o,) = out
    assert not o.error and [audit._verdict(r) for r in o.results] == ["equal"] and o.results[0].promised
    assert not o.failed and len(lines) == 1 and "[1/1] sample: tsp base trials 0-2 (fig_traj): equal" in lines[0]


def test_a_difference_where_bits_were_promised_fails(committed, tmp_path):
    data = _plant(committed, tmp_path, completion_slots=lambda c: c + 7)
    (o,) = audit.run_units([(_smoke_unit(data), "sample", 1.0)], 1, data, tmp_path / "scratch", print)
    assert audit._verdict(o.results[0]) == "DIFFERS" and o.failed


def test_kernels_this_cpu_lacks_make_another_sample_not_a_failure(committed, tmp_path, monkeypatch):
    from paper_artifact.report import verify
    monkeypatch.setattr(audit, "kernels_available", lambda: ("AVX2", "DEFAULT"))
    monkeypatch.setattr(verify, "kernels_available", lambda: ("AVX2", "DEFAULT"))
    data = _plant(committed, tmp_path, completion_slots=lambda c: c + 7, torch_kernels="AVX512")
    (o,) = audit.run_units([(_smoke_unit(data), "sample", 1.0)], 1, data, tmp_path / "scratch", print)
    r = o.results[0]
    assert audit._verdict(r) == "another sample" and not o.failed and r.kernels.run == "AVX2"
    assert "this CPU lacks" in r.kernels.note
    path = audit.write_report(tmp_path / "out" / "audit-7.md", [o], {"command": "x"}, with_shards=["fig_traj"])
    text = squeeze(path.read_text())
    t = pd.read_csv(o.unit.shards[0].path(data))
    med, ok = t.completion_slots.median(), int(t.success.sum())
    assert (f"another sample: committed median {med:g} slots, {ok}/3 successes; "
            f"recomputed median {med - 7:g} slots") in text
    assert "| 1 | sample | fig_traj | tsp | base | 0-2 |" in text
    assert "AVX512 (recorded; this CPU lacks them); re-run with AVX2: bits not promised" in text
    assert "## Differences beyond rounding" in text and "column completion_slots, trial 0" in text
    assert text.rstrip().endswith("pages covered: 1 of 1") and "0 equal, 0 equal to rounding, 1 another sample" in text
    assert [p.name for p in path.parent.iterdir()] == ["audit-7.md"]          # nothing half-written beside it


def test_a_shard_that_recorded_no_kernels_re_runs_with_mkl_unpinned(committed, tmp_path):
    data = _plant(committed, tmp_path, machine="some cpu")
    path = _smoke_unit(data).shards[0].path(data)
    pd.read_csv(path).drop(columns=["torch_kernels", "blas"]).to_csv(path, index=False)
    (o,) = audit.run_units([(_smoke_unit(data), "sample", 1.0)], 1, data, tmp_path / "scratch", print)
    r = o.results[0]
    assert not o.error and not o.failed and not r.promised and "nor suggested" in r.kernels.note
    assert audit._verdict(r) in ("equal", "equal to rounding")
    assert set(r.recomputed.blas) == {f"{r.recomputed.blas.iloc[0].partition(',')[0]}, MKL_CBWR=unset"}


def test_the_summary_names_the_pages_not_covered():
    o = audit.Outcome(_unit("a", 1, "fig_traj"), "sample")
    text = audit.summary([o], with_shards=["l4v_default", "fig_traj"])
    assert "pages covered: 1 of 2 (not: l4v_default, whose cheapest unit does not fit)" in text


def test_main_prints_the_seed_writes_the_report_and_exits_zero(committed, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(audit, "PROFILE", "smoke")
    monkeypatch.setattr(audit, "units", lambda root: [_smoke_unit(committed)])
    rc = audit.main(["--minutes", "1", "--workers", "1", "--data", str(committed), "--out", str(tmp_path)])
    out = capsys.readouterr().out
    seed = int(out.split("audit: seed ", 1)[1].split()[0])
    assert rc == 0 and f"(repeat with --seed {seed})" in out
    assert "1 shards in 1 units: 1 equal" in out and (tmp_path / f"audit-{seed}.md").is_file()
    assert f"command: ./run_all.sh --audit --minutes 1 --seed {seed} --workers 1" in (tmp_path / f"audit-{seed}.md").read_text()


@pytest.mark.parametrize("args, message", [
    (["--minutes", "0"], "argument --minutes: must be a number of minutes > 0, got '0'"),
    (["--minutes", "nan"], "argument --minutes: must be a number of minutes > 0, got 'nan'"),
    (["--minutes", "ten"], "argument --minutes: must be a number of minutes > 0, got 'ten'"),
    (["--scale", "-2"], "argument --scale: must be a factor > 0, got '-2'"),
    (["--seed", "-1"], "argument --seed: must be a whole number >= 0, got '-1'"),
    (["--workers", "0"], "argument --workers: must be a positive integer, got '0'"),
])
def test_bad_arguments_are_one_line_errors(args, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_:
        audit.main(args + ["--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and len(err.strip().splitlines()) == 1 and message in err
    assert not list(tmp_path.iterdir())


def test_a_data_folder_without_a_manifest_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(SystemExit):
        audit.main(["--data", str(tmp_path), "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"--data: no paper-profile manifest under {tmp_path}" in err
