"""Spot-check a committed number: recompute chosen shards and diff them row by row.

    python -m paper_artifact.report.verify baselines_default --method tsp sca mpc
    python -m paper_artifact.report.verify sweep_area --method l4v --values 5

The chosen shards of ``EXPERIMENT`` (``--method``, and ``--values`` of its varied
parameter) are recomputed with the current code into a scratch data folder (a temporary
directory, removed afterwards unless ``--scratch DIR``), then compared with the committed
ones under ``data/<profile>/``: every row, every column, exactly, and the saved
trajectories, training traces and policy weights (``.pt``), exactly.  Columns that record
when, where and how long a shard ran (``EXCLUDED``: wall and training seconds, start time,
commit, machine, versions, thread count) are expected to differ and are not compared.

Per shard it prints ``equal`` (bit for bit), ``equal to rounding`` (every difference is a
float within ``RTOL`` relative, a float tensor within ``RTOL`` / ``ATOL``; integers and text
equal) or ``DIFFERS`` with each difference beyond rounding (column, trial, committed and
recomputed value).  The recomputation runs on as many torch threads as the committed rows
record (1 for every committed shard), because a float sum's order, and so its last bits, can
depend on it.  So does the instruction set of torch's vector kernels: it re-runs under the
kernels the shard was made with (its ``torch_kernels`` column; for an older shard, which lacks
it, the set its machine's name suggests) and MKL's code path it recorded (``MKL_CBWR``; unset
for an older shard), restarting itself with them set when this process runs others
(``kernels_for`` says when bits are promised).  Exit status 0 when every shard is equal, or
equal to rounding where bits are not promised; 1 otherwise.
"""
from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import torch

from paper_artifact.files import data_folder
from paper_artifact.runs import experiments as ex
from paper_artifact.runs.provenance import COMMIT, DIRTY, blas, kernels, kernels_available, machine, machines

__all__ = ["EXCLUDED", "RECORDED", "CPU", "BITWISE", "RTOL", "ATOL", "ROW_ATOL", "tensors_close", "select",
           "diff_rows", "diff_artifacts", "Kernels", "kernels_for", "mkl_env", "compare", "verify", "main"]

# the provenance columns that newer shards carry and older ones lack
RECORDED = ("torch_kernels", "blas")
EXCLUDED = ("shard_wall_seconds", "train_seconds", "exec_seconds", "started_utc", "git_commit",
            "python", "torch", "numpy", "pandas", "machine", "torch_threads") + RECORDED
# in the .pt: which group a DQN/DDPG shard trained in, and how often it resumed (each
# agent trains exactly as alone, tested), so a shard recomputed alone may differ there
ARTIFACTS_EXCLUDED = ("group", "resumed")
SHOW = 10  # differences printed per shard
CPU = kernels()                    # the vector kernels torch runs in this process
BITWISE = CPU == "AVX512"          # the kernels of the committed Xeon shards, measured bit for bit there
RTOL = 1e-5                        # "to rounding": floats (float32 trajectories, float64 metrics)
ATOL = 1e-3                        # and float32 headings and positions after a few hundred slots
ROW_ATOL = 1e-9                    # a table value near 0, where a relative tolerance means nothing
# Columns added since the older committed shards were computed, with the value such a shard
# implies (its one rollout, no arm; an L4V run that did not diverge): a recomputed shard carrying exactly that is not a difference.
ADDED = {"rollout": 0, "arm": "", "diverged": False, "diverged_at": -1}


def select(exp: ex.Experiment, methods=None, values=None) -> ex.Experiment:
    """``exp`` restricted to ``methods`` and to ``values`` of its varied parameter
    (compared as numbers: ``"5"`` picks ``5.0``); a name or value not in it is an error."""
    if methods:
        bad = [m for m in methods if m not in exp.method_names]
        if bad:
            raise ValueError(f"--method {' '.join(bad)}: not in {exp.name} (methods: {', '.join(exp.method_names)})")
        exp = dataclasses.replace(exp, methods=tuple(methods))
    if values:
        if exp.param is None:
            raise ValueError(f"--values: {exp.name} varies no parameter (it has one setting)")

        def match(text):
            try:
                return next(v for v in exp.values if float(v) == float(text))
            except (ValueError, StopIteration):
                return None
        bad = [v for v in values if match(v) is None]
        if bad:
            raise ValueError(f"--values {' '.join(map(str, bad))}: not values of {exp.name} "
                             f"({exp.param}: {', '.join(map(str, exp.values))})")
        exp = dataclasses.replace(exp, values=tuple(match(v) for v in values))
    return exp


