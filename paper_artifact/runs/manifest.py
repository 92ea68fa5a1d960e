"""The manifest of finished shards, and the verification of every shard that is read.

``data/<profile>/manifest.csv`` lists every finished shard: its file, shard key,
experiment, method, setting, first trial, row count, the SHA-256 of its CSV and of its
``.pt`` artifact, the commit it was computed at and its wall time.  A shard is

* ``missing``: no CSV (never computed, or interrupted before its CSV was renamed into place);
* ``unfinished``: its CSV verifies but its artifact is missing, unreadable or not the one
  the manifest lists (a run recomputes it; rendering without computing refuses it);
* ``finished``: CSV and artifact both match the manifest;

and reading it is an error (``ShardError``, naming the file and what differs) when its CSV
does not match: other row count, scenario indices or shard key, other content (a cut or
edited row), rows that disagree with the trajectories in its artifact (``consistency``:
re-derived through the world model and the scorer, named by trial and column), or no
manifest entry at all (a shard from older code or copied in; adopt it with
``python -m paper_artifact.runs.manifest --profile P --add-missing``, which verifies all of
that first).  A damaged manifest (not UTF-8 or not CSV, other columns, a junk row, fewer
entries than the manifest committed at git HEAD) is itself an error, and nothing is adopted
into it.

A shard is written as artifact, then manifest entry, then CSV (``record`` sits between the
two): killed anywhere, the shard is missing or unfinished, never unlisted.  The manifest is
rewritten whole (atomically) under an exclusive lock, so concurrent runs on one file system
never lose each other's entries; Dask workers never write it, the submitting process does.

    python -m paper_artifact.runs.manifest --profile paper                # verify every shard
    python -m paper_artifact.runs.manifest --profile paper --add-missing  # adopt unlisted finished shards
"""
from __future__ import annotations

import contextlib
import csv
import fcntl
import functools
import hashlib
import io
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd

from paper_artifact.files import atomic_write, data_folder, sha256_file
from paper_artifact.files import ROOT
from paper_artifact.runs.shard import columns_of

__all__ = ["ShardError", "COLUMNS", "INPUTS", "manifest_path", "entries", "check", "verified_table",
           "record", "add_missing", "verify_all", "note_file", "changed_inputs"]

COLUMNS = ["file", "key", "experiment", "method", "setting", "first", "rows", "csv_sha256",
           "pt_sha256", "commit", "wall_seconds"]


# Every shard this process looked for, by profile and manifest name: the checksum of the
# CSV it read, or None where the shard was missing.  A notebook's measured record keeps
# them (``experiments.record_measurements``), so a render that shards adopted since would
# change is found stale (``changed_inputs``), instead of its old verdicts standing.
INPUTS: dict[str, str | None] = {}


class ShardError(ValueError):
    """A shard on disk that does not match its manifest entry (or has none)."""


def manifest_path(data_root: Path, profile: str) -> Path:
    return Path(data_root) / profile / "manifest.csv"


def _name(path: Path) -> str:
    path = Path(path).resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def _rel(shard, data_root: Path) -> str:
    """A shard's name in the manifest: its path under ``data/<profile>/shards``."""
    p = shard.path(data_root)
    return f"{p.parent.name}/{p.name}"


_CACHE: dict = {}

# What a manifest row holds: a file ``<method>/<name>.csv`` and (once written) 64-hex checksums.
_FILE = re.compile(r"[^/]+/[^/]+\.csv")
_SHA = re.compile(r"([0-9a-f]{64})?")


def _damaged(path: Path, why: str) -> ShardError:
    return ShardError(f"manifest {_name(path)} is damaged: {why} (restore it with: git checkout HEAD -- "
                      f"{_name(path)}, or from a copy of the repository)")


def _junk(row: dict) -> str | None:
    """Why a manifest row is not one the code writes (``_entry``), or None."""
    if None in row:
        return f"{len(row[None])} field(s) more than the {len(COLUMNS)} columns"
    if any(v is None for v in row.values()):
        return f"{sum(v is not None for v in row.values())} of the {len(COLUMNS)} fields"
    if not _FILE.fullmatch(row["file"]):
        return f"file {row['file']!r} is not <method>/<name>.csv"
    for col in ("first", "rows"):
        if not re.fullmatch(r"[0-9]+", row[col]):
            return f"{row['file']}: {col} must be a whole number, got {row[col]!r}"
    for col in ("csv_sha256", "pt_sha256"):
        if not _SHA.fullmatch(row[col]):
            return f"{row['file']}: {col} must be a SHA-256, got {row[col]!r}"
    try:
        float(row["wall_seconds"] or 0)
    except ValueError:
        return f"{row['file']}: wall_seconds must be a number, got {row['wall_seconds']!r}"
    return None


