"""What a method is: its description (``Method``), the one validator of every method's
config dataclass (``validate_config``), and the executor of a stored plan.

Each ``methods/<name>.py`` ends with ``METHOD = Method(...)``; the registry in
``methods/__init__.py`` collects them.  Everything outside ``methods/`` that needs to know
about a method (its label and colour, whether it is one of the paper's comparators, how
its saved artifact is executed for the compute table, its smoke and quick budgets) reads
it from there, so a new method plugs in by one file.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields
from typing import Callable

import torch

__all__ = ["Method", "ROLES", "validate_config", "variant_execute", "ReplayControls", "replay_executor", "check_outputs"]

# "proposed": the paper's method; "comparator": one of the paper's comparators (Sec. VI-B);
# "extra": run here but not in the paper (the classical planners of its related work);
# "variant": an extension of the proposed method that only its own experiments run (Fig. 6)
ROLES = ("proposed", "comparator", "extra", "variant")


@dataclass(frozen=True)
class Method:
    """One method, as the rest of the package sees it.

    ``solve(scenarios, world, *, seed, first, progress, **budget) -> Solution`` (budget:
    ``config`` fields); ``solve_settings`` (optional) trains several shards in one run:
    with ``group_over="settings"`` shards of several area, noise and gain settings
    (``solve_settings(blocks, *, seed, first, ...)``, DQN, DDPG), with ``"trials"`` several
    blocks of trials of one setting, each of at most ``group_rows`` trials
    (``solve_settings(blocks, *, firsts, seed, row_options, ...)``, L4V), whose options may
    differ in the fields ``row_options`` (per-row loss weights: several arms in one batch).
    ``execute(artifacts, scenarios, world, rows, *, budget, seed, first)`` rebuilds the feedback policy ``obs -> {"speed", "heading"}`` the method executes from a
    shard's saved artifacts, for rows ``rows`` (an index tensor, or None: all) of the
    shard's scenarios (``compute``).  ``trained``: its solve time is ``train_seconds``
    (else it solves online: ``exec_seconds``).  ``fast``: a setting takes minutes, not
    hours (it gets the extra layouts of the power experiments).  ``budgets``: profile name
    -> budget overrides (``smoke``, ``quick``; the defaults are the paper's).
    ``paper_times``: the paper's compute table, (solve, execution) seconds per scenario
    (None where the paper gives none).  ``columns``: the metric columns its rows carry beyond
    ``solution.METRIC_COLUMNS`` (a shard's table may hold no other).  ``released_name``: its name in the paper's
    released results.  ``fast_budget(options, optional=False) -> dict``: the budget overrides of
    the method's opt-in fast path for a shard with these options (``{}``: none for them), added
    to every shard's budget, and so to its key, when the fast path is asked for
    (``shard.FAST_ENV``) or preferred by the profile (``Profile.fast``; ``optional``: ``{}`` too
    where this machine cannot run the fast path)."""

    name: str
    label: str
    config: type
    solve: Callable
    execute: Callable
    role: str
    trained: bool
    color: str
    marker: str
    solve_settings: Callable | None = None
    group_over: str = "settings"
    group_rows: int | None = None
    row_options: tuple = ()
    fast: bool = True
    budgets: dict = field(default_factory=dict)
    paper_times: tuple | None = None
    released_name: str | None = None
    columns: tuple = ()
    fast_budget: Callable | None = None

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name.isidentifier() and self.name.islower()):
            raise ValueError(f"Method.name must be a lower-case identifier, got {self.name!r}")
        if self.role not in ROLES:
            raise ValueError(f"Method.role must be one of {', '.join(ROLES)}, got {self.role!r}")
        if self.group_over not in ("settings", "trials"):
            raise ValueError(f"Method.group_over must be 'settings' or 'trials', got {self.group_over!r}")
        for name in ("solve", "execute"):
            if not callable(getattr(self, name)):
                raise ValueError(f"Method.{name} of {self.name!r} must be callable")

    @property
    def in_paper(self) -> bool:
        return self.role != "extra"


def validate_config(cfg, *, positive=(), unit=(), open_unit=(), at_least=None, choices=None,
                    finite=(), may_be_inf=()) -> None:
    """Check every field of a method's config dataclass by its declared type, with one
    line naming the field and the value.

    ``bool`` fields must be bools; ``str`` fields strings, one of ``choices[field]`` if
    given; ``int`` fields whole numbers and ``float`` fields real numbers (not NaN), both
    >= 0; a type ``... | None`` also admits None; fields of other types are left to the
    config's own checks.  Further: ``positive`` fields > 0, ``unit`` fields in
    [0, 1], ``open_unit`` fields in (0, 1), ``at_least[field]`` a lower bound, ``finite``
    fields not infinite, and ``may_be_inf`` ``int`` fields may also be ``inf`` ("never")."""
    name, at_least, choices = type(cfg).__name__, at_least or {}, choices or {}
    for f in fields(cfg):
        v, kind = getattr(cfg, f.name), str(f.type)
        where = f"{name}.{f.name}"
        if v is None and "None" in kind:
            continue
        if kind.startswith("bool"):
            if not isinstance(v, bool):
                raise ValueError(f"{where} must be a bool, got {v!r}")
            continue
        if kind.startswith("str"):
            valid = choices.get(f.name)
            if valid is None and not isinstance(v, str):
                raise ValueError(f"{where} must be a string, got {v!r}")
            if valid is not None and v not in valid:
                raise ValueError(f"{where} must be one of {', '.join(map(repr, valid))}, got {v!r}")
            continue
        if not kind.startswith(("int", "float")):    # another kind of field: its class checks it
            continue
        integer = kind.startswith("int") and not (f.name in may_be_inf and v == math.inf)
        if isinstance(v, bool) or not isinstance(v, numbers.Integral if integer else numbers.Real) \
                or math.isnan(v):
            raise ValueError(f"{where} must be {'an integer' if integer else 'a number'}, got {v!r}")
        bound = ("> 0" if f.name in positive else "in [0, 1]" if f.name in unit else
                 "in (0, 1)" if f.name in open_unit else f">= {at_least[f.name]}" if f.name in at_least
                 else ">= 0")
        bad = (v < 0 or (f.name in positive and v <= 0) or (f.name in unit and v > 1)
               or (f.name in open_unit and not 0 < v < 1) or (f.name in at_least and v < at_least[f.name]))
        if bad:
            raise ValueError(f"{where} must be {bound}, got {v!r}")
        if f.name in finite and math.isinf(v):
            raise ValueError(f"{where} must be finite, got {v!r}")


class ReplayControls:
    """Execute a stored plan: slot ``t``'s call returns the stored controls of slot ``t``
    (what the planner flew).  Stateful: one instance per rollout."""

    def __init__(self, speed: torch.Tensor, heading: torch.Tensor):
        self.speed, self.heading, self.t = speed, heading, 0

    def __call__(self, obs: torch.Tensor) -> dict:
        t = self.t
        self.t += 1
        return {"speed": self.speed[:, t], "heading": self.heading[:, t]}


def replay_executor(artifacts, scenarios, world, rows, **_) -> ReplayControls:
    """The executor of a planning method (GA, SCA, TSP): its executed controls, replayed."""
    traj = artifacts["trajectories"]
    pick = (lambda x: x) if rows is None else (lambda x: x[rows])
    return ReplayControls(pick(traj["speed"]), pick(traj["heading"]))


def check_outputs(method: str, net, expected: int) -> None:
    """A saved network must have the outputs its config expects (e.g. ``num_headings``)."""
    if net.dims[-1] != expected:
        raise ValueError(f"{method}: policy_state has {net.dims[-1]} outputs, config expects {expected}")


def variant_execute(name: str):
    """``execute`` of a ``variant`` method: it is in no compute table (its own ``solve``
    executes its frozen policies on the held-out draws), so rebuilding one is an error."""
    def execute(*args, **kwargs):
        raise ValueError(f"{name}: a variant method (Fig. 6) has no compute-table row; its rows come from its solve")
    return execute
