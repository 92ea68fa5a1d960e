"""Fig. 4: learned allocation under fading (A1, A2) and the energy weight gamma (E1-E4).

Measures (one function per claim, ``areas.fig_alloc_energy.claims`` declares them) and tables of ``fig_alloc_energy.ipynb``, from the
rows of the experiments in ``fig_alloc_energy.experiments``; its figures are ``fig_alloc_energy.figures``.  Pairs are (trial, evaluation
draw): both arms of a pair share the layout, the initial trunk, the training draws and the
evaluation draw.  The paper's protocol is one point per trial, evaluation draw r = 0; the
25-rollout (r = 0-4) and 25-layout versions are supplementary.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import torch
from scipy import stats

from paper_artifact.runs import experiments as ex
from paper_artifact.claims.judge import measured as claim
from paper_artifact.areas.fig_alloc_energy.experiments import C_V_CALIBRATED
from paper_artifact.world.energy import ROTARY_WING, propulsion_power
from paper_artifact.world.model import WorldConfig

__all__ = ["load", "missing_text", "pairs", "pair_summary", "bootstrap_reduction", "measure_A1",
           "measure_A2", "energy_points", "measure_E1", "measure_E2", "measure_E3", "measure_E4",
           "control_arm", "power_facts", "characteristic_speeds", "calibrated_points"]

HORIZON = WorldConfig().horizon


def load(names, profile: str, **kw) -> dict:
    from paper_artifact.areas.sweeps.results import load as _load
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
