"""One file per method, all with ``solve(scenarios, world, *, seed, **budget) -> Solution``.

``l4v`` is the paper's method; ``ga``, ``dqn``, ``a2c``, ``ddpg`` and ``mpc`` are its
comparators (Sec. VI-B); ``tsp`` and ``sca`` are the classical planners of its related
work, which the paper does not run.  ``l4v_fleet``, ``l4v_nofly`` and ``l4v_zeroshot`` are
L4V's structural extensions of Sec. VI-J (M AAVs, a no-fly region, one pretrained policy).
"""
import importlib

METHODS = ("l4v", "ga", "dqn", "a2c", "ddpg", "mpc", "tsp", "sca", "l4v_fleet", "l4v_nofly", "l4v_zeroshot")


def get(name: str):
    """The module of method ``name`` (its ``solve`` is the entry point)."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; valid: {', '.join(METHODS)}")
    return importlib.import_module(f"{__name__}.{name}")
