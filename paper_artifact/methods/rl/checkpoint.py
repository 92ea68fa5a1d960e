"""Checkpoints of long training runs: save the whole state now and then, resume from it."""
from __future__ import annotations

import collections
import hashlib
import importlib
import inspect
import io
import json
import pickle
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from paper_artifact.files import atomic_write
from paper_artifact.world.model import RowWorld, trial_indices

__all__ = ["Checkpoint", "fingerprint", "TRAINING_MODULES", "pack", "unpack"]

# the modules whose source makes a training step: a save is resumed only by the same code
TRAINING_MODULES = ("paper_artifact.methods.rl.env", "paper_artifact.methods.rl.replay",
                    "paper_artifact.methods.rl.loop", "paper_artifact.methods.nets", "paper_artifact.world.model")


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

    # The file is one JSON line (fingerprint, tag) and then the state, saved as tensors and
    # plain data only (``pack``) and read back with ``torch.load(weights_only=True)``, which
    # builds nothing else: a crafted file cannot run code however it was made, and a file
    # of another run is not even read past its first line.
    MAGIC = b"l4v-checkpoint 2 "

    def save(self, state: dict) -> None:
        head = json.dumps({"fingerprint": state.get("fingerprint"), "tag": self.tag}).encode()
        buf = io.BytesIO()
        torch.save(pack({**state, "tag": self.tag}), buf)

        def write(tmp):
            with open(tmp, "wb") as f:
                f.write(self.MAGIC + head + b"\n")
                f.write(buf.getbuffer())
        atomic_write(self.path, write)
        self._last = time.perf_counter()

    def load(self, fingerprint: str) -> dict | None:
        """The saved state of this run, or None (no file, a file of another run or a cut one:
        a warning).  A file of this run that holds anything but tensors and plain data was
        not written by ``save``: ``ValueError`` naming it, and nothing it holds is run."""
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
                body = f.read()
            state = unpack(torch.load(io.BytesIO(body), weights_only=True))
        except pickle.UnpicklingError as err:              # a global: not written by save()
            found = re.search(r"Unsupported global: GLOBAL (\S+)", str(err))
            raise ValueError(f"checkpoint {self.path} holds objects other than tensors and plain data "
                             f"({f'it names {found.group(1)}' if found else 'not a pickle of them'}): not loaded; "
                             f"remove it to train from the start") from None
        except _Foreign as err:
            raise ValueError(f"checkpoint {self.path}: {err}: not loaded; remove it to train from the start") from None
        except Exception as err:                                 # e.g. truncated by a full disk
            warnings.warn(f"unreadable checkpoint {self.path} ({err}); training from the start")
            return None
        if not isinstance(state, dict) or state.get("fingerprint") != fingerprint:
            warnings.warn(f"checkpoint {self.path} is inconsistent (its state is of another run); "
                          f"training from the start")
            return None
        self.resumed += 1
        self.restored_seconds = float(state["elapsed"])
        return state


# ``pack`` takes a training state apart into what ``torch.load(weights_only=True)`` reads:
# tensors, numbers, strings, None, and lists, tuples and dicts of them.  Every other value
# becomes a tagged tuple: an object of this package (the learner, its networks, buffers and
# streams) its class name and attributes, a generator its state.  An object met twice is
# stored once and referenced (an optimiser and its network share the network), and tensors
# keep their shared storage (torch.save), so the parameters stay views of the optimiser's
# buffer.  ``unpack`` rebuilds only classes of this package and the torch containers named
# in ``_TORCH``, without calling their constructors.
_TORCH = {"torch.nn.modules.container:ParameterList": torch.nn.ParameterList,
          "torch.nn.modules.container:ModuleList": torch.nn.ModuleList}


class _Foreign(ValueError):
    """A packed state that names a class ``unpack`` does not rebuild."""


