"""Bad input, tried as a careful reviewer would: every case is refused before any work,
with one line that names the argument or field and the value (docs/bad-inputs.md lists
them all; this test checks that the list and the cases agree)."""
import errno
import re
import socket
import struct
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from paper_artifact.claims import registry as claims
from paper_artifact.report import claims as claims_md, tables as report, run, verify
from paper_artifact.runs import cli, manifest
from paper_artifact import files
from paper_artifact.runs import experiments as ex
from paper_artifact.methods import BUILTIN
from paper_artifact.methods import get as method
from paper_artifact.methods.rl.checkpoint import Checkpoint
from paper_artifact.world.model import WorldConfig, sample_scenarios
from ._benchmarks import load as _load

ROOT = Path(__file__).resolve().parent.parent




schedule = _load("schedule")


def _server(reply):
    """A loopback port that answers like something other than Dask: ``reply`` bytes
    (then closes), or nothing at all (``reply=None``: holds the connection open)."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(8)

    def serve():
        while True:
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            if reply is None:
                threading.Timer(30, conn.close).start()
            else:
                conn.sendall(reply)
                conn.close()
    threading.Thread(target=serve, daemon=True).start()
    return sock, f"tcp://127.0.0.1:{sock.getsockname()[1]}"


@pytest.fixture(scope="module")
def servers(tmp_path_factory):
    http, http_addr = _server(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
    silent, silent_addr = _server(None)
    # framed as Dask frames its messages (a length, a frame count, frame lengths), but the
    # frame is not a handshake (Client would fail on it deep inside with an IndexError)
    junk = struct.pack("<QQ", 1, 4) + b"\x00\x01\x02\x03"
    shaped, shaped_addr = _server(struct.pack("<Q", len(junk)) + junk)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        closed_addr = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    yield {"http": http_addr, "silent": silent_addr, "closed": closed_addr, "shaped": shaped_addr,
           "empty": str(tmp_path_factory.mktemp("empty-data"))}
    http.close()
    silent.close()
    shaped.close()


# (case id, module main, arguments, what the one line must say); {http} etc. are servers
CLI = [
    ("run-profile", run.main, ["--profile", "bogus"], "invalid choice: 'bogus'"),
    ("run-only", run.main, ["--only", "nope"], "invalid choice: 'nope'"),
    ("run-unknown", run.main, ["--frobnicate"], "unrecognized arguments: --frobnicate"),
    ("run-workers-0", run.main, ["--workers", "0"], "--workers: must be a positive integer, got '0'"),
    ("run-workers-float", run.main, ["--workers", "1.5"], "--workers: must be a positive integer, got '1.5'"),
    ("run-scheduler-address", run.main, ["--scheduler", "localhost"], "--scheduler: scheduler must be an address"),
    ("run-scheduler-http", run.main, ["--scheduler", "{http}"], "is not a Dask scheduler"),
    ("run-scheduler-silent", run.main, ["--scheduler", "{silent}"], "did not complete a Dask handshake within 1 s"),
    ("run-scheduler-closed", run.main, ["--scheduler", "{closed}"], "cannot reach the Dask scheduler"),
    ("run-scheduler-tls", run.main, ["--scheduler", "tls://127.0.0.1:8786"],
     "--scheduler: tls:// needs a Dask security configuration"),
    ("run-scheduler-dask-shaped", run.main, ["--scheduler", "{shaped}"],
     "is not a Dask scheduler (its first message is not a Dask handshake)"),
    ("run-workers-huge", run.main, ["--workers", "100000"], "--workers: must be at most"),
    ("run-no-data", run.main, ["--profile", "quick", "--no-compute", "--only", "l4v_default"],
     "--no-compute: no data for the quick profile"),
    ("exp-unknown", ex.main, ["nope"], "invalid choice: 'nope'"),
    ("exp-methods-unknown", ex.main, ["l4v_default", "--profile", "smoke", "--methods", "ppo"],
     "methods ['ppo'] are not in experiment 'l4v_default'"),
    ("exp-methods-other", ex.main, ["l4v_default", "--profile", "smoke", "--methods", "ga"],
     "methods ['ga'] are not in experiment 'l4v_default'"),
    ("exp-workers-0", ex.main, ["l4v_default", "--profile", "smoke", "--workers", "0"],
     "--workers: must be a positive integer, got '0'"),
    ("exp-group-0", ex.main, ["sweep_area", "--profile", "smoke", "--group", "0"],
     "--group: must be a positive integer, got '0'"),
    ("exp-group-float", ex.main, ["sweep_area", "--profile", "smoke", "--group", "2.5"],
     "--group: must be a positive integer, got '2.5'"),
    ("exp-values", ex.main, ["sweep_area", "--profile", "smoke", "--values", "7"],
     "--values ['7'] are not values of sweep_area"),
    ("exp-arms", ex.main, ["energy_gamma", "--profile", "smoke", "--arms", "gamma=7"],
     "--arms ['gamma=7'] are not arms of energy_gamma"),
    ("exp-scheduler-http", ex.main, ["l4v_default", "--profile", "smoke", "--scheduler", "{http}"],
     "is not a Dask scheduler"),
    ("exp-scheduler-tls", ex.main, ["l4v_default", "--profile", "smoke", "--scheduler", "tls://h:8786"],
     "tls:// needs a Dask security configuration"),
    ("exp-scheduler-dask-shaped", ex.main, ["l4v_default", "--profile", "smoke", "--scheduler", "{shaped}"],
     "its first message is not a Dask handshake"),
    ("exp-workers-huge", ex.main, ["l4v_default", "--profile", "smoke", "--workers", "100000"],
     "--workers: must be at most"),
    ("schedule-no-data", schedule.main, ["--profile", "quick", "--data-root", "{empty}"],
     "no data for the quick profile"),
    ("schedule-data-root", schedule.main, ["--data-root", "/nonexistent"], "--data-root: /nonexistent is not a folder"),
    ("schedule-no-runlog", schedule.main, ["--source", "runlog", "--profile", "quick", "--data-root", "{empty}"],
     "run.log does not exist (--source runlog"),
    ("verify-workers-huge", verify.main, ["l4v_default", "--workers", "100000"], "--workers: must be at most"),
    ("verify-data", verify.main, ["l4v_default", "--data", "/nonexistent"], "--data: /nonexistent is not a folder"),
    ("claims-profile", claims_md.main, ["--profile", "bogus"], "invalid choice: 'bogus'"),
    ("claims-both", claims_md.main, ["--check", "--update-baseline"], "not allowed with argument"),
    ("manifest-profile", manifest.main, ["--profile", "bogus"], "invalid choice: 'bogus'"),
    ("report-profile", report.main, ["--profile", "smoke"], "invalid choice: 'smoke'"),
]


@pytest.mark.parametrize("case, main, args, says", CLI, ids=[c[0] for c in CLI])
def test_cli_misuse_is_one_line_before_any_work(case, main, args, says, servers, capsys, monkeypatch):
    monkeypatch.setattr(cli, "SCHEDULER_DEADLINE", 1.0)
    monkeypatch.setattr(run, "_has_data", lambda profile: profile != "quick")   # quick never computed here
    monkeypatch.setattr(run, "render", lambda *a, **k: pytest.fail("a notebook was started"))
    monkeypatch.setattr(ex, "run", lambda *a, **k: pytest.fail("work was started"))
    t0 = time.monotonic()
    with pytest.raises(SystemExit) as exit_:
        main([a.format(**servers) for a in args])
    err = capsys.readouterr().err
    assert exit_.value.code not in (0, None)
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert says in err, err
    assert time.monotonic() - t0 < 5


def _config_int_fields():
    import dataclasses
    out = []
    for name in BUILTIN:
        cfg = method(name).config
        ints = [f.name for f in dataclasses.fields(cfg) if str(f.type).startswith("int")]
        out += [(name, f) for f in ints]
    return out


INT_FIELDS = _config_int_fields()


@pytest.mark.parametrize("name, field", INT_FIELDS, ids=[f"{m}-{f}" for m, f in INT_FIELDS])
def test_integer_budgets_are_whole_numbers_in_every_method(name, field):
    scen = sample_scenarios(WorldConfig(num_users=2), 1, seed=0)
    for bad in (2.5, True):
        with pytest.raises(ValueError, match=f"^{name}: budget {field} must be an integer, got {bad!r}$"):
            method(name).solve(scen, WorldConfig(num_users=2), seed=0, **{field: bad})


def test_every_method_has_its_integer_budgets_checked():
    assert {m for m, _ in INT_FIELDS} == set(BUILTIN) and len(BUILTIN) == 8


WORLD = [
    ("tau", 1e300, r"^WorldConfig.tau must be in \[1e-06, 1000\] \(physically meaningful range; the paper's default is 0.1\)"),
    ("area_size", 1e9, r"area_size must be in \[0.001, 10000\]"),
    ("eta", 1e300, r"eta must be in \[1e-06, 1e\+06\]"),
    ("sigma2", 1e-300, r"sigma2 must be in \[1e-09, 1e\+06\]"),
    ("v_max", 1e9, r"v_max must be in \[1e-06, 1000\]"),
    ("delta", 1e300, r"delta must be in \[1e-09, 1e\+06\]"),
    ("nu", 50.0, r"nu must be in \[1, 8\]"),
    ("kappa", 1e3, r"kappa must be in \[0, 10\]"),
    ("num_users", 10**9, r"num_users must be <= 1000 \(a rollout stores"),
    ("horizon", 10**12, r"horizon must be <= 100000 slots"),
    ("success_tol", 2.0, r"success_tol must be < 1"),
    ("success_tol", 1.0, r"success_tol must be < 1"),
    ("num_users", 2.0, r"num_users must be an integer, got 2.0"),
    ("horizon", 0, r"horizon must be positive"),
]


@pytest.mark.parametrize("field, value, says", WORLD, ids=[f"{f}={v}" for f, v, _ in WORLD])
def test_world_bounds_say_why(field, value, says):
    with pytest.raises(ValueError, match=says):
        WorldConfig(**{field: value})


@pytest.mark.parametrize("seed", [1.5, True, -1, "0"])
def test_seeds_are_whole_numbers_never_truncated(seed):
    with pytest.raises(ValueError, match=re.escape(f"seed must be a non-negative integer, got {seed!r}")):
        sample_scenarios(WorldConfig(), 1, seed=seed)
    with pytest.raises(ValueError, match="Experiment.seed must be a non-negative integer"):
        ex.shards(ex.Experiment("x", methods=("tsp",), seed=seed), "smoke")


def _plant(path, fingerprint, payload):
    """A checkpoint file as ``Checkpoint.save`` lays it out (header line, then torch.save)
    but with ``payload`` pickled as is: what someone who can compute the fingerprint could
    plant beside a shard."""
    import io
    import json
    buf = io.BytesIO()
    torch.save(payload, buf)
    head = json.dumps({"fingerprint": fingerprint, "tag": "planted"}).encode()
    path.write_bytes(Checkpoint.MAGIC + head + b"\n" + buf.getvalue())
    return path


def test_a_planted_checkpoint_runs_nothing_it_carries(tmp_path):
    """Checkpoints are read with weights_only=True: a file whose pickle would run code (here:
    write a marker file) is refused, naming the file, even with the right fingerprint; one of
    another run, or of the older bare-pickle format, is not read past its header."""
    marker = tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return (Path.write_text, (marker, "code ran"))
    planted = _plant(tmp_path / "x.ckpt", "this run", {"fingerprint": "this run", "elapsed": 0.0, "payload": Evil()})
    with pytest.raises(ValueError, match=f"^checkpoint {re.escape(str(planted))} holds objects other than tensors"):
        Checkpoint(planted).load("this run")
    assert not marker.exists()
    # plain data that names a class outside the package (what pack() would write for one)
    foreign = _plant(tmp_path / "y.ckpt", "this run", ("object", "os:system", 0, ("dict", False, [])))
    with pytest.raises(ValueError, match=f"^checkpoint {re.escape(str(foreign))}: names class 'os:system'"):
        Checkpoint(foreign).load("this run")
    other = _plant(tmp_path / "z.ckpt", "other run", {"fingerprint": "other run", "payload": Evil()})
    with pytest.warns(UserWarning, match="is of another run"):
        assert Checkpoint(other).load("this run") is None
    legacy = tmp_path / "legacy.ckpt"               # a bare pickle (older format): refused unread
    torch.save({"fingerprint": "this run", "payload": Evil()}, legacy)
    with pytest.warns(UserWarning, match="unreadable checkpoint"):
        assert Checkpoint(legacy).load("this run") is None
    assert not marker.exists()


def test_a_planted_checkpoint_beside_a_shard_stops_the_run_and_runs_nothing(tmp_path, monkeypatch, capsys):
    """The attack: a crafted ``.ckpt`` where a DQN group resumes, its header carrying
    the run's fingerprint (made constant here; anyone with the code can compute it)."""
    from paper_artifact.methods.rl import loop
    marker = tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return (Path.write_text, (marker, "code ran"))
    exp = ex.Experiment("tinydqn", methods=("dqn",), world={"num_users": 2, "area_size": 3.0})
    prof = ex.Profile("test", trials=1, budgets={"dqn": {"max_episodes": 2}})
    data = tmp_path / "data"
    ckpt = ex.checkpoint_path(ex.shards(exp, prof), data)
    ckpt.parent.mkdir(parents=True)
    _plant(ckpt, "fp", {"fingerprint": "fp", "elapsed": 0.0, "learner": Evil()})
    monkeypatch.setattr(loop, "fingerprint", lambda *a, **k: "fp")
    monkeypatch.setitem(ex.EXPERIMENTS, exp.name, exp)
    monkeypatch.setitem(ex.PROFILES, prof.name, prof)
    monkeypatch.setattr(ex, "ROOT", tmp_path)
    monkeypatch.setattr(files, "ROOT", tmp_path)          # the default data folder (files.data_folder)
    assert ex.main([exp.name, "--profile", prof.name]) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if "error" in line]   # below the progress bar
    assert err == [f"python -m paper_artifact.runs.experiments: error: checkpoint {ckpt} holds objects other than tensors "
                   "and plain data (it names getattr): not loaded; remove it to train from the start"]
    assert not marker.exists() and not ex.shards(exp, prof)[0].path(data).exists()


