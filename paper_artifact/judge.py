"""Every claim measured from the committed results: the shards (each read through the
manifest, which verifies its checksum) and, for what no shard can hold, the benchmark
records committed beside them (``data/<profile>/records/``: the execution timings of the
compute table and the theory checks P1-P3, each with the machine that made it).

Each page's claims are measured by one function here, ``PAGES[page](profile, data_root)
-> {claim id: measurement}``; the page's notebook calls the same function and displays
what it returns, so the notebook, ``CLAIMS.md`` and pytest read one computation.  A
measurement is ``{"value", "summary", "complete", "missing"}`` as ``measures.claim`` makes it.
``measure_all`` runs every page's function once per profile and data folder (cached on the
manifest's checksum and the records', so a changed shard or record is never read stale).
"""
from __future__ import annotations

import math
from pathlib import Path

from . import experiments as ex
from .files import ROOT, sha256_file

__all__ = ["PAGES", "RECORDS", "record_path", "read_record", "write_record", "measure_all", "page_of"]

from .records import RECORDS, read_record, record_path, write_record  # noqa: F401  (the page functions' records)


def _root(data_root) -> Path:
    return Path(data_root) if data_root is not None else ROOT / "data"


def _load(names, profile, data_root) -> dict:
    """``{experiment: (rows of its finished shards, missing shards)}``; computes nothing."""
    out = {}
    for name in names:
        exp = ex.get_experiment(name)
        rows = ex.run(exp, profile, data_root=data_root, compute=False, progress=False)
        out[name] = (rows, ex.missing_shards(exp, profile, data_root=data_root))
    return out


def _missing_record(name: str, profile: str, ids) -> dict:
    return {i: {"value": {}, "summary": f"no {name} record for the {profile} profile (written by {RECORDS[name]})",
                "complete": False, "missing": [f"records/{name}.json"]} for i in ids}


# ---------------------------------------------------------------------------
# one function per page
# ---------------------------------------------------------------------------

def l4v_default(profile: str, data_root=None) -> dict:
    from .measures import MEASURES
    (rows, _), = _load(["l4v_default"], profile, data_root).values()
    out = {"S15": MEASURES["S15"](rows) if len(rows) else
           {"value": math.nan, "summary": "no result", "complete": False, "missing": ["l4v_default"]}}
    rec = read_record("theory", profile, data_root)
    if rec is None:
        return {**out, **_missing_record("theory", profile, ("P1", "P2", "P3"))}
    return {**out, **{i: _with_machine(rec["values"]["claims"][i], rec) for i in ("P1", "P2", "P3")}}


def theory_record(grad_checks, growth, steps) -> dict:
    """What the ``theory`` record keeps: P1-P3 measured on the theory tables of
    ``theory.gradient_checks``, ``growth_slopes`` and ``descent_checks``."""
    from .measures import MEASURES
    return {"claims": {"P1": MEASURES["P1"](grad_checks), "P2": MEASURES["P2"](growth),
                       "P3": MEASURES["P3"](steps)}}


def _with_machine(m: dict, rec: dict) -> dict:
    return {**m, "summary": f"{m['summary']} (record of {rec.get('recorded_utc', '?')[:10]}, "
                            f"{rec.get('machine', 'an unrecorded machine')})"}


def _sweep_page(names, headline: bool):
    def measure(profile: str, data_root=None) -> dict:
        from . import sweeps
        from .measures import MEASURES
        results = _load(names, profile, data_root)
        out, _ = sweeps.notebook_claims(results)
        if headline:      # H1 spans all four sweeps
            others = _load([n for n in ex.SWEEPS if n not in results], profile, data_root)
            out["H1"] = MEASURES["H1"]({**others, **results})
        return out
    return measure


