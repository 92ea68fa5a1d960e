"""The registry of methods: one file per method, all with
``solve(scenarios, world, *, seed, **budget) -> Solution``, each ending with its own
description (``METHOD = spec.Method(...)``), which the registry collects.

``l4v`` is the paper's method; ``ga``, ``dqn``, ``a2c``, ``ddpg`` and ``mpc`` are its
comparators (Sec. VI-B); ``tsp`` and ``sca`` are the classical planners of its related
work, which the paper does not run.  ``register`` adds a method from elsewhere (a plug-in,
or a test); every method list of the package (experiments, sweeps, compute table, report,
plots) is read from here when it is used, so a registered method appears in all of them.

The built-in modules are imported on first use, not with the package, so importing one
method does not import every other one's dependencies.

``l4v_fleet``, ``l4v_nofly`` and ``l4v_zeroshot`` are L4V's structural extensions of
Sec. VI-J (M AAVs, a no-fly region, one pretrained policy): registered as ``variant``
methods, which only the experiments that name them run; they are in no method list
(sweeps, compute table, report), since each answers one panel of Fig. 6.
"""
from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence

from paper_artifact.methods.spec import ROLES, Method

__all__ = ["Method", "ROLES", "BUILTIN", "VARIANTS", "METHODS", "registered", "get", "names", "register",
           "unregister", "Selection", "selection", "Attribute", "budgets_of"]

BUILTIN = ("l4v", "ga", "dqn", "a2c", "ddpg", "mpc", "tsp", "sca")   # also the display order
VARIANTS = ("l4v_fleet", "l4v_nofly", "l4v_zeroshot")              # Fig. 6 (c, d, e) only
_REGISTRY: dict[str, Method] = {}


def _loaded() -> dict[str, Method]:
    if not all(n in _REGISTRY for n in BUILTIN + VARIANTS):
        extra = {k: v for k, v in _REGISTRY.items() if k not in BUILTIN + VARIANTS}
        builtin = {n: importlib.import_module(f"{__name__}.{n}").METHOD for n in BUILTIN + VARIANTS}
        _REGISTRY.clear()
        _REGISTRY.update({**builtin, **extra})
    return _REGISTRY


def registered(variants: bool = False) -> tuple[Method, ...]:
    """Every registered method, the built-in ones first, in display order; the ``variant``
    methods (Fig. 6's structural extensions of L4V) only with ``variants=True``."""
    return tuple(m for m in _loaded().values() if variants or m.role != "variant")


def get(name: str) -> Method:
    """The description of method ``name`` (``.solve`` is the entry point)."""
    reg = _loaded()
    if name not in reg:
        raise ValueError(f"unknown method {name!r}; valid: {', '.join(reg)}")
    return reg[name]


def register(method: Method) -> Method:
    """Add ``method`` to the registry (after the built-in ones); its name must be new."""
    if not isinstance(method, Method):
        raise ValueError(f"register: expected a methods.Method, got {type(method).__name__}")
    if method.name in _loaded():
        raise ValueError(f"register: a method {method.name!r} is already registered")
    _REGISTRY[method.name] = method
    return method


def unregister(name: str) -> None:
    """Remove a method added with ``register`` (the built-in ones stay)."""
    if name in BUILTIN + VARIANTS:
        raise ValueError(f"unregister: {name!r} is a built-in method")
    _REGISTRY.pop(name, None)


_SELECTIONS = {
    "all": lambda m: True,
    "paper": lambda m: m.in_paper,                   # the paper's method and its comparators
    "comparators": lambda m: m.role == "comparator",
    "extra": lambda m: not m.in_paper,               # run here, not in the paper
    "fast": lambda m: m.fast,                        # a setting in minutes, not hours
}


def names(which: str = "all") -> tuple[str, ...]:
    """The names of the registered methods of one selection: ``all``, ``paper`` (the
    paper's method and comparators), ``comparators``, ``extra`` or ``fast``."""
    if which not in _SELECTIONS:
        raise ValueError(f"unknown selection {which!r}; valid: {', '.join(_SELECTIONS)}")
    return tuple(m.name for m in registered() if _SELECTIONS[which](m))


class Selection(Sequence):
    """A tuple of method names that is read from the registry each time it is used, so
    that a method registered later is in it (``Experiment.methods``, ``sweeps.COMPARATORS``)."""

    def __init__(self, which: str):
        names(which)                 # an unknown selection fails here
        self.which = which

    def __getitem__(self, i):
        return names(self.which)[i]

    def __len__(self) -> int:
        return len(names(self.which))

    def __add__(self, other):
        return tuple(self) + tuple(other)

    def __radd__(self, other):
        return tuple(other) + tuple(self)

    def __eq__(self, other):
        return isinstance(other, Sequence) and not isinstance(other, str) and tuple(self) == tuple(other)

    def __hash__(self):
        return hash(("Selection", self.which))

    def __repr__(self) -> str:
        return f"methods.Selection({self.which!r})"


def selection(which: str) -> Selection:
    return Selection(which)


METHODS = Selection("all")


class Attribute(Mapping):
    """``{method name: one attribute of its description}``, read from the registry on use,
    plus fixed ``extra`` entries (e.g. the lower bound's plot style); methods whose
    attribute is None are left out."""

    def __init__(self, attr: str, extra: dict | None = None):
        self.attr, self.extra = attr, dict(extra or {})

    def __getitem__(self, name):
        if name in self.extra:
            return self.extra[name]
        value = getattr(_loaded()[name], self.attr) if name in _loaded() else None
        if value is None:
            raise KeyError(name)
        return value

    def __iter__(self):
        given = [n for n, m in _loaded().items() if getattr(m, self.attr) is not None]
        return iter((*given, *(k for k in self.extra if k not in given)))

    def __len__(self) -> int:
        return sum(1 for _ in self)


class _Budgets(Mapping):
    def __init__(self, profile: str):
        self.profile = profile

    def __getitem__(self, name):
        b = get(name).budgets.get(self.profile) if name in _loaded() else None
        if b is None:
            raise KeyError(name)
        return dict(b)

    def __iter__(self):
        return iter([n for n, m in _loaded().items() if self.profile in m.budgets])

    def __len__(self) -> int:
        return sum(1 for _ in self)


def budgets_of(profile: str) -> Mapping:
    """``{method: budget overrides}`` of a profile, from each method's ``budgets``."""
    return _Budgets(profile)
