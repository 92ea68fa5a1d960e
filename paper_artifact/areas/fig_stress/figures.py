"""Fig. 6 (the paper's ``fig-stress``, panels a-f in one figure) and its companions, from
the rows and summaries of ``stress`` and ``structural``.

Every panel keeps the paper's marks: a thin mark per rollout, a thick bar at each
condition's median and a thick IQR bar beside it, the success rate (the safe-completion
rate in (d)) over each condition with the paper's, and the paper's stated medians as a black x (read from ``stress.PAPER`` and
the claims registry).  What the artifact adds (more arms, 25 seeds, planners, paths) is
in the companions, never under the paper's panel letters.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from paper_artifact.areas.fig_stress.claims import FLEET, NOFLY, PANEL_CLAIM, ZEROSHOT
from paper_artifact.areas import plots
from paper_artifact.areas.plots import method_color, method_label, method_marker, plain_log_axis
from paper_artifact.areas.fig_stress.stress import (HORIZON, PAPER, PAPER_CONDITIONS, beta_panel, panel,
                                                    seed_intervals)
from paper_artifact.areas.fig_stress.structural import NOMINAL_AREA, fleet_summary, nofly_summary

__all__ = ["figure", "figure_structural", "figure_paths", "figure_extra", "TV_NOTE"]

# Why panel (f)'s two turn-variation scales differ: the paper does not define its measure.
TV_NOTE = ("turn variation, ours: mean of 1 - cos Δθ per slot;\n"
           "the paper's is {ratio:.0f}x smaller, its definition unstated: compare trends")
_ROLLOUT = {"s": 5, "alpha": 0.5, "color": "tab:blue", "lw": 0}
_COLLIDED = {"marker": "s", "s": 14, "facecolors": "none", "edgecolors": "tab:red", "lw": 0.8}


def _strip(ax, groups, *, paper_median=None, success=None, paper_success=None, marks=None):
    """``groups``: ``[(label, completions, mask of marked rollouts or None)]``.  Thin marks per
    rollout (marked ones as ``_COLLIDED``), the thick median bar over them, the IQR as a thick
    bar beside it, the paper's median (``paper_median[label]``) left of it, and over the panel
    ``success[label]`` % with ``paper_success[label]``.  Log completion axis with the cap."""
    rng = np.random.default_rng(0)
    for x, (label, y, mark) in enumerate(groups):
        y = np.asarray(y, float)
        jit = x + rng.uniform(-0.2, 0.2, len(y))
        ax.scatter(jit, y, label="one rollout" if x == 0 else None, **_ROLLOUT)
        if mark is not None and np.any(mark):
            ax.scatter(jit[mark], y[mark], label=marks, **_COLLIDED)
            marks = None                                   # one legend entry
        if len(y):
            q25, med, q75 = np.percentile(y, [25, 50, 75])
            ax.plot([x - 0.24, x + 0.24], [med, med], color="k", lw=2.4, solid_capstyle="butt", zorder=5,
                    label="median" if x == 0 else None)
            ax.plot([x + 0.32] * 2, [q25, q75], color="0.35", lw=3.0, solid_capstyle="butt", zorder=5,
                    label="IQR" if x == 0 else None)
        if paper_median and label in paper_median:
            plots.paper_mark(ax, x - 0.34, paper_median[label], label=plots.PAPER_LABEL if x == 0 else None)
        if success is not None and label in success:
            text = f"{success[label]:.0f} %"
            if paper_success and label in paper_success:
                text += f"\npaper {paper_success[label]:.0f} %"
            ax.text(x, 1.02, text, transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=6)
    ax.axhline(HORIZON, color="0.45", ls=":", lw=0.9, label=f"{HORIZON}-slot cap")
    ax.set_yscale("log")
    ax.set_ylim(top=HORIZON * 1.25)
    plain_log_axis(ax.yaxis)
    ax.set_xlim(-0.7, len(groups) - 0.3)
    ax.set_xticks(range(len(groups)), [g[0] for g in groups])
    ax.set_ylabel("completion time (slots)")


def _conditions(ax, table: pd.DataFrame, key: str, title: str):
    s = panel(table, PAPER_CONDITIONS[key]) if len(table) else pd.DataFrame()
    if len(s):
        groups = [(c, table[table.arm == c].completion_slots, None) for c in s.condition]
        _strip(ax, groups, paper_median=PAPER[key]["median"], success=dict(zip(s.condition, s["success %"])),
               paper_success=PAPER[key]["success %"])
        ax.set_xticks(range(len(s)), [c.replace(" ", "\n", 1) for c in s.condition])
    ax.set_title(f"{title}: success", pad=18)


def _fleet(ax, fleet: pd.DataFrame):
    band = FLEET.band
    rows = fleet[(fleet.L == NOMINAL_AREA) & fleet.label.isin(["M=1", "M=2"])] if len(fleet) else fleet
    if len(rows):
        names = {"M=1": "one AAV", "M=2": "two AAVs"}
        key = {"M=1": "one", "M=2": "two"}
        s = fleet_summary(rows).set_index("arm")
        groups = [(names[a], rows[rows.label == a].completion_slots, None) for a in ("M=1", "M=2") if a in s.index]
        _strip(ax, groups, paper_median={names[a]: band.medians[f"median {key[a]}"] for a in key},
               success={names[a]: s.at[a, "success %"] for a in s.index},
               paper_success={names[a]: band.rates[f"success {key[a]}"] for a in key})
    ax.set_title(f"(c) one vs two AAVs, one radio budget (L = {NOMINAL_AREA:g}): success", pad=18)


def _nofly(ax, nofly: pd.DataFrame):
    band = NOFLY.band
    rows = nofly[nofly.arm.isin(["unaware", "aware"])] if len(nofly) else nofly
    if len(rows):
        s = nofly_summary(rows).set_index("arm")
        groups = [(a, g.completion_slots, g.collided.astype(bool).to_numpy()) for a, g in rows.groupby("arm", sort=False)]
        _strip(ax, groups, paper_median={a: band.medians[f"median {a}"] for a in s.index},
               success={a: s.at[a, "safe completion %"] for a in s.index},
               paper_success={a: band.rates[f"safe {a}"] for a in s.index},
               marks="collided (recorded at 500)")
    ax.set_title("(d) circular no-fly region: safe completion", pad=18)


def _zeroshot(ax, zs_rows: pd.DataFrame):
    band = ZEROSHOT.band
    z = zs_rows[zs_rows.label == "zero-shot"] if len(zs_rows) else zs_rows
    if len(z):
        label = f"frozen policy,\n{z.scenario.nunique()} held-out layouts"
        _strip(ax, [(label, z.completion_slots, None)], paper_median={label: band.medians["median"]},
               success={label: 100.0 * float(z.success.astype(bool).mean())},
               paper_success={label: band.rates["complete %"]})
        ax.set_xlim(-1.0, 1.0)
    ax.set_title("(e) zero-shot on held-out layouts: completed", pad=18)


def _beta(ax, beta: pd.DataFrame):
    s = beta_panel(beta) if len(beta) else pd.DataFrame()
    if len(s):
        groups = [(f"{b:g}", beta[beta.arm == c].completion_slots, None) for b, c in zip(s.beta, s.condition)]
        med = {f"{b:g}": PAPER["beta"]["median"][c] for b, c in zip(s.beta, s.condition)}
        _strip(ax, groups, paper_median=med, success=dict(zip(med, s["success %"])),
               paper_success={f"{b:g}": PAPER["beta"]["success %"][c] for b, c in zip(s.beta, s.condition)})
        tw = ax.twinx()
        x = np.arange(len(s))
        tw.plot(x, s["turn variation x1e-3"], color="tab:orange", marker="D", ms=3.5, lw=1.0,
                label="median turn variation, ours")
        tw.plot(x, [PAPER["beta"]["turn variation x1e-3"][c] for c in s.condition], color="tab:orange", marker="x",
                ms=5, mew=1.4, ls=":", lw=0.8, label="paper's stated turn variation")
        tw.set_yscale("log")
        tw.set_ylim(0.3, 300)
        plain_log_axis(tw.yaxis)
        tw.set_ylabel("turn variation (x1e-3)", color="tab:orange")
        tw.grid(False)
        paper_tv = np.array([PAPER["beta"]["turn variation x1e-3"][c] for c in s.condition])
        ratio = float(np.median(s["turn variation x1e-3"].to_numpy() / paper_tv))
        tw.text(0.02, 0.87, TV_NOTE.format(ratio=ratio), transform=tw.transAxes, fontsize=6, color="tab:orange", va="top")
    ax.set_xlabel("heading-smoothness weight β")
    ax.set_title("(f) heading-smoothness sensitivity: success", pad=18)
    return tw if len(s) else None


def figure(deploy: pd.DataFrame, beta: pd.DataFrame, fleet: pd.DataFrame, nofly: pd.DataFrame,
           zs_rows: pd.DataFrame):
    """The paper's six panels, 3 x 2 at the text width: (a) channel mismatch, (b) partial
    observations, (c) one vs two AAVs, (d) the no-fly region, (e) the zero-shot policy,
    (f) the smoothness weight with the turn variation.  ``fleet``: ``structural.fleet_rows``;
    ``zs_rows``: ``structural.zeroshot_rows``."""
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 2, figsize=(plots.TEXT, 8.0), layout="constrained")
    a = axes.flat
    _conditions(a[0], deploy, "mismatch", "(a) channel-generator mismatch")
    _conditions(a[1], deploy, "observation", "(b) partial observations")
    _fleet(a[2], fleet)
    _nofly(a[3], nofly)
    _zeroshot(a[4], zs_rows)
    tw = _beta(a[5], beta)
    fig.legend(*_unique(list(a) + ([tw] if tw is not None else [])), loc="outside lower center", ncol=4, fontsize=6.5)
    return fig


def _companion_strip(ax, groups, marks=None):
    _strip(ax, [(lab, y, m) for lab, y, m in groups], marks=marks)
    ax.tick_params(axis="x", labelrotation=30)
    for t in ax.get_xticklabels():
        t.set_ha("right")


def figure_structural(fleet: pd.DataFrame, nofly: pd.DataFrame, zs_rows: pd.DataFrame):
    """Companion to Fig. 6 (c)-(e): every arm the artifact runs, success over each panel:
    (i) one and two AAVs at L = 10 and 20 and the separation-weight sensitivity, (ii) the
    no-fly arms with the linear hinge, (iii) the zero-shot policy against its fine-tuned
    variants, the per-layout methods and the certified bound."""
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(plots.TEXT, 3.3), layout="constrained", width_ratios=(6, 3, 8))
    ax = axes[0]
    if len(fleet):
        _companion_strip(ax, [(f"{lab}, L={L:g}", g.completion_slots, None) for (L, lab), g in fleet.groupby(["L", "label"])])
        s = fleet_summary(fleet)
        for x, (_, r) in enumerate(s.iterrows()):
            ax.text(x, 1.02, f"{r['success %']:.0f} %", transform=ax.get_xaxis_transform(), ha="center", fontsize=6)
    ax.set_title("(i) one vs two AAVs (success %)", pad=12)
    ax = axes[1]
    if len(nofly):
        _companion_strip(ax, [(arm, g.completion_slots, g.collided.astype(bool).to_numpy())
                              for arm, g in nofly.groupby("arm", sort=False)], marks="collided (recorded at 500)")
        for x, (_, r) in enumerate(nofly_summary(nofly).iterrows()):
            ax.text(x, 1.02, f"{r['safe completion %']:.0f} %", transform=ax.get_xaxis_transform(), ha="center",
                    fontsize=6)
    ax.set_title("(ii) no-fly (safe %)", pad=12)
    ax = axes[2]
    if len(zs_rows):
        _companion_strip(ax, [(lab, g.completion_slots, None) for lab, g in zs_rows.groupby("label", sort=False)])
    ax.set_title("(iii) zero-shot and references", pad=12)
    fig.suptitle("Companion to Fig. 6 (c)-(e): every arm (not in the paper)", fontsize=8)
    fig.legend(*_unique(axes), loc="outside lower center", ncol=5, fontsize=6.5)
    return fig


def _unique(axes):
    handles = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    return list(handles.values()), list(handles)


def figure_paths(profile: str, trial: int = 0, rollout: int = 0):
    """Companion to Fig. 6 (c, d): one layout's executed paths, (i) one AAV and two,
    (ii) unaware and aware around the disc."""
    import matplotlib.pyplot as plt
    from paper_artifact.runs import experiments as ex
    from paper_artifact.world.obstacle import sample_scenarios as nofly_layouts
    from paper_artifact.world.model import WorldConfig, sample_scenarios
    fig, axes = plt.subplots(1, 2, figsize=(plots.TEXT, 3.4), layout="constrained")
    world = WorldConfig()

    def pos(exp, key):
        art = ex.load_artifacts(exp, profile).get(key)
        if art is None:
            return None
        p = art["trajectories"]["positions"][trial, rollout]   # every panel has several draws: [B, R, T+1, (M,) 2]
        return p if p.dim() == 3 else p.unsqueeze(1)           # [T+1, M, 2]

    ax = axes[0]
    s = sample_scenarios(world, trial + 1, 0)
    ax.scatter(*s.users[trial].T, marker="s", color="k", s=14, label="users")
    for arm, style in (("M=1", "-"), ("M=2", "--")):
        p = pos("fleet", ("l4v_fleet", NOMINAL_AREA, arm))
        if p is not None:
            for j in range(p.shape[1]):
                ax.plot(p[:, j, 0], p[:, j, 1], style, lw=1.2, label=f"{arm}: AAV {j + 1}")
    ax.set_title(f"(i) one vs two AAVs: layout {trial}, draw {rollout}")
    ax = axes[1]
    o = nofly_layouts(world, trial + 1, 0)
    ax.add_patch(plt.Circle(o.centre[trial].tolist(), float(o.radius[trial]), color="tab:red", alpha=0.25,
                            label="no-fly disc"))
    ax.scatter(*o.users[trial].T, marker="s", color="k", s=14, label="users")
    for arm, style in (("unaware", "-"), ("aware", "--")):
        p = pos("nofly", ("l4v_nofly", None, arm))
        if p is not None:
            ax.plot(p[:, 0, 0], p[:, 0, 1], style, lw=1.2, label=arm)
    ax.set_title(f"(ii) no-fly layout {trial}, draw {rollout}")
    for ax in axes:
        ax.scatter([0], [0], marker="*", s=50, color="k", label="start", zorder=6)
        ax.set_aspect("equal")
        ax.set_xlabel(f"x ({plots.DISTANCE})")
        ax.set_ylabel(f"y ({plots.DISTANCE})")
        ax.legend(fontsize=6, loc="best")
    fig.suptitle("Companion to Fig. 6 (c, d): executed paths (not in the paper)", fontsize=8)
    return fig


def figure_extra(deploy25: pd.DataFrame, planners: pd.DataFrame):
    """Companion to Fig. 6 (a, b): (i) success % per condition with 95 % intervals that
    resample seeds (25 seeds x 5 rollouts), the paper's rates marked; (ii) L4V, MPC and
    TSP under the mismatched channels: median completion and success (on the bars)."""
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(plots.TEXT, 3.0), layout="constrained", width_ratios=(3, 2))
    ax = axes[0]
    arms = PAPER_CONDITIONS["mismatch"] + PAPER_CONDITIONS["observation"][1:] + ("AAV-position bias",)
    iv = seed_intervals(deploy25, arms)
    if len(iv):
        x = np.arange(len(iv))
        ax.errorbar(x, iv["success %"], yerr=[iv["success %"] - iv["success 95 % low"],
                                               iv["success 95 % high"] - iv["success %"]],
                    fmt="o", capsize=3, ms=3.5, color="tab:blue", label=f"measured, {iv.seeds.iloc[0]} seeds")
        for k, (key, marker) in enumerate((("mismatch", "x"), ("observation", "+"), ("beta", "1"))):
            rate = {**PAPER[key]["success %"], **({"nominal": PAPER["beta"]["success %"]["beta=0.01"]}
                                                  if key == "beta" else {})}
            ax.plot(x, [rate.get(c, np.nan) for c in iv.condition], marker, color="k", ls="", ms=5,
                    label=f"paper's stated rate ({PANEL_CLAIM[key].id}{', its nominal' if key == 'beta' else ''})")
        ax.set_xticks(x, [c.replace(" ", "\n", 1) for c in iv.condition])
        ax.legend(fontsize=6, loc="lower left")
    ax.set_ylabel("success (%)")
    ax.set_ylim(-5, 105)
    ax.set_title("(i) success, 95 % intervals over seeds")
    ax = axes[1]
    rows = [("l4v", deploy25)] + [(m, planners[planners.method == m]) for m in ("mpc", "tsp")
                                  if len(planners) and m in set(planners.method)]
    width = 0.8 / len(rows)
    for k, (m, t) in enumerate(rows):
        s = panel(t, PAPER_CONDITIONS["mismatch"])
        if not len(s):
            continue
        x = np.arange(len(s)) + (k - (len(rows) - 1) / 2) * width
        ax.bar(x, s["median"], width, color=method_color(m), alpha=0.8,
               label=f"{method_label(m)} ({s.seeds.iloc[0]} seeds)")
        ax.plot(x, s["median"], method_marker(m), color="k", ms=3, ls="none")
        for xi, (_, r) in zip(x, s.iterrows()):
            ax.text(xi, r["median"], f"{r['success %']:.0f}", ha="center", va="bottom", fontsize=6)
    ax.set_xticks(range(3), PAPER_CONDITIONS["mismatch"])
    ax.set_ylabel("median completion (slots)\nsuccess % on the bars")
    ax.margins(y=0.12)
    ax.legend(fontsize=6, loc="upper left")
    ax.set_title("(ii) planners under mismatch")
    fig.suptitle("Companion to Fig. 6 (a, b) (not in the paper)", fontsize=8)
    return fig
