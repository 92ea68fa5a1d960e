"""The kinds of pre-registered band (``reference/preregistration.md``): each decides
"reproduced" for one kind of claim (``check``), says what it accepts (``describe``) and,
where partial data can already refute a claim, says so (``fails_already``).  Each claim's
declaration (in its area's ``claims`` module) gives it one of them.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Part", "part", "off_band", "Near", "Points", "AllWithin", "Holds", "Ratio", "Ratios", "AtMost", "Protocol", "NearEach",
           "Percent", "Below"]


@dataclass(frozen=True)
class Part:
    """One judged (or, with ``judged=False``, shown) quantity of a claim: its name, the paper's
    value, the measured one (None: not measured), the band in words, and whether it holds."""
    name: str
    paper: object
    measured: object
    band: str
    holds: bool | None
    judged: bool = True


def part(name, paper, v, key, band: str, ok) -> Part:
    """The part ``name`` of a value dict ``v`` (``key`` in it), judged by ``ok(paper, measured)``."""
    x = v.get(key) if isinstance(v, dict) else None
    return Part(name, paper, x, band, None if x is None else bool(ok(paper, x)))


def off_band(v: dict, paper: dict, ok) -> list[str]:
    """``outside`` of a band of named parts: each measured part that fails ``ok(paper,
    measured)``, as "name measured (paper value)"."""
    return [f"{k} {v[k]:.4g} (paper {p:g})" for k, p in paper.items() if k in v and not ok(p, v[k])]


@dataclass(frozen=True)
class Near:
    """Median completion time within +-30 % of the paper's value; a paper value at the
    500-slot cap needs a measured median >= 450."""
    paper: float
    rel: float = 0.30

    def check(self, v) -> bool:
        return v >= 450 if self.paper >= 500 else abs(v - self.paper) <= self.rel * self.paper

    def describe(self) -> str:
        return ">= 450 slots" if self.paper >= 500 else \
            f"{self.paper * (1 - self.rel):g} to {self.paper * (1 + self.rel):g} slots"

    def parts(self, v) -> list[Part]:
        return [Part("median", self.paper, v, self.describe(), None if v is None else self.check(v))]


@dataclass(frozen=True)
class Points:
    """Percentages at named settings, each within +-15 percentage points."""
    paper: dict
    pp: float = 15.0

    def check(self, v) -> bool:
        return set(self.paper) <= set(v) and all(abs(v[k] - p) <= self.pp for k, p in self.paper.items())

    def describe(self) -> str:
        return "; ".join(f"{k}: {p - self.pp:g} to {p + self.pp:g} %" for k, p in self.paper.items())

    def fails_already(self, v) -> bool:  # a reduction below its band only drops with more comparators
        return any(v[k] < p - self.pp for k, p in self.paper.items() if k in v)

    def outside(self, v) -> list[str]:
        return off_band(v, self.paper, lambda p, x: abs(x - p) <= self.pp)

    def parts(self, v) -> list[Part]:
        return [part(k, p, v, k, f"{p - self.pp:g} to {p + self.pp:g} %", lambda p, x: abs(x - p) <= self.pp)
                for k, p in self.paper.items()]


@dataclass(frozen=True)
class AllWithin:
    """A stated range of percentages ("between 14 % and 41 % at every level"): every
    setting's value within the range widened by +-15 percentage points."""
    lo: float
    hi: float
    pp: float = 15.0
    settings: int = 5

    def check(self, v) -> bool:
        return len(v) >= self.settings and all(self.lo - self.pp <= x <= self.hi + self.pp for x in v.values())

    def describe(self) -> str:
        return f"every setting {self.lo - self.pp:g} to {self.hi + self.pp:g} %"

    def fails_already(self, v) -> bool:
        return any(x < self.lo - self.pp for x in v.values())

    def parts(self, v) -> list[Part]:
        band = f"{self.lo - self.pp:g} to {self.hi + self.pp:g} %"
        return [Part(k, f"{self.lo:g}-{self.hi:g}", x, band, self.lo - self.pp <= x <= self.hi + self.pp)
                for k, x in (v or {}).items()] or [Part("every setting", f"{self.lo:g}-{self.hi:g}", None, band, None)]


@dataclass(frozen=True)
class Holds:
    """"At every setting" / "monotone": holds in every case counted (k of n)."""
    what: str = "holds in every case"

    def check(self, v) -> bool:
        return v["of"] > 0 and v["holds"] == v["of"]

    def describe(self) -> str:
        return self.what

    def fails_already(self, v) -> bool:  # a counterexample stays one whatever is added
        return v["holds"] < v["of"]

    def parts(self, v) -> list[Part]:
        got = None if not isinstance(v, dict) else f"{v['holds']} of {v['of']}"
        return [Part("cases that hold", "all", got, self.what, None if got is None else self.check(v))]


