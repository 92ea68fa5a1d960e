"""Fig. 6 (c, d, e): two AAVs under one radio budget (R3), a no-fly region (R4) and the
zero-shot policy (R5, H3).  Measures (one function per claim id) and tables of
``fig_stress.ipynb`` (panels c, d, e), from the rows of the experiments in
``fig_stress.experiments_structural``; the figures are ``fig_stress.figures``.  Statistics are over every (trial, evaluation draw) rollout;
capped and collided runs count as 500 slots.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from paper_artifact.claims.judge import measured
from paper_artifact.runs import experiments as ex
from paper_artifact.world.model import WorldConfig

__all__ = ["load", "missing_text", "fleet_rows", "fleet_summary", "fleet_pairs", "nofly_summary",
           "zeroshot_rows", "zeroshot_summary", "amortisation", "ood_table", "pretrain_trace", "pretrain_timing",
           "measure_R3",
           "measure_R4", "measure_R5", "measure_H3"]

HORIZON = WorldConfig().horizon
NOMINAL_AREA = 10.0     # the fleet panel's nominal world (compared with the paper); 20.0 is the harder one


def load(names, profile: str, **kw) -> dict:
    from paper_artifact.areas.sweeps.results import load as _load
    return _load(names, profile, **kw)


def missing_text(missing) -> str:
    return ", ".join(sorted({f"{s.method} {s.arm or s.setting} trials {s.first}-{s.first + s.n - 1}"
                             for s in missing}))


def _stats(g: pd.DataFrame) -> dict:
    c = g.completion_slots
    return {"rollouts": len(g), "median": float(c.median()), "q25": float(c.quantile(0.25)),
            "q75": float(c.quantile(0.75)), "success %": 100.0 * float(g.success.astype(bool).mean())}


# ---------------------------------------------------------------------------
# (c) one vs two AAVs
# ---------------------------------------------------------------------------

def fleet_rows(fleet: pd.DataFrame, wsep: pd.DataFrame | None = None) -> pd.DataFrame:
    """Every rollout of the fleet panel with its ``label`` (``M=1``, ``M=2``, ``M=2, w_sep=...``)
    and area ``L``."""
    parts = []
    if len(fleet):
        parts.append(fleet.assign(label=fleet.arm, L=fleet.value.astype(float)))
    if wsep is not None and len(wsep):
        w = wsep[wsep.arm != "w_sep=1"]      # w_sep = 1 is the M = 2 arm itself (the same shard)
        parts.append(w.assign(label="M=2, " + w.arm, L=NOMINAL_AREA))
    if not parts:
        return pd.DataFrame()
    cols = ["label", "L", "scenario", "rollout", "completion_slots", "success", "fleet_distance", "min_separation",
            "lower_bound", "updates"]
    return pd.concat([p[cols] for p in parts], ignore_index=True)


def fleet_summary(rows: pd.DataFrame) -> pd.DataFrame:
    out = []
    for (L, label), g in (rows.groupby(["L", "label"], sort=True) if len(rows) else []):
        out.append({"L": L, "arm": label, **_stats(g), "median fleet distance": float(g.fleet_distance.median()),
                    "median min separation": float(g.min_separation.median()),
                    "smallest separation": float(g.min_separation.min()),
                    "median lower bound": float(g.lower_bound.median())})
    return pd.DataFrame(out)


def fleet_pairs(rows: pd.DataFrame, a: str = "M=2", b: str = "M=1") -> pd.DataFrame:
    """Per area: the paired (trial, draw) comparison of ``a`` against ``b``."""
    out = []
    for L, g in (rows.groupby("L") if len(rows) else []):
        p = g[g.label == a].merge(g[g.label == b], on=["scenario", "rollout"], suffixes=("_a", "_b"))
        if len(p):
            out.append({"L": L, "pairs": len(p), "a faster": int((p.completion_slots_a < p.completion_slots_b).sum()),
                        "b faster": int((p.completion_slots_a > p.completion_slots_b).sum()),
                        "median paired change %": float((100 * (p.completion_slots_a / p.completion_slots_b - 1)).median())})
    return pd.DataFrame(out)


def measure_R3(rows: pd.DataFrame, missing) -> dict:
    s = fleet_summary(rows[rows.L == NOMINAL_AREA]) if len(rows) else pd.DataFrame()
    value = {}
    for label, key in (("M=1", "one"), ("M=2", "two")):
        r = s[s.arm == label] if len(s) else s
        if len(r):
            r = r.iloc[0]
            value.update({f"median {key}": r["median"], f"success {key}": r["success %"],
                          f"fleet distance {key}": r["median fleet distance"]})
    if "fleet distance one" in value and "fleet distance two" in value:
        value["two fly less"] = bool(value["fleet distance two"] < value["fleet distance one"])
    n = "/".join(str(int(x)) for x in s.rollouts) if len(s) else "0"
    text = ("; ".join(f"{k} {v:.3g}" for k, v in value.items()) or "no rollouts") + \
        f" (K = 4, L = 10, {n} rollouts per arm; the paper's one-AAV setting is undisclosed)"
    gone = [f"{s.arm} {s.setting}" for s in missing if s.value == NOMINAL_AREA]
    return measured(value, text, gone)


# ---------------------------------------------------------------------------
# (d) the no-fly region
# ---------------------------------------------------------------------------

def nofly_summary(table: pd.DataFrame) -> pd.DataFrame:
    out = []
    for arm, g in (table.groupby("arm", sort=False) if len(table) else []):
        coll = g.collided.astype(bool)
        out.append({"arm": arm, **_stats(g), "safe completion %": 100.0 * float((g.success.astype(bool) & ~coll).mean()),
                    "collision %": 100.0 * float(coll.mean()),
                    "median min clearance": float(g.min_clearance.median()),
                    "median slots ignoring collisions": float(np.minimum(g.completion_raw, HORIZON).median())})
    return pd.DataFrame(out)


def measure_R4(table: pd.DataFrame, missing) -> dict:
    s = nofly_summary(table).set_index("arm") if len(table) else pd.DataFrame()
    value = {}
    for arm in ("unaware", "aware"):
        if arm in s.index:
            r = s.loc[arm]
            value.update({f"median {arm}": r["median"], f"safe {arm}": r["safe completion %"],
                          f"collision {arm}": r["collision %"], f"clearance {arm}": r["median min clearance"]})
    text = "; ".join(f"{k} {v:.3g}" for k, v in value.items()) or "no rollouts"
    return measured(value, text, [f"{s.arm}" for s in missing if s.arm in ("unaware", "aware")])


# ---------------------------------------------------------------------------
# (e) the zero-shot policy
# ---------------------------------------------------------------------------

def zeroshot_rows(zeroshot: pd.DataFrame, reference: pd.DataFrame) -> pd.DataFrame:
    """The zero-shot arms and the per-layout references on the same layouts and draws, one
    ``label`` each, plus the certified lower bound (free allocation) as its own label."""
    parts = []
    if len(zeroshot):
        parts.append(zeroshot.assign(label=zeroshot.arm.replace({"k=10": "pretrained + 10 updates",
                                                                 "k=100": "pretrained + 100 updates",
                                                                 "minibatch 16": "zero-shot, minibatch 16"})))
    if len(reference):
        names = {"l4v_fleet": "per-layout L4V", "l4v": "per-layout L4V", "tsp": "TSP", "sca": "SCA"}
        parts.append(reference.assign(label=reference.method.map(names)))
    if not parts:
        return pd.DataFrame()
    cols = ["label", "scenario", "rollout", "completion_slots", "success", "lower_bound", "exec_seconds",
            "train_seconds", "updates"]
    t = pd.concat([p.reindex(columns=cols + ["pretrain_seconds"]) for p in parts], ignore_index=True)
    if len(zeroshot):
        z = zeroshot[zeroshot.arm == "zero-shot"]
        bound = z.assign(label="lower bound (certified)", completion_slots=z.lower_bound, success=True,
                         exec_seconds=np.nan, pretrain_seconds=np.nan)
        t = pd.concat([t, bound.reindex(columns=t.columns)], ignore_index=True)
    return t


def zeroshot_summary(rows: pd.DataFrame) -> pd.DataFrame:
    out = []
    for label, g in (rows.groupby("label", sort=False) if len(rows) else []):
        st = _stats(g)
        out.append({"arm": label, "completed": int(g.success.astype(bool).sum()), **st,
                    "median rollout s": float(g.exec_seconds.median()) if g.exec_seconds.notna().any() else np.nan,
                    "pretrain s": float(g.pretrain_seconds.iloc[0]) if g.pretrain_seconds.notna().any() else np.nan,
                    "median train s per layout": float(g.train_seconds.median()) if g.train_seconds.notna().any()
                    else np.nan})
    return pd.DataFrame(out)


def amortisation(rows: pd.DataFrame, a: str = "zero-shot") -> pd.DataFrame:
    """The paired (trial, draw) ratio of ``a``'s completion to each reference's: the cost of amortisation."""
    out = []
    base = rows[rows.label == a]
    for label in [x for x in rows.label.unique() if x != a]:
        p = base.merge(rows[rows.label == label], on=["scenario", "rollout"], suffixes=("_a", "_b"))
        if len(p):
            ratio = p.completion_slots_a / p.completion_slots_b
            out.append({"against": label, "pairs": len(p), "median ratio": float(ratio.median()),
                        "q25": float(ratio.quantile(0.25)), "q75": float(ratio.quantile(0.75)),
                        f"{a} faster": int((ratio < 1).sum())})
    return pd.DataFrame(out)


def ood_table(area: pd.DataFrame, users: pd.DataFrame, nominal: pd.DataFrame) -> pd.DataFrame:
    """Beyond the paper: the frozen policy on K and L it was not pretrained on (K = 4, L = 10)."""
    out = []
    z = nominal[nominal.arm == "zero-shot"] if len(nominal) else nominal
    for what, t, K, L in (("pretrained (K=4, L=10)", z, 4, 10.0), ("area", area, 4, None), ("users", users, None, 10.0)):
        for v, g in (t.groupby("value") if what != "pretrained (K=4, L=10)" and len(t) else [(None, t)]):
            if len(g):
                out.append({"K": K if K is not None else int(v), "L": L if L is not None else float(v),
                            "in distribution": what.startswith("pretrained"), "completed": int(g.success.astype(bool).sum()),
                            **_stats(g)})
    return pd.DataFrame(out)


def pretrain_trace(profile: str) -> pd.DataFrame:
    """The pretraining loss and training-rollout length per update (the zero-shot shard's history)."""
    arts = ex.load_artifacts("zeroshot", profile)
    for (_, _, arm), art in arts.items():
        if arm == "zero-shot":
            h = art["history"]
            return pd.DataFrame({"update": np.arange(h["pretrain_loss"].shape[1]),
                                 "loss": h["pretrain_loss"][0].numpy(), "train slots": h["pretrain_slots"][0].numpy()})
    return pd.DataFrame()


BENCH_PRETRAIN = "benchmarks/results/bench_pretrain.json"


def pretrain_timing(profile: str, root=None) -> dict | None:
    """The zero-shot pretraining timed alone (``benchmarks/bench_pretrain.py``), when its
    record is of this profile's committed zero-shot shard and pretrained that shard's policy
    bit for bit; else None.  A shard records the wall time its pretraining took beside
    whatever else ran (3322 s for the committed one, on a shared core), so R5's wall-clock
    part is judged on the dedicated timing, which says what else ran (load average)."""
    import json
    from paper_artifact.runs import manifest
    from paper_artifact.runs import shard as _shard
    from paper_artifact.files import ROOT
    if profile != "paper":
        return None
    root = ROOT if root is None else root
    path = manifest.note_file(profile, BENCH_PRETRAIN, root / "data")
    if not path.exists():
        return None
    rec = json.loads(path.read_text())
    base = [s for s in _shard.shards(ex.get_experiment("zeroshot"), profile) if s.arm == "zero-shot"]
    if not base or not rec.get("bit_identical_to_committed") or rec.get("shard") != base[0].path(root / "data").with_suffix(".pt").name:
        return None
    return {"seconds": float(rec["seconds"]), "load": rec.get("load_average_before"),
            "recorded_utc": rec.get("recorded_utc"), "machine": rec.get("machine")}


def measure_R5(zeroshot: pd.DataFrame, missing, timing: dict | None = None) -> dict:
    """R5 from the zero-shot rollouts; the pretraining time from ``timing`` (``pretrain_timing``)
    where given, else the one the shard recorded."""
    z = zeroshot[zeroshot.arm == "zero-shot"] if len(zeroshot) else zeroshot
    if not len(z):
        return measured({}, "no rollouts", [s.arm for s in missing if s.arm == "zero-shot"] or ["zero-shot"])
    st = _stats(z)
    done = int(z.success.astype(bool).sum())
    recorded = float(z.pretrain_seconds.iloc[0])
    value = {"complete %": 100.0 * done / len(z), "median": st["median"], "q25": st["q25"], "q75": st["q75"],
             "rollout seconds": float(z.exec_seconds.median()), "pretrain seconds": recorded}
    machine = z.machine.iloc[0] if "machine" in z else "an unrecorded machine"
    # the time judged is the one of the shard that made the policy; a re-timing stands beside it
    where = f"pretraining {recorded:.4g} s as the shard that made the policy recorded it, on {machine} (one thread)"
    if timing is not None:
        load = f", load average {timing['load'][0]:.1f}" if timing.get("load") else ""
        where += (f"; timed alone {timing['seconds']:.4g} s ({BENCH_PRETRAIN}, one thread, the committed policy bit "
                  f"for bit{load}, on {timing.get('machine') or machine}; shown beside, not judged)")
        value["pretrain seconds timed alone"] = timing["seconds"]
    text = (f"{done}/{len(z)} complete; median {st['median']:g} (IQR {st['q25']:g}-{st['q75']:g}); median rollout "
            f"{1e3 * value['rollout seconds']:.3g} ms (batch 1, warmed); {where}")
    return measured(value, text, [s.arm for s in missing if s.arm == "zero-shot"])


def measure_H3(zeroshot: pd.DataFrame, missing) -> dict:
    r5 = measure_R5(zeroshot, missing)
    if "complete %" not in r5["value"]:
        return r5
    z = zeroshot[zeroshot.arm == "zero-shot"]
    done = int(z.success.astype(bool).sum())
    return measured({"complete %": r5["value"]["complete %"]}, f"{done}/{len(z)} frozen-policy rollouts complete",
                  r5["missing"])
