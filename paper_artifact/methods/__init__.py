"""The registry of methods: one file per method, all with
``solve(scenarios, world, *, seed, **budget) -> Solution``, each ending with its own
description (``METHOD = spec.Method(...)``), which the registry collects.

``l4v`` is the paper's method; ``ga``, ``dqn``, ``a2c``, ``ddpg`` and ``mpc`` are its
comparators (Sec. VI-B); ``tsp`` and ``sca`` are the classical planners of its related
work, which the paper does not run.  ``register`` adds a method from elsewhere (a plug-in,
or a test); every method list of the package (experiments, sweeps, compute table, report,
plots) is read from here by a function call when it is used (``names``, ``attribute``,
``budgets_of``), so a registered method appears in all of them.

The built-in modules are imported on first use, not with the package, so importing one
method does not import every other one's dependencies.

``l4v_fleet``, ``l4v_nofly`` and ``l4v_zeroshot`` are L4V's structural extensions of
Sec. VI-J (M AAVs, a no-fly region, one pretrained policy): registered as ``variant``
methods, which only the experiments that name them run; they are in no method list
(sweeps, compute table, report), since each answers one panel of Fig. 6.
"""
from __future__ import annotations

import importlib
from paper_artifact.methods.spec import ROLES, Method

__all__ = ["Method", "ROLES", "BUILTIN", "VARIANTS", "registered", "get", "names", "SELECTIONS", "register",
           "unregister",
           "attribute", "budgets_of"]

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


SELECTIONS = {
    "all": lambda m: True,
    "paper": lambda m: m.in_paper,                   # the paper's method and its comparators
    "comparators": lambda m: m.role == "comparator",
    "extra": lambda m: not m.in_paper,               # run here, not in the paper
    "fast": lambda m: m.fast,                        # a setting in minutes, not hours
}


def names(which: str = "all") -> tuple[str, ...]:
    """The names of the registered methods of one selection: ``all``, ``paper`` (the
    paper's method and comparators), ``comparators``, ``extra`` or ``fast``."""
    if which not in SELECTIONS:
        raise ValueError(f"unknown selection {which!r}; valid: {', '.join(SELECTIONS)}")
    return tuple(m.name for m in registered() if SELECTIONS[which](m))


def attribute(attr: str) -> dict:
    """``{method name: one attribute of its description}`` of every registered method whose
    attribute is not None (the variants included), in display order, read now."""
    return {n: getattr(m, attr) for n, m in _loaded().items() if getattr(m, attr) is not None}


def budgets_of(profile: str) -> dict:
    """``{method: budget overrides}`` of a profile, from each registered method's ``budgets``,
    read now."""
    return {n: dict(m.budgets[profile]) for n, m in _loaded().items() if profile in m.budgets}
