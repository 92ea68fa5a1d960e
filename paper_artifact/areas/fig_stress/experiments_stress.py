"""Experiment specs of Fig. 6 (a, b, f): trained L4V policies deployed frozen under channel
mismatch and observation faults, and the heading-smoothness weight beta.  Plain readings
of the open details in the README (Fig. 6 section).

Training: the *nominal set*, K = 4, L = 10, learned allocation, the nominal channel
(kappa, K_r, nu) = (0.15, 6, 2), ``train_noise="resample"``, trials 0-4 of seed 0; the beta
arms differ only in ``smooth_beta``.  Its options are exactly those of Fig. 4's learned K = 4
arm, so the two share one shard (the same key) and it is trained once for both figures.

Deployment: a shard whose options carry ``deploy`` (a condition of ``deploy.py``) executes
the policies of its *training shard*, the same shard without ``deploy`` (same method,
world, trials, budget and other options), frozen under that condition.  The condition is
an ``arm`` of the deployment experiment: rows are (trial, condition, rollout), every
condition scored on the same five held-out draws.  The trained weights are read from the
training shard's artifact, so a condition added later needs no retraining.  An experiment
names the experiments that train its policies in ``needs``; ``experiments.run`` runs them
first.
"""
from __future__ import annotations

import dataclasses

from paper_artifact.areas.fig_alloc_energy.experiments import FADING, PAIRED5, PAIRED25, STOCHASTIC

__all__ = ["NOMINAL_TRAINING", "CONDITIONS", "MISMATCH", "OBSERVATION", "BETAS", "specs"]

# the nominal set's training options (Fig. 4's learned arm: the same shard)
NOMINAL_TRAINING = {**STOCHASTIC["l4v"], "learn_allocation": True}

CONDITIONS = {
    "nominal": {"world": {}, "faults": []},
    # channel mismatch (panel a): kappa, K_r (0 = Rayleigh), nu
    "mild": {"world": {"kappa": 0.25, "rician_k": 3.0, "nu": 2.2}, "faults": []},
    "severe": {"world": {"kappa": 0.40, "rician_k": 0.0, "nu": 2.5}, "faults": []},
    # observation faults (panel b) at the nominal channel; "nominal" is full observation
    "location bias": {"world": {}, "faults": ["user_bias"], "bias_std": 0.30},
    "masking": {"world": {}, "faults": ["mask"], "mask_prob": 0.5},
    "both": {"world": {}, "faults": ["user_bias", "mask"], "bias_std": 0.30, "mask_prob": 0.5},
    # beyond the paper: a GPS-type bias on the AAV's own position
    "AAV-position bias": {"world": {}, "faults": ["aav_bias"], "bias_std": 0.30},
}
MISMATCH = ("nominal", "mild", "severe")
OBSERVATION = ("nominal", "location bias", "masking", "both", "AAV-position bias")
BETAS = (0.0, 0.0025, 0.01, 0.04)
NOMINAL_BETA = 0.01                     # L4VConfig's default: no option, the nominal set's key
# MPC re-solves every slot (seconds a mission): smoke runs one layout, for CI time
PLANNER5, PLANNER25 = {"smoke": 1, "quick": 3, "paper": 5}, {"smoke": 1, "quick": 3, "paper": 25}


def _beta(b):
    return {} if b == NOMINAL_BETA else {"smooth_beta": b}


# the nominal set first: a background run computes the arms in this order
BETA_ARMS = {f"beta={b:g}": {"l4v": _beta(b)} for b in sorted(BETAS, key=lambda b: b != NOMINAL_BETA)}


def _deploy_arms(conditions, methods=("l4v",), extra=None):
    return {c: {m: {**(extra or {}), "deploy": CONDITIONS[c]} for m in methods} for c in conditions}


def specs(Experiment):
    """The experiments (``Experiment`` passed in: this module sits below experiments.py)."""
    base = dict(methods=("l4v",), world=FADING, options={"l4v": NOMINAL_TRAINING}, block=5)
    planners = ("mpc", "tsp")
    plan = dict(methods=planners, world=FADING, block=5,
                options={m: {"eval_rollouts": STOCHASTIC["l4v"]["eval_rollouts"]} for m in planners},
                arms=_deploy_arms(MISMATCH, planners))
    deploy_arms = _deploy_arms(dict.fromkeys(MISMATCH + OBSERVATION))
    return {
        "stress_train": Experiment("stress_train", trials=PAIRED5, **base),
        "stress_deploy": Experiment("stress_deploy", trials=PAIRED5, arms=deploy_arms, needs=("stress_train",),
                                    **base),
        # panel f: each beta trained, then deployed at the nominal channel (beta = 0.01: the
        # nominal set's shard); the nominal set first, so a background run computes it first
        "stress_train_beta": Experiment("stress_train_beta", trials=PAIRED5, arms=BETA_ARMS, **base),
        "stress_beta": Experiment("stress_beta", trials=PAIRED5, needs=("stress_train_beta",), **base, arms={
            f"beta={b:g}": {"l4v": {**_beta(b), "deploy": CONDITIONS["nominal"]}} for b in BETAS}),
        # beyond the paper: 25 seeds x 5 rollouts; the first block is the 5-seed shard
        "stress_train25": Experiment("stress_train25", trials=PAIRED25, **base),
        "stress_deploy25": Experiment("stress_deploy25", trials=PAIRED25, arms=deploy_arms,
                                      needs=("stress_train25",), **base),
        # comparators that need no training, under the mismatched channels
        "stress_planners": Experiment("stress_planners", trials=PLANNER5, **plan),
        "stress_planners25": Experiment("stress_planners25", trials=PLANNER25, **plan),
    }


# ---------------------------------------------------------------------------
# the hook shard.run_group calls for a deployment shard
# ---------------------------------------------------------------------------
