"""L4V around one circular no-fly region (Sec. VI-J, Fig. stress d): ``l4v_fleet`` with one
AAV on the no-fly layouts of ``obstacle.sample_scenarios`` (the experiment runner draws a
method's layouts with its ``sample_scenarios`` when it has one).  ``aware=False`` is the
nominal L4V, which neither sees the region nor pays for entering it; ``aware=True`` sees
``(c - q, r)`` and trains with the soft clearance barrier (buffer 0.20, weight 250).  Both
are scored with the hard collision indicator on every executed segment; a collided rollout
is a failure recorded at the horizon."""
from __future__ import annotations

from paper_artifact.world.obstacle import ObstacleScenarios, sample_scenarios
from paper_artifact.world.solution import FLEET_COLUMNS, Solution
from paper_artifact.world.model import WorldConfig
from paper_artifact.methods import l4v_fleet
from paper_artifact.methods.l4v import L4VConfig
from paper_artifact.methods.spec import Method, variant_execute

__all__ = ["solve", "sample_scenarios"]


def solve(scenarios: ObstacleScenarios, world: WorldConfig, *, seed: int, aware: bool = False,
          eval_rollouts: int = 1, **kwargs) -> Solution:
    """``l4v_fleet.solve`` with one AAV on no-fly layouts (see the module docstring)."""
    if not isinstance(scenarios, ObstacleScenarios):
        raise ValueError("l4v_nofly: scenarios must be obstacle.ObstacleScenarios (obstacle.sample_scenarios)")
    if kwargs.get("fleet", 1) != 1:
        raise ValueError(f"l4v_nofly: one AAV only, got fleet={kwargs['fleet']!r}")
    sol = l4v_fleet.solve(scenarios, world, seed=seed, aware=aware, eval_rollouts=eval_rollouts, **kwargs)
    sol.method = "l4v_nofly"
    return sol


# Profile budgets: the smoke profile also caps the training rollouts at 100 slots
# (evaluation keeps the 500-slot horizon).
METHOD = Method(
    name="l4v_nofly", label="L4V, no-fly region", config=L4VConfig, solve=solve,
    execute=variant_execute("l4v_nofly"), role="variant",
    trained=True, color="tab:olive", marker="X", fast=False,
    columns=("converged_at", "diverged", "diverged_at", *FLEET_COLUMNS),
    budgets={"smoke": {"max_updates": 10, "train_slots": 100}, "quick": {"max_updates": 20}})

