"""Bad input, tried as a careful reviewer would: every case is refused before any work,
with one line that names the argument or field and the value (docs/bad-inputs.md lists
them all; this test checks that the list and the cases agree)."""
import re
import socket
import threading
import time
from pathlib import Path

import pytest
import torch

from paper_artifact import claims, cli, manifest, report, run
from paper_artifact import experiments as ex
from paper_artifact.methods import BUILTIN
from paper_artifact.methods import get as method
from paper_artifact.methods.rl.checkpoint import Checkpoint
from paper_artifact.world import WorldConfig, sample_scenarios

ROOT = Path(__file__).resolve().parent.parent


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
def servers():
    http, http_addr = _server(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
    silent, silent_addr = _server(None)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        closed_addr = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    yield {"http": http_addr, "silent": silent_addr, "closed": closed_addr}
    http.close()
    silent.close()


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
    ("claims-profile", claims.main, ["--profile", "bogus"], "invalid choice: 'bogus'"),
    ("claims-both", claims.main, ["--check", "--update-baseline"], "not allowed with argument"),
    ("manifest-profile", manifest.main, ["--profile", "bogus"], "invalid choice: 'bogus'"),
    ("report-profile", report.main, ["--profile", "smoke"], "invalid choice: 'smoke'"),
]


@pytest.mark.parametrize("case, main, args, says", CLI, ids=[c[0] for c in CLI])
def test_cli_misuse_is_one_line_before_any_work(case, main, args, says, servers, capsys, monkeypatch):
    monkeypatch.setattr(cli, "SCHEDULER_DEADLINE", 1.0)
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


def test_a_checkpoint_holds_tensors_and_plain_data_only(tmp_path):
    """What save() writes loads with weights_only=True, and objects of the package come back
    with their shared parts shared (an optimiser's network is the network)."""
    import io
    from paper_artifact.methods.rl.checkpoint import pack
    from paper_artifact.nets import BatchedMLP, RowAdam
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


def test_the_list_of_bad_inputs_is_documented():
    doc = (ROOT / "docs" / "bad-inputs.md").read_text()
    for case, *_ in CLI:
        assert f"`{case}`" in doc, case
    # the CLI cases, the world fields, 4 seeds, the checkpoint, every integer budget field,
    # and the 9 planted faults of test_integrity.py
    count = re.search(r"(\d+) bad inputs", doc)
    assert count and int(count.group(1)) == len(CLI) + len(WORLD) + 4 + 1 + len(INT_FIELDS) + 9
