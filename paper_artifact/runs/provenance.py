"""Provenance, captured once: the commit and whether the tree is dirty are read when the
package is imported, i.e. when the code that computes was loaded, not when a result is
written hours later (a commit made in between would otherwise be credited with results
it did not compute).  Only the files that decide what is computed make the tree dirty
(``SOURCES``: the package, the notebooks' sources, the lock and the project file); the
outputs a run writes (shards, measured records, figures, executed notebooks, the generated
blocks of the README) do not, so rendering one notebook does not mark the next as dirty.
Untracked files never do.
"""
from __future__ import annotations

import os
import platform
import subprocess
import time
from pathlib import Path

from paper_artifact.files import ROOT

__all__ = ["RECORD_KEYS", "ROOT", "SOURCES", "COMMIT", "DIRTY", "git_commit", "source_commit", "sources_dirty", "cpu_model", "machine", "machines", "record",
           "kernels", "kernels_available", "blas", "speed_probe", "utc_now", "benchmark_record"]

SOURCES = ("paper_artifact", ":(glob)notebooks/*.ipynb", "environment.lock", "pyproject.toml")


def sources_dirty(root: Path = ROOT) -> bool:
    """Do tracked ``SOURCES`` differ from ``HEAD``?"""
    out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *SOURCES], cwd=root,
                         capture_output=True, text=True, timeout=10).stdout.strip()
    return bool(out)


def _git_state() -> tuple[str, bool]:
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, timeout=10).stdout.strip()
        return sha or "unknown", sources_dirty()
    except (OSError, subprocess.SubprocessError):
        return "unknown", False


COMMIT, DIRTY = _git_state()


def git_commit() -> str:
    """The commit the loaded code came from, ``-dirty`` if its ``SOURCES`` differed from it."""
    return COMMIT + ("-dirty" if DIRTY else "")


def source_commit() -> str:
    """``HEAD``'s hash, with ``+modified`` when the package, the notebooks or the lock file
    differ from it now (``provenance.SOURCES``; ``unknown`` outside a git checkout)."""
    try:
        dirty = sources_dirty()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    sha = COMMIT
    return sha + ("+modified" if sha != "unknown" and dirty else "")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    """The machine as every row names it: CPU model, core count, system."""
    return f"{cpu_model()} x{os.cpu_count()} ({platform.system()} {platform.machine()})"


def machines(rows) -> str:
    """The machines a table's rows were computed on (their ``machine`` column), joined: shards
    of one table can come from different machines, and seconds compare only within one."""
    return "; ".join(sorted(set(rows.machine.dropna()))) if "machine" in rows else "not recorded"


def kernels() -> str:
    """The instruction set of the vector kernels torch runs in this process (``AVX2``,
    ``AVX512``, ``DEFAULT``): chosen once per process, by the CPU or by
    ``ATEN_CPU_CAPABILITY`` (which the package sets to ``avx2`` unless it is set)."""
    import torch
    return torch.backends.cpu.get_cpu_capability()


# what torch's ATen needs of the CPU for each kernel set (its cpuinfo checks)
_NEEDS = {"AVX512": ("avx512vl", "avx512bw", "avx512dq", "fma"), "AVX2": ("avx2", "fma")}


def kernels_available(flags: str | None = None) -> tuple[str, ...]:
    """The kernel sets torch can run on this CPU, best first (``DEFAULT`` always), read
    from the CPU's flags (``/proc/cpuinfo``, or ``flags``), not from torch: torch in this
    process runs the set it was pinned to."""
    if flags is None:
        try:
            flags = next((line.split(":", 1)[1] for line in Path("/proc/cpuinfo").read_text().splitlines()
                          if line.startswith("flags")), "")
        except OSError:
            flags = ""
    have = set(flags.split())
    return tuple(k for k, need in _NEEDS.items() if have.issuperset(need)) + ("DEFAULT",)


def blas() -> str:
    """torch's BLAS (its name and version, from ``torch.__config__``) and MKL's code-path
    switch (``MKL_CBWR``), which decide a matrix product's last bits beside the kernels."""
    import re

    import torch
    config = torch.__config__.show()
    name = (re.search(r"BLAS_INFO=(\w+)", config) or [None, "unknown"])[1]
    version = re.search(r"Math Kernel Library Version ([\d.]+)", config)
    out = f"{name} {version[1]}" if name == "mkl" and version else name
    return out + f", MKL_CBWR={os.environ.get('MKL_CBWR', 'unset')}"


# what ``record`` gives, and what records of earlier versions of it gave
RECORD_KEYS = ("git_commit", "python", "torch", "numpy", "pandas", "machine", "torch_threads", "torch_kernels", "blas")


def record() -> dict:
    """What every result row and measurement carries (``RECORD_KEYS``)."""
    import numpy
    import pandas as pd
    import torch
    return {
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "pandas": pd.__version__,
        "machine": machine(),
        "torch_threads": torch.get_num_threads(),
        "torch_kernels": kernels(),
        "blas": blas(),
    }


def utc_now() -> str:
    """Now, as a record's ``recorded_utc``."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def benchmark_record(load_before: list | None = None, started: float | None = None) -> dict:
    """What a benchmark's result file ends with: the load average before the run (when given)
    and now, the seconds since ``started`` (a ``time.perf_counter()`` reading, when given) as
    ``bench_wall_s``, ``recorded_utc`` and ``record()``."""
    out = {} if load_before is None else {"load_average_before": load_before}
    out["load_average_after"] = list(os.getloadavg())
    if started is not None:
        out["bench_wall_s"] = time.perf_counter() - started
    return {**out, "recorded_utc": utc_now(), **record()}


def speed_probe() -> dict:
    """How fast this machine runs, now, the three kinds of work the methods do: a Python
    loop step (ns), one small torch op (microseconds: the dispatch that bounds L4V's and
    the RL agents' per-slot work) and a 512 x 512 float32 matmul (GFLOP/s), each the best
    of 5 short repeats, on one thread.  The same CPU model has run several times slower
    on some days than on others (a shared host), so a timing means little without it;
    the timing benchmarks record it beside every wall time.  About 0.3 s."""
    import time
    import torch
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        def best(fn, n):
            out = []
            for _ in range(5):
                t = time.perf_counter()
                fn(n)
                out.append((time.perf_counter() - t) / n)
            return min(out)

        def loop(n):
            s = 0
            for i in range(n):
                s += i

        x, a = torch.zeros(4), torch.randn(512, 512)

        def op(n):
            for _ in range(n):
                torch.add(x, 1.0)

        def mm(n):
            for _ in range(n):
                a @ a
        mm(2)
        return {"python_loop_ns": 1e9 * best(loop, 100_000), "torch_small_op_us": 1e6 * best(op, 2_000),
                "matmul_512_gflops": 2 * 512 ** 3 / best(mm, 5) / 1e9}
    finally:
        torch.set_num_threads(threads)
