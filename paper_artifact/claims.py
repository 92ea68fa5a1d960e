"""The claims registry: every checkable claim of the paper, its pre-registered band (with
its parts), the side of the band that favours the paper's conclusion, and the page whose
function in ``judge.PAGES`` computes it from the committed shards.

Bands are transcribed from ``reference/preregistration.md``, where they were fixed
before any result existed; nothing here is adjusted to a measurement.  A measurement
``m = {"value", "summary", "complete", "missing"}`` (``measurement``) is judged by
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

``python -m paper_artifact.claims --profile paper`` writes the report (``CLAIMS.md`` and
the README's table of readings for the paper profile; ``data/<profile>/CLAIMS.md``
otherwise); ``--json`` prints every claim with its parts.  ``--check`` compares every claim's verdict and value with the committed
baseline and ``--update-baseline`` records today's as the new baseline (``guard.py``).
"""
from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from .files import ROOT
from .files import atomic_write, json_digest

__all__ = ["Claim", "CLAIMS", "OWN", "get", "measurement", "verdict", "report", "tally", "Near", "Points",
           "AllWithin", "Holds", "Ratio", "Ratios", "AtMost", "Protocol", "NearEach",
           "Percent", "Below"]


from .bands import (AllWithin, AtMost, Below, Holds, Near, NearEach, Percent, Points, Protocol,  # noqa: F401
                    Ratio, Ratios, _seconds)


# ---------------------------------------------------------------------------
# the registry
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Claim:
    id: str
    where: str          # the paper's section
    statement: str
    paper: str          # the paper's value, as stated
    band: object
    notebook: str | None = None   # the page whose claims function (judge.PAGES) measures it
    figure: str | None = None
    wall_clock: bool = False   # a time, from a benchmark record that names its machine
    # Which side of the band favours the paper's conclusion: "higher", "lower", None (a yes/no
    # statement: no side), or {substring of a part's name: side} for a compound claim (the
    # longest matching key decides).  ``reading`` derives "stronger" / "weaker than stated" from it.
    favours: object = None

    def side_of(self, part_name: str):
        if not isinstance(self.favours, dict):
            return self.favours
        keys = sorted((k for k in self.favours if k in part_name), key=len, reverse=True)
        return self.favours[keys[0]] if keys else self.favours.get("", None)

    def parts(self, value, beside=()) -> list:
        """The band's parts (``bands.Part``), judged on ``value``, then the other readings a
        measurement carries (``beside``: shown, not judged)."""
        from .bands import Part
        return self.band.parts(value) + [Part(b["name"], None, b["value"], "another reading, not judged", None,
                                              judged=False) for b in beside]


_AREA, _NOISE = "fig_area_noise", "fig_area_noise"
_DENS = _GAIN = "fig_density_gain"
_C = "tab_compute"

