"""Shared figure style: one look for every notebook, figures saved as PDF and PNG."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # notebooks and CI have no screen; inline display still works in Jupyter
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import seaborn as sns  # noqa: E402

from .experiments import ROOT  # noqa: E402

__all__ = ["style", "save", "METHOD_COLORS", "METHOD_LABELS", "draw_mission", "median_iqr"]

METHOD_LABELS = {"l4v": "L4V", "ga": "GA", "dqn": "DQN", "a2c": "A2C", "ddpg": "DDPG", "mpc": "MPC",
                 "tsp": "TSP", "sca": "SCA", "lower_bound": "lower bound"}
# The released plotting colours for the paper's five methods, then distinct extra hues.
METHOD_COLORS = {"l4v": "tab:blue", "ga": "tab:orange", "dqn": "tab:green", "a2c": "tab:red",
                 "ddpg": "tab:purple", "mpc": "tab:brown", "tsp": "tab:gray", "sca": "tab:olive",
                 "lower_bound": "black"}


def style():
    sns.set_theme(context="paper", style="whitegrid", font_scale=1.1)
    plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 200, "savefig.bbox": "tight",
                         "axes.titlesize": "medium", "legend.frameon": False})


def save(fig, name: str, profile: str, figures_root: Path | str | None = None) -> list[Path]:
    """Write ``figures/<profile>/<name>.pdf`` and ``.png``; returns the paths."""
    root = Path(figures_root) if figures_root is not None else ROOT / "figures"
    out = root / profile
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}.pdf", out / f"{name}.png"]
    for p in paths:
        fig.savefig(p, metadata={"CreationDate": None} if p.suffix == ".pdf" else None)
    return paths


def median_iqr(x) -> tuple[float, float, float]:
    q = np.percentile(np.asarray(x, dtype=float), [50, 25, 75])
    return float(q[0]), float(q[1]), float(q[2])


def draw_mission(ax, users, demand, positions, completion: int, area_size: float, *,
                 color="tab:blue", label=None, scale=40.0, users_too=True, ls="-", lw=1.2, zorder=2):
    """One mission: the area box, users sized by demand, the executed path up to completion.
    ``users_too=False`` draws the path only (to overlay several methods on one layout)."""
    users, demand, positions = (np.asarray(a, dtype=float) for a in (users, demand, positions))
    h = area_size / 2
    if users_too:
        ax.plot([-h, h, h, -h, -h], [-h, -h, h, h, -h], color="0.7", lw=0.8)
        ax.scatter(users[:, 0], users[:, 1], s=scale * demand, color="0.25", zorder=5, alpha=0.8)
    path = positions[:completion + 1]
    ax.plot(path[:, 0], path[:, 1], color=color, lw=lw, ls=ls, label=label, zorder=zorder)
    ax.plot(*path[0], marker="o", color=color, ms=4, zorder=zorder)
    ax.plot(*path[-1], marker="*", color=color, ms=8, zorder=6)      # above users and other paths
    ax.set_aspect("equal")
    ax.set_xlim(-h * 1.1, h * 1.1)
    ax.set_ylim(-h * 1.1, h * 1.1)
