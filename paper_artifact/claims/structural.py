"""The band kind of Fig. 6 (c, d, e)'s claims (``areas.fig_stress.claims`` declares them, with their
values from ``reference/preregistration.md``): a median within +-30 % of the paper's
(>= 450 slots where the paper's is the 500 cap), a rate within +-20 percentage points, a
wall-clock time at most the paper's."""
from __future__ import annotations

from dataclasses import dataclass, field

from paper_artifact.claims.bands import Part, part

__all__ = ["Stress"]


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
