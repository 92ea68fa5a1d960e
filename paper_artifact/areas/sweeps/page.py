"""What the broad-sweep notebook shows (the template ``notebooks/sweeps.ipynb``, rendered as
the pages ``fig_area_noise`` and ``fig_density_gain``): the figure and its tables, kept here
so the notebook stays thin.

The figure is the paper's: one row per sweep, collection rate and completion time, panels
(a)-(d) in the paper's order, the released results overlaid.  Its companion
(``figure_claims``) sets L4V's reduction against the strongest paper comparator beside the
paper's claim, with the claimed value and the pre-registered band taken from the claims
registry (never retyped), so agreement or disagreement is visible at a glance.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from paper_artifact.runs import experiments as ex
from paper_artifact import methods as _methods
from paper_artifact.areas import notebook, plots
from paper_artifact.areas.sweeps import results as sweeps
from paper_artifact.areas.sweeps.claims import REDUCTION as REDUCTION_CLAIM
from paper_artifact.claims.bands import AllWithin, Points
from paper_artifact.claims.registry import verdict as judged

__all__ = ["REDUCTION_CLAIM", "AXIS_LABELS", "plot_sweep", "plot_agreement", "figure", "figure_claims", "show_medians", "show_reductions", "show_extra",
           "show_title"]

# REDUCTION_CLAIM: the claim about L4V's reduction against the strongest comparator, per sweep
# (its band is a Points or an AllWithin).


# Axis labels in plain text (a TeX superscript prints under 6 pt), with the world's units.
AXIS_LABELS = {"area_size": f"service-area side L ({plots.DISTANCE})", "sigma2": "noise power σ²",
               "num_users": "users K", "eta": "unit-distance gain η"}
# Panel titles in the paper's words (Figs. 2 and 3: "Area: collection rate." ...).
PANEL_WORDS = {"area_size": "area", "sigma2": "noise", "num_users": "density", "eta": "gain"}


def plot_sweep(ax_rate, ax_time, summary: pd.DataFrame, param: str, released: pd.DataFrame | None = None,
               methods=None, cap: int | None = None):
    """Two panels of one sweep: average collection rate and completion time (log axis),
    medians with inter-quartile bands (each method its colour and marker), the certified
    lower bound as its own band, the ``cap`` (the horizon: a failed mission counts as
    ``cap`` slots) as a line, and the released medians as the method's marker, hollow."""
    top, extra = cap or 0, _methods.names("extra")
    for m in [m for m in (methods or _methods.names()) if m in set(summary.method)]:
        d = summary[summary.method == m].sort_values("value")
        st = plots.method_style(m)
        ls = "--" if m in extra else "-"
        for ax, k in ((ax_rate, "rate"), (ax_time, "completion")):
            ax.plot(d.value, d[f"{k}_median"], ls=ls, ms=3.5, **st)
            ax.fill_between(d.value, d[f"{k}_q25"], d[f"{k}_q75"], color=st["color"], alpha=0.12, lw=0)
        if released is not None:
            p = released[(released.method == m) & (released.param == param)].sort_values("value")
            if len(p):
                ax_rate.plot(p.value, p.rate_median, **plots.released_style(m))
                ax_time.plot(p.value, p.completion_median, **plots.released_style(m))
                top = max(top, float(p.completion_median.max()))
    lb = summary.drop_duplicates("value").sort_values("value")
    ax_time.fill_between(lb.value, lb.lower_bound_q25, lb.lower_bound_q75, color="0.2", alpha=0.18, lw=0,
                         label="certified lower bound (IQR)")
    ax_time.plot(lb.value, lb.lower_bound_median, ":", color="0.2", lw=1)
    if cap is not None:
        ax_time.axhline(cap, color="0.35", ls=(0, (5, 2)), lw=0.8, label=f"{cap}-slot cap")
    if released is not None:
        ax_time.plot([], [], marker="o", mfc="none", mec="0.3", ls="none", ms=4.5, mew=0.9,
                     label="released results (median; hollow: the method's marker)")
    ax_time.set_yscale("log")
    if top:
        ax_time.set_ylim(top=top * 1.3)   # the cap line and every released marker inside the frame
    plots.plain_log_axis(ax_time.yaxis)
    for ax in (ax_rate, ax_time):
        ax.set_xlabel(AXIS_LABELS.get(param, param))
        ax.set_xticks(sorted(summary.value.unique()))
    ax_rate.set_ylabel("average collection rate")
    ax_time.set_ylabel("completion time (slots)")


def plot_agreement(ax, name: str, table: pd.DataFrame) -> str:
    """L4V's reduction against the strongest paper comparator per setting (the comparator
    named above each point), the paper's claimed value(s) and the pre-registered band of
    the sweep's reduction claim.  Returns the claim's verdict on ``table``."""
    claim = REDUCTION_CLAIM[name]
    band = claim.band
    s = sweeps.summarize(table)
    red = sweeps.reduction(s)
    values = np.asarray(ex.get_experiment(name).values, dtype=float)
    width = 0.4 * float(np.min(np.diff(values))) if len(values) > 1 else 1.0
    if isinstance(band, Points):
        for i, (k, p) in enumerate(band.paper.items()):
            x = float(k)
            ax.bar(x, 2 * band.pp, bottom=p - band.pp, width=width, color="0.55", alpha=0.3, lw=0,
                   label="pre-registered band" if i == 0 else None)
            ax.plot([x - width / 2, x + width / 2], [p, p], color="k", lw=1.4,
                    label="paper's claimed value" if i == 0 else None)
    elif isinstance(band, AllWithin):
        ax.axhspan(band.lo - band.pp, band.hi + band.pp, color="0.55", alpha=0.3, lw=0, label="pre-registered band")
        ax.axhspan(band.lo, band.hi, facecolor="none", edgecolor="k", lw=1.0, hatch="////", alpha=0.6,
                   label="paper's claimed range")
    else:
        raise ValueError(f"claim {claim.id} has a {type(band).__name__} band; the agreement panel needs "
                         "Points or AllWithin")
    ax.axhline(0, color="0.3", lw=0.6)
    st = plots.method_style("l4v")
    st["label"] = "L4V vs strongest paper comparator"
    ax.plot(red.value, red.reduction_pct, **st)
    for v, r, who in zip(red.value, red.reduction_pct, red.strongest):
        ax.annotate(plots.method_label(who), (v, r), textcoords="offset points", xytext=(0, 4),
                    ha="center", fontsize=6, color="0.25")
    measured = sweeps.measure_claims(name, table, ex.get_experiment(name).values)["reduction"]
    verdict = judged(claim, measured)
    ax.set_xticks(values)
    ax.set_xlabel(AXIS_LABELS[sweeps.SWEEP_PARAM[name]])
    ax.set_ylabel("L4V reduction (%)")
    return verdict