def test_a_checkpoint_holds_tensors_and_plain_data_only(tmp_path):
    """What save() writes loads with weights_only=True, and objects of the package come back
    with their shared parts shared (an optimiser's network is the network)."""
    import io
    from paper_artifact.methods.rl.checkpoint import pack
    from paper_artifact.methods.nets import BatchedMLP, RowAdam
    net = BatchedMLP(2, 3, 1, seed=0)
    opt = RowAdam(net, lr=1e-3)
    ck = Checkpoint(tmp_path / "s.ckpt")
    ck.save({"fingerprint": "f", "elapsed": 1.0, "opt": opt, "gen": torch.Generator().manual_seed(3)})
    body = (tmp_path / "s.ckpt").read_bytes().split(b"\n", 1)[1]
    torch.load(io.BytesIO(body), weights_only=True)          # plain data: no global needed
    back = Checkpoint(tmp_path / "s.ckpt").load("f")
    assert back["opt"].net.weights[0].data_ptr() == back["opt"].buf.data_ptr()   # still views of buf
    assert torch.equal(back["opt"].net(torch.ones(2, 3)), net(torch.ones(2, 3)))
    assert torch.equal(torch.rand(3, generator=back["gen"]), torch.rand(3, generator=torch.Generator().manual_seed(3)))
    with pytest.raises(TypeError, match="not builtins:function"):
        pack({"f": lambda: 0})


