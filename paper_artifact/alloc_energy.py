"""Fig. 4: learned allocation under fading (A1, A2) and the energy weight gamma (E1-E4).

Measures (one function per claim id) and the figures of ``fig_alloc_energy.ipynb``, from
the rows of the experiments in ``experiments_alloc_energy``.  Pairs are (trial, evaluation
draw): both arms of a pair share the layout, the initial trunk, the training draws and the
evaluation draw.  The paper's protocol is one point per trial, evaluation draw r = 0; the
25-rollout (r = 0-4) and 25-layout versions are supplementary.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import torch
from scipy import stats

from . import experiments as ex, plots
from .measures import claim
from .experiments_alloc_energy import C_V_CALIBRATED
from .energy import ROTARY_WING, propulsion_power
from .world import WorldConfig

__all__ = ["load", "missing_text", "pairs", "pair_summary", "bootstrap_reduction", "measure_A1",
           "measure_A2", "energy_points", "measure_E1", "measure_E2", "measure_E3", "measure_E4",
           "control_arm", "power_facts", "characteristic_speeds", "calibrated_points",
           "notebook_claims", "figure", "figure_extra"]

HORIZON = WorldConfig().horizon


def load(names, profile: str, **kw) -> dict:
    from .sweeps import load as _load
    return _load(names, profile, **kw)


def missing_text(missing) -> str:
    return ", ".join(sorted({f"{s.arm} {s.setting} trials {s.first}-{s.first + s.n - 1}" for s in missing}))


# ---------------------------------------------------------------------------
# A1, A2: learned allocation vs equal split
# ---------------------------------------------------------------------------

def pairs(table: pd.DataFrame, a: str = "learned", b: str = "equal", rollouts=(0,)) -> pd.DataFrame:
    """One row per (K, trial, rollout) present in both arms: ``slots_a, slots_b, energy_*, success_*``."""
    if not len(table):
        return pd.DataFrame()
    t = table[table.rollout.isin(rollouts)]
    cols = ["value", "scenario", "rollout", "completion_slots", "energy", "success", "lower_bound"]
    left, right = t[t.arm == a][cols], t[t.arm == b][cols]
    p = left.merge(right, on=["value", "scenario", "rollout"], suffixes=("_a", "_b"))
    p["change_pct"] = 100.0 * (p.completion_slots_a / p.completion_slots_b - 1.0)
    return p.rename(columns={"value": "K"})


def _reduction(sa, sb) -> float:
    return 100.0 * (1.0 - np.median(sa) / np.median(sb))


def pair_summary(p: pd.DataFrame) -> pd.DataFrame:
    """Per K: medians, the reduction 100 (1 - med_a / med_b), the median paired change,
    improved / regressed / tied counts and the runs at the cap of each arm."""
    rows = []
    for K, g in (p.groupby("K") if len(p) else []):
        rows.append({"K": K, "pairs": len(g), "median a": g.completion_slots_a.median(),
                     "median b": g.completion_slots_b.median(),
                     "reduction %": _reduction(g.completion_slots_a, g.completion_slots_b),
                     "median paired change %": g.change_pct.median(),
                     "improved": int((g.completion_slots_a < g.completion_slots_b).sum()),
                     "regressed": int((g.completion_slots_a > g.completion_slots_b).sum()),
                     "tied": int((g.completion_slots_a == g.completion_slots_b).sum()),
                     "capped a": int((~g.success_a.astype(bool)).sum()),
                     "capped b": int((~g.success_b.astype(bool)).sum()),
                     "median energy a": g.energy_a.median(), "median energy b": g.energy_b.median()})
    return pd.DataFrame(rows)


def bootstrap_reduction(p: pd.DataFrame, n_resamples: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Per K: the paired bootstrap 95 % interval of the median reduction (pairs resampled)."""
    rows = []
    for K, g in (p.groupby("K") if len(p) else []):
        a, b = g.completion_slots_a.to_numpy(float), g.completion_slots_b.to_numpy(float)
        ci = stats.bootstrap((a, b), lambda x, y: _reduction(x, y), paired=True, vectorized=False,
                             n_resamples=n_resamples, method="percentile",
                             random_state=np.random.default_rng(seed)).confidence_interval
        rows.append({"K": K, "pairs": len(g), "reduction %": _reduction(a, b),
                     "95 % low": ci.low, "95 % high": ci.high})
    return pd.DataFrame(rows)