def _read(path: Path) -> pd.DataFrame:
    from paper_artifact.runs.manifest import TEXT_COLUMNS
    return pd.read_csv(path, keep_default_na=False, na_values=[""], dtype=TEXT_COLUMNS)


def _same(a, b, rtol: float = 0.0) -> bool:
    if a == b or (pd.isna(a) and pd.isna(b)):
        return True
    floats = isinstance(a, float) and isinstance(b, float)     # integers and text stay exact
    return bool(rtol) and floats and math.isclose(a, b, rel_tol=rtol, abs_tol=ROW_ATOL)


def diff_rows(old: pd.DataFrame, new: pd.DataFrame, rtol: float = 0.0) -> list[str]:
    """Every difference between two shard tables, outside ``EXCLUDED``, as text; with
    ``rtol``, floats that agree to ``rtol`` relative are not differences."""
    cols_old, cols_new = [c for c in old if c not in EXCLUDED], [c for c in new if c not in EXCLUDED]
    out = [f"column {c}: only in the committed shard" for c in cols_old if c not in cols_new]
    implied = [c for c in cols_new if c not in cols_old and c in ADDED
               and all(_same(x, ADDED[c]) or (ADDED[c] == "" and pd.isna(x)) for x in new[c])]
    out += [f"column {c}: only in the recomputed shard" for c in cols_new if c not in cols_old and c not in implied]
    if len(old) != len(new):
        return out + [f"rows: {len(old)} committed, {len(new)} recomputed"]
    trial = old["scenario"] if "scenario" in old else pd.Series(range(len(old)))
    for c in [c for c in cols_old if c in cols_new]:
        for i, (a, b) in enumerate(zip(old[c], new[c])):
            if not _same(a, b, rtol):
                out.append(f"column {c}, trial {trial.iloc[i]}: committed {a!r}, recomputed {b!r}")
    return out


def tensors_close(x: torch.Tensor, y: torch.Tensor, rtol: float = 0.0) -> bool:
    """The same shape and values: integers exactly; floats bit for bit (``rtol`` 0) or within
    ``rtol`` / ``ATOL``; NaN equals NaN in the same place. The one tensor rule of a spot check
    and of the tests (``tests/rounding.py``)."""
    if x.shape != y.shape:
        return False
    if not x.is_floating_point():
        return torch.equal(x, y)
    if not rtol:
        return bool(((x == y) | (x.isnan() & y.isnan())).all())
    return torch.allclose(x, y, rtol=rtol, atol=ATOL, equal_nan=True)


def diff_artifacts(old: dict, new: dict, rtol: float = 0.0) -> list[str]:
    """Every saved tensor (trajectories, training traces, weights) that is not bit-equal; with
    ``rtol``, float tensors within ``rtol`` / ``ATOL`` are not differences."""
    out = []
    for part in sorted((set(old) | set(new)) - set(ARTIFACTS_EXCLUDED)):
        a, b = old.get(part), new.get(part)
        if not isinstance(a, dict) or not isinstance(b, dict):
            if a != b:
                out.append(f"{part}: committed {a!r}, recomputed {b!r}")
            continue
        for k in sorted(set(a) | set(b)):
            x, y = a.get(k), b.get(k)
            if x is None or y is None:
                out.append(f"{part}.{k}: only in the {'recomputed' if x is None else 'committed'} shard")
            elif x.shape != y.shape:
                out.append(f"{part}.{k}: shape {tuple(x.shape)} committed, {tuple(y.shape)} recomputed")
            elif not tensors_close(x, y, rtol):
                gap = (x.double() - y.double()).abs().nan_to_num(float("inf")).max().item()
                out.append(f"{part}.{k}: not {'within rounding' if rtol else 'bit-equal'} (largest difference {gap:.3g})")
    return out


