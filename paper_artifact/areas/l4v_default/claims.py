"""The ``l4v_default`` page's claims: the default configuration's median (S15, from the
``l4v_default`` shards) and the theory checks of Sec. IV-V (P1-P3, from the ``theory``
benchmark record that ``theory_record`` makes of ``theory``'s tables when the page computes).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from paper_artifact.claims.bands import Below, Holds, Near
from paper_artifact.claims.registry import Claim, register
from paper_artifact.claims.judge import measured, missing_record

__all__ = ["CLAIMS", "DEFAULT_MEDIAN", "default_median", "gradient_agreement", "growth_order", "descent", "theory_record"]

PAGE = "l4v_default"


def default_median(table: pd.DataFrame) -> dict:
    """S15 from the ``l4v_default`` rows: L4V's median completion over the layouts."""
    c = table.completion_slots.astype(float)
    med, q25, q75 = np.percentile(c, [50, 25, 75])
    return measured(float(med), f"{med:g} slots (IQR {q25:g}-{q75:g}, {len(c)} layouts)")


def gradient_agreement(checks: pd.DataFrame) -> dict:
    """P1 from ``theory.gradient_checks``: the largest relative differences over the cases."""
    if not len(checks):
        return measured({}, "no gradient check ran", ["gradient checks"])
    v = {"AD vs adjoint": float(checks["max rel. diff AD vs adjoint"].max()),
         "AD vs FD": float(checks["max rel. diff AD vs FD"].max())}
    return measured(v, f"largest relative difference AD vs adjoint {v['AD vs adjoint']:.2g}, AD vs central FD "
                       f"{v['AD vs FD']:.2g} ({len(checks)} cases: {checks.scenario.nunique()} trained policies x "
                       f"{checks.channel.nunique()} channels)")


def growth_order(slopes: pd.DataFrame) -> dict:
    """P2 from ``theory.growth_slopes``: the steepest growth over the missions, and the
    number of slots where the proof's bound is exceeded."""
    if not len(slopes):
        return measured({}, "no mission analysed", ["growth tables"])
    v = {"product slope": float(slopes["product slope"].max()), "co-state slope": float(slopes["co-state slope"].max()),
         "slots above bound": int(slopes["slots above bound"].sum())}
    return measured(v, f"log-log slope at most {v['product slope']:.2f} (product) and {v['co-state slope']:.2f} "
                       f"(co-state) over {len(slopes)} missions; the proof's bounds exceeded at "
                       f"{v['slots above bound']} of {int(slopes.slots.sum())} slots")


def descent(rows: pd.DataFrame) -> dict:
    """P3 from ``theory.descent_checks``: in how many (case, small step) pairs the step
    decreased J by at least zeta/2 ||grad||^2."""
    judged = rows[rows.judged] if len(rows) else rows
    if not len(judged):
        return measured({"holds": 0, "of": 0}, "no step checked", ["descent checks"])
    v = {"holds": int(judged.holds.sum()), "of": int(len(judged))}
    large = rows[~rows.judged]
    rs = sorted(judged.r.unique())
    text = (f"decrease >= zeta/2 |grad|^2 in {v['holds']} of {v['of']} steps "
            f"({judged.groupby(['scenario', 'channel']).ngroups} cases x zeta ||grad||^2 / J in "
            f"{{{', '.join(f'{r:g}' for r in rs)}}})")
    if len(large):
        text += "; larger steps: " + ", ".join(f"{r:g}: {int(g.holds.sum())} of {len(g)}"
                                               for r, g in large.groupby("r", sort=False))

    def down_to(g):      # the largest step at which it holds, and at every smaller step
        ok = g.sort_values("r").holds.to_numpy()
        k = len(ok) if ok.all() else int(np.argmin(ok))
        return f"{g.sort_values('r').r.iloc[k - 1]:g}" if k else "none"
    text += "; holds at every step up to r = " + ", ".join(
        f"{down_to(g)} (scenario {i}, {ch})" for (i, ch), g in rows.groupby(["scenario", "channel"]))
    return measured(v, text)


# ---------------------------------------------------------------------------
# the claims
# ---------------------------------------------------------------------------

def _s15(inputs) -> dict:
    rows, _ = inputs.load("l4v_default")
    if not len(rows):
        return measured(float("nan"), "no result", ["l4v_default"])
    return default_median(rows)


_THEORY = {"P1": gradient_agreement, "P2": growth_order, "P3": descent}


def theory_record(grad_checks, growth, steps) -> dict:
    """What the ``theory`` record keeps: P1-P3 measured on the tables of
    ``theory.gradient_checks``, ``growth_slopes`` and ``descent_checks``."""
    return {"claims": {cid: fn(t) for (cid, fn), t in zip(_THEORY.items(), (grad_checks, growth, steps))}}


def _from_record(claim_id: str):
    def measure(inputs) -> dict:
        rec = inputs.record("theory")
        if rec is None:
            return missing_record("theory", inputs.profile)
        m = rec["values"]["claims"][claim_id]
        return {**m, "summary": f"{m['summary']} (record of {rec.get('recorded_utc', '?')[:10]}, "
                                f"{rec.get('machine', 'an unrecorded machine')})"}
    return measure


def _p3_cause(v, ctx) -> str:
    return ("the decrease fails at the largest judged step sizes in some cases and holds at every smaller step: "
            "the theorem's \"small enough\" step (set by a smoothness constant the paper does not state) is "
            "smaller than the judged range there")


# P1's tolerance is torch.autograd.gradcheck's default rtol (the standard test that an analytic
# gradient agrees with finite differences); P2's limits are Proposition 2's orders; P3 is
# judged on the steps ``theory.JUDGED_RATIO`` calls small.
DEFAULT_MEDIAN = Claim("S15", "VI-A", "Default configuration (K=4, L=10): L4V median mission about 50 slots",
                       "50 slots", Near(50.0), PAGE, "l4v_default_vs_bound", favours="lower", measure=_s15,
                       reads=("l4v_default",))
CLAIMS = register(
    DEFAULT_MEDIAN,
    Claim("P1", "IV", "Reverse-mode AD = explicit closed-loop adjoint = central finite differences",
          "agree", Below({"AD vs adjoint": 1e-3, "AD vs FD": 1e-3}, "agreement, relative difference"), PAGE,
          favours="lower", measure=_from_record("P1"), reads=("records/theory",)),
    Claim("P2", "IV", "Open-loop Jacobian products grow at most linearly, the co-state at most quadratically",
          "linear / quadratic", Below({"product slope": 1.0, "co-state slope": 2.0, "slots above bound": 0},
                                      "growth order (log-log slope)"), PAGE, "l4v_default_prop2_growth",
          favours="lower", measure=_from_record("P2"), reads=("records/theory",)),
    Claim("P3", "V", "An exact-gradient step of small fixed size decreases J by >= (zeta/2)||grad J||^2",
          "descent", Holds("holds at every step with zeta ||grad J||^2 <= 1e-3 J, in every case"), PAGE,
          "l4v_default_descent", measure=_from_record("P3"), reads=("records/theory",), cause=_p3_cause),
)
