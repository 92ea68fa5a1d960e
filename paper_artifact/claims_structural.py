"""The bands of Fig. 6 (c, d, e)'s claims (R3, R4, R5, H3), transcribed from
``reference/preregistration.md`` (fixed before any result existed): a median within +-30 % of the paper's
(>= 450 slots where the paper's is the 500 cap), a rate within +-20 percentage points, a
wall-clock time at most the paper's.  ``claims.py`` adds them to the registry;
``structural.py`` measures them.  Nothing here imports ``claims`` (which may run as
``__main__``): its median band, ``Near``, is passed in."""
from __future__ import annotations

from dataclasses import dataclass, field

from .bands import Part, part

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
    # quantities whose kind the pre-registration names no band for (a distance, a clearance, a
    # quartile): judged within +-30 % of the paper's value, the band of a stated median
    open: dict = field(default_factory=dict)
    flags: dict = field(default_factory=dict)   # stated comparisons ("two AAVs fly less")
    beside: tuple = ()                         # measured and shown, not judged (a re-timing)

    def _bands(self):
        for k, p in self.medians.items():
            yield k, p, self.near(p).describe(), lambda p, x: self.near(p).check(x)
        for k, p in self.rates.items():
            yield k, p, f"{max(p - self.pp, 0):g} to {min(p + self.pp, 100):g} %", lambda p, x: abs(x - p) <= self.pp
        for k, p in self.times.items():
            yield k, p, f"<= {p:g} s", lambda p, x: x <= p
        for k, p in self.open.items():
            lo, hi = sorted((p - 0.3 * abs(p), p + 0.3 * abs(p)))
            yield k, p, f"{lo:.3g} to {hi:.3g} (no pre-registered band kind: +-30 % applied)", \
                lambda p, x: abs(x - p) <= 0.3 * abs(p)
        for k, e in self.flags.items():
            yield k, e, f"{k} is {e}", lambda p, x: x is p

    def _ok(self, v) -> dict:
        return {k: ok(p, v[k]) for k, p, _, ok in self._bands() if k in v}

    def check(self, v) -> bool:
        ok = self._ok(v)
        return len(ok) == len(list(self._bands())) and all(ok.values())

    def outside(self, v) -> list[str]:
        """The measured quantities outside their band, each with its value and the paper's."""
        paper = {k: p for k, p, _, _ in self._bands()}
        return [f"{k} {v[k]:.4g} (paper {paper[k]:g})" if not isinstance(v[k], bool) else f"{k} is {v[k]}"
                for k, good in self._ok(v).items() if not good]

    def describe(self) -> str:
        return "; ".join(f"{k}: {band}" if not band.startswith(k) else band for k, _, band, _ in self._bands())

    def parts(self, v) -> list[Part]:
        out = [part(k, p, v, k, band, ok) for k, p, band, ok in self._bands()]
        return out + [Part(k, None, v.get(k), "shown beside, not judged", None, judged=False)
                      for k in self.beside if isinstance(v, dict) and k in v]


def structural_wired(Near) -> dict:
    """``{claim id: (band, notebook, figure)}`` for ``claims._WIRED``."""
    return {
        "R3": (Stress(Near, medians={"median one": 500.0, "median two": 50.0},
                      rates={"success one": 40.0, "success two": 84.0},
                      open={"fleet distance one": 14.6, "fleet distance two": 10.7},
                      flags={"two fly less": True}), _NB, _FIG),
        "R4": (Stress(Near, medians={"median unaware": 500.0, "median aware": 46.0},
                      rates={"safe unaware": 20.0, "safe aware": 100.0, "collision unaware": 80.0,
                             "collision aware": 0.0},
                      open={"clearance unaware": -0.95, "clearance aware": 0.48}), _NB, _FIG),
        "R5": (Stress(Near, medians={"median": 65.0}, rates={"complete %": 100.0},
                      times={"pretrain seconds": 453.0, "rollout seconds": 0.085},
                      open={"q25": 57.0, "q75": 97.0}, beside=("pretrain seconds timed alone",)), _NB, _FIG),
        "H3": (Stress(Near, rates={"complete %": 100.0}), _NB, _FIG),
    }
