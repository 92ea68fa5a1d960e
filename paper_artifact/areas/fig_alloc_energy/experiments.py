"""Experiment specs of Fig. 4: learned allocation under fading (A1, A2) and the energy
weight (E1-E4).  Plain readings of the open details in the README (Fig. 4 section).

Every arm of a comparison runs on the same layouts (trials of seed 0), the same initial
trunk weights ``(seed, trial, "policy")``, the same training draws ``(seed, trial,
"channel_train", update)`` and the same held-out evaluation draws ``(seed, trial,
"channel", r)``; arms differ only in their ``l4v`` options, which the rows record (``arm``,
``options``).  Shards are blocks of 5 trials, so the first block of the 25-layout
experiments is the 5-trial experiment's own shard (same key) and is computed once.
"""

# (kappa, K_r) = (0.15, 6): log-normal shadowing with Rician fading, nu = 2 (Sec. VI-F).
FADING = dict(kappa=0.15, rician_k=6.0)
EVAL_ROLLOUTS = 5               # r = 0 is the paper's one point per trial; r = 0-4 supplementary
STOCHASTIC = {"l4v": {"train_noise": "resample", "eval_rollouts": EVAL_ROLLOUTS}}
PAIRED5 = {"smoke": 2, "quick": 3, "paper": 5}        # the paper's five paired trials (smoke: 2, for CI time)
PAIRED25 = {"smoke": 2, "quick": 3, "paper": 25}      # beyond the paper: 25 layouts per K

ALLOC_ARMS = {
    "learned": {"l4v": {"learn_allocation": True}},
    "equal": {"l4v": {}},
    # sanity arm: the same trajectory network trained under a one-line allocation rule
    "heuristic": {"l4v": {"heuristic_allocation": True}},
    # sensitivity: trained on evaluation draw 0 itself (clairvoyant; labelled as such)
    "learned, fixed draw": {"l4v": {"learn_allocation": True, "train_noise": "fixed"}},
    "equal, fixed draw": {"l4v": {"train_noise": "fixed"}},
}

GAMMAS = (0.0, 1e-5, 1e-4, 3e-4, 1e-3)
# Calibrated speed scale (beyond the paper): c_v m/s per normalised unit of displacement
# per slot, so that v_max = 0.2 is flown at 20 m/s, inside the 10-30 m/s of rotary-wing
# AAVs, above the model's own maximum-endurance speed (~10 m/s) and about at its
# maximum-range speed (both computed from ROTARY_WING in alloc_energy.characteristic_speeds).
C_V_CALIBRATED = 100.0


def _gamma_arm(g, **extra):
    return {"l4v": {**({"energy_gamma": g} if g else {}), **extra}}


ENERGY_ARMS = {f"gamma={g:g}": _gamma_arm(g) for g in GAMMAS}
# control: gamma = 0 trained for the full budget (the convergence rule never fires), to
# tell "gamma helps" apart from "training longer helps"
ENERGY_ARMS["gamma=0, conv_tol=0"] = _gamma_arm(0.0, conv_tol=0.0)
CALIBRATED_ARMS = {f"gamma={g:g}": _gamma_arm(g, **({"c_v": C_V_CALIBRATED} if g else {}))
                   for g in GAMMAS}


def specs(Experiment):
    """The experiments (``Experiment`` passed in: this module sits below experiments.py)."""
    alloc = dict(methods=("l4v",), param="num_users", values=(4, 8), world=FADING,
                 options=STOCHASTIC, block=5)
    energy = dict(methods=("l4v",), trials=PAIRED5, block=5)
    return {
        "alloc_paired": Experiment("alloc_paired", trials=PAIRED5, arms=ALLOC_ARMS, **alloc),
        "alloc_power": Experiment("alloc_power", trials=PAIRED25,
                                  arms={k: ALLOC_ARMS[k] for k in ("learned", "equal")}, **alloc),
        # VI-G names no channel and the term is channel-independent: the deterministic default
        "energy_gamma": Experiment("energy_gamma", arms=ENERGY_ARMS, **energy),
        "energy_calibrated": Experiment("energy_calibrated", arms=CALIBRATED_ARMS, **energy),
    }
