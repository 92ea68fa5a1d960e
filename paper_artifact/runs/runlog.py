"""The run log: ``data/<profile>/run.log``, one tab-separated line per shard event.

A paper-profile run lasts hours; the terminal shows a progress bar, and this file keeps
what happened: when each shard (or group of DQN/DDPG shards trained together) started,
when each finished and how long it took, and any failure.  It is append-only: a rerun or a
resumed run adds lines and never rewrites old ones, so it is the history of every run of
that profile.  Columns (``COLUMNS``): UTC time, event (``start``, ``queued`` when the shard
went to a remote Dask worker whose start this process does not see, ``end``, ``failed``),
experiment, method, setting, trials, shard key, wall seconds (``end`` only), and progress
``done/total`` of the experiment's shards.  ``read`` gives it back as a table.
"""
from __future__ import annotations

import datetime as _dt
from pathlib import Path

import pandas as pd

__all__ = ["COLUMNS", "write", "read"]

COLUMNS = ("utc", "event", "experiment", "method", "setting", "trials", "shard", "wall_s", "progress")


def write(path: Path | str | None, event: str, shards, *, wall: float | None = None,
          done: int | None = None, total: int | None = None, note: str = "") -> None:
    """Append one line per shard of ``shards`` (``path=None``: no log)."""
    if path is None:
        return
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    lines = []
    for s in shards:
        fields = [now, event, s.experiment, s.method, s.setting, f"{s.first}-{s.first + s.n - 1}", s.key,
                  # milliseconds: a small shard on a fast idle core (a TSP block) takes under 50 ms,
                  # which one decimal would log as a wall time of 0.0
                  "" if wall is None else f"{wall:.3f}",
                  "" if done is None else f"{done}/{total}"]
        lines.append("\t".join(fields) + (f"\t{note}" if note else "") + "\n")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # one write in append mode per event: lines of concurrent writers (local Dask workers)
    # never interleave mid-line
    with open(path, "a") as f:
        f.write("".join(lines))


def read(path: Path | str) -> pd.DataFrame:
    """The log as a table (``COLUMNS``, plus ``note`` for failures)."""
    return pd.read_csv(path, sep="\t", header=None, names=list(COLUMNS) + ["note"],
                       dtype=str, keep_default_na=False)