def _read(path: Path) -> dict:
    """``{file: entry}`` of the manifest at ``path``; a file that is not one the code writes
    (not UTF-8, not CSV, other columns, a junk or repeated row) raises ``ShardError``."""
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise _damaged(path, f"not UTF-8 text (byte {err.start})") from None
    reader = csv.DictReader(io.StringIO(text, newline=""))
    out = {}
    try:
        if reader.fieldnames != COLUMNS:
            raise _damaged(path, "empty, no header" if reader.fieldnames is None else
                           f"columns {reader.fieldnames}, expected {COLUMNS}")
        for row in reader:
            why = _junk(row) or (f"{row['file']} listed twice" if row["file"] in out else None)
            if why:
                raise _damaged(path, f"line {reader.line_num}: {why}")
            out[row["file"]] = row
    except csv.Error as err:
        raise _damaged(path, f"line {reader.line_num}: not CSV ({err})") from None
    return out


def _at_head(path: Path) -> set | None:
    """The files the manifest at ``path`` lists as committed at git HEAD; None where git,
    a repository or a committed manifest is not there to compare with."""
    slot = ("head", str(path))
    if slot not in _CACHE:
        try:
            out = subprocess.run(["git", "-C", str(path.parent), "show", f"HEAD:./{path.name}"],
                                 capture_output=True, timeout=60)
            ok = out.returncode == 0
        except (OSError, subprocess.SubprocessError):
            ok = False
        _CACHE[slot] = ({r.get("file") for r in csv.DictReader(io.StringIO(out.stdout.decode("utf-8", "replace")))}
                        - {None, ""} if ok else None)
    return _CACHE[slot]


def entries(data_root: Path, profile: str) -> dict:
    """``{file: entry}`` of the manifest (empty if there is none yet).  A damaged manifest
    raises ``ShardError``: unreadable or junk rows (``_read``), or fewer entries than the
    manifest committed at git HEAD (a cut or truncated file; where git is available)."""
    path = manifest_path(data_root, profile)
    try:
        st = path.stat()
    except FileNotFoundError:
        st = None
    stamp, slot = (None if st is None else (st.st_mtime_ns, st.st_size)), ("manifest", str(path))
    if _CACHE.get(slot, (None,))[0] != stamp or stamp is None:
        rows = {} if st is None else _read(path)
        head = _at_head(path) if path.parent.is_dir() else None
        lost = sorted((head or set()) - set(rows))
        if lost:
            raise _damaged(path, ("missing" if st is None else f"{len(rows)} entries") + f", the manifest "
                           f"at git HEAD lists {len(head)}: {len(lost)} of them absent (first {lost[0]})")
        if st is None:
            return {}
        _CACHE[slot] = (stamp, rows)
    return _CACHE[slot][1]


def _pt_sha(path: Path) -> str | None:
    """SHA-256 of an artifact, cached by (path, size, mtime) within this process."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    stamp = (str(path), st.st_size, st.st_mtime_ns)
    if stamp not in _CACHE:
        _CACHE[stamp] = sha256_file(path)
    return _CACHE[stamp]


def _problems(shard, table: pd.DataFrame) -> list[str]:
    """How a shard's rows differ from what its spec says they are."""
    out = []
    # a stochastic shard has one row per (trial, held-out evaluation rollout)
    rollouts = int(shard.options.get("eval_rollouts", 1))
    if len(table) != shard.n * rollouts:
        out.append(f"{len(table)} rows, its shard has {shard.n * rollouts}"
                   + (f" ({shard.n} trials x {rollouts} rollouts)" if rollouts > 1 else ""))
    want = [i for i in range(shard.first, shard.first + shard.n) for _ in range(rollouts)]
    got = table["scenario"].tolist() if "scenario" in table else None
    if got != want:
        out.append(f"scenario indices {got if got is None or len(got) < 12 else str(got[:12])[:-1] + ', ...]'}, "
                   f"expected {shard.first}-{shard.first + shard.n - 1}"
                   + (f", each {rollouts} times" if rollouts > 1 else ""))
    if rollouts > 1 and ("rollout" not in table or table["rollout"].tolist() != list(range(rollouts)) * shard.n):
        out.append(f"rollout indices, expected 0-{rollouts - 1} for each trial")
    keys = set(table["shard_key"].astype(str)) if "shard_key" in table else set()
    if keys != {shard.key}:
        out.append(f"shard_key {sorted(keys)}, expected {shard.key}")
    unknown = [c for c in table.columns if c not in columns_of(shard)]
    if unknown:
        out.append(f"column(s) {', '.join(map(repr, unknown))} that no code writes for a {shard.method} shard")
    return out


