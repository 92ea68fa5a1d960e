"""What the experiments are: profiles and experiment specs, and the table of every experiment.

An ``Experiment`` names the methods, the world around which it varies one parameter,
and the seed.  A ``Profile`` sets the number of trials and the budgets (``smoke`` for CI,
``quick`` for a reviewer's first look, ``paper`` for the paper's trial counts and
budgets).  Together they expand into shards (``shard.shards``).  The figure areas add
their own experiments: each ``experiments*`` module under ``areas/`` has a ``specs(Experiment)``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from paper_artifact import methods as _methods
from paper_artifact.world.model import WorldConfig

__all__ = ["Profile", "PROFILES", "get_profile", "Experiment", "EXPERIMENTS", "get_experiment", "SWEEPS", "POWER",
           "RELEASED_GA", "RELEASED_GA_SWEEPS"]


def _check_count(what: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{what} must be a positive integer, got {value!r}")


@dataclass(frozen=True)
class Profile:
    name: str
    trials: int                                     # trials per setting
    # method -> budget overrides; None: each registered method's own ``budgets`` of this
    # profile, read when used (``budget_of``), so a method registered later has its budget
    budgets: dict | None = None
    # Methods with an opt-in fast path (``Method.fast_budget``: L4V) take it wherever this
    # machine can run it.  Only for profiles whose shards are never committed: the fast path
    # rounds otherwise, and the paper's committed shards are the default path's.
    fast: bool = False

    def __post_init__(self):
        _check_count(f"Profile {self.name!r}: trials", self.trials)

    def method_budgets(self) -> dict:
        """``{method: budget overrides}`` of this profile."""
        return dict(self.budgets) if self.budgets is not None else _methods.budgets_of(self.name)

    def budget_of(self, method: str) -> dict:
        """The budget overrides of ``method`` in this profile (``{}``: the paper's budget)."""
        return dict(self.method_budgets().get(method, {}))


# Budgets left out mean the method's own defaults, which are the paper's.  The quick budgets
# (each method's ``budgets``) only shorten the search; they never change what is
# optimised.  smoke is a plumbing check sized for CI: it also shortens L4V's training rollouts
# to 100 slots (``train_slots``; evaluation keeps the 500-slot horizon), as the smoke budgets
# of its structural variants do.  quick: every panel of every page from scratch in at most 10
# minutes on 2 cores with --workers 2.  Measured end to end in fresh clones on one 2-core AMD
# EPYC, one after the other (set-up excluded): 5 min 49 s with L4V's fast path (``fast``; its
# kernel built into an empty cache in the run), 214 shards in 3 min 20 s; 7 min 54 s on L4V's
# default path, shards 5 min 37 s; the pages and reports about 2 min 20 s either way.
# 3 trials per setting (the experiments' own quick counts too), the
# attribution study at its default setting only (``Experiment.profile_values``), execution
# timed on 3 rollouts (``compute.REPEATS``), and the budgets in the methods' files: L4V and its
# variants 20 updates, the zero-shot policy 32 pretraining layouts, GA 30 generations, DQN and
# DDPG 2 episodes, A2C 10, MPC 3 inner steps, SCA 3 iterations.  On L4V's default path its
# trainings are most of it (about 10 CPU-seconds each, whatever the number of trials: its
# scenarios run in lockstep); on the fast path about 0.1 s (l4v_default's 3 trials: 7.5 s
# against 0.1 s, the same medians).  20
# updates is where L4V starts to learn: its median mission on the first 3 default layouts is
# 139 slots there, 66 at 30 and 45 at 80; at 15 and fewer it stays at the 500-slot horizon.
PROFILES = {
    "smoke": Profile("smoke", trials=3),
    "quick": Profile("quick", trials=3, fast=True),
    "paper": Profile("paper", trials=10, budgets={}),
}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise ValueError(f"unknown profile {name!r}; valid: {', '.join(PROFILES)}")
    return PROFILES[name]


@dataclass(frozen=True)
class Experiment:
    """``methods`` on ``world`` (overrides of the default ``WorldConfig``), with ``param``
    set to each of ``values`` in turn (``param=None``: the base world only).  ``methods``
    is a tuple of method names or the name of a selection of ``methods.names`` ("all",
    "fast", ...), read from the registry when used (``method_names``), so a method
    registered later is in it."""

    name: str
    methods: tuple | str
    param: str | None = None
    values: tuple = ()
    world: dict = field(default_factory=dict)
    seed: int = 0
    trials: int | dict | None = None                 # None: the profile's (times trials_factor);
                                                     # a dict: per profile name
    arms: dict = field(default_factory=dict)         # arm name -> {method: solve() keywords}, added
                                                     # to ``options``; every arm runs every method
    options: dict = field(default_factory=dict)      # method -> extra solve() keywords
    block: int | None = None                         # trials per shard (None: the profile's trials)
    trials_factor: int = 1                           # run this many times the profile's trials
    needs: tuple = ()                                # experiments run first (e.g. those that train
                                                     # the policies a deployment executes)
    worlds: dict = field(default_factory=dict)       # named settings (name -> world overrides), used
                                                     # instead of param/values; ``param`` names them
    arms_only_named: bool = False                    # True: an arm runs only the methods it names
    budgets: dict = field(default_factory=dict)      # profile -> method -> budget overrides of this
                                                     # experiment only (e.g. a tinier smoke run)
    profile_values: dict = field(default_factory=dict)  # profile -> the values it runs, of ``values``
                                                        # (a profile not named runs them all)

    def __post_init__(self):
        # 0 or None would fall back to the profile's trials; a count must be given as one
        trials = self.trials.items() if isinstance(self.trials, dict) else [(None, self.trials)]
        for prof, n in trials:
            if n is not None or prof is not None:
                _check_count(f"Experiment {self.name!r}: trials" + (f"[{prof!r}]" if prof else ""), n)
        if self.block is not None:
            _check_count(f"Experiment {self.name!r}: block", self.block)
        _check_count(f"Experiment {self.name!r}: trials_factor", self.trials_factor)
        if isinstance(self.methods, str) and self.methods not in _methods.SELECTIONS:
            raise ValueError(f"Experiment {self.name!r}: methods {self.methods!r} is no selection; "
                             f"valid: {', '.join(_methods.SELECTIONS)}, or a tuple of method names")

    @property
    def method_names(self) -> tuple[str, ...]:
        """The names of the methods this experiment runs."""
        return _methods.names(self.methods) if isinstance(self.methods, str) else tuple(self.methods)

    def values_in(self, profile: str | None = None) -> tuple:
        """The values ``profile`` runs, in the order of ``values``: those ``profile_values``
        names for it, else all of them (``profile=None``: all of them)."""
        runs = self.profile_values.get(profile)
        return tuple(v for v in self.values if runs is None or v in runs)

    def settings(self, profile: str | None = None):
        """``[(value, world)]`` of the values ``profile`` runs (``values_in``)."""
        base = WorldConfig().replace(**self.world)
        if self.worlds:
            # named worlds, in the order of ``values`` (which --values may narrow)
            return [(name, base.replace(**self.worlds[name])) for name in self.values_in(profile)]
        if self.param is None:
            return [(None, base)]
        return [(v, base.replace(**{self.param: v})) for v in self.values_in(profile)]


EXPERIMENTS = {
    "l4v_default": Experiment("l4v_default", methods=("l4v",)),
    # every method on the same 10 default-configuration layouts
    "baselines_default": Experiment("baselines_default", methods="all"),
    # The broad sweeps (Figs. area/noise and density/gain): one parameter varied at a time
    # around the default.  Values are written with the field's own type (10.0, not 10) so
    # the default setting's shard key is the same in every sweep and it is computed once.
    "sweep_area": Experiment("sweep_area", methods="all", param="area_size",
                             values=(5.0, 10.0, 15.0, 20.0, 25.0)),
    "sweep_noise": Experiment("sweep_noise", methods="all", param="sigma2",
                              values=(0.05, 0.1, 0.15, 0.2, 0.25)),
    "sweep_density": Experiment("sweep_density", methods="all", param="num_users",
                                values=(2, 4, 6, 8, 10)),
    "sweep_gain": Experiment("sweep_gain", methods="all", param="eta",
                             values=(0.5, 1.0, 1.5, 2.0, 2.5)),
    # The compute table's "single scenario alone" solve times: every method on the first
    # default layout by itself (the batch-of-10 times come from baselines_default).
    "compute_single": Experiment("compute_single", methods="all", trials=1),
    # More power where it is cheap: at the default and both ends of each sweep, 40 further
    # paired layouts (trials 10-49) for the methods that take minutes, not hours.  Shards are
    # blocks of the profile's trials, so the first block of each is the broad sweep's own
    # shard (same key) and only the new layouts are computed.  The claims keep their
    # paper-protocol (10-layout) verdicts; these say whether they would stand with more data.
    **{f"power_{name}": Experiment(f"power_{name}", methods="fast", param=param,   # minutes a setting
                                   values=values, trials_factor=5)
       for name, param, values in (("area", "area_size", (5.0, 10.0, 25.0)),
                                   ("noise", "sigma2", (0.05, 0.25)),
                                   ("density", "num_users", (2, 10)),
                                   ("gain", "eta", (0.5, 2.5)))},
}
SWEEPS = ("sweep_area", "sweep_noise", "sweep_density", "sweep_gain")
# The broad sweep once more with GA as the paper ran it: the released fitness channel and
# elitism (``GAConfig(fidelity="released")``), scored on the shared world model as every
# method is, plus the released GA's own evaluation formula as an extra column
# (``released_eval_slots``).  So every S-claim can be judged against GA as run here and
# against GA as released (the attribution page).
RELEASED_GA = {"ga": {"fidelity": "released", "released_scoring": True}}
EXPERIMENTS.update({f"released_ga_{name[6:]}": dataclasses.replace(
    EXPERIMENTS[name], name=f"released_ga_{name[6:]}", methods=("ga",), options=RELEASED_GA) for name in SWEEPS})
RELEASED_GA_SWEEPS = tuple(f"released_ga_{name[6:]}" for name in SWEEPS)
POWER = ("power_area", "power_noise", "power_density", "power_gain")


def get_experiment(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]


def _area_specs() -> dict:
    """The experiments the areas add: every module ``areas/**/experiments*.py`` defines
    ``specs(Experiment)``.  Found by name, so runs/ imports no area."""
    import importlib
    import pkgutil
    areas = importlib.import_module(__name__.rsplit(".", 2)[0] + ".areas")
    out = {}
    for info in sorted(pkgutil.walk_packages(areas.__path__, areas.__name__ + "."), key=lambda i: i.name):
        if info.name.rpartition(".")[2].startswith("experiments"):
            out.update(importlib.import_module(info.name).specs(Experiment))
    return out


EXPERIMENTS.update(_area_specs())
