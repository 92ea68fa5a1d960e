"""Fig. 4 (the paper's ``fig-alloc``) and its companion, from the pairs and points of
``alloc_energy``: learned allocation against equal split (a, b) and the energy weight
gamma (c, d), in the paper's 2 x 2 layout at the text width, the paper's stated values
(A1, A2, E2, E3, read from the claims registry) marked as such."""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from paper_artifact.areas import plots
from paper_artifact.areas.fig_alloc_energy.claims import COUNTS, LINE, MEDIANS, REDUCTION
from paper_artifact.areas.fig_alloc_energy.alloc_energy import HORIZON, bootstrap_reduction
from paper_artifact.areas.fig_alloc_energy.experiments import C_V_CALIBRATED

__all__ = ["figure", "figure_extra"]

_IMPROVED, _REGRESSED = dict(color="tab:blue", ls="-"), dict(color="tab:red", ls="--")
_GAMMA_MARKERS = ("o", "s", "^", "D", "v", "P")


def _paper_of(claim):
    return claim.band.paper


def _reduction(a, b) -> float:
    return 100.0 * (1.0 - np.median(a) / np.median(b))


def _sweep(points: pd.DataFrame) -> pd.DataFrame:
    """The gamma sweep without its control arm."""
    return points[~points.control] if len(points) else points


def _paired(ax, p, col, labels=("equal", "learned"), top=None):
    """Every pair as a thin segment from arm b to arm a (blue and solid: a is lower; red
    and dashed: a is higher), the thick bar of each arm's median, per K side by side.
    ``top``: the sliver axis above a broken axis, drawn with the same segments."""
    for ax_ in (ax, top) if top is not None else (ax,):
        for j, (K, g) in enumerate(p.groupby("K")):
            x0, x1 = 2.5 * j, 2.5 * j + 1
            for _, r in g.iterrows():
                st = _REGRESSED if r[f"{col}_a"] > r[f"{col}_b"] else _IMPROVED
                ax_.plot([x0, x1], [r[f"{col}_b"], r[f"{col}_a"]], marker="o", ms=3, lw=0.8, alpha=0.8, **st)
            for x, arm in ((x0, "b"), (x1, "a")):
                ax_.plot([x - 0.3, x + 0.3], [g[f"{col}_{arm}"].median()] * 2, color="k", lw=2.6, solid_capstyle="butt",
                         zorder=5, label="median of the arm" if j == 0 and arm == "b" else None)
    ticks = [x for j in range(p.K.nunique()) for x in (2.5 * j, 2.5 * j + 1)]
    ax.set_xticks(ticks, [f"{lab}\nK = {K}" for K in sorted(p.K.unique()) for lab in labels])
    ax.set_xlim(-0.6, ticks[-1] + 0.6)
    ax.plot([], [], marker="o", ms=3, lw=0.8, label="one pair: learned lower", **_IMPROVED)
    ax.plot([], [], marker="o", ms=3, lw=0.8, label="one pair: learned higher", **_REGRESSED)


def _broken_completion(fig, cell, p, cap=HORIZON):
    """Panel (a): completion per pair on a broken axis, the data's range below and the
    cap above (a capped run is drawn there), the empty range between them omitted; the
    paper's stated reduction applied to each K's equal-split median as its mark."""
    sub = cell.subgridspec(2, 1, height_ratios=(1, 4.5), hspace=0.06)
    top, ax = fig.add_subplot(sub[0]), fig.add_subplot(sub[1])
    _paired(ax, p, "completion_slots", top=top)
    paper = _paper_of(REDUCTION)
    implied = [g.completion_slots_b.median() * (1 - paper[f"K={K}"] / 100) for K, g in p.groupby("K")]
    y = p[["completion_slots_a", "completion_slots_b"]].to_numpy(float)
    below = np.concatenate([y[y < 0.9 * cap], [v for v in implied if v < 0.9 * cap]])
    ax.set_ylim(0.85 * below.min(), 1.12 * below.max()) if len(below) else ax.set_ylim(0, cap * 0.8)
    top.set_ylim(cap - 60, cap + 25)
    top.axhline(cap, color="0.4", ls=":", lw=0.9)
    learned, equal = int((p.completion_slots_a >= cap).sum()), int((p.completion_slots_b >= cap).sum())
    paper_capped = sum(v for k, v in _paper_of(COUNTS).items() if k.startswith("learned capped"))
    top.text(0.5, 0.3, f"{cap}-slot cap: {learned} learned, {equal} equal run(s) here; paper: {paper_capped} learned",
             ha="center",
             va="center", transform=top.transAxes, fontsize=6, color="0.3")
    top.set_yticks([cap])
    top.tick_params(axis="x", bottom=False, labelbottom=False)
    top.spines["bottom"].set_visible(False)
    ax.spines["top"].set_visible(False)
    for a, yy in ((top, 0), (ax, 1)):   # the break marks
        a.plot([0, 0.02, None, 0.98, 1], [yy - 0.03, yy + 0.03, None, yy - 0.03, yy + 0.03], transform=a.transAxes,
               color="k", lw=0.8, clip_on=False)
    ticks = []
    for j, (K, g) in enumerate(p.groupby("K")):
        eq = g.completion_slots_b.median()
        plots.paper_mark(ax, 2.5 * j + 1.45, eq * (1 - paper[f"K={K}"] / 100),
                         label="paper's stated reduction (A1) from the equal median" if j == 0 else None)
        here = _reduction(g.completion_slots_a, g.completion_slots_b)
        ticks += [f"equal\nK = {K}", f"learned\nK = {K}\n{0.0 - here:+.0f} % (paper {-paper[f'K={K}']:+.0f} %)"]
    ax.set_xticks(ax.get_xticks(), ticks)
    ax.set_ylabel("completion time (slots)")
    top.set_title("(a) completion time, learned vs equal")
    return top, ax


