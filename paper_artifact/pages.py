"""The rendered notebooks ("pages"): their names, in rendering order, and the experiments
each one reads (computed by the runner before the notebook starts, so that their progress
reaches the terminal; a test checks this against the notebooks).

A page is ``notebooks/executed/<profile>/<name>.ipynb|html``, made by executing a source
notebook of ``notebooks/`` with papermill; its figures are ``figures/<profile>/<name>*``
and its measured record ``data/<profile>/measured/<name>.json``.
"""
from __future__ import annotations

__all__ = ["NOTEBOOKS", "EXPERIMENTS_OF"]

NOTEBOOKS = ("l4v_default", "fig_area_noise", "fig_density_gain", "tab_compute", "fig_alloc_energy", "fig_traj")

# the experiments each notebook reads (a test checks this against the notebooks' sources)
EXPERIMENTS_OF = {"l4v_default": ("l4v_default",), "fig_area_noise": ("sweep_area", "sweep_noise"),
                  # H1 spans all four sweeps: the density/gain notebook reads area and noise too
                  "fig_density_gain": ("sweep_density", "sweep_gain", "sweep_area", "sweep_noise"),
                  "tab_compute": ("baselines_default", "compute_single"),
                  "fig_traj": ("baselines_default",),
                  "fig_alloc_energy": ("energy_gamma", "energy_calibrated", "alloc_paired", "alloc_power")}
