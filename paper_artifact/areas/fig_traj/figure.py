"""Fig. 5 (the paper's ``fig-traj``, Sec. VI-I): every method's executed path on one
shared K = 4 instance, and a small-multiples supplement with all default layouts.

No new compute: the paths are the executed trajectories saved with the
``baselines_default`` shards (``trajectories.positions [B, T+1, 2]``, frozen once a
mission completes).  Which instance is shown is decided by ``areas.fig_traj.claims.v1_instance``
from L4V's results alone; ``areas.fig_traj.claims.largest_gap_instance`` gives the most favourable
one for contrast.  TSP and SCA are drawn dashed and marked as not in the paper.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from paper_artifact.areas import plots
from paper_artifact.areas.fig_traj.claims import FIG5_ORDER, per_layout
from paper_artifact import methods as _methods

__all__ = ["drawn_methods", "path_label", "draw_instance", "figure", "small_multiples"]


def drawn_methods() -> tuple[str, ...]:
    """The methods a trajectory panel draws, in legend order: the paper's (Sec. VI-I's
    order), then those run here only."""
    return FIG5_ORDER + _methods.names("extra")


def path_label(method: str, slots: float, horizon: int, distance: float | None = None,
               paper: float | None = None) -> str:
    """Legend text: the method, its mission length (the cap said as such), the paper's
    stated length if given and, if given, the distance flown (a method that hovers at the
    start has no visible path)."""
    lab = plots.method_label(method)
    lab += f": {slots:.0f} slots (cap)" if slots >= horizon else f": {slots:.0f} slots"
    if paper is not None:
        lab += f" (paper {paper:.0f})"
    if distance is not None:
        lab += f", flies {distance:.1f}"
    return lab + (" [not in the paper]" if method in _methods.names("extra") else "")


def _arrows(ax, path: np.ndarray, color, at=(0.2, 0.5, 0.8)):
    """Direction arrows at fractions of the path's arc length."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    if cum[-1] <= 0:
        return
    point = lambda s: np.array([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])])
    for f in at:
        s = f * cum[-1]
        ax.annotate("", xy=point(s), xytext=point(max(0.0, s - 0.03 * cum[-1])), zorder=4,
                    arrowprops=dict(arrowstyle="-|>", color=color, lw=0, mutation_scale=11))


def draw_instance(ax, trial: int, table: pd.DataFrame, artifacts: dict, scenarios, world, *,
                  methods=None, arrows: bool = True, demand_text: bool = True, scale: float = 40.0,
                  paper: dict | None = None):
    """Every ``methods`` path on layout ``trial``: users sized by demand, start and end
    marked, direction arrows; returns ``{method: completion slots}`` of what was drawn.
    ``paper``: the paper's stated length per method, named in each path's label.

    ``table``: the ``baselines_default`` rows; ``artifacts``: ``experiments.load_artifacts``
    of the same experiment; ``scenarios``: its layouts (row ``trial`` is the layout);
    ``methods``: None, ``drawn_methods()``."""
    methods = drawn_methods() if methods is None else methods
    piv = per_layout(table)
    drawn = [m for m in methods if m in piv.columns and (m, None) in artifacts]
    users, demand = scenarios.users[trial], scenarios.demand[trial]
    lengths, extras = {}, _methods.names("extra")
    for k, m in enumerate(drawn):       # the legend in the paper's order; L4V drawn on top (zorder)
        T = int(piv.at[trial, m])
        pos = artifacts[(m, None)]["trajectories"]["positions"][trial].numpy()
        extra = m in extras
        flown = float(np.linalg.norm(np.diff(pos[:T + 1], axis=0), axis=1).sum())
        plots.draw_mission(ax, users, demand, pos, T, world.area_size, color=plots.method_color(m),
                           label=path_label(m, T, world.horizon, flown, (paper or {}).get(m)), scale=scale,
                           users_too=k == 0,
                           ls="--" if extra else "-", lw=1.0 if extra else 1.5, zorder=4 if m == "l4v" else 2,
                           end_marker=plots.method_marker(m), end_ms=6.0 if scale >= 20 else 4.0)
        if arrows:
            _arrows(ax, pos[:T + 1], plots.method_color(m))
        lengths[m] = T
    start = scenarios.start[trial].numpy()
    ax.plot(*start, marker="s", ms=10 if scale >= 20 else 6, mfc="none", mec="black", mew=1.2, zorder=7, ls="none",
            label="start (each path ends at its method's marker)")
    if demand_text:
        for (x, y), d in zip(users.numpy(), demand.numpy()):
            ax.annotate(f"D={d:.1f}", (x, y), xytext=(5, 5), textcoords="offset points", fontsize=6, zorder=6)
    return lengths


