"""A forest plot of every quantitative claim: band shaded, measured value with its
interval, colour by verdict.

Claims of different units share one axis by measuring each against its own band: ``x`` is
the deviation from the paper's value in band half-widths, so every band is [-1, 1]
(percentages: +-15 points; medians: +-30 %; a stated range: its centre and half-width
widened by 15 points; ratios: log2 of measured / paper over log2 of the factor 2).  A
wall-clock claim (measured <= paper) is log2(measured / paper), its band everything <= 0.
Intervals: the paired bootstrap 95 % interval of a reduction (``evidence``), a bootstrap
interval of a median over layouts; the power experiments' interval (all their layouts,
against the stronger of GA and MPC) is drawn beside it, lighter, where they have more
than 10.  Claims that count settings or cases ("at every setting", "monotone"), protocol
statements and tolerance checks (P1-P3) have no value on such an axis and are left out.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from paper_artifact.areas.attribution import claims as area_attribution
from paper_artifact.areas.l4v_default import claims as area_l4v_default
from paper_artifact.areas.sweeps import claims as area_sweeps
from paper_artifact.claims import bands
from paper_artifact.report import evidence as evidence_report
from paper_artifact.claims import registry
from paper_artifact.claims.registry import verdict
from paper_artifact.claims.judge import measurement

__all__ = ["VERDICT_COLORS", "VERDICT_MARKERS", "items", "left_out", "figure"]

# A verdict is told by its marker's shape as well as its colour (greyscale print).
VERDICT_COLORS = {"reproduced": "tab:green", "not reproduced": "tab:red", "incomplete": "tab:orange",
                  "no data": "0.6"}
VERDICT_MARKERS = {"reproduced": "o", "not reproduced": "s", "incomplete": "^", "no data": "D"}


def _interval(st, key):
    """The 10-layout reduction interval at a sweep setting named ``key`` ("5", "0.5")."""
    if st is None or not len(st):
        return math.nan, math.nan
    r = st[np.array([f"{v:g}" == key for v in st.value], dtype=bool)]
    return (float(r.ci_low.iloc[0]), float(r.ci_high.iloc[0])) if len(r) else (math.nan, math.nan)


def _power_interval(power, sweep, key):
    if power is None or not len(power):
        return math.nan, math.nan
    r = power[(power.sweep == sweep).to_numpy() & np.array([f"{v:g}" == key for v in power.value])]
    if not len(r) or r.n_all.iloc[0] <= 10:
        return math.nan, math.nan
    return float(r.ci_low_all.iloc[0]), float(r.ci_high_all.iloc[0])


def _median_interval(x) -> tuple:
    from scipy import stats as st
    x = np.asarray(x, dtype=float)
    if len(x) < 2 or np.all(x == x[0]):
        return float(np.median(x)), float(np.median(x))
    res = st.bootstrap((x,), np.median, n_resamples=10_000, method="percentile",
                       random_state=np.random.default_rng(20261212))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def items(profile: str = "paper", ctx: dict | None = None, *, data_root=None) -> pd.DataFrame:
    """One row per plotted quantity: claim, label, verdict, ``x`` and its interval
    ``lo``-``hi`` (and ``plo``-``phi``, the power experiments') in band units, and the band
    ``band_lo``-``band_hi``."""
    from paper_artifact.areas.attribution import evidence
    ctx = ctx if ctx is not None else evidence_report.context(profile, data_root=data_root)
    st = ctx["stats"]["here"]
    power = evidence.power_table(ctx["data"])
    rows = []

    def add(c, v, label, x, lo=math.nan, hi=math.nan, plo=math.nan, phi=math.nan, band=(-1.0, 1.0)):
        rows.append({"claim": c.id, "label": f"{c.id} {label}".strip(), "verdict": v, "x": x, "lo": lo, "hi": hi,
                     "plo": plo, "phi": phi, "band_lo": band[0], "band_hi": band[1]})

    for c in registry.CLAIMS + registry.OWN:
        m = measurement(c, profile, data_root=data_root)
        if m is None or m.get("value") is None:
            continue
        v, val, b = verdict(c, m), m["value"], c.band
        sweep = c.reads[0] if c.reads else None
        if isinstance(b, bands.Points):
            for k, p in b.paper.items():
                if k in val:
                    lo, hi = _interval(st.get(sweep), k)
                    plo, phi = _power_interval(power, sweep, k)
                    add(c, v, k, (val[k] - p) / b.pp, (lo - p) / b.pp, (hi - p) / b.pp, (plo - p) / b.pp,
                        (phi - p) / b.pp)
        elif isinstance(b, bands.AllWithin):
            mid, half = (b.lo + b.hi) / 2, (b.hi - b.lo) / 2 + b.pp
            for k, x in val.items():
                lo, hi = _interval(st.get(sweep), k)
                plo, phi = _power_interval(power, sweep, k)
                add(c, v, k, (x - mid) / half, (lo - mid) / half, (hi - mid) / half, (plo - mid) / half,
                    (phi - mid) / half)
        elif isinstance(b, bands.Percent) and not _nan(val):
            lo, hi = _percent_interval(c, ctx)
            add(c, v, "", (val - b.paper) / b.pp, (lo - b.paper) / b.pp, (hi - b.paper) / b.pp)
        elif isinstance(b, bands.Near) and not _nan(val) and b.paper < 500:
            lo, hi = _median_rows_interval(c, ctx)
            half = b.rel * b.paper
            add(c, v, "", (val - b.paper) / half, (lo - b.paper) / half, (hi - b.paper) / half)
        elif isinstance(b, bands.NearEach):
            for k, p in b.paper.items():
                if k in val:
                    add(c, v, k, (val[k] - p) / (0.3 * p))
        elif isinstance(b, (bands.Ratio, bands.Ratios)):
            paper = {k: b.paper for k in b.items} if isinstance(b, bands.Ratio) else b.paper
            for k, p in paper.items():
                if k in val and val[k] > 0:
                    add(c, v, k, math.log2(val[k] / p) / math.log2(b.factor))
        elif isinstance(b, bands.AtMost):
            for k, p in b.paper.items():
                if k in val and val[k] > 0:
                    add(c, v, k, math.log2(val[k] / p), band=(-math.inf, 0.0))
    return pd.DataFrame(rows)


def _nan(x) -> bool:
    return not isinstance(x, (int, float)) or math.isnan(x)


def _percent_interval(claim, ctx) -> tuple:
    """H1: the interval at the setting of the largest reduction; X2: L4V against the
    released-faithful GA at the default (the attribution table)."""
    if claim is area_sweeps.HEADLINE:
        best = None
        for t in ctx["stats"]["here"].values():
            if len(t) and (best is None or t.reduction_pct.max() > best.reduction_pct):
                best = t.loc[t.reduction_pct.idxmax()]
        return (best.ci_low, best.ci_high) if best is not None else (math.nan, math.nan)
    t = ctx["attribution"].get("default")
    if claim is area_attribution.AGAINST_RELEASED_GA and t is not None and (t.arm == "GA released").any() and "l4v_ci_low" in t:
        r = t[t.arm == "GA released"].iloc[0]
        return r.l4v_ci_low, r.l4v_ci_high
    return math.nan, math.nan


def _median_rows_interval(claim, ctx) -> tuple:
    """S15: L4V's default median over its layouts; X1: the released-faithful GA's, by its
    released evaluation."""
    if claim is area_l4v_default.DEFAULT_MEDIAN:
        t = ctx["data"]["sweeps"]["sweep_area"][0]
        x = t[(t.method == "l4v") & (t.value == 10.0)].completion_slots if len(t) else []
    elif claim is area_attribution.RELEASED_GA:
        t = ctx["data"]["attribution"]
        x = t[(t.arm == "GA released") & (t.value == "default")].get("released_eval_slots", []) if len(t) else []
    else:
        x = []
    return _median_interval(x) if len(x) else (math.nan, math.nan)


def left_out(it: pd.DataFrame) -> list[str]:
    """The ids of the registry's claims that have no row in ``it``."""
    drawn = set(it.claim) if len(it) else set()
    return [c.id for c in registry.CLAIMS + registry.OWN if c.id not in drawn]


def figure(it: pd.DataFrame, clip: float = 4.0):
    """The forest plot of ``items``: one row per quantity, the band shaded, the measured
    value (marker: its verdict's shape and colour) with its 10-layout interval (line) and
    the power one (lighter), clipped at +-``clip`` band units (a value beyond is drawn at
    the edge as a triangle pointing out).  The title says which claims are drawn."""
    import textwrap
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from paper_artifact.areas import plots
    n = max(len(it), 1)
    fig, ax = plt.subplots(figsize=(plots.COLUMN * 1.6, 0.16 * n + 1.5), layout="constrained")
    for i, r in enumerate(it.itertuples()):
        y = n - 1 - i
        lo, hi = max(r.band_lo, -clip), min(r.band_hi, clip)
        ax.fill_betweenx([y - 0.4, y + 0.4], lo, hi, color="0.88", lw=0)
        col = VERDICT_COLORS.get(r.verdict, "0.5")
        if not math.isnan(r.plo):
            ax.plot(np.clip([r.plo, r.phi], -clip, clip), [y - 0.22] * 2, color=col, lw=2.5, alpha=0.35)
        if not math.isnan(r.lo):
            ax.plot(np.clip([r.lo, r.hi], -clip, clip), [y] * 2, color=col, lw=1.2)
        x = float(np.clip(r.x, -clip, clip))
        inside = abs(r.x) <= clip
        ax.plot(x, y, VERDICT_MARKERS.get(r.verdict, "o") if inside else (">" if r.x > 0 else "<"), color=col, ms=4,
                mec="k" if not inside else col, mew=0.5)
    ax.set_yticks(range(n))
    ax.set_yticklabels(list(it.label[::-1]) if len(it) else [])
    ax.axvline(0, color="0.4", lw=0.6)
    ax.set_xlim(-clip - 0.3, clip + 0.3)
    ax.set_xlabel("measured against the band (band = grey; edges at -1 and 1; wall-clock: log2 measured / paper)")
    handles = [Line2D([], [], color=c, marker=VERDICT_MARKERS[k], ls="-", label=k) for k, c in VERDICT_COLORS.items()]
    handles.append(Line2D([], [], color="0.4", marker=">", mec="k", mew=0.5, ls="none", label=f"beyond ±{clip:g}"))
    ax.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=5, fontsize=6.5,
              handlelength=1.5, columnspacing=0.8)
    gone = left_out(it)
    drawn = it.claim.nunique() if len(it) else 0
    title = (f"{drawn} of {drawn + len(gone)} claims drawn; the other {len(gone)} have no single value on a band "
             f"axis here (counts of settings or cases, flags, protocol statements, tolerance checks, or parts "
             f"not yet mapped to one): " + ", ".join(gone))
    ax.set_title("\n".join(textwrap.wrap(title, 95)), fontsize=6.5, loc="left", pad=18)
    ax.set_ylim(-0.7, n - 0.3)
    return fig