CLAIMS = [
    Claim("S1", "VI-C", "Area L in {5..25}: L4V has the lowest median completion time at every L",
          "5 of 5", Holds(), _AREA, "fig_area_noise"),
    Claim("S2", "VI-C", "Area: reduction vs the strongest comparator grows from 10 % (L=5) to 65 % (L=25)",
          "10 % / 65 %", Points({"5": 10.0, "25": 65.0}), _AREA, "fig_area_noise", favours="higher"),
    Claim("S3", "VI-C", "Area: A2C and DDPG completion times grow by roughly an order of magnitude, L=5 to 25",
          "x10", Ratio(10.0, ("a2c", "ddpg")), _AREA, "fig_area_noise", favours="higher"),
    Claim("S4", "VI-C", "Area: the average collection rate preserves the ordering of methods",
          "every L", Holds(), _AREA, "fig_area_noise"),
    Claim("S5", "VI-D", "Noise sigma^2 in {0.05..0.25}: L4V lowest median at every level",
          "5 of 5", Holds(), _NOISE, "fig_area_noise"),
    Claim("S6", "VI-D", "Noise: reduction vs the strongest comparator between 14 % and 41 % at every level",
          "14-41 %", AllWithin(14.0, 41.0), _NOISE, "fig_area_noise", favours="higher"),
    Claim("S7", "VI-D", "Noise: higher noise lengthens every method's mission (monotone)",
          "monotone", Holds(), _NOISE, "fig_area_noise"),
    Claim("S8", "VI-E", "Density K in {2..10}: L4V lowest median at every K",
          "5 of 5", Holds(), _DENS, "fig_density_gain"),
    Claim("S9", "VI-E", "Density: reduction 35 %-46 % vs the strongest comparator",
          "35-46 %", AllWithin(35.0, 46.0), _DENS, "fig_density_gain", favours="higher"),
    Claim("S10", "VI-E", "Density: average collection rate rises with K for all methods",
          "monotone", Holds(), _DENS, "fig_density_gain"),
    Claim("S11", "VI-H", "Gain eta in {0.5..2.5}: every method's completion time decreases monotonically",
          "monotone", Holds(), _GAIN, "fig_density_gain"),
    Claim("S12", "VI-H", "Gain: L4V lowest median at every eta", "5 of 5", Holds(), _GAIN, "fig_density_gain"),
    Claim("S13", "VI-H", "Gain: reduction 64 % at eta=0.5 narrowing to 13 % at eta=2.5",
          "64 % / 13 %", Points({"0.5": 64.0, "2.5": 13.0}), _GAIN, "fig_density_gain", favours="higher"),
    Claim("S14", "VI-H", "Gain: average collection rate rises with eta for every method",
          "monotone", Holds(), _GAIN, "fig_density_gain"),
    Claim("S15", "VI-A", "Default configuration (K=4, L=10): L4V median mission about 50 slots",
          "50 slots", Near(50.0), "l4v_default", "l4v_default_vs_bound", favours="lower"),
    Claim("T1", "VI-G", "L4V scenario optimisation 293 s; execution 53 ms", "293 s / 53 ms",
          AtMost({"l4v solve": 293.0, "l4v exec": 0.053}), _C, wall_clock=True, favours="lower"),
    Claim("T2", "VI-G", "GA solve 2369 s; DQN 887 s / 118 ms; A2C 2475 s / 131 ms; DDPG 3506 s / 111 ms; "
          "MPC solve 64 s", "see statement",
          AtMost({"ga solve": 2369.0, "dqn solve": 887.0, "dqn exec": 0.118, "a2c solve": 2475.0,
                  "a2c exec": 0.131, "ddpg solve": 3506.0, "ddpg exec": 0.111, "mpc solve": 64.0}),
          _C, wall_clock=True, favours="higher"),
    Claim("T3", "VI-G", "L4V execution is about 1.2e3 x faster than the MPC solve and 4.5e4 x faster than GA",
          "1.2e3 / 4.5e4", Ratios({"mpc solve / l4v exec": 1.2e3, "ga solve / l4v exec": 4.5e4}),
          _C, wall_clock=True, favours="higher"),
    Claim("T4", "VI-G", "Execution is the warmed median of 30 rollouts, scaled to the median mission length",
          "protocol", Protocol("measured with 30 warmed rollouts, scaled to the median mission length"),
          _C),
]


