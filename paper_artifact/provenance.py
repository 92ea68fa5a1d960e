"""Provenance, captured once: the commit and whether the tree is dirty are read when the
package is imported, i.e. when the code that computes was loaded, not when a result is
written hours later (a commit made in between would otherwise be credited with results
it did not compute).  Untracked files do not make the tree dirty: only tracked files can
change what the package computes.
"""
from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

__all__ = ["ROOT", "COMMIT", "DIRTY", "git_commit", "cpu_model", "record"]

ROOT = Path(__file__).resolve().parent.parent


def _git_state() -> tuple[str, bool]:
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return sha or "unknown", bool(dirty)
    except (OSError, subprocess.SubprocessError):
        return "unknown", False


COMMIT, DIRTY = _git_state()


def git_commit() -> str:
    """The commit the loaded code came from, ``-dirty`` if tracked files differed from it."""
    return COMMIT + ("-dirty" if DIRTY else "")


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