# Older shards do not record their kernels: the kernels their machine's kind ran. The
# committing Xeons have AVX-512 (and their re-runs there were measured bit for bit); the
# committing EPYCs have AVX2 only, but a later EPYC, named alike, has AVX-512: no promise there.
INFERRED = (("Xeon", "AVX512"), ("EPYC", "AVX2"))


@dataclass(frozen=True)
class Kernels:
    """Which kernels a committed shard was made with, which a re-run here uses, and whether
    that re-run promises the shard's bits."""
    made: str          # AVX512, AVX2, DEFAULT; "" when neither recorded nor suggested
    recorded: bool     # read off the shard's rows (else inferred from its machine's name)
    run: str           # the kernels to re-run it with here
    cbwr: str          # the MKL_CBWR to re-run it with ("": unset, as older shards were made)
    promised: bool
    note: str          # one sentence saying which, and why


def _cbwr(blas_text: str) -> str:
    value = blas_text.rpartition("MKL_CBWR=")[2] if "MKL_CBWR=" in blas_text else "unset"
    return "" if value == "unset" else value


def mkl_env(cbwr: str) -> dict:
    """The environment that starts a process with MKL's path ``cbwr`` ("": left to MKL, which
    the package's default would otherwise pin); a value None removes the variable."""
    return {"MKL_CBWR": cbwr, "L4V_MKL_UNPINNED": None} if cbwr else {"MKL_CBWR": None, "L4V_MKL_UNPINNED": "1"}


def kernels_for(rows: pd.DataFrame, available=None, current: str | None = None,
                current_cbwr: str | None = None) -> Kernels:
    """The kernels of a committed shard (its rows) and of its re-run on this CPU
    (``available``: ``provenance.kernels_available()``), in a process that runs ``current``
    kernels with ``MKL_CBWR`` = ``current_cbwr`` (default: this one's).  Bits are promised
    where the re-run uses the kernels, BLAS and MKL code path the shard recorded; for an older
    shard, only where its machine's name says AVX-512 and the re-run uses AVX-512 kernels with
    MKL's path unpinned, as then (measured bit for bit on those Xeons)."""
    available = kernels_available() if available is None else tuple(available)
    current = kernels() if current is None else current
    current_cbwr = os.environ.get("MKL_CBWR", "") if current_cbwr is None else current_cbwr
    made = sorted(set(rows.torch_kernels.dropna())) if "torch_kernels" in rows else []
    shard_blas = sorted(set(rows.blas.dropna())) if "blas" in rows else []
    recorded = bool(made)
    cbwr = _cbwr(shard_blas[0]) if shard_blas else ""
    if recorded:
        made = "+".join(made)
        how = f"made with {made} kernels (recorded)"
    else:
        names = " ".join(sorted(set(rows.machine.dropna()))) if "machine" in rows else ""
        made = next((k for kind, k in INFERRED if kind in names), "")
        how = ("kernels not recorded" + (f"; its machine's name suggests {made}" if made else
                                          " nor suggested by its machine's name"))
    run = made if made in available else next(k for k in ("AVX2", "DEFAULT") if k in available)

    def out(promised, why):
        return Kernels(made, recorded, run, cbwr, promised, f"{how}{why}")
    if made and made not in available:
        return out(False, f", which this CPU lacks: bits cannot be promised here; re-run with {run} kernels "
                          "and compared as another sample")
    if current != run or current_cbwr != cbwr:
        return out(False, f"; this process runs {current} kernels with MKL_CBWR={current_cbwr or 'unset'}, not "
                          f"{run} with MKL_CBWR={cbwr or 'unset'}: bits not promised")
    here = blas().partition(",")[0]
    if shard_blas and shard_blas[0].partition(",")[0] != here:
        return out(False, f"; made with BLAS {shard_blas[0].partition(',')[0]}, here {here}: bits not promised")
    if recorded or made == "AVX512":
        return out(True, f"; re-run with {run} kernels: bits promised")
    return out(False, f"; re-run with {run} kernels: bits not promised, the kernels not being recorded")