def pack(obj, memo: dict | None = None):
    memo = {} if memo is None else memo
    if obj is None or type(obj) in (bool, int, float, str) or isinstance(obj, torch.Tensor):
        return obj
    for kind in (bool, int, float, str):            # numpy scalars, IntEnum...: their plain value
        if isinstance(obj, kind):
            return kind(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, torch.Size):
        return ("size", list(obj))
    if isinstance(obj, torch.dtype):
        return ("dtype", str(obj).removeprefix("torch."))
    if isinstance(obj, torch.Generator):
        return ("generator", obj.get_state())
    if type(obj) in (list, set, frozenset):
        return (type(obj).__name__, [pack(v, memo) for v in obj])
    if type(obj) is tuple:
        return ("tuple", [pack(v, memo) for v in obj])
    if isinstance(obj, dict) and type(obj) in (dict, collections.OrderedDict):
        return ("dict", type(obj) is collections.OrderedDict, [[pack(k, memo), pack(v, memo)] for k, v in obj.items()])
    name = f"{type(obj).__module__}:{type(obj).__qualname__}"
    if not (name.startswith("paper_artifact") or name in _TORCH):
        raise TypeError(f"a checkpoint holds tensors, plain data and objects of this package, not {name}")
    if id(obj) in memo:
        return ("ref", memo[id(obj)])
    memo[id(obj)] = len(memo)
    if isinstance(obj, tuple):                      # a NamedTuple
        return ("namedtuple", name, memo[id(obj)], [pack(v, memo) for v in obj])
    return ("object", name, memo[id(obj)], pack(vars(obj), memo))


def _class(name: str):
    if name in _TORCH:
        return _TORCH[name]
    module, _, qualname = name.partition(":")
    if not (module == "paper_artifact" or module.startswith("paper_artifact.")):
        raise _Foreign(f"names class {name!r}, which is not of this package")
    try:
        cls = importlib.import_module(module)
        for part in qualname.split("."):
            cls = getattr(cls, part)
    except (ImportError, AttributeError):
        raise _Foreign(f"names class {name!r}, which this code does not have") from None
    if not isinstance(cls, type):
        raise _Foreign(f"names {name!r}, which is not a class")
    return cls


def unpack(tree, memo: dict | None = None):
    memo = {} if memo is None else memo
    if not isinstance(tree, tuple):
        if tree is None or isinstance(tree, (bool, int, float, str, torch.Tensor)):
            return tree
        raise _Foreign(f"holds a {type(tree).__name__} that pack() does not write")
    tag, *rest = tree
    if tag == "dtype":
        dtype = getattr(torch, rest[0], None)
        if not isinstance(dtype, torch.dtype):
            raise _Foreign(f"names dtype {rest[0]!r}")
        return dtype
    if tag == "generator":
        g = torch.Generator()
        g.set_state(rest[0])
        return g
    if tag == "size":
        return torch.Size(rest[0])
    if tag in ("list", "set", "frozenset", "tuple"):
        items = [unpack(v, memo) for v in rest[0]]
        return {"list": list, "set": set, "frozenset": frozenset, "tuple": tuple}[tag](items)
    if tag == "dict":
        ordered, items = rest
        return (collections.OrderedDict if ordered else dict)((unpack(k, memo), unpack(v, memo)) for k, v in items)
    if tag == "ref":
        if rest[0] not in memo:
            raise _Foreign(f"refers to object {rest[0]!r} before it is stored")
        return memo[rest[0]]
    if tag == "namedtuple":
        cls = _class(rest[0])
        if not issubclass(cls, tuple):
            raise _Foreign(f"names {rest[0]!r} as a named tuple")
        obj = memo[rest[1]] = cls(*(unpack(v, memo) for v in rest[2]))
        return obj
    if tag == "object":
        cls = _class(rest[0])
        obj = cls.__new__(cls)
        memo[rest[1]] = obj
        attrs = unpack(rest[2], memo)
        if not isinstance(attrs, dict):
            raise _Foreign(f"holds the attributes of {rest[0]!r} as a {type(attrs).__name__}")
        obj.__dict__.update(attrs)          # frozen dataclasses too: no __setattr__ is called
        return obj
    raise _Foreign(f"holds an unknown tag {tag!r}")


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