EXPERIMENT = [
    (dict(trials=-2), r"^Experiment 'x': trials must be a positive integer, got -2$"),
    (dict(trials=0), r"^Experiment 'x': trials must be a positive integer, got 0$"),
    (dict(trials={"smoke": 0}), r"^Experiment 'x': trials\['smoke'\] must be a positive integer, got 0$"),
    (dict(block=0), r"^Experiment 'x': block must be a positive integer, got 0$"),
    (dict(trials=2.5), r"^Experiment 'x': trials must be a positive integer, got 2.5$"),
    (dict(trials_factor=0), r"^Experiment 'x': trials_factor must be a positive integer, got 0$"),
]


@pytest.mark.parametrize("kw, says", EXPERIMENT, ids=[str(k) for k, _ in EXPERIMENT])
def test_trial_counts_are_refused_not_defaulted(kw, says):
    """A count is given or left out (None), never 0 meaning "the profile's" or below 1."""
    with pytest.raises(ValueError, match=says):
        ex.Experiment("x", methods=("tsp",), **kw)
    with pytest.raises(ValueError, match=r"^Profile 'p': trials must be a positive integer, got 0$"):
        ex.Profile("p", trials=0)


def _one_line(err: str, says: str):
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert says in err, err


def test_duplicate_values_are_computed_once(monkeypatch, capsys):
    seen = []
    monkeypatch.setattr(ex, "run", lambda exp, profile, **kw: seen.append(exp.values) or pd.DataFrame(
        {"method": ["tsp"], "value": [5.0], "completion_slots": [1]}))
    assert ex.main(["sweep_area", "--profile", "smoke", "--methods", "tsp", "--values", "5", "5", "5.0", "10"]) == 0
    assert seen == [(5.0, 10.0)]