# The claims of Fig. 4-6, the theory and the headline: (id, section, statement, paper, band kind in
# words); ``_WIRED`` below gives each its band, page and figure.
_LATER = [
    ("V1", "VI-I", "Mission lengths on one shared instance: L4V 51, MPC 56, GA 118, DQN 201, DDPG 229, A2C 274",
     "51/56/118/201/229/274", "median completion +-30 %"),
    ("R1", "VI-J", "Channel mismatch nominal/mild/severe: medians 63/117/500; success 76/68/44 %; monotone",
     "63/117/500", "median +-30 %, success +-20 pp, monotone"),
    ("R2", "VI-J", "Observation faults: medians 57/56/49/49; success 80/84/88/92 %", "57/56/49/49",
     "median +-30 %, success +-20 pp"),
    ("R3", "VI-J", "One vs two AAVs: medians 500/50; success 40/84 %; fleet distance 14.6 vs 10.7",
     "500/50", "median +-30 % (cap >= 450), success +-20 pp"),
    ("R4", "VI-J", "No-fly region unaware/aware: medians 500/46; safe 20/100 %; collisions 80/0 %; "
     "clearance -0.95/0.48", "500/46", "median, rate bands"),
    ("R5", "VI-J", "Zero-shot policy on 1,600 layouts (453 s): all 60 complete; median 65 (IQR 57-97); 85 ms",
     "60/60, 65 slots", "rate +-20 pp, median +-30 %, wall-clock"),
    ("R6", "VI-J", "Heading smoothness beta: medians 60/67/67/57; success 84/72/80/92 %; turn variation -32 %",
     "60/67/67/57", "median +-30 %, rate +-20 pp, change +-15 pp"),
    ("P1", "IV", "Reverse-mode AD = explicit closed-loop adjoint = central finite differences",
     "agree", "agreement"),
    ("P2", "IV", "Open-loop Jacobian products grow at most linearly, the co-state at most quadratically",
     "linear / quadratic", "growth order"),
    ("P3", "V", "An exact-gradient step of small fixed size decreases J by >= (zeta/2)||grad J||^2",
     "descent", "inequality"),
    ("H1", "abstract", "Mission time reduced by up to 65 % against the baselines", "65 %",
     "percentage change +-15 pp"),
    ("H2", "abstract", "A default mission executes in 53 ms", "53 ms", "wall-clock <= paper"),
    ("H3", "abstract", "All 60 frozen-policy tests complete after pretraining on 1,600 layouts", "60/60",
     "rate +-20 pp"),
]
# Claims of that list measured since: their band (the kind named above, made concrete),
# notebook and figure.  P1's tolerance is torch.autograd.gradcheck's default rtol (the
# standard test that an analytic gradient agrees with finite differences); P2's limits are
# Proposition 2's orders; P3 is judged on the steps ``theory.JUDGED_RATIO`` calls small.
_WIRED = {
    "V1": (NearEach({"l4v": 51.0, "mpc": 56.0, "ga": 118.0, "dqn": 201.0, "ddpg": 229.0, "a2c": 274.0}),
           "fig_traj", "fig_traj"),
    "P1": (Below({"AD vs adjoint": 1e-3, "AD vs FD": 1e-3}, "agreement, relative difference"),
           "l4v_default", None),
    "P2": (Below({"product slope": 1.0, "co-state slope": 2.0, "slots above bound": 0},
                 "growth order (log-log slope)"), "l4v_default", "l4v_default_prop2_growth"),
    "P3": (Holds("holds at every step with zeta ||grad J||^2 <= 1e-3 J, in every case"), "l4v_default",
           "l4v_default_descent"),
    "H1": (Percent(65.0), "fig_density_gain", None),
    "H2": (AtMost({"l4v exec": 0.053}), "tab_compute", None),
}
from .claims_stress import stress_claims  # noqa: E402
_WIRED.update(stress_claims(Near))     # Fig. 6 a, b, f
from .claims_structural import structural_wired  # noqa: E402
_WIRED.update(structural_wired(Near))   # Fig. 6 (c, d, e): R3, R4, R5, H3
_WALL_CLOCK = {"H2"}   # a time from the execution record
# the side of each band that favours the paper's conclusion (Claim.favours)
_FAVOURS = {
    "V1": {"": "higher", "l4v": "lower"},                      # L4V short, its comparators long
    "A1": "higher", "A2": {"improved": "higher", "capped": "lower", "regressed": "lower"},
    "E1": "higher", "E2": {"gamma=1e-4": "lower", "gamma=0": "higher"},
    "R1": {"median": "lower", "success": "higher"}, "R2": {"median": "lower", "success": "higher"},
    "R3": {"median two": "lower", "success two": "higher", "distance two": "lower",
           "median one": "higher", "success one": "lower", "distance one": "higher"},
    "R4": {"median aware": "lower", "safe aware": "higher", "collision aware": "lower", "clearance aware": "higher",
           "median unaware": "higher", "safe unaware": "lower", "collision unaware": "higher",
           "clearance unaware": "lower"},
    "R5": {"complete": "higher", "median": "lower", "q25": "lower", "q75": "lower", "seconds": "lower"},
    "R6": {"median": "lower", "success": "higher", "change %": "lower", "turn variation": "lower",
           "slots change": "lower"},
    "P1": "lower", "P2": "lower", "H1": "higher", "H2": "lower", "H3": "higher",
}
CLAIMS += [Claim(i, w, s, p, *_WIRED[i], wall_clock=i in _WALL_CLOCK, favours=_FAVOURS.get(i))
           for i, w, s, p, _kind in _LATER]