def _alloc_missing(missing, arms=("learned", "equal")):
    return [f"{s.arm} {s.setting}" for s in missing if s.arm in arms]


def measure_A1(table: pd.DataFrame, missing) -> dict:
    s = pair_summary(pairs(table))
    value = {f"K={int(r.K)}": float(r["reduction %"]) for _, r in s.iterrows()}
    text = "; ".join(f"{k}: {v:.0f} %" for k, v in value.items()) or "no pairs"
    return claim(value, "median reduction " + text, _alloc_missing(missing))


def measure_A2(table: pd.DataFrame, missing) -> dict:
    s = pair_summary(pairs(table))
    value = {}
    for _, r in s.iterrows():
        K = int(r.K)
        value.update({f"improved K={K}": int(r.improved), f"regressed K={K}": int(r.regressed),
                      f"learned capped K={K}": int(r["capped a"])})
    n = "/".join(str(int(x)) for x in s.pairs) if len(s) else "0"
    text = "; ".join(f"{k} {v}" for k, v in value.items()) or "no pairs"
    return claim(value, f"{text} (of {n} pairs)", _alloc_missing(missing))


# ---------------------------------------------------------------------------
# E1-E4: the energy weight
# ---------------------------------------------------------------------------

def _gamma(arm: str) -> float:
    return float(arm.split("=")[1].split(",")[0])


def energy_points(table: pd.DataFrame) -> pd.DataFrame:
    """One row per (arm, instance): gamma, completion, energy, updates, converged_at,
    and the paired % changes against gamma = 0."""
    if not len(table):
        return pd.DataFrame()
    t = table[["arm", "scenario", "completion_slots", "energy", "success", "updates", "converged_at"]].copy()
    t["gamma"] = t.arm.map(_gamma)
    t["control"] = t.arm.str.contains("conv_tol")
    base = t[t.arm == "gamma=0"].set_index("scenario")
    t["slots change %"] = 100 * (t.completion_slots / t.scenario.map(base.completion_slots) - 1)
    t["energy change %"] = 100 * (t.energy / t.scenario.map(base.energy) - 1)
    return t


def _sweep(points):
    return points[~points.control] if len(points) else points


def _energy_missing(missing):
    return [f"{s.arm}" for s in missing if "conv_tol" not in s.arm]


def _no_points(missing, value=None):
    return claim({} if value is None else value, "no finished arm", _energy_missing(missing) or ["all"])


def measure_E1(points: pd.DataFrame, missing) -> dict:
    if not len(points):
        return _no_points(missing)
    p = _sweep(points)
    pair = p[p.arm.isin(["gamma=0", "gamma=0.0001"])].pivot(index="scenario", columns="arm",
                                                            values="completion_slots").dropna()
    if pair.shape[1] < 2:
        return claim({}, "gamma=1e-4 or gamma=0 missing", _energy_missing(missing) or ["gamma=0.0001"])
    n = int((pair["gamma=0.0001"] < pair["gamma=0"]).sum())
    return claim({"improved at 1e-4": n, "of": len(pair)}, f"{n} of {len(pair)} improve at gamma=1e-4",
                  [m for m in _energy_missing(missing) if m in ("gamma=0", "gamma=0.0001")])


def measure_E2(points: pd.DataFrame, missing) -> dict:
    if not len(points):
        return _no_points(missing)
    p = _sweep(points)
    value = {}
    for g, label in ((0.0, "gamma=0"), (1e-4, "gamma=1e-4")):
        q = p[p.gamma == g]
        if len(q):
            value[f"slots {label}"] = float(q.completion_slots.median())
            value[f"energy {label}"] = float(q.energy.median())
    text = ", ".join(f"{k} {v:.4g}" for k, v in value.items())
    return claim(value, "medians " + text, [m for m in _energy_missing(missing)
                                              if m in ("gamma=0", "gamma=0.0001")])


