"""The claim type and the claims registry.

A claim (``Claim``) is declared once, in its area's module, beside the measure that computes
it: its id, the paper's section, statement and numbers, its pre-registered band (each part of
a compound claim its own part, ``bands.Part``), the page that shows it, the experiments it
reads, its measure and which side of the band favours the paper's conclusion.  The areas
``register`` their claims the way the method files describe their methods; ``CLAIMS`` (the
paper's, in the order of ``reference/preregistration.md``) and ``OWN`` (the artifact's own
hypotheses) read the registry.

Bands are transcribed from ``reference/preregistration.md``, where they were fixed before
any result existed; nothing here is adjusted to a measurement.  A measurement
``m = {"value", "summary", "complete", "missing"}`` (``judge.measurement``) is judged by
``verdict``, one of

* ``reproduced`` / ``not reproduced``: measured on complete data, inside / outside the band;
* ``incomplete``: measured, but some method or setting the claim needs has no result yet
  (the value shown is provisional and gets no verdict), unless the partial data already
  decide against the claim (a counterexample to "at every setting"; a reduction already
  below its band, which more comparators can only lower): then ``not reproduced``;
* ``no data``: nothing measured yet.

``reading`` adds, by rule, whether a claim outside its band misses on the favourable side
(stronger than stated) or the other (weaker than stated, fails), or only within noise.

The notebooks' records, ``data/<profile>/measured/<notebook>.json``, say what a page showed
and which shards it read (``guard.stale``); no claim is read from them.  A file there that is
no notebook's, a record that is not valid JSON, or one whose values no longer match the
digest they were recorded with is an error naming the file (``records``).
"""
from __future__ import annotations

import importlib
import json
import pkgutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from paper_artifact.files import ROOT, data_folder
from paper_artifact.files import json_digest

__all__ = ["Claim", "CLAIMS", "OWN", "register", "get", "verdict", "reading", "READINGS", "records"]


# ---------------------------------------------------------------------------
# the claim type
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Claim:
    id: str
    where: str          # the paper's section ("own": the artifact's own hypothesis)
    statement: str
    paper: str          # the paper's value, as stated
    band: object
    notebook: str | None = None   # the page that shows it
    figure: str | None = None
    wall_clock: bool = False   # a time, from a benchmark record that names its machine
    # Which side of the band favours the paper's conclusion: "higher", "lower", None (a yes/no
    # statement: no side), or {substring of a part's name: side} for a compound claim (the
    # longest matching key decides).  ``reading`` derives "stronger" / "weaker than stated" from it.
    favours: object = None
    # ``measure(inputs) -> measurement``: computes the claim from ``judge.Inputs`` (the rows of
    # the experiments in ``reads``, verified through the manifest, and the benchmark records).
    measure: Callable | None = field(default=None, compare=False, repr=False)
    reads: tuple = ()
    # the sweep whose paired intervals tell whether an "L4V lowest" miss rests on ties
    ties: str | None = None
    # ``cause(value, ctx) -> text``: the measured cause the claims report gives when it is not
    # reproduced, beyond what its parts and the attribution study say
    cause: Callable | None = field(default=None, compare=False, repr=False)

    @property
    def own(self) -> bool:
        return self.where == "own"

    def side_of(self, part_name: str):
        if not isinstance(self.favours, dict):
            return self.favours
        keys = sorted((k for k in self.favours if k in part_name), key=len, reverse=True)
        return self.favours[keys[0]] if keys else self.favours.get("", None)

    def parts(self, value, beside=()) -> list:
        """The band's parts (``bands.Part``), judged on ``value``, then the other readings a
        measurement carries (``beside``: shown, not judged)."""
        from paper_artifact.claims.bands import Part
        return self.band.parts(value) + [Part(b["name"], None, b["value"], "another reading, not judged", None,
                                              judged=False) for b in beside]


# ---------------------------------------------------------------------------
# the registry
# ---------------------------------------------------------------------------

_REGISTRY: dict = {}
# reference/preregistration.md's order: the sweeps, the compute table, Fig. 4, Fig. 5, Fig. 6,
# the theory, the headline; the artifact's own hypotheses last
_ORDER = "STAEVRPHX"
_LOADED: list = []


def register(*claims: Claim) -> tuple:
    """Add ``claims`` to the registry (an area module calls it once, when imported)."""
    for c in claims:
        if not isinstance(c, Claim):
            raise TypeError(f"register: {c!r} is not a Claim")
        if c.id in _REGISTRY and _REGISTRY[c.id] is not c:
            raise ValueError(f"claim {c.id!r} declared twice")
        if c.id[:1] not in _ORDER or not c.id[1:].isdigit():
            raise ValueError(f"claim id {c.id!r}: expected a letter of {_ORDER} and a number")
        _REGISTRY[c.id] = c
    return claims


def _load() -> list:
    """Every declared claim, in order.  The first call imports every area's ``claims`` module
    (found by name under ``areas/``, as ``runs.specs`` finds the areas' experiments), each of
    which registers its claims."""
    if not _LOADED:
        _LOADED.append(True)
        areas = importlib.import_module(__name__.rsplit(".", 2)[0] + ".areas")
        for info in sorted(pkgutil.walk_packages(areas.__path__, areas.__name__ + "."), key=lambda i: i.name):
            if info.name.rpartition(".")[2] == "claims":
                importlib.import_module(info.name)
    return sorted(_REGISTRY.values(), key=lambda c: (_ORDER.index(c.id[0]), int(c.id[1:])))