from .claims_fig4 import fig4_claims  # noqa: E402
_at = next(i for i, c in enumerate(CLAIMS) if c.id == "V1")   # the order of reference/preregistration.md
CLAIMS[_at:_at] = [Claim(*c, favours=_FAVOURS.get(c[0])) for c in fig4_claims(Points)]

# The artifact's own hypotheses (the last section of reference/preregistration.md, bands
# fixed 2026-12-16, before any of their results): not claims of the paper, so not in
# CLAIMS (the paper's 38) nor in its tally; judged and guarded like them, reported apart.
OWN = [
    Claim("X1", "own", "GA with the released fitness channel and elitism, scored by the released GA's own "
          "evaluation formula: default (K=4, L=10) median within +-30 % of the released GA's 76.5 slots",
          "76.5 slots", Near(76.5), "attribution"),   # two-sided: no side favours a conclusion
    Claim("X2", "own", "Against that released-faithful GA, L4V's default reduction lies within 35 % +-15 pp",
          "35 %", Percent(35.0), "attribution", favours="higher"),
    Claim("X3", "own", "Against the released-faithful GA over the broad sweep, \"L4V lowest\" holds at every "
          "setting where L4V's paired difference to every other paper comparator is not within noise (95 % "
          "bootstrap interval of the paired median difference excludes 0)", "every such setting",
          Holds("holds at every setting decided beyond noise"), "attribution"),
]
_BY_ID = {c.id: c for c in CLAIMS + OWN}


def get(claim_id: str) -> Claim:
    if claim_id not in _BY_ID:
        raise ValueError(f"unknown claim {claim_id!r}; valid: {', '.join(_BY_ID)}")
    return _BY_ID[claim_id]


# ---------------------------------------------------------------------------
# measurements and verdicts
# ---------------------------------------------------------------------------

def notebooks() -> set:
    """The notebooks that may record measurements: those rendered, and those claims name."""
    from .pages import NOTEBOOKS
    return set(NOTEBOOKS) | {c.notebook for c in CLAIMS + OWN if c.notebook}


def records(profile: str = "paper", *, data_root=None) -> dict:
    """``{notebook: record}`` of ``data/<profile>/measured/``, each verified: a file that is
    no notebook's record, invalid JSON, a record of another notebook or profile, or values
    that differ from their digest raise ``ValueError`` naming the file."""
    data_root = Path(data_root) if data_root is not None else ROOT / "data"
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


def measurement(claim: Claim | str, profile: str = "paper", *, data_root=None) -> dict | None:
    """The measurement of ``claim``, computed from the committed shards (and the benchmark
    records, for timings and the theory checks) by its page's function (``judge.PAGES``);
    None when nothing it reads exists."""
    from . import judge
    claim = get(claim) if isinstance(claim, str) else claim
    m = judge.measure_all(profile, data_root).get(claim.id)
    nothing = m is not None and (m.get("value") in ({}, None) or (isinstance(m["value"], float) and m["value"] != m["value"]))
    if m is None or (nothing and not m.get("complete", True)):      # nothing it needs exists yet
        return None
    return m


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
# "L4V lowest at every setting": comparative claims whose failure may rest on ties
_LOWEST = {"S1": "sweep_area", "S5": "sweep_noise", "S8": "sweep_density", "S12": "sweep_gain"}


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
    if claim.id in _LOWEST and ctx is not None:
        st = ctx["stats"]["here"].get(_LOWEST[claim.id])
        if st is not None and len(st) and not st.lowest.str.startswith("reversal").any():
            return "within noise", "no side"
    if "no side" in sides or not sides:
        return "fails", "no side"
    if sides == {"favourable"}:
        return "stronger than stated", "favourable"
    return "weaker than stated", "unfavourable" if sides == {"unfavourable"} else "mixed"


