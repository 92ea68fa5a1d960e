"""What every command line shares: one-line errors naming the argument, argument types
that reject bad values before any work starts, and the Dask scheduler check."""
from __future__ import annotations

import argparse
import time

__all__ = ["Parser", "positive_int", "workers_int", "check_workers", "max_workers", "check_scheduler"]


class Parser(argparse.ArgumentParser):
    """``error``: one line on stderr (``prog: error: ...``), exit status 2, no usage block
    and no traceback; ``hint`` is appended (e.g. the valid choices)."""

    def __init__(self, *args, hint: str = "", **kw):
        super().__init__(*args, **kw)
        self.hint = hint

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())}{self.hint}\n")


def positive_int(text: str) -> int:
    """An argparse type: a whole number >= 1 ("0", "1.5", "two" are refused)."""
    try:
        value = int(text, 10)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def _is_handshake(body: bytes) -> bool:
    """Whether ``body`` is what a Dask server sends first: a frame count, each frame's
    length (8-byte little-endian words), then the frames, the first a msgpack map with the
    handshake's keys (compression, python, pickle-protocol)."""
    import struct

    import msgpack
    try:
        (n,) = struct.unpack_from("<Q", body)
        if not 0 < n < 64:
            return False
        sizes = struct.unpack_from(f"<{n}Q", body, 8)
        if 8 * (n + 1) + sum(sizes) != len(body):
            return False
        msg = msgpack.loads(body[8 * (n + 1):8 * (n + 1) + sizes[0]], raw=False, strict_map_key=False)
    except Exception:                   # struct.error, msgpack's own errors
        return False
    return isinstance(msg, dict) and {"compression", "python", "pickle-protocol"} <= set(msg)


# What one local worker process needs: the interpreter with torch and this package
# (about 0.4 GB resident) and a paper-budget DQN/DDPG group's replay memories, with room.
WORKER_MEMORY_GIB = 1.0


def machine() -> tuple[int, float]:
    """``(cores this process may use, GiB of physical memory)``."""
    import os
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return cores, mem


def max_workers() -> tuple[int, str]:
    """The most local worker processes this machine holds (one single-threaded process per
    core, and two on a one-core machine, each with ``WORKER_MEMORY_GIB``), and that bound in
    words.  More processes than cores only share them; far more exhaust the memory."""
    cores, mem = machine()
    n = max(1, min(max(cores, 2), int(mem // WORKER_MEMORY_GIB)))
    return n, (f"at most {n} on this machine (one per core, at least 2: {cores} core(s); {mem:.0f} GiB of "
               f"memory at {WORKER_MEMORY_GIB:g} GiB per worker)")


def check_workers(value) -> int:
    """``value`` if it is a positive integer this machine can hold (``max_workers``)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"workers must be a positive integer, got {value!r}")
    n, bound = max_workers()
    if value > n:
        raise ValueError(f"workers must be {bound}, got {value}")
    return value


def workers_int(text: str) -> int:
    """An argparse type for local worker processes: ``positive_int`` within ``max_workers``."""
    value = positive_int(text)
    n, bound = max_workers()
    if value > n:
        raise argparse.ArgumentTypeError(f"must be {bound}, got {text!r}")
    return value


SCHEDULER_DEADLINE = 10.0    # seconds for connecting and the scheduler's whole handshake message


def check_scheduler(address: str, deadline: float | None = None) -> None:
    """Fail fast, in one line, unless ``address`` is a Dask scheduler that sends its whole
    handshake message within ``deadline`` seconds of the connect (``SCHEDULER_DEADLINE``).
    A Dask server speaks first: an 8-byte little-endian length, then that many bytes;
    something else (an HTTP server, a silent port) would otherwise hang ``Client`` or make
    it allocate whatever its first bytes read as a length.  ``distributed.Client(address,
    timeout=...)`` alone does not bound this (measured with distributed 2026.11.0: against an
    HTTP server it raised MemoryError allocating 3.07 EiB, against a port that accepts and
    stays silent it was still waiting after 60 s with timeout="3s"), so the handshake is read
    here first, with its own deadline; the run then connects with ``Client``."""
    import socket
    import struct
    from urllib.parse import urlsplit
    deadline = SCHEDULER_DEADLINE if deadline is None else deadline
    bad = f"scheduler must be an address like tcp://host:8786, got {address!r}"
    if not isinstance(address, str) or "://" not in address:
        raise ValueError(bad)
    url = urlsplit(address)
    try:
        host, port = url.hostname, url.port
    except ValueError:
        host = port = None
    if url.scheme == "tls":
        raise ValueError(f"tls:// needs a Dask security configuration (certificates), which these "
                         f"commands do not take, got {address!r}: use tcp:// to a scheduler you run on a "
                         f"trusted network (e.g. through an SSH tunnel)")
    if url.scheme != "tcp" or not host or not port:
        raise ValueError(bad)
    t0 = time.monotonic()

    def read(sock, n: int) -> bytes:
        data = b""
        while len(data) < n:
            left = deadline - (time.monotonic() - t0)
            if left <= 0:
                raise TimeoutError
            sock.settimeout(left)
            chunk = sock.recv(min(n - len(data), 1 << 16))
            if not chunk:
                raise ConnectionError("closed the connection")
            data += chunk
        return data

    try:
        with socket.create_connection((host, port), timeout=deadline) as sock:
            head = read(sock, 8)
            (size,) = struct.unpack("<Q", head)
            if not 0 < size < 1 << 20:   # a handshake is a few hundred bytes
                raise RuntimeError(f"the server at {address!r} is not a Dask scheduler "
                                   f"(its first bytes {head!r} are not a Dask message)")
            if not _is_handshake(read(sock, size)):
                raise RuntimeError(f"the server at {address!r} is not a Dask scheduler "
                                   f"(its first message is not a Dask handshake)")
    except (TimeoutError, socket.timeout):
        raise RuntimeError(f"the server at {address!r} did not complete a Dask handshake within "
                           f"{deadline:g} s: not a Dask scheduler") from None
    except ConnectionError as err:
        raise RuntimeError(f"the server at {address!r} {err} during the handshake: not a Dask scheduler"
                           if "closed" in str(err) else
                           f"cannot reach the Dask scheduler at {address!r}: {err}") from None
    except OSError as err:
        raise RuntimeError(f"cannot reach the Dask scheduler at {address!r}: {err}") from None
