"""One file per method, all with ``solve(scenarios, world, *, seed, **budget) -> Solution``."""
import importlib

METHODS = ("l4v",)


def get(name: str):
    """The module of method ``name`` (its ``solve`` is the entry point)."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; valid: {', '.join(METHODS)}")
    return importlib.import_module(f"{__name__}.{name}")