def measure_E3(points: pd.DataFrame, missing) -> dict:
    if not len(points):
        return _no_points(missing, float("nan"))
    p = _sweep(points)
    if len(p) < 3:
        return claim(float("nan"), "too few points", _energy_missing(missing) or ["all"])
    if p.completion_slots.nunique() < 2:     # e.g. no mission finished: every point at the cap
        return claim(float("nan"), f"no line to fit: every one of the {len(p)} points has "
                     f"{p.completion_slots.iloc[0]} slots", _energy_missing(missing))
    fit = stats.linregress(p.completion_slots.astype(float), p.energy)
    return claim(float(fit.rvalue ** 2),
                  f"R^2 = {fit.rvalue ** 2:.6f} over {len(p)} points; energy = {fit.slope:.4f} x slots "
                  f"+ {fit.intercept:.3g}", _energy_missing(missing))


def measure_E4(points: pd.DataFrame, missing) -> dict:
    if not len(points):
        return _no_points(missing, {"monotone": None})
    p = _sweep(points)
    med = p.groupby("gamma").completion_slots.median().sort_index()
    d = np.diff(med.to_numpy())
    mono = bool((d >= 0).all() or (d <= 0).all())
    return claim({"monotone": mono, "medians": {f"{g:g}": float(v) for g, v in med.items()}},
                  ("monotone" if mono else "not monotone") + " in gamma: medians "
                  + " / ".join(f"{v:g}" for v in med), _energy_missing(missing))


def control_arm(points: pd.DataFrame) -> pd.DataFrame:
    """Per instance: gamma = 0, gamma = 1e-4 and the control gamma = 0 with conv_tol = 0
    (full budget): completion and updates.  If the control matches gamma = 1e-4's gains,
    gamma acts through the convergence rule (longer training), not the loss gradient."""
    if not len(points):
        return pd.DataFrame()
    arms = ["gamma=0", "gamma=0.0001", "gamma=0, conv_tol=0"]
    p = points[points.arm.isin(arms)]
    out = p.pivot(index="scenario", columns="arm", values=["completion_slots", "updates"])
    return out.reindex(columns=[(m, a) for m in ("completion_slots", "updates") for a in arms if a in set(p.arm)])


def power_facts(world: WorldConfig | None = None, c_v: float = 1.0) -> dict:
    """P(v) tau over [0, v_max], its range, and the energy gradient scale gamma tau P'(v)."""
    world = world or WorldConfig()
    v = torch.linspace(0, world.v_max, 2001, dtype=torch.float64, requires_grad=True)
    e = propulsion_power(v, c_v) * world.tau
    (g,) = torch.autograd.grad(propulsion_power(v, c_v).sum(), v)
    e = e.detach()
    return {"c_v": c_v, "energy/slot min": float(e.min()), "energy/slot max": float(e.max()),
            "range %": float(100 * (e.max() - e.min()) / e.min()),
            "dP/dv at v_max": float(g[-1]), "gamma tau |P'| max at 1e-4": float(1e-4 * world.tau * g.abs().max())}


def characteristic_speeds() -> dict:
    """The rotary-wing model's maximum-endurance (min P) and maximum-range (min P / V) speeds, m/s."""
    V = torch.linspace(0.1, 40, 40000, dtype=torch.float64)
    P = propulsion_power(V)
    return {"hover W": float(propulsion_power(torch.zeros(1, dtype=torch.float64))[0]),
            "max-endurance m/s": float(V[P.argmin()]), "max-range m/s": float(V[(P / V).argmin()]),
            "min P W": float(P.min()), "constants": dict(ROTARY_WING)}