def _cap(name: str, profile: str) -> int:
    return ex.shards(ex.get_experiment(name), profile)[0].world.horizon


def figure(results: dict, released: pd.DataFrame | None, profile: str):
    """The paper's figure: per sweep, collection rate and completion time, panels (a, b)
    for the first sweep and (c, d) for the second, as in the paper.  Drawn at the IEEE
    text width; one legend under the panels.  Returns the matplotlib figure."""
    import matplotlib.pyplot as plt
    rows = len(results)
    fig, axes = plt.subplots(rows, 2, figsize=(plots.TEXT, 2.15 * rows + 0.2), squeeze=False)
    letters = iter("abcdefghijkl")
    for (name, (table, _)), (ax_r, ax_t) in zip(results.items(), axes):
        what = PANEL_WORDS[sweeps.SWEEP_PARAM[name]]
        ax_r.set_title(f"({next(letters)}) {what}: collection rate")
        ax_t.set_title(f"({next(letters)}) {what}: completion time")
        if len(table):
            plot_sweep(ax_r, ax_t, sweeps.summarize(table), sweeps.SWEEP_PARAM[name], released, cap=_cap(name, profile))
    fig.tight_layout(h_pad=0.8, w_pad=1.0)
    plots.figure_legend(fig, axes.flat, ncol=4)
    return fig


def figure_claims(results: dict, profile: str):
    """Companion (not a panel of the paper): per sweep, L4V's reduction against the
    strongest paper comparator beside the paper's claimed value and the pre-registered
    band, the claim's verdict in the title."""
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(results), figsize=(plots.TEXT, 2.5), squeeze=False)
    for (name, (table, _)), ax in zip(results.items(), axes[0]):
        cid = REDUCTION_CLAIM[name].id
        if not len(table):
            ax.set_title(f"claim {cid}: no data")
            continue
        verdict = plot_agreement(ax, name, table)
        ax.set_title(f"claim {cid}: {verdict}")
    fig.suptitle("Companion: the sweeps' reduction claims against their bands", fontsize=8)
    fig.tight_layout(w_pad=1.0)
    plots.figure_legend(fig, axes.flat, ncol=3)
    return fig


def _symbol(name: str) -> str:
    return notebook.WORDS[sweeps.SWEEP_PARAM[name]]


def show_medians(results: dict) -> None:
    """Per sweep: median [IQR] completion time and average collection rate per method."""
    for name, (table, _) in results.items():
        if not len(table):
            continue
        for metric, what in (("completion", "completion time (slots)"), ("rate", "average collection rate")):
            t = sweeps.median_table(table, metric)
            t.index = t.index.map(plots.method_label)
            t.columns = [f"{_symbol(name)} = {v:g}" for v in t.columns]
            notebook.table(t.rename_axis("method"), index=True,
                           caption=f"{notebook.WORDS[name]}: {what}, median [IQR]")


def show_reductions(results: dict) -> None:
    """Per sweep and setting: the strongest paper comparator and L4V's reduction against it."""
    for name, (table, _) in results.items():
        if not len(table):
            continue
        notebook.table(sweeps.reduction(sweeps.summarize(table)),
                       formats={"reduction_pct": "{:+.1f} %"},
                       labels={"value": _symbol(name), "strongest": "strongest comparator",
                               "strongest_median": "its median (slots)", "l4v_median": "L4V median (slots)",
                               "reduction_pct": "L4V reduction"},
                       caption=notebook.WORDS[name])


def show_extra(extra: pd.DataFrame) -> None:
    """L4V against TSP and SCA per sweep and setting (negative: L4V slower)."""
    if not len(extra):
        return
    for name, part in extra.groupby("sweep", sort=False):
        notebook.table(part.drop(columns="sweep"),
                       formats={"l4v_reduction_pct": "{:+.1f} %"},
                       labels={"value": _symbol(name), "median": "its median (slots)",
                               "l4v_median": "L4V median (slots)", "l4v_reduction_pct": "L4V reduction",
                               "l4v_lower": "L4V faster"},
                       caption=notebook.WORDS[name])


def show_title(title: str, names) -> None:
    """The page's heading: what it shows and its sweeps' values (the template is rendered
    once per figure, so its own first cell cannot say which)."""
    from IPython.display import Markdown, display
    values = "; ".join(f"{notebook.WORDS[name]}: {', '.join(f'{v:g}' for v in ex.get_experiment(name).values)}"
                       for name in names)
    display(Markdown(f"## Broad sweeps: {title}\n\n{values}"))

