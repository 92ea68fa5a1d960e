"""``python -m paper_artifact.report.verify``: recomputed shards are diffed row by row against
the committed ones; a planted difference is found, named, and fails the exit code."""
import pandas as pd
import pytest
import torch

from paper_artifact.runs import experiments as ex
from paper_artifact.report import verify

torch.set_num_threads(1)
ARGS = ["baselines_default", "--method", "tsp", "mpc", "--profile", "smoke"]


@pytest.fixture(scope="module")
def committed(tmp_path_factory):
    """A stand-in for the committed data folder: the smoke shards of TSP and MPC."""
    root = tmp_path_factory.mktemp("committed")
    ex.run("baselines_default", "smoke", data_root=root, methods=["tsp", "mpc"], progress=False)
    return root


def _shard(root, method):
    s = next(s for s in ex.shards(ex.get_experiment("baselines_default"), "smoke") if s.method == method)
    return s.path(root)


def test_recomputed_shards_are_equal(committed, capsys):
    assert verify.main(ARGS + ["--data", str(committed)]) == 0
    out = capsys.readouterr().out
    assert out.count(": equal") == 2 and "2 of 2 shards equal" in out
    assert "shard_wall_seconds" in out          # says what it did not compare


def test_a_planted_difference_is_reported_and_fails(committed, tmp_path, capsys):
    import shutil
    shutil.copytree(committed, tmp_path / "data")
    path = _shard(tmp_path / "data", "mpc")
    t = pd.read_csv(path)
    old = int(t.loc[1, "completion_slots"])
    t.loc[1, "completion_slots"] = old + 7
    t["shard_wall_seconds"] = 123.0             # a timing column: expected to differ, not reported
    t.to_csv(path, index=False)
    assert verify.main(ARGS + ["--data", str(tmp_path / "data")]) == 1
    out = capsys.readouterr().out
    assert "tsp base trials 0-2" in out and ": equal" in out
    assert "mpc base trials 0-2" in out and "DIFFERS in 1 place(s)" in out
    assert f"column completion_slots, trial {t.loc[1, 'scenario']}: committed {old + 7}, recomputed {old}" in out
    assert "1 of 2 shards equal" in out


def test_a_changed_trajectory_is_reported(committed, tmp_path):
    import shutil
    shutil.copytree(committed, tmp_path / "data")
    pt = _shard(tmp_path / "data", "tsp").with_suffix(".pt")
    art = torch.load(pt, weights_only=True)
    art["trajectories"]["positions"][0, 3, 0] += 0.5
    torch.save(art, pt)
    res = verify.verify("baselines_default", "smoke", methods=["tsp"], data_root=tmp_path / "data", progress=False)
    assert [r.equal for r in res] == [False]
    assert len(res[0].differences) == 1
    assert res[0].differences[0].startswith("trajectories.positions: not bit-equal (largest difference 0.5)")


@pytest.mark.parametrize("args, message", [
    (["baselines_default", "--values", "5"], "baselines_default varies no parameter"),
    (["sweep_area", "--values", "7"], "--values 7: not values of sweep_area"),
    (["sweep_area", "--method", "ppo"], "--method ppo: not in sweep_area"),
])
def test_bad_selection_is_one_line_error(args, message, capsys):
    assert verify.main(args) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err


