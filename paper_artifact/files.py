"""Where the repository is (``ROOT``), and writing results so that nothing half-written is
ever left behind."""
from __future__ import annotations

import errno
import fcntl
import os
import re
import tempfile
import time
from pathlib import Path

__all__ = ["ROOT", "data_folder", "WriteError", "atomic_write", "check_writable", "try_lock", "lock_holder", "write_json", "clean_stale", "sha256_file", "canonical_json", "json_digest"]

# the repository (this checkout): data/, figures/, notebooks/, reference/ live under it
ROOT = Path(__file__).resolve().parent.parent


def data_folder(data_root=None) -> Path:
    """The data folder: ``data_root`` when given, else the repository's ``data/``."""
    return Path(data_root) if data_root is not None else ROOT / "data"


class WriteError(RuntimeError):
    """A result that could not be written: the disk is full, or the folder is read-only or
    not ours.  One line naming the file (commands print it as their error)."""


def _why(err: BaseException) -> str | None:
    """What an error of writing a file means, in words, or None if it is not about the disk."""
    if isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT):
        return "the disk is full (no space left on the device)"
    if isinstance(err, OSError) and err.errno == errno.EROFS:
        return "its folder is on a read-only file system"
    if isinstance(err, OSError) and err.errno in (errno.EACCES, errno.EPERM):
        return "its folder is read-only (permission denied)"
    if isinstance(err, RuntimeError) and "file write failed" in str(err):   # torch.save's own error
        return "the file write failed (is the disk full?)"
    return None


def atomic_write(path: Path, write) -> None:
    """``write(tmp)`` a temporary file in the same folder, then rename it to ``path``: a
    reader never sees a half-written result and an interrupted run leaves no partial file
    (a kill -9 leaves the temporary file, named with the writer's pid: ``clean_stale``).
    A full disk or a read-only folder raises ``WriteError`` naming ``path``, and nothing
    is left behind."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.{os.getpid()}.", suffix=".tmp")
        os.close(fd)
        write(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; results are for everyone to read
        os.replace(tmp, path)
    except BaseException as err:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        why = _why(err)
        if why is None:
            raise
        raise WriteError(f"cannot write {_shown(path)}: {why}") from None


def _shown(path: Path) -> str:
    """``path`` relative to the checkout when it is inside it (messages name no machine's layout)."""
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def check_writable(folder, what: str) -> Path:
    """``folder`` (made if missing) if a file can be written in it, before any work that
    would write there; else ``WriteError`` naming ``what`` and the folder."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _probe(folder)
    except OSError as err:
        why = _why(err) or " ".join(str(err).split())
        raise WriteError(f"{what} {_shown(folder)} is not writable: {why.replace('its folder is', 'it is')}") from None
    return folder


def _probe(folder: Path) -> None:
    # a real write: root ignores permission bits, and a read-only mount shows only on writing
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".probe.{os.getpid()}.", suffix=".tmp")
    os.close(fd)
    os.unlink(tmp)


# <name>.<pid>.<random>.tmp (atomic_write) and .<notebook>.<pid>.partial.ipynb (run.render)
_PID = re.compile(r"\.(\d+)\.[^.]*\.tmp$|\.(\d+)\.partial\.ipynb$")


def write_json(path, payload) -> Path:
    """``payload`` as indented JSON at ``path`` (its folder made), atomically: a benchmark's
    result file."""
    import json
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(payload, indent=1, default=float)))
    return path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(folder: Path, max_age_s: float = 3600.0) -> list[Path]:
    """Remove the temporary files that interrupted writes left under ``folder``: those
    whose writer (the pid in the name) is gone, and unnamed ones (older code) not touched
    for ``max_age_s``.  A concurrent run's files are left alone: its pid is alive."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for p in [*folder.rglob("*.tmp"), *folder.rglob(".*.partial.ipynb")]:
        m = _PID.search(p.name)
        pid = int(m.group(1) or m.group(2)) if m else None
        try:
            stale = (not _alive(pid)) if pid is not None else time.time() - p.stat().st_mtime > max_age_s
            if stale:
                p.unlink()
                removed.append(p)
        except FileNotFoundError:       # finished (renamed) or removed by another run meanwhile
            pass
    return removed


def sha256_file(path: Path) -> str:
    import hashlib
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def canonical_json(values):
    """``values`` as JSON will read them back (numpy numbers as floats), so a digest of
    what is written equals the digest of what is read."""
    import json
    return json.loads(json.dumps(values, default=float))


def json_digest(values) -> str:
    """SHA-256 of ``values`` (already canonical) in one fixed serialisation."""
    import hashlib
    import json
    return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()


def try_lock(path: Path):
    """An exclusive lock on ``path`` (made if missing, naming this process's pid), held until
    the returned file is closed; None if another process holds it.  ``fcntl.flock``: the
    kernel releases it when its holder exits, however it exits, so a lock file left by a
    dead process is free and simply taken over."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    f = open(path, "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        return None
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    return f


def lock_holder(path: Path) -> str:
    """The pid a lock file names (its last holder), or '?'."""
    try:
        return Path(path).read_text().strip() or "?"
    except OSError:
        return "?"
