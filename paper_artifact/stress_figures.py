"""The figures of Fig. 6 (a, b, f) and of the beyond-the-paper checks, from the rows and
summaries of ``stress.py``."""
from __future__ import annotations

import numpy as np
import pandas as pd

from .plots import METHOD_COLORS, METHOD_LABELS, METHOD_MARKERS, plain_log_axis
from .stress import HORIZON, PAPER, PAPER_CONDITIONS, panel, seed_intervals

__all__ = ["figure", "figure_extra"]


def _strip(ax, table: pd.DataFrame, arms, paper: dict | None, title: str):
    """Every rollout's completion per condition (jittered), its median, its success % on
    top, and the paper's median as a cross."""
    s = panel(table, arms)
    rng = np.random.default_rng(0)
    for j, r in s.reset_index(drop=True).iterrows():
        y = table[table.arm == r.condition].completion_slots.to_numpy(float)
        ax.scatter(j + rng.uniform(-0.18, 0.18, len(y)), y, s=6, alpha=0.5, color="tab:blue", lw=0)
        ax.plot([j - 0.25, j + 0.25], [r["median"]] * 2, color="k", lw=1.5)
        ax.text(j, 1.01, f"{r['success %']:.0f} %", transform=ax.get_xaxis_transform(), ha="center", fontsize=6)
        if paper and r.condition in paper["median"]:
            ax.plot(j, paper["median"][r.condition], marker="x", color="tab:red", ms=5, ls="",
                    label="paper median" if j == 0 else None)
    ax.axhline(HORIZON, color="0.5", ls=":", lw=0.8)
    ax.set_yscale("log")
    plain_log_axis(ax.yaxis)
    ax.set_xticks(range(len(s)), [c.replace(" ", "\n", 1) for c in s.condition], fontsize=6)
    ax.set_ylabel("completion time (slots)")
    ax.set_title(title, pad=12)
    if paper:
        ax.legend(fontsize=6, loc="upper left")


def figure(deploy: pd.DataFrame, beta: pd.DataFrame):
    """(a) channel mismatch, (b) observation faults: every rollout, medians, success % (on
    top), the paper's medians; (f) beta: median completion and median turn variation."""
    import matplotlib.pyplot as plt
    from .stress import beta_panel
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.2))
    _strip(axes[0], deploy, PAPER_CONDITIONS["R1"], PAPER["R1"], "(a) channel mismatch (success on top)")
    _strip(axes[1], deploy, PAPER_CONDITIONS["R2"] + ("AAV-position bias",), PAPER["R2"],
           "(b) observation faults (success on top)")
    ax = axes[2]
    s = beta_panel(beta)
    if len(s):
        x = np.arange(len(s))
        ax.plot(x, s["median"], marker="o", color="tab:blue", label="median completion")
        ax.plot(x, [PAPER["R6"]["median"].get(c) for c in s.condition], marker="x", ls="", color="tab:blue",
                label="paper median")
        ax.set_xticks(x, [f"{b:g}" for b in s.beta])
        ax.set_ylabel("median completion (slots)", color="tab:blue")
        tw = ax.twinx()
        tw.plot(x, s["turn variation x1e-3"], marker="s", color="tab:orange", label="turn variation")
        tw.plot(x, [PAPER["R6"]["turn variation x1e-3"].get(c) for c in s.condition], marker="x", ls="",
                color="tab:orange", label="paper TV")
        tw.set_ylabel("median turn variation (x1e-3)", color="tab:orange")
        tw.grid(False)
        for j, r in s.reset_index(drop=True).iterrows():
            ax.text(j, 1.01, f"{r['success %']:.0f} %", transform=ax.get_xaxis_transform(), ha="center", fontsize=6)
        lines = ax.get_legend_handles_labels()
        more = tw.get_legend_handles_labels()
        ax.legend(lines[0] + more[0], lines[1] + more[1], fontsize=6, loc="lower left")
    ax.set_xlabel("heading-smoothness weight beta")
    ax.set_title("(f) smoothness weight (success on top)", pad=12)
    fig.tight_layout()
    return fig


def figure_extra(deploy25: pd.DataFrame, planners: pd.DataFrame):
    """Beyond the paper: (i) success % per condition with 95 % intervals that resample seeds
    (25 seeds x 5 rollouts), the paper's rates as crosses; (ii) L4V, MPC and TSP under the
    mismatched channels: median completion and success (on top)."""
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    ax = axes[0]
    arms = PAPER_CONDITIONS["R1"] + PAPER_CONDITIONS["R2"][1:] + ("AAV-position bias",)
    iv = seed_intervals(deploy25, arms)
    if len(iv):
        x = np.arange(len(iv))
        ax.errorbar(x, iv["success %"], yerr=[iv["success %"] - iv["success 95 % low"],
                                               iv["success 95 % high"] - iv["success %"]],
                    fmt="o", capsize=3, color="tab:blue", label=f"measured, {iv.seeds.iloc[0]} seeds")
        for k, (claim, marker) in enumerate((("R1", "x"), ("R2", "+"), ("R6", "1"))):
            rate = {**PAPER[claim]["success %"], **({"nominal": PAPER["R6"]["success %"]["beta=0.01"]}
                                                    if claim == "R6" else {})}
            ax.plot(x, [rate.get(c, np.nan) for c in iv.condition], marker, color="tab:red", ls="",
                    label=f"paper ({claim}{', its nominal' if claim == 'R6' else ''})")
        ax.set_xticks(x, [c.replace(" ", "\n", 1) for c in iv.condition], fontsize=6)
        ax.legend(fontsize=6)
    ax.set_ylabel("success (%)")
    ax.set_ylim(-5, 105)
    ax.set_title("(i) success, 95 % intervals over seeds")
    ax = axes[1]
    rows = [("l4v", deploy25)] + [(m, planners[planners.method == m]) for m in ("mpc", "tsp")
                                  if len(planners) and m in set(planners.method)]
    width = 0.8 / len(rows)
    for k, (m, t) in enumerate(rows):
        s = panel(t, PAPER_CONDITIONS["R1"])
        if not len(s):
            continue
        x = np.arange(len(s)) + (k - (len(rows) - 1) / 2) * width
        ax.bar(x, s["median"], width, color=METHOD_COLORS[m], label=f"{METHOD_LABELS[m]} ({s.seeds.iloc[0]} seeds)")
        ax.plot(x, s["median"], METHOD_MARKERS[m], color="k", ms=3)
        for xi, (_, r) in zip(x, s.iterrows()):
            ax.text(xi, r["median"], f"{r['success %']:.0f}%", ha="center", va="bottom", fontsize=5)
    ax.set_xticks(range(3), PAPER_CONDITIONS["R1"])
    ax.set_ylabel("median completion (slots); success on bars")
    ax.legend(fontsize=6)
    ax.set_title("(ii) planners without retraining under mismatch")
    fig.tight_layout()
    return fig