def __getattr__(name: str):
    if name == "CLAIMS":         # the paper's claims
        return [c for c in _load() if not c.own]
    if name == "OWN":            # the artifact's own hypotheses: judged and guarded, reported apart
        return [c for c in _load() if c.own]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def get(claim_id: str) -> Claim:
    every = {c.id: c for c in _load()}
    if claim_id not in every:
        raise ValueError(f"unknown claim {claim_id!r}; valid: {', '.join(every)}")
    return every[claim_id]


# ---------------------------------------------------------------------------
# verdicts and readings
# ---------------------------------------------------------------------------

def notebooks() -> set:
    """The notebooks that may record measurements: those rendered, and those claims name."""
    from paper_artifact.runs.pages import NOTEBOOKS
    return set(NOTEBOOKS) | {c.notebook for c in _load() if c.notebook}


def records(profile: str = "paper", *, data_root=None) -> dict:
    """``{notebook: record}`` of ``data/<profile>/measured/``, each verified: a file that is
    no notebook's record, invalid JSON, a record of another notebook or profile, or values
    that differ from their digest raise ``ValueError`` naming the file."""
    data_root = data_folder(data_root)
    folder, known, out = data_root / profile / "measured", notebooks(), {}
    for path in sorted(folder.glob("*")) if folder.is_dir() else []:
        if path.name.endswith(".tmp"):      # a concurrent or interrupted write (files.clean_stale)
            continue
        name = path.relative_to(ROOT) if path.resolve().is_relative_to(ROOT) else path
        if path.suffix != ".json" or path.stem not in known:
            raise ValueError(f"{name}: not a notebook's record (measured/ holds <notebook>.json for "
                             f"{', '.join(sorted(known))}); remove it")
        try:
            rec = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ValueError(f"{name}: not valid JSON ({err})") from None
        if not isinstance(rec, dict) or rec.get("notebook") != path.stem or rec.get("profile") != profile:
            raise ValueError(f"{name}: records notebook {rec.get('notebook') if isinstance(rec, dict) else None!r}"
                             f" of profile {rec.get('profile') if isinstance(rec, dict) else None!r}, "
                             f"expected {path.stem!r} of {profile!r}")
        if rec.get("values_sha256") != json_digest(rec.get("values")):
            raise ValueError(f"{name}: its values do not match the digest they were recorded with "
                             "(edited by hand?); re-render the notebook")
        out[path.stem] = rec
    return out


def verdict(claim: Claim | str, m: dict | None) -> str:
    claim = get(claim) if isinstance(claim, str) else claim
    if m is None:
        return "no data"
    if not m.get("complete", True):
        # Some claims are already decided by part of the data: "L4V lowest at every setting"
        # fails on one counterexample, and a reduction against the strongest comparator can
        # only shrink when more comparators arrive.  Those bands say so (fails_already).
        fails = getattr(claim.band, "fails_already", None)
        return "not reproduced" if fails is not None and fails(m["value"]) else "incomplete"
    return "reproduced" if claim.band.check(m["value"]) else "not reproduced"


READINGS = ("reproduced", "stronger than stated", "weaker than stated", "fails", "within noise",
            "incomplete", "no data")


def _number(x):
    if isinstance(x, bool) or x is None:
        return None
    if isinstance(x, (int, float)):
        return float(x)
    if isinstance(x, str) and "-" in x.strip("-"):      # a stated range "14-41": its middle
        lo, hi = x.split("-", 1)
        try:
            return (float(lo) + float(hi)) / 2
        except ValueError:
            return None
    return None


def part_side(claim: Claim, p) -> str:
    """Where an outside part lies relative to the paper's conclusion: "favourable",
    "unfavourable", or "no side" (a yes/no statement, or a claim without a declared side)."""
    side, a, b = claim.side_of(p.name), _number(p.measured), _number(p.paper)
    if side is None or a is None or b is None:
        return "no side"
    return "favourable" if (a > b) == (side == "higher") else "unfavourable"


def reading(claim: Claim | str, m: dict | None, ctx: dict | None = None) -> tuple[str, str]:
    """``(reading, direction)`` of a claim, derived by rule from its verdict and parts:
    *reproduced* (inside its band); *stronger than stated* (outside only on the side that
    favours the paper's conclusion: it stands, the number differs); *weaker than stated*
    (outside on the other side); *fails* (a yes/no part does not hold); *within noise* (an
    "L4V lowest" claim whose every failing setting is a tie within its paired interval, from
    ``ctx``, the evidence context).  The direction is "inside", "favourable", "unfavourable",
    "mixed" or "no side".  Pre-registered verdicts are unchanged by this reading."""
    claim = get(claim) if isinstance(claim, str) else claim
    v = verdict(claim, m)
    if v in ("no data", "incomplete"):
        return v, ""
    if v == "reproduced":
        return "reproduced", "inside"
    sides = {part_side(claim, p) for p in claim.parts(m["value"]) if p.judged and p.holds is False}
    if claim.ties is not None and ctx is not None:
        st = ctx["stats"]["here"].get(claim.ties)
        if st is not None and len(st) and not st.lowest.str.startswith("reversal").any():
            return "within noise", "no side"
    if "no side" in sides or not sides:
        return "fails", "no side"
    if sides == {"favourable"}:
        return "stronger than stated", "favourable"
    return "weaker than stated", "unfavourable" if sides == {"unfavourable"} else "mixed"
