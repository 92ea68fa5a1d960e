"""Forged rows and laundering repairs, on copies of committed paper shards.

A row edited and its checksum put into the manifest still disagrees with the trajectory
saved beside it (``consistency``): ``python -m paper_artifact.runs.manifest`` fails naming the
shard, the trial and the column.  A damaged manifest (not UTF-8, not CSV, junk rows, other
columns, fewer entries than at git HEAD) is reported as such, and ``--add-missing`` adopts
nothing from it, nor any shard whose rows disagree with their trajectories or whose commit
is not one of this repository's.
"""
import functools
import hashlib
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
import torch

from paper_artifact.runs import consistency, manifest

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "data" / "paper"
TSP = "tsp/31d0e7d6e863__trials0-9.csv"     # its trial 0 took 87 slots: the row a forger edits to 40
SHARDS = (TSP, "l4v/00d9f22e024f__trials0-9.csv", "l4v_fleet/79c03afce155__trials0-4.csv")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def data(tmp_path):
    """A data folder with three committed paper shards (one fleet) and their manifest rows."""
    root = tmp_path / "data"
    lines = (PAPER / "manifest.csv").read_text().splitlines(keepends=True)
    (root / "paper").mkdir(parents=True)
    (root / "paper" / "manifest.csv").write_text(lines[0] + "".join(ln for ln in lines if ln.split(",")[0] in SHARDS))
    for rel in SHARDS:
        dst = root / "paper" / "shards" / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        for suffix in (".csv", ".pt"):
            shutil.copy(PAPER / "shards" / Path(rel).with_suffix(suffix), dst.with_suffix(suffix))
    return root


@functools.cache
def _known():
    return manifest._known("paper", ROOT / "data")


def _shard(rel):
    return _known()[rel]


def _edit_row(root, rel, column, value, row=0):
    path = root / "paper" / "shards" / rel
    t = pd.read_csv(path, keep_default_na=False, na_values=[""], dtype=manifest.TEXT_COLUMNS)
    if isinstance(value, str):
        t[column] = t[column].astype(object)
    t.loc[row, column] = value
    t.to_csv(path, index=False, lineterminator="\n")
    return path


def _relist(root, rel, column, path):
    """Put ``path``'s new checksum into its manifest row, as a forger would."""
    m = root / "paper" / "manifest.csv"
    t = pd.read_csv(m, dtype=str, keep_default_na=False)
    t.loc[t.file == rel, column] = _sha(path)
    t.to_csv(m, index=False, lineterminator="\n")