# Hex strings that read as numbers (a key "1009353624e2" is 1.0e11 to pandas) stay text.
TEXT_COLUMNS = {"shard_key": str, "git_commit": str}


def _parse(data: bytes, name: str) -> pd.DataFrame:
    try:
        return pd.read_csv(io.BytesIO(data), keep_default_na=False, na_values=[""], dtype=TEXT_COLUMNS)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ShardError(f"shard {name} is unreadable: {str(err).strip()}") from None


_PARSED: dict = {}     # content checksum -> parsed table: a report reads each shard several times


def _parsed(sha: str, data: bytes, name: str) -> pd.DataFrame:
    """``_parse`` of these bytes, once per content per process (a copy each call: callers may
    modify what they get)."""
    if sha not in _PARSED:
        _PARSED[sha] = _parse(data, name)
    return _PARSED[sha].copy()


def verified_table(shard, data_root: Path) -> pd.DataFrame:
    """The rows of a shard whose CSV exists, verified against the manifest and its spec."""
    path = shard.path(data_root)
    name = _name(path)
    e = entries(data_root, shard.profile).get(_rel(shard, data_root))
    if e is None:
        raise ShardError(f"shard {name} has no entry in {_name(manifest_path(data_root, shard.profile))} "
                         f"(adopt it with: python -m paper_artifact.runs.manifest --profile {shard.profile} "
                         f"--add-missing)")
    data = path.read_bytes()
    sha = hashlib.sha256(data).hexdigest()
    table = _parsed(sha, data, name)
    problems = _problems(shard, table)
    if int(e["rows"]) != len(table):
        problems.append(f"{len(table)} rows, the manifest lists {e['rows']}")
    if sha != e["csv_sha256"]:
        problems.append(f"content checksum {sha[:12]}, the manifest lists {e['csv_sha256'][:12]}")
    if problems:
        raise ShardError(f"shard {name} is damaged: " + "; ".join(problems))
    pt = path.with_suffix(".pt")
    if _pt_sha(pt) == e["pt_sha256"]:      # an unfinished shard's rows are recomputed or refused
        _consistent(shard, table, name, pt, (sha, e["pt_sha256"]))
    INPUTS[f"{shard.profile}/{_rel(shard, data_root)}"] = sha
    return table


_CONSISTENT: set = set()   # (CSV checksum, artifact checksum) pairs whose rows agree with their trajectories


def _consistent(shard, table: pd.DataFrame, name: str, pt: Path, shas: tuple) -> None:
    """Raise ``ShardError`` unless every row of ``table`` agrees with the trajectories of
    its artifact ``pt`` (``consistency.problems``), naming the trial and the column."""
    if shas in _CONSISTENT:
        return
    why = _disagreement(shard, table, _load_pt(pt), pt)
    if why:
        raise ShardError(f"shard {name}: {why}")
    _CONSISTENT.add(shas)


def _disagreement(shard, table: pd.DataFrame, artifacts, pt: Path) -> str | None:
    """How the rows disagree with the trajectories of ``pt`` (the first three), or None."""
    from paper_artifact.runs import consistency
    problems = consistency.problems(shard, table, artifacts)
    if not problems:
        return None
    more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
    return f"its rows disagree with the trajectories of {pt.name}: " + "; ".join(problems[:3]) + more


def _load_pt(pt: Path):
    import torch
    try:
        return torch.load(pt, weights_only=True)
    except Exception as err:  # cut, not a torch file, or not plain tensors and data
        raise ShardError(f"artifact {_name(pt)} is unreadable ({type(err).__name__})") from None


def check(shard, data_root: Path) -> str:
    """``missing``, ``unfinished`` or ``finished`` (see the module docstring); a damaged
    or unlisted CSV raises ``ShardError``."""
    path = shard.path(data_root)
    if not path.exists():
        INPUTS.setdefault(f"{shard.profile}/{_rel(shard, data_root)}", None)
        return "missing"
    verified_table(shard, data_root)
    e = entries(data_root, shard.profile)[_rel(shard, data_root)]
    return "finished" if _pt_sha(path.with_suffix(".pt")) == e["pt_sha256"] else "unfinished"