@dataclass(frozen=True)
class Ratio:
    """A ratio stated in the paper, within a factor 2, for each named item."""
    paper: float
    items: tuple
    factor: float = 2.0

    def check(self, v) -> bool:
        return set(self.items) <= set(v) and all(self.paper / self.factor <= v[k] <= self.paper * self.factor
                                                 for k in self.items)

    def describe(self) -> str:
        return f"{', '.join(self.items)}: x{self.paper / self.factor:g} to x{self.paper * self.factor:g}"

    def parts(self, v) -> list[Part]:
        band = f"x{self.paper / self.factor:g} to x{self.paper * self.factor:g}"
        return [part(k, self.paper, v, k, band, lambda p, x: p / self.factor <= x <= p * self.factor)
                for k in self.items]


@dataclass(frozen=True)
class Ratios:
    """Several stated ratios, each within a factor 2."""
    paper: dict
    factor: float = 2.0

    def check(self, v) -> bool:
        return set(self.paper) <= set(v) and all(p / self.factor <= v[k] <= p * self.factor
                                                 for k, p in self.paper.items())

    def describe(self) -> str:
        return "; ".join(f"{k}: x{p / self.factor:.3g} to x{p * self.factor:.3g}" for k, p in self.paper.items())

    def parts(self, v) -> list[Part]:
        return [part(k, p, v, k, f"x{p / self.factor:.3g} to x{p * self.factor:.3g}",
                     lambda p, x: p / self.factor <= x <= p * self.factor) for k, p in self.paper.items()]


@dataclass(frozen=True)
class AtMost:
    """Wall-clock (hardware dependent): each measured time <= the paper's value."""
    paper: dict          # label -> seconds

    def check(self, v) -> bool:
        return set(self.paper) <= set(v) and all(v[k] <= p for k, p in self.paper.items())

    def describe(self) -> str:
        return "; ".join(f"{k} <= {_seconds(p)}" for k, p in self.paper.items())

    def fails_already(self, v) -> bool:
        return any(v[k] > p for k, p in self.paper.items() if k in v)

    def outside(self, v) -> list[str]:
        return off_band(v, self.paper, lambda p, x: x <= p)

    def parts(self, v) -> list[Part]:
        return [part(k, p, v, k, f"<= {_seconds(p)}", lambda p, x: x <= p) for k, p in self.paper.items()]


@dataclass(frozen=True)
class Protocol:
    """A statement of method: reproduced when the measurement followed it (recorded)."""
    what: str

    def check(self, v) -> bool:
        return bool(v.get("followed"))

    def describe(self) -> str:
        return self.what

    def parts(self, v) -> list[Part]:
        got = None if not isinstance(v, dict) else bool(v.get("followed"))
        return [Part("protocol followed", True, got, self.what, got)]


@dataclass(frozen=True)
class NearEach:
    """Several completion times (slots), each within ``Near``'s band of the paper's value."""
    paper: dict

    def check(self, v) -> bool:
        return set(self.paper) <= set(v) and all(Near(p).check(v[k]) for k, p in self.paper.items())

    def describe(self) -> str:
        return "; ".join(f"{k}: {Near(p).describe()}" for k, p in self.paper.items())

    def fails_already(self, v) -> bool:  # a value outside its band stays outside
        return any(not Near(p).check(v[k]) for k, p in self.paper.items() if k in v)

    def outside(self, v) -> list[str]:
        return off_band(v, self.paper, lambda p, x: Near(p).check(x))

    def parts(self, v) -> list[Part]:
        return [part(k, p, v, k, Near(p).describe(), lambda p, x: Near(p).check(x)) for k, p in self.paper.items()]


@dataclass(frozen=True)
class Percent:
    """One percentage within +-15 percentage points.  No ``fails_already``: a "largest
    reduction" can still grow when a missing setting arrives."""
    paper: float
    pp: float = 15.0

    def check(self, v) -> bool:
        return abs(v - self.paper) <= self.pp

    def describe(self) -> str:
        return f"{self.paper - self.pp:g} to {self.paper + self.pp:g} %"

    def parts(self, v) -> list[Part]:
        ok = v is not None and v == v
        return [Part("reduction %", self.paper, v if ok else None, self.describe(), self.check(v) if ok else None)]


@dataclass(frozen=True)
class Below:
    """Measured quantities each at most a limit the claim itself states (a growth order,
    an inequality's slack, an agreement tolerance); ``what`` names the band's kind."""
    limits: dict
    what: str

    def check(self, v) -> bool:
        return set(self.limits) <= set(v) and all(v[k] <= p for k, p in self.limits.items())

    def describe(self) -> str:
        return f"{self.what}: " + "; ".join(f"{k} <= {p:g}" for k, p in self.limits.items())

    def fails_already(self, v) -> bool:
        return any(v[k] > p for k, p in self.limits.items() if k in v)

    def parts(self, v) -> list[Part]:
        return [part(k, p, v, k, f"<= {p:g}", lambda p, x: x <= p) for k, p in self.limits.items()]


def _seconds(s: float) -> str:
    return f"{s * 1e3:.3g} ms" if s < 1 else f"{s:.4g} s"
