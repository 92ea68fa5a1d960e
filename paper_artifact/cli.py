"""What every command line shares: one-line errors naming the argument, argument types
that reject bad values before any work starts, and the Dask scheduler check."""
from __future__ import annotations

import argparse
import time

__all__ = ["Parser", "positive_int", "check_scheduler"]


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


SCHEDULER_DEADLINE = 10.0    # seconds for connecting and the scheduler's whole handshake message


def check_scheduler(address: str, deadline: float | None = None) -> None:
    """Fail fast, in one line, unless ``address`` is a Dask scheduler that sends its whole
    handshake message within ``deadline`` seconds of the connect (``SCHEDULER_DEADLINE``).
    A Dask server speaks first: an 8-byte little-endian length, then that many bytes;
    something else (an HTTP server, a silent port) would otherwise hang ``Client`` or make
    it allocate whatever its first bytes read as a length."""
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
    if url.scheme not in ("tcp", "tls") or not host or not port:
        raise ValueError(bad)
    if url.scheme == "tls":
        return                          # encrypted: the client's own timeout must do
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
            read(sock, size)
    except (TimeoutError, socket.timeout):
        raise RuntimeError(f"the server at {address!r} did not complete a Dask handshake within "
                           f"{deadline:g} s: not a Dask scheduler") from None
    except ConnectionError as err:
        raise RuntimeError(f"the server at {address!r} {err} during the handshake: not a Dask scheduler"
                           if "closed" in str(err) else
                           f"cannot reach the Dask scheduler at {address!r}: {err}") from None
    except OSError as err:
        raise RuntimeError(f"cannot reach the Dask scheduler at {address!r}: {err}") from None
