"""Every claim measured from the committed results: the shards (each read through the
manifest, which verifies its checksum) and, for what no shard can hold, the benchmark
records committed beside them (``data/<profile>/records/``: the execution timings of the
compute table and the theory checks P1-P3, each with the machine that made it).

Each claim's own ``measure`` computes it from an ``Inputs``, which loads every experiment
and record once; a page's notebook shows ``page(name, profile)``, the same computation, so
the notebook, ``CLAIMS.md`` and pytest read one number.  A measurement is
``{"value", "summary", "complete", "missing"}`` (``measured``).  ``measure_all`` measures
every claim once per profile and data folder (cached on the manifest's checksum and the
records', so a changed shard or record is never read stale).
"""
from __future__ import annotations

import math
from pathlib import Path

from paper_artifact.claims import registry
from paper_artifact.runs import experiments as ex
from paper_artifact.files import data_folder, sha256_file
from paper_artifact.runs.pages import experiments_of
from paper_artifact.claims.records import RECORDS, read_record

__all__ = ["Inputs", "measured", "missing_record", "measure_all", "measurement", "page"]


def measured(value, summary: str, missing=()) -> dict:
    """A measurement; ``missing`` names what the claim needs and has no result yet."""
    missing = list(missing)
    return {"value": value, "summary": summary, "complete": not missing, "missing": missing}


def missing_record(name: str, profile: str) -> dict:
    """The measurement of a claim whose benchmark record ``name`` is absent."""
    return {"value": {}, "summary": f"no {name} record for the {profile} profile (written by {RECORDS[name]})",
            "complete": False, "missing": [f"records/{name}.json"]}


class Inputs:
    """What the claims' measures read, each loaded once: the rows of an experiment's finished
    shards with its missing shards (``load``), the benchmark records (``record``), and
    whatever several claims compute alike (``memo``).  Computes no shard."""

    def __init__(self, profile: str, data_root=None):
        self.profile, self.data_root = profile, data_root
        self._memo: dict = {}

    def memo(self, key, fn):
        if key not in self._memo:
            self._memo[key] = fn()
        return self._memo[key]

    def load(self, name: str) -> tuple:
        """``(rows of the finished shards, missing shards)`` of experiment ``name``."""
        def read():
            exp = ex.get_experiment(name)
            rows = ex.run(exp, self.profile, data_root=self.data_root, compute=False, progress=False)
            return rows, ex.missing_shards(exp, self.profile, data_root=self.data_root)
        return self.memo(("experiment", name), read)

    def loaded(self, names) -> dict:
        """``{experiment: (rows, missing shards)}``, the form the areas' measures take."""
        return {n: self.load(n) for n in names}

    def record(self, name: str) -> dict | None:
        return self.memo(("record", name), lambda: read_record(name, self.profile, self.data_root))


def _key(profile: str, data_root) -> tuple:
    """What the measurements depend on: the manifest and the records, by checksum."""
    root = data_folder(data_root) / profile
    files = [root / "manifest.csv", *sorted((root / "records").glob("*.json"))]
    return tuple((str(p), sha256_file(p) if p.exists() else None) for p in files)


def _any_finished(page: str, profile: str, data_root) -> bool:
    """Whether any shard the page reads is finished (by the manifest, without reading its rows)."""
    return any(len(ex.missing_shards(e, profile, data_root=data_root)) < len(ex.shards(ex.get_experiment(e), profile))
               for e in experiments_of(page, profile))


def _measure(claims, inputs: Inputs) -> dict:
    out, pages = {}, {}
    for c in claims:
        if c.notebook not in pages:
            pages[c.notebook] = _any_finished(c.notebook, inputs.profile, inputs.data_root)
        if pages[c.notebook]:       # a page none of whose shards is finished measures nothing
            out[c.id] = {**c.measure(inputs), "page": c.notebook}
    return out


_CACHE: dict = {}


def cache_key(profile: str, data_root) -> tuple:
    """The state of the data the measurements were made on (profile, folder, checksums)."""
    return profile, str(data_folder(data_root).resolve()), _key(profile, data_root)


def measure_all(profile: str = "paper", data_root=None) -> dict:
    """``{claim id: measurement}`` of every claim, from the shards and records of ``profile``;
    a claim whose page has no finished shard is absent (no data)."""
    key = cache_key(profile, data_root)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = _measure(registry.CLAIMS + registry.OWN, Inputs(profile, data_root))
    return _CACHE[key]


def page(name: str, profile: str = "paper", data_root=None) -> dict:
    """``{claim id: measurement}`` of the claims page ``name`` shows (what its notebook displays)."""
    claims = [c for c in registry.CLAIMS + registry.OWN if c.notebook == name]
    if not claims:
        raise ValueError(f"page {name!r} shows no claim; pages with claims: "
                         f"{', '.join(dict.fromkeys(c.notebook for c in registry.CLAIMS + registry.OWN))}")
    key = cache_key(profile, data_root)
    if key in _CACHE:
        return {c.id: _CACHE[key][c.id] for c in claims if c.id in _CACHE[key]}
    return _measure(claims, Inputs(profile, data_root))


def measurement(claim, profile: str = "paper", *, data_root=None) -> dict | None:
    """The measurement of ``claim`` (a Claim or its id), computed from the committed shards and
    benchmark records by its measure; None when nothing it reads exists."""
    claim = registry.get(claim) if isinstance(claim, str) else claim
    m = measure_all(profile, data_root).get(claim.id)
    nothing = m is not None and (m.get("value") in ({}, None) or (isinstance(m["value"], float) and math.isnan(m["value"])))
    if m is None or (nothing and not m.get("complete", True)):      # nothing it needs exists yet
        return None
    return m
