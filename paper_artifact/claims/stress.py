"""The band kind of Fig. 6's deployment panels (``areas.fig_stress.claims`` declares the claims, with
their values from ``reference/preregistration.md``): each median completion within ``Near``'s band (+-30 %;
a paper value at the 500 cap needs >= 450), each success rate within +-20 percentage
points, each stated change within +-15 points, and the stated monotone trend."""
from __future__ import annotations

from dataclasses import dataclass, field

from paper_artifact.claims.bands import Part, part

__all__ = ["Panel"]

RATE_PP, CHANGE_PP, OPEN_REL = 20.0, 15.0, 0.30


@dataclass(frozen=True)
class Panel:
    """A stress panel: ``median`` (slots), ``success %`` and ``change %`` per condition, and
    flags; reproduced when every part is inside its band.  ``near``: ``bands.Near``."""
    near: type
    median: dict
    success: dict
    change: dict = field(default_factory=dict)
    flags: dict = field(default_factory=dict)
    # quantities whose kind the pre-registration names no band for (a turn variation, a change
    # in slots): judged within +-OPEN_REL of the paper's value, the band of a stated median
    open: dict = field(default_factory=dict)

    def _parts(self):
        yield "median", self.median, lambda p, x: self.near(p).check(x)
        yield "success %", self.success, lambda p, x: abs(x - p) <= RATE_PP
        yield "change %", self.change, lambda p, x: abs(x - p) <= CHANGE_PP
        for key, paper in self.open.items():
            yield key, paper, lambda p, x: abs(x - p) <= OPEN_REL * abs(p)

    def _band(self, key, p) -> str:
        if key == "median":
            return self.near(p).describe()
        if key in self.open:
            lo, hi = sorted((p - OPEN_REL * abs(p), p + OPEN_REL * abs(p)))
            return f"{lo:.3g} to {hi:.3g} (no pre-registered band kind: +-30 % applied)"
        pp = RATE_PP if key == "success %" else CHANGE_PP
        return f"{p - pp:g} to {p + pp:g} %"

    def parts(self, v) -> list[Part]:
        out = [part(f"{key} {k}", p, v.get(key, {}) if isinstance(v, dict) else {}, k, self._band(key, p), ok)
               for key, paper, ok in self._parts() for k, p in paper.items()]
        return out + [part(k, e, v, k, f"{k} is {e}", lambda p, x: x is p) for k, e in self.flags.items()]

    def check(self, v) -> bool:
        for key, paper, ok in self._parts():
            got = v.get(key, {})
            if not set(paper) <= set(got) or not all(ok(p, got[k]) for k, p in paper.items()):
                return False
        return all(v.get(k) is expected for k, expected in self.flags.items())

    def outside(self, v) -> list[str]:
        """Every measured part outside its band (``median beta=0 29 slots``), flags included."""
        out = [f"{key} {k} {v[key][k]:.4g} (paper {p:g})" for key, paper, ok in self._parts()
               for k, p in paper.items() if k in v.get(key, {}) and not ok(p, v[key][k])]
        return out + [f"{k} is {v.get(k)}, not {e}" for k, e in self.flags.items() if k in v and v[k] is not e]

    def describe(self) -> str:
        parts = ["medians " + "; ".join(f"{k}: {self.near(p).describe()}" for k, p in self.median.items()),
                 "success " + "; ".join(f"{k}: {p - RATE_PP:g} to {p + RATE_PP:g} %" for k, p in self.success.items())]
        if self.change:
            parts.append("; ".join(f"{k}: {p - CHANGE_PP:g} to {p + CHANGE_PP:g} %" for k, p in self.change.items()))
        parts += [f"{k} is {e}" for k, e in self.flags.items()]
        return " | ".join(parts)