@pytest.mark.parametrize("err, says", [
    (OSError(errno.EROFS, "Read-only file system"), "is not writable: it is on a read-only file system"),
    (PermissionError(errno.EACCES, "Permission denied"), "is not writable: it is read-only (permission denied)"),
])
def test_a_read_only_folder_is_named_before_any_work(err, says, tmp_path, monkeypatch, capsys):
    """Root ignores permission bits, so the probe write is made to fail as a read-only
    mount or folder fails it."""
    def probe(folder):
        raise err
    monkeypatch.setattr(files, "_probe", probe)
    monkeypatch.setattr(run, "render", lambda *a, **k: pytest.fail("a notebook was started"))
    monkeypatch.setattr(ex, "run_group", lambda *a, **k: pytest.fail("work was started"))
    with pytest.raises(SystemExit) as exit_:                  # run_all.sh: the data folder
        run.main(["--profile", "smoke", "--only", "l4v_default"])
    assert exit_.value.code == 2
    _one_line(capsys.readouterr().err, f"the data folder data/smoke {says}")
    with pytest.raises(SystemExit):                           # verify --scratch
        verify.main(["l4v_default", "--profile", "smoke", "--scratch", str(tmp_path / "scratch")])
    _one_line(capsys.readouterr().err, f"--scratch {tmp_path / 'scratch'} {says}")
    from .test_experiments import EXP, TINY                   # the library, before any shard is solved
    with pytest.raises(files.WriteError, match=re.escape(f"the data folder {tmp_path}/data/test {says}")):
        ex.run(EXP, TINY, data_root=tmp_path / "data", progress=False)