def test_nothing_committed_to_verify_against(tmp_path, capsys):
    assert verify.main(ARGS + ["--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no committed shard to verify against for tsp base, mpc base" in err
    assert not list(tmp_path.iterdir())          # nothing computed, nothing written


def test_diff_rows_names_column_trial_and_values():
    a = pd.DataFrame({"scenario": [0, 1], "x": [1.0, float("nan")], "machine": ["a", "b"]})
    b = pd.DataFrame({"scenario": [0, 1], "x": [1.0, float("nan")], "machine": ["c", "d"]})
    assert verify.diff_rows(a, b) == []                              # NaN = NaN; machine excluded
    assert verify.diff_rows(a, b.assign(x=[2.0, float("nan")])) == ["column x, trial 0: committed 1.0, recomputed 2.0"]
    assert verify.diff_rows(a, b.iloc[:1]) == ["rows: 2 committed, 1 recomputed"]
    assert verify.diff_rows(a, b.assign(y=1)) == ["column y: only in the recomputed shard"]


def test_diff_rows_with_rtol_forgives_only_float_rounding():
    a = pd.DataFrame({"scenario": [0, 1], "x": [1.0, 2.0], "slots": [40, 50], "arm": ["", "a"]})
    near = a.assign(x=[1.0 + 1e-7, 2.0])
    assert verify.diff_rows(a, near) == ["column x, trial 0: committed 1.0, recomputed 1.0000001"]
    assert verify.diff_rows(a, near, rtol=verify.RTOL) == []
    assert verify.diff_rows(a, a.assign(x=[1.001, 2.0]), rtol=verify.RTOL) != []   # beyond rounding
    assert verify.diff_rows(a, a.assign(slots=[41, 50]), rtol=verify.RTOL) != []   # integers stay exact
    assert verify.diff_rows(a, a.assign(arm=["", "b"]), rtol=verify.RTOL) != []    # so does text


def test_tensors_close_is_one_rule_for_nan_shape_integers_and_rounding():
    x = torch.tensor([1.0, float("nan")], dtype=torch.float64)
    assert verify.tensors_close(x, x.clone())                                   # NaN where NaN
    assert not verify.tensors_close(x, torch.tensor([float("nan"), 1.0], dtype=torch.float64))
    assert not verify.tensors_close(x[:1], x[:1].expand(2))                     # no broadcasting
    near = x + torch.tensor([1e-12, 0.0], dtype=torch.float64)
    assert not verify.tensors_close(x, near) and verify.tensors_close(x, near, verify.RTOL)
    assert not verify.tensors_close(torch.tensor([3]), torch.tensor([4]), verify.RTOL)   # integers exact


@pytest.mark.parametrize("lacking, status", [(False, 1), (True, 0)])
def test_a_rounding_difference_is_accepted_only_where_bits_were_not_promised(committed, tmp_path, capsys,
                                                                              monkeypatch, lacking, status):
    import shutil
    shutil.copytree(committed, tmp_path / "data")
    pt = _shard(tmp_path / "data", "tsp").with_suffix(".pt")
    art = torch.load(pt, weights_only=True)
    art["trajectories"]["positions"][0, 3, 0] += 1e-6        # a last-bits change, not a new path
    torch.save(art, pt)
    if lacking:     # the shards made with kernels this CPU lacks: bits cannot be promised here
        monkeypatch.setattr(verify, "kernels_available", lambda: ("AVX2", "DEFAULT"))
        monkeypatch.setattr(verify, "kernels", lambda: "AVX2")
        for m in ("tsp", "mpc"):
            path = _shard(tmp_path / "data", m)
            pd.read_csv(path).assign(torch_kernels="AVX512").to_csv(path, index=False)
    assert verify.main(ARGS + ["--data", str(tmp_path / "data")]) == status
    out = capsys.readouterr().out
    assert "tsp base trials 0-2" in out and "equal to rounding (0 table value(s) and 1 saved tensor(s) not bit-equal)" in out
    assert "1 of 2 shards equal, 1 equal to rounding" in out
    machine = pd.read_csv(_shard(tmp_path / "data", "tsp")).machine.iloc[0]
    assert f"committed on {machine}): equal to rounding" in out           # names where it was computed
    assert ("bits cannot be promised here" in out) == lacking
    assert (f"made with {verify.CPU} kernels (recorded); re-run with {verify.CPU} kernels: bits promised" in out) \
        == (not lacking)


def _rows(**cols):
    return pd.DataFrame({"scenario": [0], "machine": ["Intel(R) Xeon(R) Processor x2 (Linux x86_64)"], **cols})


@pytest.mark.parametrize("rows, available, current, run, promised, says", [
    (_rows(torch_kernels=["AVX2"]), ("AVX512", "AVX2", "DEFAULT"), "AVX2", "AVX2", True, "(recorded)"),
    (_rows(torch_kernels=["AVX512"]), ("AVX2", "DEFAULT"), "AVX2", "AVX2", False, "bits cannot be promised here"),
    (_rows(torch_kernels=["AVX2"]), ("AVX2", "DEFAULT"), "DEFAULT", "AVX2", False, "this process runs DEFAULT"),
    (_rows(), ("AVX512", "AVX2", "DEFAULT"), "AVX512", "AVX512", True, "its machine's name suggests AVX512"),
    (_rows(), ("AVX2", "DEFAULT"), "AVX2", "AVX2", False, "suggests AVX512, which this CPU lacks"),
    (_rows(machine=["AMD EPYC x2 (Linux x86_64)"]), ("AVX2", "DEFAULT"), "AVX2", "AVX2", False,
     "kernels not being recorded"),
    (_rows(machine=["some cpu"]), ("AVX2", "DEFAULT"), "AVX2", "AVX2", False, "nor suggested"),
    (_rows(torch_kernels=["AVX2"], blas=["openblas, MKL_CBWR=unset"]), ("AVX2", "DEFAULT"), "AVX2", "AVX2", False,
     "BLAS openblas"),
    (_rows(torch_kernels=["AVX2"], blas=["mkl 2024.2, MKL_CBWR=AVX2"]), ("AVX2", "DEFAULT"), "AVX2", "AVX2", False,
     "not AVX2 with MKL_CBWR=AVX2"),
])
def test_kernels_for_promises_bits_only_on_the_recorded_kernels(rows, available, current, run, promised, says):
    k = verify.kernels_for(rows, available, current, current_cbwr="")
    assert (k.run, k.promised) == (run, promised) and says in k.note, k


def test_a_shard_re_runs_with_the_kernels_it_recorded(committed, tmp_path, capsys):
    """A shard recorded with other kernels than this process runs: verify restarts itself
    with ATEN_CPU_CAPABILITY set to them, and says so."""
    import shutil
    shutil.copytree(committed, tmp_path / "data")
    other = "DEFAULT" if verify.CPU != "DEFAULT" else "AVX2"
    path = _shard(tmp_path / "data", "tsp")
    pd.read_csv(path).assign(torch_kernels=other).to_csv(path, index=False)
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "paper_artifact.report.verify", "baselines_default", "--method", "tsp",
                          "--profile", "smoke", "--data", str(tmp_path / "data")], capture_output=True, text=True,
                         cwd=ex.ROOT)
    assert f"restarting with ATEN_CPU_CAPABILITY={other.lower()}" in out.stderr
    assert f"torch's {other} kernels" in out.stdout, out.stdout + out.stderr
    assert f"made with {other} kernels (recorded); re-run with {other} kernels: bits promised" in out.stdout