def _md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        return "nan" if x != x else f"{x:.3g}"
    if isinstance(x, dict):
        if "holds" in x and "of" in x:
            return f"{x['holds']} of {x['of']}"
        return ", ".join(f"{k} {'/'.join(_fmt(u) for u in v.values()) if isinstance(v, dict) else _fmt(v)}"
                         for k, v in x.items() if not isinstance(v, list) and v != {})
    return str(x)


def _cut(text: str, n: int = 110) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[:n - 1].rsplit(" ", 1)[0] + " …"


def judged(profile: str = "paper", *, data_root=None) -> tuple[list[dict], dict]:
    """Every claim (the paper's, then the artifact's own), judged from the shards: id,
    statement, paper, verdict, reading, direction, summary, the measurement and its parts."""
    from . import evidence_report
    ctx = evidence_report.context(profile, data_root=data_root)
    out = []
    for c in CLAIMS + OWN:
        m = measurement(c, profile, data_root=data_root)
        r, direction = reading(c, m, ctx)
        parts = c.parts(None if m is None else m["value"], () if m is None else m.get("beside", ()))
        out.append({"claim": c, "m": m, "verdict": verdict(c, m), "reading": r, "direction": direction,
                    "parts": parts, "second": evidence_report.second_cell(c, ctx),
                    "why": evidence_report.why(c, verdict(c, m), ctx, m)})
    return out, ctx


