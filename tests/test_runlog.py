"""Progress of a long run: ``data/<profile>/run.log`` records each shard's start, end and
wall time (append-only), and ``run_all.sh`` computes each notebook's experiments in its
own process first, so their progress bars reach the terminal."""
import json
import re

import pytest
import torch

from paper_artifact.runs import experiments as ex, pages, runlog
from paper_artifact.report import run

torch.set_num_threads(1)
TINY = ex.Profile("test", trials=2, budgets={"l4v": {"max_updates": 3, "train_slots": 40}})
EXP = ex.Experiment("tiny", methods=("l4v", "tsp"), param="area_size", values=(3.0, 4.0),
                    world={"num_users": 2}, block=1)


def _events(path):
    log = runlog.read(path)
    return log, {(e, k) for e, k in zip(log.event, log.shard)}


@pytest.mark.parametrize("workers", [1, 2])
def test_every_shard_logs_start_and_end_with_wall_time(tmp_path, workers):
    ex.run(EXP, TINY, data_root=tmp_path, progress=False, workers=workers)
    path = tmp_path / "test" / "run.log"
    log, events = _events(path)
    keys = {s.key for s in ex.shards(EXP, TINY)}
    assert len(log) == 2 * len(keys) and events == {(e, k) for e in ("start", "end") for k in keys}
    ends = log[log.event == "end"]
    assert (ends.wall_s.astype(float) > 0).all()
    assert sorted(ends.progress) == [f"{i}/8" for i in range(1, 9)]
    assert set(log.experiment) == {"tiny"} and set(log.setting) == {"area_size=3.0", "area_size=4.0"}
    assert all(re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", t) for t in log.utc)
    # start before end, shard by shard
    for k in keys:
        rows = log[log.shard == k]
        assert rows.event.tolist() == ["start", "end"]
    # append-only: a rerun that computes nothing adds nothing; a recomputation adds lines
    before = path.read_text()
    ex.run(EXP, TINY, data_root=tmp_path, progress=False)
    assert path.read_text() == before
    next(iter(sorted((tmp_path / "test" / "shards" / "tsp").glob("*.csv")))).unlink()
    ex.run(EXP, TINY, data_root=tmp_path, progress=False)
    after = path.read_text()
    assert after.startswith(before) and len(after.splitlines()) == len(before.splitlines()) + 2


def test_a_failed_shard_is_logged(tmp_path, monkeypatch):
    real = ex.run_group

    def boom(group, **kw):
        if group[0].method == "tsp":
            raise RuntimeError("solver exploded\nsecond line")
        return real(group, **kw)
    monkeypatch.setattr(ex, "run_group", boom)
    with pytest.raises(RuntimeError):
        ex.run(EXP, TINY, data_root=tmp_path, progress=False)
    log = runlog.read(tmp_path / "test" / "run.log")
    failed = log[log.event == "failed"]
    assert len(failed) == 1 and failed.method.iloc[0] == "tsp"
    assert failed.note.iloc[0] == "RuntimeError: solver exploded"


def test_notebook_experiments_are_listed_for_the_runner():
    """``run.EXPERIMENTS_OF`` must name every experiment a notebook reads, or that
    notebook's computation would run silently inside the kernel."""
    assert set(run.EXPERIMENTS_OF) == set(run.NOTEBOOKS)
    for name in run.NOTEBOOKS:
        nb = json.loads((ex.ROOT / "notebooks" / pages.source(name)).read_text())
        code = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"
                         and "parameters" not in c["metadata"].get("tags", []))   # a template's defaults: another page's
        code += json.dumps(pages.PARAMETERS.get(name, {}))
        named = {e for e in ex.EXPERIMENTS if re.search(rf"""['"]{e}['"]""", code)}
        assert named and named <= set(run.EXPERIMENTS_OF[name]), (name, named)


def test_runner_computes_before_rendering_and_not_with_no_compute(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(ex, "run", lambda exp, profile, **kw: calls.append(("run", exp, profile)))
    monkeypatch.setattr(run, "render", lambda name, profile, **kw: calls.append(("render", name))
                        or ex.ROOT / "notebooks" / f"{name}.ipynb")
    from paper_artifact.report import claims as claims_md
    monkeypatch.setattr(claims_md, "write_report", lambda profile: [])
    monkeypatch.setattr(run, "write_index", lambda profile: ex.ROOT / "index.html")   # it reads every page's claims
    assert run.main(["--profile", "smoke", "--only", "fig_area_noise", "tab_compute"]) == 0
    assert calls == [("run", "sweep_area", "smoke"), ("run", "sweep_noise", "smoke"), ("render", "fig_area_noise"),
                     ("run", "baselines_default", "smoke"), ("run", "compute_single", "smoke"),
                     ("render", "tab_compute")]
    calls.clear()
    monkeypatch.setattr(run, "_has_data", lambda profile: True)    # a render of what is there
    assert run.main(["--profile", "smoke", "--only", "l4v_default", "--no-compute"]) == 0
    assert calls == [("render", "l4v_default")]
    # with workers, every page's experiments first as one pool (then each page finds them cached);
    # the paper profile adds the attribution page's paper-only experiments
    monkeypatch.setattr(ex, "run_many", lambda names, profile, **kw: calls.append(("many", tuple(names), profile)))
    from paper_artifact.report import tables as report          # the paper profile's README tables and index: not rewritten here
    monkeypatch.setattr(report, "blocks", lambda profile: {})
    monkeypatch.setattr(report, "write_all", lambda **kw: [])
    monkeypatch.setattr(run, "write_index", lambda profile: ex.ROOT / "index.html")
    for profile in ("smoke", "paper"):
        calls.clear()
        assert run.main(["--profile", profile, "--only", "tab_compute", "attribution", "--workers", "2"]) == 0
        extra = pages.PAPER_ONLY_OF["attribution"] if profile == "paper" else ()
        assert calls[0] == ("many", ("baselines_default", "compute_single", "attribution") + extra, profile)
        assert [c for c in calls if c[0] == "run"][-1] == ("run", (extra or ("baselines_default",))[-1], profile)
