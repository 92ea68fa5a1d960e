"""The bands and registry entries of Fig. 4's claims (A1, A2, E1-E4), transcribed from
``reference/preregistration.md`` (fixed before any result existed).  ``claims.py`` adds them to the
registry; ``alloc_energy.py`` measures them.  Nothing here imports ``claims`` (which may
run as ``__main__``): the one shared band kind, ``Points``, is passed in."""
from __future__ import annotations

from dataclasses import dataclass

from .bands import Part, off_band, part

__all__ = ["Counts", "WithinShare", "Within", "Flag", "fig4_claims"]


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


_A, _FIG = "fig_alloc_energy", "fig_alloc_energy"


def fig4_claims(Points) -> list[tuple]:
    """``(id, where, statement, paper, band, notebook, figure)`` of each claim."""
    return [
        ("A1", "VI-F", "Learned allocation cuts median completion time by 22 % (K=4) and 29 % (K=8) vs equal split",
         "22 % / 29 %", Points({"K=4": 22.0, "K=8": 29.0}), _A, _FIG),
        ("A2", "VI-F", "Improvement in 4 of 5 pairs at each K; one K=4 learned run reaches the cap; one K=8 pair regresses",
         "4/5, 4/5", Counts({"improved K=4": 4, "improved K=8": 4, "learned capped K=4": 1,
                             "regressed K=8": 1}), _A, _FIG),
        ("E1", "VI-I", "At gamma=1e-4, 4 of 5 instances improve vs gamma=0", "4 of 5",
         Counts({"improved at 1e-4": 4}), _A, _FIG),
        ("E2", "VI-I", "Medians move from 40 to 36 slots and from 674 to 606 energy units", "40->36, 674->606",
         WithinShare({"slots gamma=0": 40.0, "slots gamma=1e-4": 36.0, "energy gamma=0": 674.0,
                   "energy gamma=1e-4": 606.0}), _A, _FIG),
        ("E3", "VI-I", "Energy vs completion time lies on one line, R^2 = 1.000", "R^2 = 1.000",
         Within(1.0, 0.02), _A, _FIG),
        ("E4", "VI-I", "The energy trend is not monotone in gamma", "not monotone",
         Flag("monotone", False), _A, _FIG),
    ]
