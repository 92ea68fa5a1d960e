"""One home per claim: claim id -> the package function that measures it.

A claim with a function of its own is in ``measures.MEASURES``.  The claims of a figure
area are measured together, from the rows that area loads, by that area's one function,
which returns a record for each of them; it is registered here under every id it returns.
Each notebook calls the homes of its claims (``notebooks/*.ipynb`` name them; a test checks
it) and records what they return; ``claims`` judges those records.  Nothing else measures.
"""
from __future__ import annotations

from . import alloc_energy, compute, measures, stress, structural, sweeps

__all__ = ["HOMES", "AREAS", "home"]

# the functions that measure several claims at once, and the ids each returns
AREAS = {
    sweeps.notebook_claims: tuple(f"S{i}" for i in range(1, 15)),          # the broad sweeps
    compute.measure_claims: ("T1", "T2", "T3", "T4"),                        # the compute table
    alloc_energy.notebook_claims: ("A1", "A2", "E1", "E2", "E3", "E4"),      # Fig. 4
    stress.notebook_claims: ("R1", "R2", "R6"),                              # Fig. 6 a, b, f
    structural.notebook_claims: ("R3", "R4", "R5", "H3"),                    # Fig. 6 c, d, e
}


def _homes() -> dict:
    out = dict(measures.MEASURES)
    for fn, ids in AREAS.items():
        for i in ids:
            if i in out:
                raise ValueError(f"claim {i} has two homes: {out[i].__module__}.{out[i].__name__} "
                                 f"and {fn.__module__}.{fn.__name__}")
            out[i] = fn
    return out


HOMES = _homes()


def home(claim_id: str):
    """The function that measures claim ``claim_id``."""
    if claim_id not in HOMES:
        raise ValueError(f"claim {claim_id!r} has no registered measurement; registered: {', '.join(sorted(HOMES))}")
    return HOMES[claim_id]