def test_a_full_disk_is_named_and_leaves_nothing(tmp_path, monkeypatch):
    def full(tmp):
        with open(tmp, "wb") as f:
            f.write(b"half")
        raise OSError(errno.ENOSPC, "No space left on device")
    path = tmp_path / "x" / "result.csv"
    with pytest.raises(files.WriteError, match=rf"^cannot write {re.escape(str(path))}: the disk is full"):
        files.atomic_write(path, full)
    assert not list(tmp_path.rglob("*")) or [p.name for p in tmp_path.rglob("*")] == ["x"]

    def torch_full(tmp):                                      # what torch.save raises on a full disk
        raise RuntimeError("[enforce fail at inline_container.cc:672] . PytorchStreamWriter failed "
                           "writing file data/0: file write failed")
    with pytest.raises(files.WriteError, match=r"cannot write .*result.csv: the file write failed \(is the disk full\?\)"):
        files.atomic_write(path, torch_full)
    # a shard: its .pt is the first write; nothing of it is left, and the run says so in one line
    from .test_experiments import EXP, TINY
    monkeypatch.setattr(ex.torch, "save", lambda obj, tmp: full(tmp))
    with pytest.raises(files.WriteError, match=r"cannot write .*\.pt: the disk is full"):
        ex.run(EXP, TINY, data_root=tmp_path / "data", progress=False)
    shards = tmp_path / "data" / "test" / "shards"
    assert not [p for p in shards.rglob("*") if p.is_file()]