def _entry(shard, data_root: Path, table: pd.DataFrame, csv_bytes: bytes, pt_sha: str) -> dict:
    return {"file": _rel(shard, data_root), "key": shard.key, "experiment": shard.experiment,
            "method": shard.method, "setting": shard.setting, "first": shard.first, "rows": len(table),
            "csv_sha256": hashlib.sha256(csv_bytes).hexdigest(), "pt_sha256": pt_sha,
            "commit": str(table["git_commit"].iloc[0]) if "git_commit" in table and len(table) else "",
            "wall_seconds": repr(float(table["shard_wall_seconds"].iloc[0]))
            if "shard_wall_seconds" in table and len(table) else ""}


@contextlib.contextmanager
def _locked(data_root: Path, profile: str):
    lock = Path(data_root) / profile / ".manifest.lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _add(data_root: Path, profile: str, new: list[dict]) -> None:
    with _locked(data_root, profile):
        _CACHE.pop(("manifest", str(manifest_path(data_root, profile))), None)  # re-read under the lock
        rows = {**entries(data_root, profile), **{e["file"]: e for e in new}}
        buf = io.StringIO()
        w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows[k] for k in sorted(rows))
        atomic_write(manifest_path(data_root, profile), lambda tmp: Path(tmp).write_text(buf.getvalue()))


def record(shard, data_root: Path, table: pd.DataFrame, csv_bytes: bytes) -> None:
    """List a shard whose artifact is written and whose CSV is about to be."""
    _add(data_root, shard.profile, [_entry(shard, data_root, table, csv_bytes,
                                           _pt_sha(shard.path(data_root).with_suffix(".pt")))])


def _known(profile: str, data_root: Path) -> dict:
    """``{file: shard}`` for every shard of every experiment of this code under ``profile``."""
    from paper_artifact.runs import specs
    from paper_artifact.runs import shard
    out = {}
    for exp in specs.EXPERIMENTS.values():
        for s in shard.shards(exp, profile):
            out.setdefault(_rel(s, data_root), s)
    return out


@functools.lru_cache(maxsize=None)
def _in_repository(commit: str) -> bool | None:
    """Whether ``commit`` names a commit of this repository; None where git cannot say (no
    repository, or a shallow clone, which lacks the older commits)."""
    try:
        shallow = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--is-shallow-repository"],
                                 capture_output=True, text=True, timeout=60)
        if shallow.returncode != 0 or shallow.stdout.strip() != "false":
            return None
        return bool(re.fullmatch(r"[0-9a-f]{40}", commit)) and subprocess.run(
            ["git", "-C", str(ROOT), "cat-file", "-e", f"{commit}^{{commit}}"], capture_output=True,
            timeout=60).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return None


def _commit_problem(table: pd.DataFrame) -> str | None:
    """Why the commit a shard's rows record is not one of this repository's, or None (also
    where git is not there to ask)."""
    commits = sorted(set(table["git_commit"].astype(str))) if "git_commit" in table else []
    if len(commits) != 1:
        return f"its rows record {len(commits)} commits {commits[:3]}, expected one"
    if _in_repository(commits[0].removesuffix("-dirty")) is False:
        return f"its rows record commit {commits[0]!r}, not a commit of this repository"
    return None


def add_missing(profile: str, data_root: Path | None = None) -> tuple[list[str], list[str]]:
    """Adopt finished shards that have no manifest entry (e.g. written by code before the
    manifest): each must be a shard of this code's experiments, with the rows, scenario
    indices and shard key its spec says, rows recorded at one commit of this repository,
    and an artifact that loads and whose trajectories give its rows (``consistency``).
    Returns ``(added, refused)``; ``refused`` says why for each.  A damaged manifest
    (``entries``) raises ``ShardError`` before anything is adopted."""
    data_root = data_folder(data_root)
    listed, known = entries(data_root, profile), _known(profile, data_root)
    added, refused, new = [], [], []
    for path in sorted((data_root / profile / "shards").glob("*/*.csv")):
        rel = f"{path.parent.name}/{path.name}"
        if rel in listed:
            continue
        shard = known.get(rel)
        if shard is None:
            refused.append(f"{_name(path)}: no experiment of this code has this shard")
            continue
        data = path.read_bytes()
        try:
            table = _parse(data, _name(path))
        except ShardError as err:
            refused.append(str(err))
            continue
        problems = _problems(shard, table) + [p for p in [_commit_problem(table)] if p]
        try:
            art = _load_pt(path.with_suffix(".pt"))
        except ShardError:                    # missing, cut, not a torch file
            problems.append("artifact unreadable")
        else:
            why = None if problems else _disagreement(shard, table, art, path.with_suffix(".pt"))
            problems += [why] if why else []
        if problems:
            refused.append(f"{_name(path)}: " + "; ".join(problems))
            continue
        new.append(_entry(shard, data_root, table, data, _pt_sha(path.with_suffix(".pt"))))
        added.append(_name(path))
    if new:
        _add(data_root, profile, new)
    return added, refused


