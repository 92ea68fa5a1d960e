"""Experiment spec of the attribution study (``paper_artifact.areas.attribution.attribution``): which of the
released code's deviations make the paper's comparative claims hold there and fail here.

An *arm* is one method with some of its options on: ``ARMS[name] = (method, options)``.
Each method's first arm, with no options, is that method as this artifact runs it (its
"artifact arm", which every other arm of the method is compared with); a method listed
without one gets it added (``with_artifact_arms``: named by the method, e.g. "A2C"), so a
comparator's released options are one line.  GA has one arm per
released deviation alone, then all of them together (``fidelity="released"``, the
released-faithful GA); L4V has one arm per repair (``methods.l4v``, "Repairs") and all of
them together.

``READINGS`` are second readings of an arm's own run through another column: the
released-faithful GA scored by the released GA's own evaluation formula
(``released_eval_slots``), which is how the paper's GA numbers were made.  Nothing is
recomputed for them.

Settings: the default, eta = 0.5 (the same physical setting as sigma^2 = 0.2: the rate
depends on eta / sigma^2 only; the paper reports 64 % and 41 % there) and L = 25 (the
largest area, where the paper reports 65 %).  Every arm runs on the broad sweep's 10
paired layouts, so an arm whose options are an existing shard's (the artifact's own GA and
L4V; the released-faithful GA of ``released_ga_*``) has that shard's key and is read, not
recomputed.
"""

RELEASED_GA = {"fidelity": "released", "released_scoring": True}

ARMS = {
    "GA": ("ga", {}),
    "GA log2": ("ga", {"fitness_log2": True}),
    "GA no sigma2": ("ga", {"fitness_sigma2": False}),
    "GA distance clamp": ("ga", {"fitness_distance_clamp": 1e-3}),
    "GA pre-move": ("ga", {"fitness_premove": True}),
    "GA per-user done": ("ga", {"fitness_per_user_done": True}),
    "GA elitism best": ("ga", {"elitism": "best"}),
    "GA released": ("ga", RELEASED_GA),
    "L4V": ("l4v", {}),
    "L4V best": ("l4v", {"select": "best"}),
    "L4V vector heading": ("l4v", {"heading": "vector"}),
    "L4V no early stop": ("l4v", {"conv_tol": 0.0}),
    "L4V paper loss": ("l4v", {"loss": "paper"}),
    "L4V repaired": ("l4v", {"select": "best", "heading": "vector", "conv_tol": 0.0}),
}


def with_artifact_arms(arms: dict) -> dict:
    """``arms`` with, before the first arm of each method that has no options-free arm,
    that method as run here (named by the method): the reference of its other arms."""
    out, covered = {}, {m for m, o in arms.values() if not o}
    for name, (m, o) in arms.items():
        if m not in covered:
            out[m.upper()], covered = (m, {}), covered | {m}
        out[name] = (m, o)
    return out


ALL_ARMS = with_artifact_arms(ARMS)
# reading name -> (arm, the column read as its completion time)
READINGS = {"GA released, released scoring": ("GA released", "released_eval_slots")}

SETTINGS = {"default": {}, "eta=0.5": {"eta": 0.5}, "L=25": {"area_size": 25.0}}
# smoke (CI time): two layouts and a few updates / generations, since an untrained L4V
# rolls out to the 500-slot horizon (about 100 s a shard at 40 updates
# on the loaded 2-core machine); quick and paper: the profile's trials and budgets
TRIALS = {"smoke": 2}
BUDGETS = {"smoke": {"l4v": {"max_updates": 3}, "ga": {"max_generations": 3}}}
# quick: the default setting only (where X1 and X2 are judged): each further setting adds 6
# L4V and 7 GA arms, about a minute of one core at the quick budgets
VALUES = {"quick": ("default",)}


def specs(Experiment):
    """The experiment (``Experiment`` passed in: this module sits below experiments.py)."""
    methods = tuple(dict.fromkeys(m for m, _ in ALL_ARMS.values()))
    return {"attribution": Experiment(
        "attribution", methods=methods, param="setting", values=tuple(SETTINGS), worlds=SETTINGS,
        arms={name: {m: dict(o)} for name, (m, o) in ALL_ARMS.items()}, arms_only_named=True, trials=TRIALS,
        budgets=BUDGETS, profile_values=VALUES)}