def _cli(root, capsys, *args):
    code = manifest.main(["--profile", "paper", "--data", str(root), *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_copied_shards_verify(data, capsys):
    assert _cli(data, capsys) == (0, "3 shards listed; 0 problem(s)\n", "")


def test_the_forged_row_fails_naming_the_shard_the_trial_and_the_column(data, capsys):
    assert pd.read_csv(data / "paper" / "shards" / TSP).completion_slots[0] == 87
    _relist(data, TSP, "csv_sha256", _edit_row(data, TSP, "completion_slots", 40))
    code, _, err = _cli(data, capsys)
    assert code == 1 and err.count("\n") == 1
    assert TSP.split("/")[1] in err and "trial 0: completion_slots 40, its trajectory gives 87" in err
    with pytest.raises(manifest.ShardError, match="trial 0: completion_slots 40, its trajectory gives 87"):
        manifest.verified_table(_shard(TSP), data)


def test_an_extra_column_with_a_matching_checksum_is_refused(data, capsys):
    """A column no code writes (added, its checksum put into the manifest) fails by name."""
    path = data / "paper" / "shards" / TSP
    t = pd.read_csv(path, keep_default_na=False, na_values=[""], dtype=manifest.TEXT_COLUMNS)
    t["verified_by"] = "me"
    t.to_csv(path, index=False, lineterminator="\n")
    _relist(data, TSP, "csv_sha256", path)
    code, _, err = _cli(data, capsys)
    assert code == 1 and "column(s) 'verified_by' that no code writes for a tsp shard" in err
    with pytest.raises(manifest.ShardError, match="column\\(s\\) 'verified_by' that no code writes"):
        manifest.verified_table(_shard(TSP), data)


def test_another_methods_column_is_refused(data):
    """A real column, but of another method (GA's evaluation count in an L4V shard)."""
    rel = SHARDS[1]
    _relist(data, rel, "csv_sha256", _edit_row(data, rel, "fitness_evaluations", 7))
    with pytest.raises(manifest.ShardError, match="'fitness_evaluations' that no code writes for a l4v shard"):
        manifest.verified_table(_shard(rel), data)


def test_every_committed_shard_holds_only_declared_columns():
    from paper_artifact.runs.shard import columns_of
    known = _known()
    for rel, s in known.items():
        cols = pd.read_csv(PAPER / "shards" / rel, nrows=0).columns
        assert set(cols) <= columns_of(s), (rel, sorted(set(cols) - columns_of(s)))


@pytest.mark.parametrize("column, value", [("success", False), ("delivered", 11.0), ("path_length", 3.0)])
def test_every_re_derived_column_is_checked(data, column, value):
    rel = SHARDS[1]
    _relist(data, rel, "csv_sha256", _edit_row(data, rel, column, value, row=2))
    with pytest.raises(manifest.ShardError, match=rf"trial 2: {column} {value}, its trajectory gives"):
        manifest.verified_table(_shard(rel), data)


def test_text_where_a_number_belongs_disagrees(data):
    rel = SHARDS[1]
    _relist(data, rel, "csv_sha256", _edit_row(data, rel, "delivered", "lots", row=1))
    with pytest.raises(manifest.ShardError, match=r"trial 1: delivered lots, its trajectory gives 1\d\."):
        manifest.verified_table(_shard(rel), data)


def test_a_fleet_row_is_checked_against_every_aav(data):
    rel = SHARDS[2]
    path = data / "paper" / "shards" / rel
    fleet = pd.read_csv(path).fleet_distance[1]
    _relist(data, rel, "csv_sha256", _edit_row(data, rel, "fleet_distance", fleet / 2, row=1))
    with pytest.raises(manifest.ShardError, match=r"trial 0 \(rollout 1\): fleet_distance"):
        manifest.verified_table(_shard(rel), data)


def _edit_pt(root, rel, edit):
    pt = (root / "paper" / "shards" / rel).with_suffix(".pt")
    art = torch.load(pt, weights_only=True)
    edit(art["trajectories"])
    torch.save(art, pt)
    _relist(root, rel, "pt_sha256", pt)


def test_trajectories_must_start_at_the_seeded_scenario_and_move_within_v_max(data):
    def teleport(traj):        # slot 5 onwards shifted by a metre: one step of 1 m
        traj["positions"][3, 5:] += 1.0
    _edit_pt(data, TSP, teleport)
    with pytest.raises(manifest.ShardError, match=r"trial 3: trajectory has a step of 1\.\d+ > v_max 0\.2"):
        manifest.verified_table(_shard(TSP), data)


def test_a_trajectory_that_is_not_finite_is_refused(data):
    def nan(traj):
        traj["positions"][2, 7:] = float("nan")
    _edit_pt(data, TSP, nan)
    with pytest.raises(manifest.ShardError, match=r"trial 2: trajectory or backlog is not finite"):
        manifest.verified_table(_shard(TSP), data)


def test_a_backlog_that_is_not_the_scenarios_demand_is_refused(data):
    def more_demand(traj):
        traj["backlog"][4, 0, 0] += 1.0
    _edit_pt(data, TSP, more_demand)
    with pytest.raises(manifest.ShardError, match="trial 4: backlog does not start at its scenario's demand"):
        manifest.verified_table(_shard(TSP), data)


def _copy_shard(root, rel):
    lines = (PAPER / "manifest.csv").read_text().splitlines(keepends=True)
    with open(root / "paper" / "manifest.csv", "a") as f:
        f.write(next(ln for ln in lines if ln.startswith(rel + ",")))
    dst = root / "paper" / "shards" / rel
    dst.parent.mkdir(parents=True, exist_ok=True)
    for suffix in (".csv", ".pt"):
        shutil.copy(PAPER / "shards" / Path(rel).with_suffix(suffix), dst.with_suffix(suffix))


@pytest.mark.parametrize("rel, says", [
    (TSP, r"trial 0: backlog at slot 40 is \[0\.0, 0\.0, 0\.0, 0\.0\], the world model gives \[.*\] from its position"),
    # a deployed policy that allocated the radio itself, its allocation not saved: held to the channel's capacity
    ("l4v/e438c0b855b7__trials0-4.csv", r"trial 0 \(rollout 0\): backlog serves shares summing to .* at slot 40 \(at most 1\)"),
])
def test_a_consistent_forgery_must_still_follow_the_world_model(data, rel, says):
    """A careful forger: the backlog cleared at slot 40 and the row re-scored from it, both
    checksums relisted.  The rows agree with the trajectory, the trajectory not with the world."""
    if rel != TSP:
        _copy_shard(data, rel)
    shard = _shard(rel)
    _edit_pt(data, rel, lambda traj: traj["backlog"].view(-1, *traj["backlog"].shape[-2:])[0, 40:].zero_())
    pt = (data / "paper" / "shards" / rel).with_suffix(".pt")
    table = pd.read_csv(pt.with_suffix(".csv"), keep_default_na=False, na_values=[""], dtype=manifest.TEXT_COLUMNS)
    redone = consistency.derived(shard, table, torch.load(pt, weights_only=True))
    assert redone.completion_slots[0] == 40
    for col in consistency.DERIVED:
        if col in table:
            _edit_row(data, rel, col, redone[col][0])
    _relist(data, rel, "csv_sha256", pt.with_suffix(".csv"))
    with pytest.raises(manifest.ShardError, match=says) as err:
        manifest.verified_table(shard, data)
    assert "its trajectory gives" not in str(err.value)               # every row agrees with it


def test_rows_of_another_shard_do_not_fit(data):
    table = manifest.verified_table(_shard(TSP), data)
    other = torch.load((data / "paper" / "shards" / SHARDS[1]).with_suffix(".pt"), weights_only=True)
    assert consistency.problems(_shard(TSP), table, other)            # other layouts, other missions
    assert consistency.problems(_shard(TSP), table, {"history": {}}) == [
        "the artifact holds no trajectories (positions, backlog) to check the rows against"]


# --- repairs that refuse -----------------------------------------------------------------

def test_the_laundering_sequence_adopts_only_the_unedited_shards(data, capsys):
    """Truncate the manifest, edit a shard, --add-missing: the edited shard is refused."""
    m = data / "paper" / "manifest.csv"
    m.write_text(m.read_text().splitlines(keepends=True)[0])       # header only: every entry gone
    _edit_row(data, TSP, "completion_slots", 40)
    code, out, err = _cli(data, capsys, "--add-missing")
    assert code == 1 and "2 added, 1 refused" in out
    assert f"refused: {data / 'paper' / 'shards' / TSP}" in err
    assert "trial 0: completion_slots 40, its trajectory gives 87" in err
    assert set(manifest.entries(data, "paper")) == set(SHARDS[1:])


@pytest.mark.parametrize("damage, says", [
    (lambda b: b[: len(b) - 30], r"line 4: 10 of the 11 fields"),                    # cut mid-row: a junk row
    (lambda b: b.replace(b"tsp/", b"tsp/\xff", 1), r"not UTF-8 text \(byte \d+\)"),
    (lambda b: b.replace(b"wall_seconds\n", b"wall_seconds,extra\n", 1), r"columns \[.*'extra'\], expected"),
    (lambda b: b.replace(b"\n", b",x\n", 2).replace(b"wall_seconds,x\n", b"wall_seconds\n"),
     r"line 2: 1 field\(s\) more than the 11 columns"),
    (lambda b: b.replace(b",10,", b",ten,", 1), r"line 2: l4v/00d9f22e024f__trials0-9.csv: rows must be a whole number, got 'ten'"),
    (lambda b: b + b"junk\n", r"line 5: 1 of the 11 fields"),
    (lambda b: b + b.splitlines(keepends=True)[1], r"line 5: .* listed twice"),
    (lambda b: b"", r"empty, no header"),
    (lambda b: b + b'"' + b"x" * 200_000 + b'"\n', r"not CSV \(field larger than field limit"),
])
def test_a_damaged_manifest_is_reported_and_nothing_is_adopted(data, capsys, damage, says):
    m = data / "paper" / "manifest.csv"
    m.write_bytes(damage(m.read_bytes()))
    before = m.read_bytes()
    (data / "paper" / "shards" / TSP).rename(data / "paper" / "shards" / "tsp" / "unlisted.csv")  # a shard to adopt
    for args in ((), ("--add-missing",)):
        code, out, err = _cli(data, capsys, *args)
        assert code == 1 and out == "" and err.count("\n") == 1, (args, out, err)
        assert err.startswith(f"manifest {m} is damaged: ") and re.search(says, err), err
    assert m.read_bytes() == before                                    # nothing written
    with pytest.raises(manifest.ShardError, match="is damaged"):
        manifest.verified_table(_shard(SHARDS[1]), data)


def _git(cwd, *args):
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=cwd, check=True,
                   capture_output=True)


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_fewer_entries_than_the_committed_manifest_is_damage(data, capsys):
    _git(data, "init", "-q")
    _git(data, "add", "paper/manifest.csv")
    _git(data, "commit", "-q", "-m", "shards")
    m = data / "paper" / "manifest.csv"
    lines = m.read_text().splitlines(keepends=True)
    m.write_text("".join(ln for ln in lines if not ln.startswith(TSP)))       # a clean cut: no junk row
    _edit_row(data, TSP, "completion_slots", 40)
    for args in ((), ("--add-missing",)):
        code, out, err = _cli(data, capsys, *args)
        assert code == 1 and out == "" and "is damaged: 2 entries, the manifest at git HEAD lists 3" in err
        assert f"first {TSP}" in err and "git checkout HEAD --" in err
    m.unlink()
    assert "is damaged: missing, the manifest at git HEAD lists 3" in _cli(data, capsys)[2]
    _git(data, "checkout", "-q", "HEAD", "--", "paper/manifest.csv")          # the repair it names
    code, _, err = _cli(data, capsys)
    assert code == 1 and "content checksum" in err and TSP.split("/")[1] in err   # the edited shard, as listed


@pytest.mark.skipif(manifest._in_repository(subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"],
                                                            capture_output=True, text=True).stdout.strip()) is None,
                    reason="needs the repository's history (git, not a shallow clone)")