def note_file(profile: str, rel: str, data_root: Path | None = None) -> Path:
    """Record in ``INPUTS`` a result file a notebook reads beside the shards (``rel``: its
    path in the repository, e.g. a benchmark's JSON) by its checksum, or None if absent;
    returns its path."""
    data_root = data_folder(data_root)
    path = data_root.parent / rel
    INPUTS[f"{profile}/file:{rel}"] = sha256_file(path) if path.exists() else None
    return path


def changed_inputs(inputs: dict, profile: str, data_root: Path | None = None) -> list[str]:
    """The shards of ``inputs`` (``{name: checksum or None}``, as a record keeps ``INPUTS``)
    that are not what they were: missing then and finished now, read then and gone or
    changed now.  Empty: a render from these inputs would read the same rows."""
    data_root = data_folder(data_root)
    now, out = entries(data_root, profile), []
    for key, then in sorted(inputs.items()):
        prof, _, rel = key.partition("/")
        if prof != profile:
            continue
        if rel.startswith("file:"):      # a result file beside the shards (a benchmark's), by checksum
            path = data_root.parent / rel[5:]
            current = sha256_file(path) if path.exists() else None
            if current != then:
                out.append(f"{rel[5:]}: " + ("absent then, present now" if then is None else
                                            "read then, missing now" if current is None else "changed since"))
            continue
        e = now.get(rel)
        current = e["csv_sha256"] if e is not None and (data_root / profile / "shards" / rel).exists() else None
        if current != then:
            out.append(f"{rel}: " + ("missing then, finished now" if then is None else
                                     "read then, missing now" if current is None else
                                     f"read as {then[:12]}, now {current[:12]}"))
    return out


def verify_all(profile: str, data_root: Path | None = None) -> list[str]:
    """Every problem with the shards of ``profile``: damaged, unlisted, unfinished, or
    listed but absent."""
    data_root = data_folder(data_root)
    known, listed, out = _known(profile, data_root), entries(data_root, profile), []
    for path in sorted((data_root / profile / "shards").glob("*/*.csv")):
        shard = known.get(f"{path.parent.name}/{path.name}")
        if shard is None:
            out.append(f"{_name(path)}: no experiment of this code has this shard")
            continue
        try:
            if check(shard, data_root) == "unfinished":
                out.append(f"{_name(path.with_suffix('.pt'))}: artifact missing or not the one the manifest lists")
        except ShardError as err:
            out.append(str(err))
    for rel in listed:
        if not (data_root / profile / "shards" / rel).exists():
            out.append(f"{rel}: listed in the manifest, no such file")
    return out


def main(argv=None) -> int:
    from paper_artifact.runs.cli import Parser
    from paper_artifact.runs.specs import PROFILES
    ap = Parser(prog="python -m paper_artifact.runs.manifest",
                description="Verify the shards of a profile against its manifest and their trajectories.")
    ap.add_argument("--profile", default="paper", choices=list(PROFILES))
    ap.add_argument("--data", default=None, help="the data folder (default: the repository's data/)")
    ap.add_argument("--add-missing", action="store_true",
                    help="adopt finished shards that have no manifest entry (after verifying them)")
    args = ap.parse_args(argv)
    data_root = data_folder(args.data)
    try:
        if not manifest_path(data_root, args.profile).exists() and not any(
                (data_root / args.profile / "shards").glob("*/*.csv")):
            entries(data_root, args.profile)      # a committed manifest that is gone is damage, not "no data"
            print(f"profile {args.profile} has no data: no {_name(manifest_path(data_root, args.profile))} and "
                  f"no shards (compute them with: ./run_all.sh --profile {args.profile})", file=sys.stderr)
            return 1
        if args.add_missing:
            added, refused = add_missing(args.profile, data_root)
            for a in added:
                print(f"added: {a}")
            for r in refused:
                print(f"refused: {r}", file=sys.stderr)
            print(f"{len(added)} added, {len(refused)} refused")
            return 1 if refused else 0
        problems = verify_all(args.profile, data_root)
        listed = len(entries(data_root, args.profile))
    except ShardError as err:                    # a damaged manifest: nothing verified, nothing adopted
        print(err, file=sys.stderr)
        return 1
    for p in problems:
        print(p, file=sys.stderr)
    print(f"{listed} shards listed; {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