def tab_compute(profile: str, data_root=None) -> dict:
    from . import compute
    from .measures import MEASURES
    res = _load(["baselines_default", "compute_single"], profile, data_root)
    rec = read_record("execution", profile, data_root)
    if rec is None:
        return _missing_record("execution", profile, ("T1", "T2", "T3", "T4", "H2"))
    import pandas as pd
    execution = pd.DataFrame(rec["values"]["execution"])
    table = compute.compute_table(res["baselines_default"][0], res["compute_single"][0], execution)
    out = compute.measure_claims(table, repeats=int(rec["values"]["repeats"]))
    out["H2"] = MEASURES["H2"](table)
    where = f" (execution timed {rec['recorded_utc'][:10]} on {rec.get('machine', 'an unrecorded machine')})"
    return {i: {**m, "summary": m["summary"] + where} if i != "T4" else m for i, m in out.items()}


def fig_alloc_energy(profile: str, data_root=None) -> dict:
    from . import alloc_energy as ae
    res = _load(["energy_gamma", "alloc_paired"], profile, data_root)
    alloc, alloc_missing = res["alloc_paired"]
    energy, energy_missing = res["energy_gamma"]
    return ae.notebook_claims(alloc, alloc_missing, ae.energy_points(energy), energy_missing)


def fig_traj(profile: str, data_root=None) -> dict:
    from .measures import MEASURES
    (rows, _), = _load(["baselines_default"], profile, data_root).values()
    return {"V1": MEASURES["V1"](rows)}


def fig_stress(profile: str, data_root=None) -> dict:
    from . import stress, structural as st
    res = _load(["stress_deploy", "stress_beta", "fleet", "fleet_wsep", "nofly", "zeroshot"], profile, data_root)
    deploy, deploy_missing = res["stress_deploy"]
    beta, beta_missing = res["stress_beta"]
    fleet = st.fleet_rows(res["fleet"][0], res["fleet_wsep"][0])
    return {**stress.notebook_claims(deploy, deploy_missing, beta, beta_missing),
            **st.notebook_claims(fleet, res["fleet"][1], *res["nofly"], *res["zeroshot"],
                                 st.pretrain_timing(profile, None if data_root is None else _root(data_root).parent))}


def attribution(profile: str, data_root=None) -> dict:
    from . import evidence_report
    from .measures import MEASURES
    (rows, _), = _load(["attribution"], profile, data_root).values()
    ctx = evidence_report.context(profile, data_root=data_root)
    return {"X1": MEASURES["X1"](rows), "X2": MEASURES["X2"](rows), "X3": MEASURES["X3"](ctx["readings"])}


PAGES = {"l4v_default": l4v_default,
         "fig_area_noise": _sweep_page(["sweep_area", "sweep_noise"], headline=False),
         "fig_density_gain": _sweep_page(["sweep_density", "sweep_gain"], headline=True),
         "tab_compute": tab_compute, "fig_alloc_energy": fig_alloc_energy, "fig_traj": fig_traj,
         "fig_stress": fig_stress, "attribution": attribution}


def _key(profile: str, data_root) -> tuple:
    """What the measurements depend on: the manifest and the records, by checksum."""
    root = _root(data_root) / profile
    files = [root / "manifest.csv", *sorted((root / "records").glob("*.json"))]
    return tuple((str(p), sha256_file(p) if p.exists() else None) for p in files)


_CACHE: dict = {}


def _any_finished(page: str, profile: str, data_root) -> bool:
    """Whether any shard the page reads is finished (by the manifest, without reading its rows)."""
    from .pages import experiments_of
    return any(len(ex.missing_shards(e, profile, data_root=data_root)) < len(ex.shards(ex.get_experiment(e), profile))
               for e in experiments_of(page, profile))


def measure_all(profile: str = "paper", data_root=None) -> dict:
    """``{claim id: measurement}`` of every page, from the shards and records of ``profile``;
    a page none of whose experiments has a finished shard measures nothing (its claims: no data)."""
    key = (profile, str(_root(data_root).resolve()), _key(profile, data_root))
    if key not in _CACHE:
        out = {}
        for page, fn in PAGES.items():
            if not _any_finished(page, profile, data_root):
                continue
            for cid, m in fn(profile, data_root).items():
                out[cid] = {**m, "page": page}
        _CACHE.clear()
        _CACHE[key] = out
    return _CACHE[key]


def page_of(claim_id: str) -> str:
    """The page whose function measures ``claim_id`` (from ``claims``' declarations)."""
    from .claims import get
    return get(claim_id).notebook
