"""Deployment shards: a shard whose options carry ``deploy`` executes the trained policies of
its training shard (or a planner) frozen under that condition (``deploy.py``)."""
from __future__ import annotations

import dataclasses

TRAINED = ("l4v",)          # methods whose deployment executes trained weights
COLUMNS = ("training_shard",)   # what a deployment shard's rows add to the deployed rollout's


def deploys(shard) -> bool:
    return "deploy" in shard.options


def training_shard(shard):
    """The shard whose trained policies ``shard`` deploys: the same spec without ``deploy``."""
    return dataclasses.replace(shard, options={k: v for k, v in shard.options.items() if k != "deploy"},
                               arm="", experiment="")


def solve(shard, scenarios, world, *, pretrained: dict | None, seed: int, first: int = 0, deploy: dict,
          eval_rollouts: int = 1, progress: bool = False, **rest):
    """Execute a deployment shard: its trained policies (``pretrained``) or its planner, frozen
    under the condition ``deploy``.  ``rest``: the training options (recorded in the key,
    unused here) or the planner's budget."""
    from paper_artifact.world import deploy as _deploy
    from paper_artifact import methods
    if shard.method not in TRAINED:
        return _deploy.deploy_method(methods.get(shard.method).solve, scenarios, world, deploy, seed=seed,
                                     first=first, rollouts=eval_rollouts, **rest)
    trained = (pretrained or {}).get(training_shard(shard).key)
    if trained is None:
        raise ValueError(f"deployment shard {shard.experiment} [{shard.arm}]: no trained policies given")
    from paper_artifact.methods.l4v import policy_from_state
    allocates = bool(rest.get("learn_allocation"))
    policy = policy_from_state(trained["policy_state"], world, learn_allocation=allocates, dtype=scenarios.dtype)
    sol = _deploy.deploy_policy(policy, scenarios, world, deploy, seed=seed, first=first, rollouts=eval_rollouts,
                                allocation="free" if allocates else "equal", updates=trained["updates"])
    sol.metrics["training_shard"] = training_shard(shard).key      # where the weights came from (COLUMNS)
    return sol