def _units(ax, x: bool = True, y: bool = True):
    if x:
        ax.set_xlabel(f"x ({plots.DISTANCE})")
    if y:
        ax.set_ylabel(f"y ({plots.DISTANCE})")


def figure(trial: int, table: pd.DataFrame, artifacts: dict, scenarios, world, *, title: str | None = None,
           paper: dict | None = None):
    """One instance at the width of one column (Fig. 5), the legend under it: each path
    with its mission length and ``paper``'s, the paper's stated length per method."""
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(plots.COLUMN, 5.0), layout="constrained")
    draw_instance(ax, trial, table, artifacts, scenarios, world, paper=paper)
    _units(ax)
    ax.set_title(title or f"default layout {trial} (K = {world.num_users}, L = {world.area_size:g})", fontsize=7)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", fontsize=6, ncol=1, handlelength=2.0,
              title="mission length here (paper's stated length)" if paper else None, title_fontsize=6)
    return fig


def small_multiples(table: pd.DataFrame, artifacts: dict, scenarios, world, *, highlight=(), ncol: int = 5):
    """Companion: every layout of the table, one panel each (2 x 5 for the paper's 10) at
    the text width, titled with L4V's slots and the best paper comparator's;
    ``highlight``: trials to mark."""
    import matplotlib.pyplot as plt
    piv = per_layout(table)
    trials = list(piv.index)
    ncol = min(ncol, len(trials))
    nrow = -(-len(trials) // ncol)
    side = plots.TEXT / ncol
    fig, axes = plt.subplots(nrow, ncol, figsize=(plots.TEXT, side * nrow + 0.8), squeeze=False,
                             layout="constrained", sharex=True, sharey=True)
    others = [m for m in _methods.names("comparators") if m in piv.columns]
    for k, (ax, trial) in enumerate(zip(axes.flat, trials)):
        draw_instance(ax, trial, table, artifacts, scenarios, world, arrows=False, demand_text=False, scale=8.0)
        best = piv.loc[trial, others].idxmin()
        ax.set_title(f"#{trial}{' *' if trial in highlight else ''}: L4V {piv.at[trial, 'l4v']:.0f},\n"
                     f"best {plots.method_label(best)} {piv.at[trial, best]:.0f}", fontsize=6.5,
                     fontweight="bold" if trial in highlight else "normal")
        ax.tick_params(labelsize=6)
        _units(ax, x=k // ncol == nrow - 1, y=k % ncol == 0)
        ax.xaxis.label.set_size(6.5)
        ax.yaxis.label.set_size(6.5)
    for ax in list(axes.flat)[len(trials):]:
        ax.axis("off")
    extras = _methods.names("extra")
    handles = [plt.Line2D([], [], color=plots.method_color(m), ls="--" if m in extras else "-",
                          marker=plots.method_marker(m), ms=4,
                          label=plots.method_label(m) + (" (not in the paper)" if m in extras else ""))
               for m in drawn_methods() if m in piv.columns]
    handles.append(plt.Line2D([], [], marker="s", mfc="none", mec="black", ls="none", label="start (a path ends at its marker)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(5, len(handles)), fontsize=6.5)
    fig.suptitle("Companion to Fig. 5: every default layout (slots)", fontsize=7.5)
    return fig