@dataclass
class Result:
    shard: ex.Shard
    differences: list = field(default_factory=list)     # every difference, bit for bit
    beyond_rounding: list = field(default_factory=list)  # those not within RTOL / ATOL
    machines: str = ""                                   # where the committed shard was computed
    kernels: Kernels | None = None                       # with which kernels, and the promise
    committed: pd.DataFrame | None = None                # the two tables, for their summaries
    recomputed: pd.DataFrame | None = None

    @property
    def equal(self) -> bool:
        return not self.differences

    @property
    def equal_to_rounding(self) -> bool:
        return not self.beyond_rounding

    @property
    def promised(self) -> bool:
        return self.kernels is not None and self.kernels.promised

    @property
    def accepted(self) -> bool:
        """Bit-equal, or equal to rounding where bit-equality was not promised."""
        return self.equal or (self.equal_to_rounding and not self.promised)


def compare(shard: ex.Shard, data_root: Path, scratch: Path, current: str | None = None,
            current_cbwr: str | None = None) -> Result:
    """The committed shard under ``data_root`` against its recomputation under ``scratch``,
    recomputed in a process running ``current`` kernels with ``current_cbwr`` (default: this one's)."""
    old, new = shard.path(data_root), shard.path(scratch)
    rows = _read(old), _read(new)
    arts = (torch.load(old.with_suffix(".pt"), weights_only=True),
            torch.load(new.with_suffix(".pt"), weights_only=True))
    d = diff_rows(*rows) + diff_artifacts(*arts)
    far = diff_rows(*rows, rtol=RTOL) + diff_artifacts(*arts, rtol=RTOL) if d else []
    return Result(shard, d, far, machines(rows[0]), kernels_for(rows[0], current=current, current_cbwr=current_cbwr),
                  *rows)


def _chosen(exp, profile, methods, values, data_root):
    exp = select(ex.get_experiment(exp) if isinstance(exp, str) else exp, methods, values)
    data_root = data_folder(data_root)
    chosen = ex.shards(exp, profile)
    absent = [s for s in chosen if not s.path(data_root).exists()]
    if absent:
        raise ValueError(f"no committed shard to verify against for {', '.join(f'{s.method} {s.setting}' for s in absent)}"
                         f" under {data_root / profile}")
    return exp, chosen, data_root


def rerun_kernels(exp, profile: str = "paper", *, methods=None, values=None, data_root=None) -> tuple:
    """``(kernels, MKL_CBWR)`` the chosen committed shards re-run with here (``kernels_for``); one pair."""
    _, chosen, data_root = _chosen(exp, profile, methods, values, data_root)
    runs = {(k.run, k.cbwr) for k in (kernels_for(_read(s.path(data_root))) for s in chosen)}
    if len(runs) != 1:
        raise ValueError(f"the chosen shards re-run with different kernels or MKL paths {sorted(runs)}; "
                         "verify them one by one")
    return runs.pop()


def verify(exp, profile: str = "paper", *, methods=None, values=None, data_root=None, scratch=None,
           workers: int = 1, progress: bool = True) -> list[Result]:
    """Recompute the chosen committed shards of ``exp`` into ``scratch`` (default: a
    temporary directory) and compare them with those under ``data_root`` (default: the
    repository's ``data/``)."""
    exp, chosen, data_root = _chosen(exp, profile, methods, values, data_root)
    threads = {int(t) for s in chosen for t in _read(s.path(data_root)).torch_threads}
    if len(threads) != 1:
        raise ValueError(f"the chosen shards ran on different thread counts {sorted(threads)}; verify them one by one")
    before = torch.get_num_threads()
    torch.set_num_threads(threads.pop())
    try:
        with tempfile.TemporaryDirectory(prefix="l4v-verify-") as tmp:
            root = Path(scratch) if scratch is not None else Path(tmp)
            # a scratch result, never a committed one: checking uncommitted code against the
            # committed shards is what verify is for, so a dirty tree is allowed (its rows say so)
            ex.run(exp, profile, data_root=root, workers=workers, progress=progress, allow_dirty=True)
            return [compare(s, data_root, root) for s in chosen]
    finally:
        torch.set_num_threads(before)