def _plain(x):
    """JSON-ready: numpy scalars as Python numbers."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        return x.item()
    return x


def as_json(profile: str = "paper", *, data_root=None) -> list[dict]:
    """``[{"id", "verdict", "reading", "direction", "parts": [{"statement", "paper",
    "measured", "band", "holds", "judged"}]}]``, one object per claim."""
    rows, _ = judged(profile, data_root=data_root)
    return [_plain({"id": r["claim"].id, "statement": r["claim"].statement, "verdict": r["verdict"],
                    "reading": r["reading"], "direction": r["direction"],
                    "parts": [{"statement": p.name, "paper": p.paper, "measured": p.measured, "band": p.band,
                               "holds": p.holds, "judged": p.judged} for p in r["parts"]]}) for r in rows]


def _root(data_root) -> Path:
    return Path(data_root) if data_root is not None else ROOT / "data"


def _anchor(cid: str) -> str:
    return cid.lower()


def _section(r: dict) -> str:
    c, m = r["claim"], r["m"]
    src = "" if c.notebook is None else f" Page: [`{c.notebook}`](notebooks/executed/paper/{c.notebook}.html)" + (
        f", figure `{c.figure}`." if c.figure else ".")
    lines = [f'<a id="{_anchor(c.id)}"></a>', f"### {c.id}: {_md(c.statement)}", "",
             f"Paper ({c.where}): {_md(c.paper)}. Pre-registered verdict: **{r['verdict']}**; reading: "
             f"**{r['reading']}**" + (f" ({r['direction']})" if r["direction"] and r["direction"] != "inside" else "")
             + "." + src, ""]
    if m is not None:
        lines += [f"Measured: {_md(m['summary'])}"
                  + (f" (provisional; missing: {', '.join(m['missing'])})" if m.get("missing") else ""), ""]
    rows = [p for p in r["parts"]]
    if rows:
        lines += ["| part | paper | measured | band | holds |", "|---|---|---|---|---|"]
        lines += [f"| {_md(p.name)} | {_md(_fmt(p.paper))} | {_md(_fmt(p.measured))} | {_md(p.band)} | "
                  f"{'-' if p.holds is None else ('yes' if p.holds else '**no**')} |" for p in rows]
        lines.append("")
    if r["second"] not in ("", "–"):
        lines += [f"Against the released-faithful GA: {r['second']}.", ""]
    if r["why"]:
        lines += [f"Cause (measured): {_md(r['why'])}", ""]
    return "\n".join(lines) + "\n"


def _counts(rows) -> dict:
    by = {}
    for r in rows:
        by.setdefault(r["reading"], []).append(r["claim"].id)
    return {k: by[k] for k in READINGS if k in by}


def report(profile: str = "paper", *, data_root=None) -> str:
    """The claims report as Markdown: one short row per claim (id, claim, paper, measured,
    reading, link), then a section per claim with its parts, band, second verdict and cause,
    then the statistics behind the comparative claims."""
    from . import evidence_report
    rows, ctx = judged(profile, data_root=data_root)
    paper_rows = [r for r in rows if r["claim"] in CLAIMS]
    verdicts = {}
    for r in paper_rows:
        verdicts[r["verdict"]] = verdicts.get(r["verdict"], 0) + 1
    counts = _counts(paper_rows)
    head = (f"The paper's {len(CLAIMS)} checkable claims against this artifact's `{profile}`-profile results, each "
            "computed from the committed shards by `python -m paper_artifact.claims` (which writes this file). "
            "Pre-registered verdicts: " + ", ".join(f"{n} {k}" for k, n in sorted(verdicts.items())) + ".\n\n"
            "Reading, by rule: *reproduced* (inside its pre-registered band); *stronger than stated* (outside, "
            "on the side that favours the paper's conclusion: it stands, the number differs); *weaker than "
            "stated* (outside on the other side); *fails* (a yes/no part does not hold); *within noise* (an "
            "\"L4V lowest\" claim whose failing settings are all ties within their paired intervals). "
            "Readings: " + "; ".join(f"{k} {len(v)}" for k, v in counts.items()) + ". The reading categories were "
            "added after the results ([`reference/preregistration.md`](reference/preregistration.md), "
            "2026-12-22); the bands and verdicts are the pre-registered ones.\n\n")
    table = ["| id | claim | paper | measured | reading | details |", "|---|---|---|---|---|---|"]
    for r in paper_rows:
        c, m = r["claim"], r["m"]
        got = "-" if m is None else _cut(_fmt(m["value"]) if not isinstance(m["value"], (int, float))
                                         else _fmt(m["value"]), 100)
        table.append(f"| {c.id} | {_md(_cut(c.statement, 100))} | {_md(_cut(c.paper, 40))} | {_md(got)} | "
                     f"**{r['reading']}** | [{c.id}](#{_anchor(c.id)}) |")
    own = [r for r in rows if r["claim"] in OWN]
    own_table = ["| id | hypothesis | target | measured | reading | details |", "|---|---|---|---|---|---|"]
    own_table += [f"| {r['claim'].id} | {_md(_cut(r['claim'].statement, 100))} | {_md(r['claim'].paper)} | "
                  f"{_md(_cut(_fmt(r['m']['value']) if r['m'] else '-', 100))} | **{r['reading']}** | "
                  f"[{r['claim'].id}](#{_anchor(r['claim'].id)}) |" for r in own]
    moves = (_root(data_root) / profile / "claims-moves.md")
    moved = f"\n## Moves from the previous baseline\n\n{moves.read_text()}" if moves.exists() else ""
    return (head + "\n".join(table) + "\n" + moved + "\n## The artifact's own hypotheses (X1-X3)\n\nNot claims of the paper: "
            "pre-registered by this artifact (bands fixed 2026-12-16).\n\n" + "\n".join(own_table) + "\n"
            "\n## Claim by claim\n\n" + "\n".join(_section(r) for r in rows)
            + evidence_report.sections(ctx, profile, data_root=data_root))


def tally(profile: str = "paper", *, data_root=None) -> str:
    """The readings as a small table, the claims named under each (the README's first screen)."""
    rows, _ = judged(profile, data_root=data_root)
    paper_rows = [r for r in rows if r["claim"] in CLAIMS]
    meaning = {"reproduced": "inside the pre-registered band",
               "stronger than stated": "outside the band, on the side of the paper's conclusion",
               "weaker than stated": "outside the band, against the paper's conclusion",
               "fails": "a stated yes/no part does not hold",
               "within noise": "\"L4V lowest\" fails only on ties within the paired intervals",
               "incomplete": "a result it needs is missing", "no data": "nothing measured"}
    lines = [f"| {len(CLAIMS)} claims of the paper | n | which | means |", "|---|---|---|---|"]
    for k, ids in _counts(paper_rows).items():
        lines.append(f"| **{k}** | {len(ids)} | {', '.join(ids)} | {meaning[k]} |")
    return "\n".join(lines) + "\n"


_START, _END = "<!-- claims:start -->", "<!-- claims:end -->"


def write_report(profile: str = "paper", *, data_root=None, root: Path | None = None) -> list[Path]:
    """``CLAIMS.md`` and the README's tally of it (paper profile), or
    ``data/<profile>/CLAIMS.md`` (other profiles, so a smoke run never touches the
    committed report)."""
    root = Path(root) if root is not None else ROOT
    text = report(profile, data_root=data_root)
    if profile != "paper":
        path = (Path(data_root) if data_root is not None else root / "data") / profile / "CLAIMS.md"
        atomic_write(path, lambda tmp: Path(tmp).write_text("# Claims\n\n" + text))
        return [path]
    out = [root / "CLAIMS.md"]
    atomic_write(out[0], lambda tmp: Path(tmp).write_text("# Claims\n\n" + text))
    readme = root / "README.md"
    if readme.exists():
        body = readme.read_text()
        if _START in body and _END in body:
            new = re.sub(re.escape(_START) + ".*?" + re.escape(_END),
                         lambda _: f"{_START}\n{tally(profile, data_root=data_root)}{_END}", body, flags=re.S)
            atomic_write(readme, lambda tmp: Path(tmp).write_text(new))
            out.append(readme)
    return out


def main(argv=None) -> int:
    from .cli import Parser
    from .experiments import PROFILES
    from . import guard
    ap = Parser(prog="python -m paper_artifact.claims")
    ap.add_argument("--profile", default="paper", choices=list(PROFILES))
    what = ap.add_mutually_exclusive_group()
    what.add_argument("--check", action="store_true",
                      help="compare every claim's verdict and value with the committed baseline, and every "
                           "measured record's shards with the committed ones; exit 1 if any moved or is stale")
    what.add_argument("--json", action="store_true", help="print every claim, its verdict, reading and parts as JSON")
    what.add_argument("--update-baseline", action="store_true",
                      help="accept today's verdicts and values as the baseline (data/<profile>/claims-baseline.json)")
    args = ap.parse_args(argv)
    try:
        if args.json:
            print(json.dumps(as_json(args.profile), indent=1, default=float, allow_nan=True))
            return 0
        if args.check:
            found, old = guard.problems(args.profile), guard.stale(args.profile)
            for line in found + old:
                print(line, file=sys.stderr)
            print(f"{len(CLAIMS) + len(OWN)} claims, {len(found)} moved from the baseline; "
                  f"{len(old)} stale record(s)")
            return 1 if found or old else 0
        gone = guard.lost(args.profile)
        if gone:      # an input went missing: a report now would drop what the baseline judged
            ap.exit(1, f"{ap.prog}: error: {len(gone)} claim(s) can no longer be judged, nothing written: "
                       + "; ".join(gone) + "\n")
        paths = [guard.update_baseline(args.profile)] if args.update_baseline else write_report(args.profile)
    except ValueError as err:          # a damaged or unknown measured record: one line, nothing written
        ap.exit(1, f"{ap.prog}: error: {' '.join(str(err).split())}\n")
    for p in paths:
        print(p.relative_to(ROOT) if p.is_relative_to(ROOT) else p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