def calibrated_points(profile: str, c_v: float = C_V_CALIBRATED) -> pd.DataFrame:
    """The calibrated sweep: per (arm, instance) completion and the energy at speed scale
    ``c_v`` (from the executed trajectories: sum over mission slots of P(c_v |dq|) tau)."""
    exp = ex.get_experiment("energy_calibrated")
    arts = ex.load_artifacts(exp, profile)
    if not arts:
        return pd.DataFrame()
    table = ex.run(exp, profile, compute=False, progress=False)
    rows, tau = [], WorldConfig().tau
    for (_, _, arm), art in arts.items():
        pos = art["trajectories"]["positions"].double()
        t = table[table.arm == arm].sort_values("scenario")
        steps = torch.linalg.vector_norm(pos[:, 1:] - pos[:, :-1], dim=-1)
        T = torch.as_tensor(t.completion_slots.to_numpy().copy())
        live = torch.arange(steps.shape[1])[None] < T[:, None]
        energy = (propulsion_power(steps, c_v) * tau * live).sum(1)
        for i, (s, slots) in enumerate(zip(t.scenario, t.completion_slots)):
            rows.append({"arm": arm, "gamma": _gamma(arm), "scenario": s, "completion_slots": slots,
                         "energy_calibrated": float(energy[i]),
                         "mean speed m/s": float(c_v * steps[i][live[i]].mean() / 1.0)})
    return pd.DataFrame(rows)


def notebook_claims(alloc_table, alloc_missing, points, energy_missing) -> dict:
    return {"A1": measure_A1(alloc_table, alloc_missing), "A2": measure_A2(alloc_table, alloc_missing),
            "E1": measure_E1(points, energy_missing), "E2": measure_E2(points, energy_missing),
            "E3": measure_E3(points, energy_missing), "E4": measure_E4(points, energy_missing)}


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------

_IMPROVED, _REGRESSED = dict(color="tab:blue", ls="-"), dict(color="tab:red", ls="--")
_GAMMA_MARKERS = ("o", "s", "^", "D", "v", "P")


def _paper_of(claim_id: str):
    from . import claims as registry
    return registry.get(claim_id).band.paper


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
    y = p[["completion_slots_a", "completion_slots_b"]].to_numpy(float)
    below = y[y < 0.9 * cap]
    ax.set_ylim(0.85 * below.min(), 1.12 * below.max()) if len(below) else ax.set_ylim(0, cap * 0.8)
    top.set_ylim(cap - 60, cap + 25)
    top.axhline(cap, color="0.4", ls=":", lw=0.9)
    capped = int((y >= cap).sum())
    paper_capped = sum(v for k, v in _paper_of("A2").items() if k.startswith("learned capped"))
    top.text(0.5, 0.3, f"{cap}-slot cap: {capped} run(s) here; paper: {paper_capped} learned run", ha="center",
             va="center", transform=top.transAxes, fontsize=6, color="0.3")
    top.set_yticks([cap])
    top.tick_params(axis="x", bottom=False, labelbottom=False)
    top.spines["bottom"].set_visible(False)
    ax.spines["top"].set_visible(False)
    for a, yy in ((top, 0), (ax, 1)):   # the break marks
        a.plot([0, 0.02, None, 0.98, 1], [yy - 0.03, yy + 0.03, None, yy - 0.03, yy + 0.03], transform=a.transAxes,
               color="k", lw=0.8, clip_on=False)
    paper, ticks = _paper_of("A1"), []
    for j, (K, g) in enumerate(p.groupby("K")):
        eq = g.completion_slots_b.median()
        plots.paper_mark(ax, 2.5 * j + 1.45, eq * (1 - paper[f"K={K}"] / 100),
                         label="paper's stated reduction (A1) from the equal median" if j == 0 else None)
        here = _reduction(g.completion_slots_a, g.completion_slots_b)
        ticks += [f"equal\nK = {K}", f"learned\nK = {K}\n{-here:+.0f} % (paper {-paper[f'K={K}']:+.0f} %)"]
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
    e2 = _paper_of("E2")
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
                    label=f"fit {fit.slope:.2f} J/slot, R² = {fit.rvalue ** 2:.4f} (paper {_paper_of('E3'):.3f})")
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
