"""Checkpoints of long training runs: save the whole state now and then, resume from it."""
from __future__ import annotations

import hashlib
import inspect
import io
import json
import sys
import time
import warnings
from pathlib import Path

import torch

from ...files import atomic_write
from ...world import RowWorld, trial_indices

__all__ = ["Checkpoint", "fingerprint", "TRAINING_MODULES"]

# the modules whose source makes a training step: a save is resumed only by the same code
TRAINING_MODULES = ("paper_artifact.methods.rl.env", "paper_artifact.methods.rl.replay",
                    "paper_artifact.methods.rl.loop", "paper_artifact.nets", "paper_artifact.world")


class Checkpoint:
    """Where a long training run saves its whole state, every ``every`` seconds, and
    resumes from.  A paper-budget DQN/DDPG group trains for hours; killed and restarted, it
    goes on from its last save and ends with exactly the agents, rows and histories of an
    uninterrupted run (tested).  Its ``train_seconds`` add up the saved runs' time, so the
    work lost since the last save is not counted; ``resumed`` says how often that happened
    and ``restored_seconds`` how much training time the resumed save carried.

    A save is only resumed by the same run: same learner, configuration, world, seed,
    trials and layouts, and the same source of the modules that make a training step.
    Anything else (say, a code change between the two) starts afresh with a warning that
    names the save's ``tag`` (``experiments`` tags saves with the git commit, so a run can
    be finished from a checkout of the code that began it)."""

    def __init__(self, path, every: float = 600.0, tag: str = ""):
        if not (isinstance(every, (int, float)) and every >= 0):
            raise ValueError(f"Checkpoint.every must be a number of seconds >= 0, got {every!r}")
        self.path, self.every, self.tag = Path(path), float(every), tag
        self.resumed, self.restored_seconds = 0, 0.0
        self._last = time.perf_counter()

    def due(self) -> bool:
        return time.perf_counter() - self._last >= self.every

    # The file is one JSON line (fingerprint, tag) and then the pickled state: the state
    # holds whole objects (the learner) and needs a full unpickle, which runs code, so the
    # fingerprint is checked on the JSON line first and a file of another run is never unpickled.
    MAGIC = b"l4v-checkpoint 1 "

    def save(self, state: dict) -> None:
        head = json.dumps({"fingerprint": state.get("fingerprint"), "tag": self.tag}).encode()
        buf = io.BytesIO()
        torch.save({**state, "tag": self.tag}, buf)

        def write(tmp):
            with open(tmp, "wb") as f:
                f.write(self.MAGIC + head + b"\n")
                f.write(buf.getbuffer())
        atomic_write(self.path, write)
        self._last = time.perf_counter()

    def load(self, fingerprint: str) -> dict | None:
        self._last = time.perf_counter()
        if not self.path.exists():
            return None
        try:
            with open(self.path, "rb") as f:
                line = f.readline(1 << 16)
                if not line.startswith(self.MAGIC):
                    raise ValueError("not a checkpoint of this code")
                head = json.loads(line[len(self.MAGIC):])
                if head.get("fingerprint") != fingerprint:
                    warnings.warn(f"checkpoint {self.path} (tag {head.get('tag')!r}) is of another run or "
                                  f"other training code; training from the start")
                    return None
                state = torch.load(io.BytesIO(f.read()), weights_only=False)  # ours: fingerprint matched
        except Exception as err:                                 # e.g. truncated by a full disk
            warnings.warn(f"unreadable checkpoint {self.path} ({err}); training from the start")
            return None
        if state.get("fingerprint") != fingerprint:
            warnings.warn(f"checkpoint {self.path} is inconsistent (its state is of another run); "
                          f"training from the start")
            return None
        self.resumed += 1
        self.restored_seconds = float(state["elapsed"])
        return state


def fingerprint(learner, scenarios, world, cfg, seed, first, modules=TRAINING_MODULES) -> str:
    """What a training run is a function of (see ``Checkpoint``); ``modules``: those whose
    source makes a training step (besides the learner's own)."""
    h = hashlib.sha256()
    base = world.base if isinstance(world, RowWorld) else world
    h.update(repr((type(learner).__qualname__, cfg, base, int(seed),
                   [int(i) for i in trial_indices(first, len(scenarios))])).encode())
    tensors = [scenarios.users, scenarios.demand, scenarios.start]
    if isinstance(world, RowWorld):
        tensors += [getattr(world, f) for f in RowWorld.ROW_FIELDS]
    for t in tensors:
        h.update(t.contiguous().numpy().tobytes())
    for name in sorted({*modules, type(learner).__module__}):
        h.update(inspect.getsource(sys.modules[name]).encode())
    return h.hexdigest()
