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
from pathlib import Path

from .files import ROOT

__all__ = ["ROOT", "SOURCES", "COMMIT", "DIRTY", "git_commit", "source_commit", "sources_dirty", "cpu_model", "record"]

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


def record() -> dict:
    """What every result row and measurement carries."""
    import numpy
    import pandas as pd
    import torch
    return {
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "pandas": pd.__version__,
        "machine": f"{cpu_model()} x{os.cpu_count()} ({platform.system()} {platform.machine()})",
        "torch_threads": torch.get_num_threads(),
    }
