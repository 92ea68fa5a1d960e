"""Fig. 4's claims: learned allocation under fading (A1, A2, from ``alloc_paired``) and the
energy weight gamma (E1-E4, from ``energy_gamma``), measured by ``alloc_energy``."""
from __future__ import annotations

from paper_artifact.areas.fig_alloc_energy import alloc_energy as ae
from paper_artifact.claims.bands import Points
from paper_artifact.claims.registry import Claim, register
from paper_artifact.claims.fig4 import Counts, Flag, Within, WithinShare

__all__ = ["CLAIMS", "REDUCTION", "COUNTS", "MEDIANS", "LINE"]

PAGE = "fig_alloc_energy"


def _alloc(fn):
    def measure(inputs) -> dict:
        table, missing = inputs.load("alloc_paired")
        return fn(table, missing)
    return measure


def _energy(fn):
    def measure(inputs) -> dict:
        rows, missing = inputs.load("energy_gamma")
        return fn(inputs.memo("energy points", lambda: ae.energy_points(rows)), missing)
    return measure


def _fig4(cid, where, statement, paper, band, measure, favours=None):
    return Claim(cid, where, statement, paper, band, PAGE, PAGE, favours=favours, measure=measure,
                 reads=("alloc_paired",) if cid.startswith("A") else ("energy_gamma",))


REDUCTION = _fig4("A1", "VI-F", "Learned allocation cuts median completion time by 22 % (K=4) and 29 % (K=8) "
                  "vs equal split", "22 % / 29 %", Points({"K=4": 22.0, "K=8": 29.0}), _alloc(ae.measure_A1),
                  favours="higher")
COUNTS = _fig4("A2", "VI-F", "Improvement in 4 of 5 pairs at each K; one K=4 learned run reaches the cap; one K=8 "
               "pair regresses", "4/5, 4/5", Counts({"improved K=4": 4, "improved K=8": 4, "learned capped K=4": 1,
                                                     "regressed K=8": 1}), _alloc(ae.measure_A2),
               favours={"improved": "higher", "capped": "lower", "regressed": "lower"})
MEDIANS = _fig4("E2", "VI-I", "Medians move from 40 to 36 slots and from 674 to 606 energy units", "40->36, 674->606",
                WithinShare({"slots gamma=0": 40.0, "slots gamma=1e-4": 36.0, "energy gamma=0": 674.0,
                             "energy gamma=1e-4": 606.0}), _energy(ae.measure_E2),
                favours={"gamma=1e-4": "lower", "gamma=0": "higher"})
LINE = _fig4("E3", "VI-I", "Energy vs completion time lies on one line, R^2 = 1.000", "R^2 = 1.000",
             Within(1.0, 0.02), _energy(ae.measure_E3))
CLAIMS = register(
    REDUCTION, COUNTS,
    _fig4("E1", "VI-I", "At gamma=1e-4, 4 of 5 instances improve vs gamma=0", "4 of 5",
          Counts({"improved at 1e-4": 4}), _energy(ae.measure_E1), favours="higher"),
    MEDIANS, LINE,
    _fig4("E4", "VI-I", "The energy trend is not monotone in gamma", "not monotone",
          Flag("monotone", False), _energy(ae.measure_E4)),
)
