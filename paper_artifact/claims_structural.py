"""The bands of Fig. 6 (c, d, e)'s claims (R3, R4, R5, H3), transcribed from
``paper-claims.md`` (fixed before any result existed): a median within +-30 % of the paper's
(>= 450 slots where the paper's is the 500 cap), a rate within +-20 percentage points, a
wall-clock time at most the paper's.  ``claims.py`` adds them to the registry;
``structural.py`` measures them.  Nothing here imports ``claims`` (which may run as
``__main__``): its median band, ``Near``, is passed in."""
from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Stress", "structural_wired"]

_NB = _FIG = "fig_stress"


@dataclass(frozen=True)
class Stress:
    """Named medians (``near``: the median band), rates (+-``pp`` percentage points) and
    wall-clock times (<= the paper's); reproduced when every named quantity is in its band.
    Quantities the paper states without a band kind (a fleet distance, a clearance) are
    reported, not judged."""
    near: object
    medians: dict = field(default_factory=dict)
    rates: dict = field(default_factory=dict)
    times: dict = field(default_factory=dict)
    pp: float = 20.0

    def _ok(self, v) -> dict:
        out = {k: self.near(p).check(v[k]) for k, p in self.medians.items() if k in v}
        out.update({k: abs(v[k] - p) <= self.pp for k, p in self.rates.items() if k in v})
        out.update({k: v[k] <= p for k, p in self.times.items() if k in v})
        return out

    def check(self, v) -> bool:
        ok = self._ok(v)
        return len(ok) == len(self.medians) + len(self.rates) + len(self.times) and all(ok.values())

    def outside(self, v) -> list[str]:
        """The measured quantities outside their band, each with its value and the paper's."""
        paper = {**self.medians, **self.rates, **self.times}
        return [f"{k} {v[k]:.4g} (paper {paper[k]:g})" for k, good in self._ok(v).items() if not good]

    def describe(self) -> str:
        parts = [f"{k}: {self.near(p).describe()}" for k, p in self.medians.items()]
        parts += [f"{k}: {max(p - self.pp, 0):g} to {min(p + self.pp, 100):g} %" for k, p in self.rates.items()]
        parts += [f"{k} <= {p:g} s" for k, p in self.times.items()]
        return "; ".join(parts)


def structural_wired(Near) -> dict:
    """``{claim id: (band, notebook, figure)}`` for ``claims._WIRED``."""
    return {
        "R3": (Stress(Near, medians={"median one": 500.0, "median two": 50.0},
                      rates={"success one": 40.0, "success two": 84.0}), _NB, _FIG),
        "R4": (Stress(Near, medians={"median unaware": 500.0, "median aware": 46.0},
                      rates={"safe unaware": 20.0, "safe aware": 100.0, "collision unaware": 80.0,
                             "collision aware": 0.0}), _NB, _FIG),
        "R5": (Stress(Near, medians={"median": 65.0}, rates={"complete %": 100.0},
                      times={"pretrain seconds": 453.0, "rollout seconds": 0.085}), _NB, _FIG),
        "H3": (Stress(Near, rates={"complete %": 100.0}), _NB, _FIG),
    }