def main(argv=None) -> int:
    from paper_artifact.runs.cli import Parser, workers_int
    from paper_artifact.files import WriteError, check_writable
    ap = Parser(prog="python -m paper_artifact.report.verify", description="Recompute committed shards and diff them row by row.")
    ap.add_argument("experiment", choices=sorted(ex.EXPERIMENTS))
    ap.add_argument("--method", nargs="+", default=None, help="only these methods (default: all of the experiment)")
    ap.add_argument("--values", nargs="+", default=None, help="only these values of the varied parameter")
    ap.add_argument("--profile", default="paper", choices=list(ex.PROFILES))
    ap.add_argument("--data", default=None, help="the committed data folder (default: the repository's data/)")
    ap.add_argument("--scratch", default=None, help="keep the recomputed shards here (default: a temporary folder)")
    ap.add_argument("--workers", type=workers_int, default=1, help="local worker processes (one per core)")
    args = ap.parse_args(argv)
    if args.data is not None and not Path(args.data).is_dir():
        ap.error(f"--data: {args.data} is not a folder")
    if args.scratch is not None:
        try:                               # before anything is recomputed into it
            check_writable(args.scratch, "--scratch")
        except WriteError as err:
            ap.error(str(err))
    try:
        run, cbwr = rerun_kernels(args.experiment, args.profile, methods=args.method, values=args.values,
                                  data_root=args.data)
        here = (kernels(), os.environ.get("MKL_CBWR", ""))
        if (run, cbwr) != here and os.environ.get("L4V_VERIFY_RESTARTED") != "1":
            # torch and MKL choose their code paths once per process, before this could: a process of its own
            print(f"verify: restarting with ATEN_CPU_CAPABILITY={run.lower()} MKL_CBWR={cbwr or '(unset)'} "
                  f"(this process runs {here[0]} kernels, MKL_CBWR={here[1] or '(unset)'})", file=sys.stderr, flush=True)
            env = {**os.environ, **mkl_env(cbwr), "ATEN_CPU_CAPABILITY": run.lower(), "L4V_VERIFY_RESTARTED": "1"}
            env = {k: v for k, v in env.items() if v is not None}
            argv = sys.argv[1:] if argv is None else list(argv)
            return subprocess.run([sys.executable, "-m", "paper_artifact.report.verify", *argv], env=env).returncode
        results = verify(args.experiment, args.profile, methods=args.method, values=args.values,
                         data_root=args.data, scratch=args.scratch, workers=args.workers)
    except (ValueError, RuntimeError) as err:      # a damaged shard, a full disk: one line
        print(f"{ap.prog}: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    print(f"recomputed with commit {COMMIT[:12]}{' (with uncommitted changes)' if DIRTY else ''} on {machine()}, "
          f"torch's {kernels()} kernels, BLAS {blas()} (bits are promised where the kernels are the shard's; "
          f"elsewhere a difference within rounding, floats to {RTOL:g} relative, is accepted)")
    for r in results:
        s = r.shard
        n_rows = sum(d.startswith("column ") for d in r.differences)
        verdict = ("equal" if r.equal else
                   f"equal to rounding ({n_rows} table value(s) and {len(r.differences) - n_rows} saved "
                   "tensor(s) not bit-equal)" if r.equal_to_rounding else
                   f"DIFFERS in {len(r.beyond_rounding)} place(s) beyond rounding")
        print(f"{s.method} {s.setting} trials {s.first}-{s.first + s.n - 1} ({s.path(Path('data')).name}, "
              f"committed on {r.machines}): {verdict}; {r.kernels.note}")
        for line in r.beyond_rounding[:SHOW]:
            print(f"    {line}")
        if len(r.beyond_rounding) > SHOW:
            print(f"    ... and {len(r.beyond_rounding) - SHOW} more")
    n_eq, n_round = sum(r.equal for r in results), sum(r.equal_to_rounding and not r.equal for r in results)
    print(f"{n_eq} of {len(results)} shards equal, {n_round} equal to rounding (rows, trajectories, training traces "
          f"and weights; not compared, as they record when, where and how long a shard ran: {', '.join(EXCLUDED)})")
    return 0 if all(r.accepted for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
