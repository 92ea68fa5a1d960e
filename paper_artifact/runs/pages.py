"""The rendered notebooks ("pages"): their names, in rendering order, the source notebook
each one executes with its parameters, and the experiments each one reads (computed by the
runner before the notebook starts, so that their progress reaches the terminal; a test
checks this against the notebooks).

A page is ``notebooks/executed/<profile>/<name>.ipynb|html``, made by executing its source
notebook of ``notebooks/`` with papermill, ``PARAMETERS[name]`` injected into its
``parameters`` cell; its figures are ``figures/<profile>/<name>*`` and its measured record
``data/<profile>/measured/<name>.json``.  The two broad-sweep pages are one template,
``sweeps.ipynb``, rendered twice.
"""
from __future__ import annotations

__all__ = ["PAPER_ITEMS", "NOTEBOOKS", "EXPERIMENTS_OF", "PAPER_ONLY_OF", "SOURCES", "PARAMETERS", "source", "experiments_of"]

NOTEBOOKS = ("l4v_default", "fig_area_noise", "fig_density_gain", "tab_compute", "fig_alloc_energy", "fig_traj",
             "fig_stress", "attribution")

# the paper's figure or table each page regenerates (the summary page's headings)
PAPER_ITEMS = {"l4v_default": "Sec. VI-A and IV-V: the default configuration and the theory checks",
               "fig_area_noise": "Fig. 2 (fig-area): service area and noise power",
               "fig_density_gain": "Fig. 3 (fig-userhunit): user density and unit-distance gain",
               "tab_compute": "Table I (tab:compute): optimisation and execution cost",
               "fig_alloc_energy": "Fig. 4 (fig-alloc): learned allocation and the energy weight",
               "fig_traj": "Fig. 5 (fig-traj): every method's path on one shared instance",
               "fig_stress": "Fig. 6 (fig-stress): six stress tests",
               "attribution": "Beyond the paper: why the comparative claims fail (X1-X3)"}

# pages that are not their own source notebook, and their parameters
SOURCES = {"fig_area_noise": "sweeps.ipynb", "fig_density_gain": "sweeps.ipynb"}
PARAMETERS = {
    "fig_area_noise": {"page": "fig_area_noise", "sweep_names": ["sweep_area", "sweep_noise"],
                       "title": "service area and noise power (Fig. area/noise; paper Sec. VI-C, VI-D)",
                       "headline": False},
    # H1 spans all four sweeps: measured on the last sweep page, which reads area and noise too
    "fig_density_gain": {"page": "fig_density_gain", "sweep_names": ["sweep_density", "sweep_gain"],
                         "title": "user density and unit-distance gain (Fig. density/gain; paper Sec. VI-E, VI-H)",
                         "headline": True},
}

# the experiments each notebook reads (a test checks this against the notebooks' sources)
EXPERIMENTS_OF = {"l4v_default": ("l4v_default",), "fig_area_noise": ("sweep_area", "sweep_noise"),
                  "fig_density_gain": ("sweep_density", "sweep_gain", "sweep_area", "sweep_noise"),
                  "tab_compute": ("baselines_default", "compute_single"),
                  "fig_traj": ("baselines_default",),
                  "fig_alloc_energy": ("energy_gamma", "energy_calibrated", "alloc_paired", "alloc_power"),
                  # each deployment experiment runs the training it needs first (Experiment.needs);
                  # then Fig. 6 (c, d, e), in the background run's priority order: pretraining first
                  "fig_stress": ("stress_deploy", "stress_beta", "stress_deploy25", "stress_planners",
                                 "stress_planners25", "zeroshot", "zeroshot_ood_area", "zeroshot_ood_users",
                                 "zeroshot_reference", "nofly", "fleet", "fleet_wsep"),
                  # the claims' statistics also read the sweeps, released_ga_* and power_* (PAPER_ONLY_OF)
                  "attribution": ("attribution", "baselines_default")}
# Computed before the page in the paper profile only: the claims' second verdicts (GA as released
# over the broad sweep, X3) and the 50-layout view (the power experiments).  At the smoke and
# quick budgets they are 245 small shards each, beyond what CI and a first look should take; there
# the page reads whichever of them exist.
PAPER_ONLY_OF = {"attribution": ("released_ga_area", "released_ga_noise", "released_ga_density", "released_ga_gain",
                                 "power_area", "power_noise", "power_density", "power_gain")}


def experiments_of(name: str, profile: str) -> tuple:
    """The experiments the runner computes before page ``name`` in ``profile``."""
    return EXPERIMENTS_OF.get(name, ()) + (PAPER_ONLY_OF.get(name, ()) if profile == "paper" else ())


def source(name: str) -> str:
    """The source notebook (a file name in ``notebooks/``) that page ``name`` executes."""
    return SOURCES.get(name, f"{name}.ipynb")
