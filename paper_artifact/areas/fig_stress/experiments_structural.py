"""Experiment specs of Fig. 6 (c, d, e): two AAVs under one radio budget (R3), a circular
no-fly region (R4) and one policy pretrained on 1,600 layouts (R5, H3).  The plain readings
of the open details are in the README (Fig. 6 c-e) and in the method modules.

(c) and (d) follow the deployment panels' protocol: the nominal L4V (K = 4, L = 10, the
nominal channel kappa = 0.15, K_r = 6, nu = 2, learned allocation, a fresh training draw per
update), five scenario seeds (trials 0-4 of seed 0) x five paired held-out evaluation draws
(r = 0-4).  Every arm of a panel shares the layouts, the initial trunk ``(seed, trial,
"policy")``, the training draws and the evaluation draws.  Every per-layout L4V arm of
these panels runs as ``l4v_fleet``: with one AAV it is ``l4v.solve`` exactly (tested), the
nominal L4V, and so the smoke profile's short budget of the new methods applies to it too.

(e): the zero-shot policy is tested on 20 layouts (trials 0-19 of seed 0) x 3 evaluation
draws; the per-layout references (L4V, TSP, SCA) run on the same layouts and draws.
"""
from paper_artifact.areas.fig_alloc_energy.experiments import FADING, PAIRED5

NOMINAL = {"learn_allocation": True, "train_noise": "resample", "eval_rollouts": 5}

# (c): the panel's nominal world (K = 4, L = 10: compared with the paper) and a harder stated
# one where one AAV is stretched (L = 20: four times the area; not compared with the paper)
FLEET_AREAS = (10.0, 20.0)
FLEET = {**NOMINAL, "fleet": 2}
FLEET_ARMS = {"M=1": {"l4v_fleet": {"fleet": 1}}, "M=2": {"l4v_fleet": {"fleet": 2}}}
WSEP_ARMS = {"w_sep=1": {}, "w_sep=0.1": {"l4v_fleet": {"w_sep": 0.1}},
             "w_sep=10": {"l4v_fleet": {"w_sep": 10.0}}}

NOFLY_ARMS = {"unaware": {}, "aware": {"l4v_nofly": {"aware": True}},
              # sensitivity: the linear hinge instead of the squared one
              "aware, linear hinge": {"l4v_nofly": {"aware": True, "barrier_hinge": "linear"}}}

TEST20 = {"smoke": 1, "quick": 3, "paper": 20}      # the paper's 20 disjoint test layouts
ZS_ROLLOUTS = 3                                      # x 3 channel rollouts = 60
ZEROSHOT = {"train_noise": "resample", "eval_rollouts": ZS_ROLLOUTS}
ZS_ARMS = {"zero-shot": {},
           # beyond the paper: k per-layout L4V updates from the pretrained weights
           "k=10": {"l4v_zeroshot": {"finetune": 10}}, "k=100": {"l4v_zeroshot": {"finetune": 100}},
           # sensitivity: the same 1,600 layouts as 100 updates of 16 (mean loss)
           "minibatch 16": {"l4v_zeroshot": {"pretrain_batch": 16}}}
REFERENCE = {"l4v_fleet": {"learn_allocation": True, **ZEROSHOT}, "tsp": {"eval_rollouts": ZS_ROLLOUTS},
             "sca": {"eval_rollouts": ZS_ROLLOUTS}}

# The profile budgets of the new methods are in their descriptions (methods/l4v_*.py).


def specs(Experiment):
    """The experiments (``Experiment`` passed in: this module sits below experiments.py)."""
    paired = dict(world=FADING, trials=PAIRED5, block=5)
    test = dict(world=FADING, trials=TEST20, block=20)
    return {
        "fleet": Experiment("fleet", methods=("l4v_fleet",), param="area_size", values=FLEET_AREAS,
                            options={"l4v_fleet": NOMINAL}, arms=FLEET_ARMS, **paired),
        "fleet_wsep": Experiment("fleet_wsep", methods=("l4v_fleet",), options={"l4v_fleet": FLEET},
                                 arms=WSEP_ARMS, **paired),
        "nofly": Experiment("nofly", methods=("l4v_nofly",), options={"l4v_nofly": NOMINAL}, arms=NOFLY_ARMS,
                            **paired),
        "zeroshot": Experiment("zeroshot", methods=("l4v_zeroshot",), options={"l4v_zeroshot": ZEROSHOT},
                               arms=ZS_ARMS, **test),
        "zeroshot_reference": Experiment("zeroshot_reference", methods=("l4v_fleet", "tsp", "sca"),
                                         options=REFERENCE,
                                         **test),
        # beyond the paper, said plainly: K and L the policy was not pretrained on (K = 4, L = 10)
        "zeroshot_ood_area": Experiment("zeroshot_ood_area", methods=("l4v_zeroshot",), param="area_size",
                                        values=(5.0, 15.0, 20.0), options={"l4v_zeroshot": ZEROSHOT}, **test),
        "zeroshot_ood_users": Experiment("zeroshot_ood_users", methods=("l4v_zeroshot",), param="num_users",
                                         values=(2, 3), options={"l4v_zeroshot": ZEROSHOT}, **test),
    }