def test_add_missing_refuses_rows_of_a_commit_this_repository_lacks(data, capsys):
    m = data / "paper" / "manifest.csv"
    m.write_text(m.read_text().splitlines(keepends=True)[0])
    path = data / "paper" / "shards" / TSP
    t = pd.read_csv(path, keep_default_na=False, na_values=[""], dtype=manifest.TEXT_COLUMNS)
    t["git_commit"] = "0" * 40
    t.to_csv(path, index=False, lineterminator="\n")
    code, out, err = _cli(data, capsys, "--add-missing")
    assert code == 1 and "2 added, 1 refused" in out
    assert f"its rows record commit '{'0' * 40}', not a commit of this repository" in err


def test_add_missing_refuses_a_shard_whose_key_is_not_its_specs(data, capsys):
    m = data / "paper" / "manifest.csv"
    m.write_text(m.read_text().splitlines(keepends=True)[0])
    path = data / "paper" / "shards" / TSP
    t = pd.read_csv(path, keep_default_na=False, na_values=[""], dtype=manifest.TEXT_COLUMNS)
    t["shard_key"] = "0123456789ab"              # rows of another spec under this shard's name
    t.to_csv(path, index=False, lineterminator="\n")
    code, out, err = _cli(data, capsys, "--add-missing")
    assert code == 1 and "2 added, 1 refused" in out
    assert "shard_key ['0123456789ab'], expected 31d0e7d6e863" in err


def test_a_profile_with_no_data_says_so(tmp_path, capsys):
    code = manifest.main(["--profile", "quick", "--data", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("profile quick has no data: no ") and "./run_all.sh --profile quick" in err
    assert manifest.main(["--profile", "quick", "--data", str(tmp_path), "--add-missing"]) == 1