def test_a_damaged_shard_in_compute_mode_is_one_line(tmp_path, monkeypatch, capsys):
    from .test_experiments import EXP, TINY
    ex.run(EXP, TINY, data_root=tmp_path / "data", progress=False)
    csv = ex.shards(EXP, TINY)[0].path(tmp_path / "data")
    csv.write_text(csv.read_text()[:-20])                     # cut mid-row
    monkeypatch.setitem(ex.EXPERIMENTS, EXP.name, EXP)
    monkeypatch.setitem(ex.PROFILES, TINY.name, TINY)
    monkeypatch.setattr(ex, "ROOT", tmp_path)
    monkeypatch.setattr(files, "ROOT", tmp_path)          # the default data folder (files.data_folder)
    monkeypatch.setattr(ex, "run_group", lambda *a, **k: pytest.fail("work was started"))
    assert ex.main([EXP.name, "--profile", TINY.name]) == 1
    err = capsys.readouterr().err
    _one_line(err, "python -m paper_artifact.runs.experiments: error: shard ")
    assert f"{csv.parent.name}/{csv.name} is " in err       # damaged or unreadable: named, one line


def test_report_writes_nothing_from_missing_or_stale_inputs(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(report, "write_all", lambda *a, **k: pytest.fail("a table was written"))
    monkeypatch.setattr(report, "ROOT", tmp_path)             # a checkout with no data
    with pytest.raises(SystemExit) as exit_:
        report.main([])
    assert exit_.value.code == 1
    _one_line(capsys.readouterr().err, "nothing written: no data for the paper profile")
    monkeypatch.undo()
    # the committed data with one table's shard missing, and the execution record gone
    first = ex.shards(ex.get_experiment("baselines_default"), "paper")[0]
    monkeypatch.setattr(ex, "missing_shards", lambda name, *a, **k: [first] if name == "baselines_default" else [])
    from paper_artifact.claims import records
    monkeypatch.setattr(records, "read_record", lambda *a, **k: None)
    problems = report.input_problems("paper")
    assert problems[0].startswith("baselines_default: 1 shard(s) not computed, e.g. paper/shards/")
    assert problems[1].startswith("data/paper/records/execution.json: missing")
    monkeypatch.setattr(report, "write_all", lambda *a, **k: pytest.fail("a table was written"))
    with pytest.raises(SystemExit):
        report.main([])
    _one_line(capsys.readouterr().err, "nothing written: baselines_default: 1 shard(s) not computed")


def test_a_first_run_of_one_page_renders_it_without_the_other_pages_reports(monkeypatch, capsys):
    """The claims report and the README's tables read every page's results; a run of one
    page from an empty data folder renders it and leaves them alone."""
    done = []
    monkeypatch.setattr(ex, "run", lambda exp, profile, **kw: done.append(exp))
    monkeypatch.setattr(run, "render", lambda name, profile, **kw: done.append(name) or ex.ROOT / "notebooks" / "x")
    monkeypatch.setattr(run, "write_index", lambda profile: ex.ROOT / "index.html")
    monkeypatch.setattr(claims_md, "write_report", lambda *a, **k: pytest.fail("the claims report was written"))
    monkeypatch.setattr(report, "write_all", lambda *a, **k: pytest.fail("a table was written"))
    assert run.main(["--profile", "smoke", "--only", "l4v_default"]) == 0
    assert done == ["l4v_default", "l4v_default"]
    assert "claims report and result tables: not rewritten (1 of" in capsys.readouterr().out


# every case of these tests, named in docs/bad-inputs.md
OTHER = ["exp-trials", "exp-block", "values-twice", "read-only-data", "read-only-scratch", "disk-full",
         "damaged-shard-compute", "report-missing", "report-record-missing", "first-page-run", "concurrent-runs",
         "stale-lock", "checkpoint-planted", "checkpoint-foreign-class"]


def test_the_list_of_bad_inputs_is_documented():
    doc = (ROOT / "docs" / "bad-inputs.md").read_text()
    for case, *_ in CLI:
        assert f"`{case}`" in doc, case
    for case in OTHER:
        assert f"`{case}`" in doc, case
    for field, *_ in WORLD[:8]:
        assert f"`{field}`" in doc, field
    # the CLI cases, the world fields, 4 seeds, the checkpoint of another run, every integer
    # budget field, the 9 planted faults of test_integrity.py, and the cases of OTHER
    count = re.search(r"(\d+) bad inputs", doc)
    assert count and int(count.group(1)) == len(CLI) + len(WORLD) + 4 + 1 + len(INT_FIELDS) + 9 + len(OTHER)