def figure(alloc_pairs: pd.DataFrame, points: pd.DataFrame):
    """The paper's four panels, 2 x 2 at the text width: (a) completion and (b) flight
    energy per pair, learned vs equal, thin segments per pair and thick median bars, (a) on
    a broken axis that keeps the cap; (c) energy vs completion over every (instance, gamma),
    the per-gamma medians and IQRs and the line fit; (d) the paired % change against
    gamma = 0 (median, IQR band).  The paper's stated values are marked with a black x."""
    import matplotlib.pyplot as plt
    fig = plt.figure(figsize=(plots.TEXT, 5.6), layout="constrained")
    gs = fig.add_gridspec(2, 2)
    axes = []
    if len(alloc_pairs):
        axes += _broken_completion(fig, gs[0, 0], alloc_pairs)
    else:
        axes.append(fig.add_subplot(gs[0, 0]))
        axes[-1].set_title("(a) completion time, learned vs equal: no pairs")
    ax = fig.add_subplot(gs[0, 1])
    axes.append(ax)
    if len(alloc_pairs):
        _paired(ax, alloc_pairs, "energy")
    ax.set_ylabel(f"total flight energy ({plots.ENERGY})")
    ax.set_title("(b) flight energy, the same pairs")
    p = _sweep(points)
    e2 = _paper_of(MEDIANS)
    ax = fig.add_subplot(gs[1, 0])
    axes.append(ax)
    if len(p):
        for k, (g, q) in enumerate(p.groupby("gamma")):
            col = f"C{k}"
            ax.scatter(q.completion_slots, q.energy, s=10, alpha=0.6, color=col, marker=_GAMMA_MARKERS[k % 6], lw=0,
                       label=f"γ = {g:g}")
            (s25, s50, s75), (e25, e50, e75) = (np.percentile(q[c], [25, 50, 75]) for c in ("completion_slots", "energy"))
            ax.errorbar(s50, e50, xerr=[[s50 - s25], [s75 - s50]], yerr=[[e50 - e25], [e75 - e50]], color=col,
                        marker=_GAMMA_MARKERS[k % 6], ms=4, mec="k", mew=0.6, lw=1.2, capsize=0, zorder=4)
        ax.errorbar([], [], xerr=[], yerr=[], color="0.3", marker="o", ms=4, mec="k", mew=0.6, lw=1.2,
                    label="median, IQR per γ")
        if len(p) >= 3 and p.completion_slots.nunique() >= 2:
            fit = stats.linregress(p.completion_slots.astype(float), p.energy)
            x = np.linspace(p.completion_slots.min(), p.completion_slots.max(), 10)
            ax.plot(x, fit.intercept + fit.slope * x, color="k", lw=0.8,
                    label=f"fit {fit.slope:.2f} J/slot, R² = {fit.rvalue ** 2:.4f} (paper {_paper_of(LINE):.3f})")
        plots.paper_mark(ax, [e2["slots gamma=0"], e2["slots gamma=1e-4"]], [e2["energy gamma=0"], e2["energy gamma=1e-4"]],
                         label="paper's stated medians, γ = 0 and 1e-4 (E2)")
        h, lab = ax.get_legend_handles_labels()
        n = p.gamma.nunique()     # the gammas in two columns at the top left, the rest below right
        ax.add_artist(ax.legend(h[:n], lab[:n], fontsize=6, loc="upper left", ncol=2, handletextpad=0.2,
                                columnspacing=0.6))
        ax.legend(h[n:], lab[n:], fontsize=6, loc="lower right", handletextpad=0.3, borderaxespad=0.3)
    ax.set_xlabel("completion time (slots)")
    ax.set_ylabel(f"total flight energy ({plots.ENERGY})")
    ax.set_title("(c) energy against time over the γ sweep")
    ax = fig.add_subplot(gs[1, 1])
    axes.append(ax)
    if len(p):
        s = p[p.gamma > 0].groupby("gamma")[["slots change %", "energy change %"]]
        med, lo, hi = s.median(), s.quantile(0.25), s.quantile(0.75)
        x = np.arange(len(med))
        for col, c, mk, off in (("slots change %", "tab:blue", "o", -0.06), ("energy change %", "tab:orange", "s", 0.06)):
            ax.fill_between(x + off, lo[col], hi[col], color=c, alpha=0.18, lw=0)
            ax.plot(x + off, med[col], marker=mk, color=c, ms=3.5, label=f"{col.replace(' change %', '')}: median, IQR")
        g4 = list(med.index).index(1e-4) if 1e-4 in med.index else None
        if g4 is not None:
            plots.paper_mark(ax, [g4 - 0.06, g4 + 0.06],
                             [100 * (e2["slots gamma=1e-4"] / e2["slots gamma=0"] - 1),
                              100 * (e2["energy gamma=1e-4"] / e2["energy gamma=0"] - 1)],
                             label="paper's stated medians at 1e-4 against γ = 0 (E2)")
        ax.set_xticks(x, [f"{g:g}" for g in med.index])
        ax.axhline(0, color="0.5", lw=0.8)
        ax.legend(fontsize=6, loc="center", handletextpad=0.3)
    ax.set_xlabel("energy weight γ")
    ax.set_ylabel("paired change against γ = 0 (%)\n(lower is better)")
    ax.set_title("(d) paired change from γ = 0")
    fig.legend(*axes[1].get_legend_handles_labels(), loc="outside lower center", ncol=4, fontsize=6.5)
    return fig


