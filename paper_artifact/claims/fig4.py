"""The band kinds Fig. 4's claims add (``areas.fig_alloc_energy.claims`` declares the claims, with
their values from ``reference/preregistration.md``): counts as stated, values within a share
of the paper's, one value within a margin, a yes/no flag."""
from __future__ import annotations

from dataclasses import dataclass

from paper_artifact.claims.bands import Part, off_band, part

__all__ = ["Counts", "WithinShare", "Within", "Flag"]


@dataclass(frozen=True)
class Counts:
    """Counts as stated: each named count equal to the paper's."""
    paper: dict

    def check(self, v) -> bool:
        return set(self.paper) <= set(v) and all(v[k] == p for k, p in self.paper.items())

    def describe(self) -> str:
        return "; ".join(f"{k} = {p}" for k, p in self.paper.items())

    def fails_already(self, v) -> bool:   # a count is final once its pairs all exist
        return any(v[k] != p for k, p in self.paper.items() if k in v)

    def outside(self, v) -> list[str]:
        return off_band(v, self.paper, lambda p, x: x == p)

    def parts(self, v) -> list[Part]:
        return [part(k, p, v, k, f"= {p} (an exact count: the pre-registration names no band kind for counts)",
                     lambda p, x: x == p) for k, p in self.paper.items()]


@dataclass(frozen=True)
class WithinShare:
    """Several medians (slots or energy), each within +-30 % of the paper's value (no cap rule:
    ``bands.NearEach`` is the one for completion times that may sit at the 500-slot cap)."""
    paper: dict
    rel: float = 0.30

    def check(self, v) -> bool:
        return set(self.paper) <= set(v) and all(abs(v[k] - p) <= self.rel * p for k, p in self.paper.items())

    def describe(self) -> str:
        return "; ".join(f"{k}: {p * (1 - self.rel):.4g} to {p * (1 + self.rel):.4g}" for k, p in self.paper.items())

    def outside(self, v) -> list[str]:
        return off_band(v, self.paper, lambda p, x: abs(x - p) <= self.rel * p)

    def parts(self, v) -> list[Part]:
        return [part(k, p, v, k, f"{p * (1 - self.rel):.4g} to {p * (1 + self.rel):.4g}"
                     + (" (energy: no pre-registered band kind; +-30 % applied)" if k.startswith("energy") else ""),
                     lambda p, x: abs(x - p) <= self.rel * p) for k, p in self.paper.items()]


@dataclass(frozen=True)
class Within:
    """A fit statistic within an absolute tolerance (R^2 within 0.02)."""
    paper: float
    tol: float = 0.02

    def check(self, v) -> bool:
        return abs(v - self.paper) <= self.tol

    def describe(self) -> str:
        return f"{self.paper - self.tol:g} to {self.paper + self.tol:g}"

    def parts(self, v) -> list[Part]:
        return [Part("R^2", self.paper, v, self.describe(), None if v is None else self.check(v))]


@dataclass(frozen=True)
class Flag:
    """A yes/no statement ("not monotone"): reproduced when the measured flag equals it."""
    key: str
    expected: bool

    def check(self, v) -> bool:
        return bool(v[self.key]) == self.expected

    def describe(self) -> str:
        return f"{self.key} is {self.expected}"

    def parts(self, v) -> list[Part]:
        return [part(self.key, self.expected, v, self.key, self.describe(), lambda p, x: bool(x) == p)]