def figure_extra(power_pairs: pd.DataFrame, heuristic_pairs: pd.DataFrame, calibrated: pd.DataFrame):
    """Companion (beyond the paper): (i) the 25-layout contrast's paired changes per K
    with the bootstrap interval of the median reduction; (ii) learned vs the one-line
    heuristic; (iii) the calibrated-speed sweep: energy at c_v vs completion per gamma."""
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(plots.TEXT, 2.9), layout="constrained")
    ax = axes[0]
    if len(power_pairs):
        for j, (K, g) in enumerate(power_pairs.groupby("K")):
            ax.scatter(np.full(len(g), j) + np.linspace(-0.2, 0.2, len(g)), g.change_pct, s=8, alpha=0.7, lw=0,
                       label="one pair" if j == 0 else None)
        b = bootstrap_reduction(power_pairs)
        for j, r in b.reset_index(drop=True).iterrows():
            ax.errorbar(j + 0.35, -r["reduction %"], yerr=[[r["95 % high"] - r["reduction %"]],
                                                           [r["reduction %"] - r["95 % low"]]],
                        fmt="D", color="k", capsize=3, ms=3.5, label="-reduction, 95 % CI" if j == 0 else None)
        ax.set_xticks(range(len(b)), [f"K = {k}\n({n} pairs)" for k, n in zip(b.K, b.pairs)])
        ax.axhline(0, color="0.5", lw=0.8)
        ax.legend(fontsize=6, loc="upper right")
    ax.set_ylabel("learned vs equal, paired change (%)")
    ax.set_title("(i) 25 layouts per K")
    ax = axes[1]
    if len(heuristic_pairs):
        _paired(ax, heuristic_pairs, "completion_slots", labels=("rule", "learned"))
        ax.axhline(HORIZON, color="0.5", ls=":", lw=0.9)
        ax.set_yscale("log")
        plots.plain_log_axis(ax.yaxis)
        ax.set_ylim(top=HORIZON * 1.3)
    ax.set_ylabel("completion time (slots)")
    ax.set_title("(ii) learned vs a ∝ R·1[d > 0]")
    ax = axes[2]
    if len(calibrated):
        for k, (g, q) in enumerate(calibrated.groupby("gamma")):
            ax.scatter(q.completion_slots, q.energy_calibrated, label=f"γ = {g:g}", s=12, marker=_GAMMA_MARKERS[k % 6])
        ax.legend(fontsize=6)
    ax.set_xlabel("completion time (slots)")
    ax.set_ylabel(f"energy at c_v = {C_V_CALIBRATED:g} ({plots.ENERGY})")
    ax.set_title(f"(iii) v_max = {0.2 * C_V_CALIBRATED:g} m/s")
    fig.suptitle("Companion to Fig. 4 (not in the paper)", fontsize=8)
    return fig
