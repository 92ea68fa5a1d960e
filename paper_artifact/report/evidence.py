"""The claims report's statistics: what ``report.claims.report`` adds to the claims table.

Computed from the finished shards (``evidence.load``; any subset), so the report completes
itself as the released-faithful GA and power shards arrive:

* per claim, a second verdict against the released-faithful GA (S1-S14 and H1; the others
  do not involve GA) and, for a claim not reproduced, the measured ``why``: its verdict
  against the released-faithful GA, whether "L4V lowest" fails on ties within noise or on
  reversals beyond it, and what the attribution study measured at the claim's setting;
  "unknown" where none of these has data;
* the paired statistics of every setting of the four sweeps, in both readings;
* the one physical setting the noise and gain sweeps share (eta = 0.5, sigma^2 = 0.2);
* the 50-layout view of the power experiments beside the paper protocol's 10;
* the artifact's own hypotheses (X1-X3) with their verdicts.
"""
from __future__ import annotations

import math

from paper_artifact.areas.l4v_default import claims as area_l4v_default
from paper_artifact.areas.sweeps import claims as area_sweeps, results as sweeps
from paper_artifact.areas.attribution import attribution, evidence
from paper_artifact.claims.registry import verdict
from paper_artifact.report.tables import markdown
from paper_artifact.claims.judge import cache_key

__all__ = ["CLAIM_SWEEP", "ATTRIBUTION_SETTING", "context", "second_verdict", "second_cell", "why", "sections"]

CLAIM_SWEEP = area_sweeps.SWEEP_OF
_NO_GA = area_sweeps.NO_GA                   # A2C and DDPG only
_HEADLINE = area_sweeps.HEADLINE.id
# the attribution study's setting for each sweep's claims: the largest area, eta = 0.5 (the
# noise sweep's sigma^2 = 0.2 is the same physical setting), the default K = 4
ATTRIBUTION_SETTING = {"sweep_area": "L=25", "sweep_noise": "eta=0.5", "sweep_gain": "eta=0.5",
                       "sweep_density": "default", _HEADLINE: "L=25"}
# where the study's setting is not a point of the claim's own sweep
_ELSEWHERE = {"sweep_noise": " (the gain sweep's eta = 0.5, physically sigma^2 = 0.2 for every method but the "
                             "released-faithful GA, whose fitness drops sigma^2, and S6 states 14-41 % over the "
                             "noise sweep)"}
# the claims on the collection rate, which the study's completion times do not explain
_RATE_CLAIMS = area_sweeps.RATE
_PARAM = {"sweep_area": "L", "sweep_noise": "sigma^2", "sweep_density": "K", "sweep_gain": "eta"}


_CONTEXT: dict = {}


def context(profile: str = "paper", *, data_root=None) -> dict:
    """Everything the statistics need, computed once per profile and state of the data
    (keyed like ``judge.measure_all``: a changed shard or record is never read stale)."""
    key = cache_key(profile, data_root)
    if key not in _CONTEXT:
        _CONTEXT.clear()
        _CONTEXT[key] = _context(profile, data_root=data_root)
    return _CONTEXT[key]


def _context(profile: str, *, data_root=None) -> dict:
    data, readings = evidence.loaded(profile, data_root=data_root)
    st = {r: {n: evidence.setting_stats(t) for n, (t, _) in tabs.items()} for r, tabs in readings.items()}
    attr = data["attribution"]
    return {"profile": profile, "data_root": data_root,
            "data": data, "readings": readings, "stats": st, "second": evidence.second_measurements(readings),
            "attribution": attribution.tables(attr) if len(attr) else {},
            "repaired": evidence.repaired_table(data, readings)}


def second_cell(claim, ctx) -> str:
    """The claims table's "vs released GA" cell: the second verdict, "same (no GA)" for a
    sweep claim GA is not part of, "–" for the others."""
    v = second_verdict(claim, ctx)
    return v or ("same (no GA)" if claim.id in _NO_GA or claim is area_l4v_default.DEFAULT_MEDIAN else "–")


def second_verdict(claim, ctx) -> str:
    """The claim's verdict against the released-faithful GA ("" where GA is not involved)."""
    if claim.id in _NO_GA or claim.id not in ctx["second"] or not (claim.id in CLAIM_SWEEP or claim.id == _HEADLINE):
        return ""
    return verdict(claim, ctx["second"][claim.id])


def _pct(x) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.0f}"


def _interval(r) -> str:
    return f"{_pct(r['reduction_pct'])} % [{_pct(r['ci_low'])}, {_pct(r['ci_high'])}]"


def _lowest_clause(st, sweep) -> str:
    """Where "L4V lowest" holds, ties within noise, or reverses beyond it, setting by setting."""
    if st is None or not len(st):
        return ""
    kinds = st.lowest.str.split(" \\(").str[0]
    parts = [f"{k} at {_PARAM[sweep]} = {', '.join(f'{v:g}' for v in st.value[kinds == k])}"
             for k in dict.fromkeys(kinds)]
    if not (kinds == "reversal").any():
        parts.append("no reversal beyond noise")
    return "as run here: " + "; ".join(parts)


def _attribution_clause(key: str, ctx) -> str:
    setting = ATTRIBUTION_SETTING.get(key)
    t = ctx["attribution"].get(setting)
    if t is None or not len(t):
        return ""
    t = t.set_index("arm")
    parts = []
    ga = t[(t.method == "ga") & (t.get("diff_verdict") == "higher")] if "diff_verdict" in t else t.iloc[:0]
    if len(ga):
        parts.append("GA's released deviations that lengthen its missions beyond noise: " +
                     ", ".join(f"{a} ({-r.diff_reduction_pct:+.0f} %)" for a, r in ga.iterrows()))
    elif "diff_verdict" in t:
        parts.append("no single released GA deviation lengthens its missions beyond noise")
    if "GA released" in t.index and "l4v_reduction_pct" in t and not math.isnan(t.at["GA released", "l4v_reduction_pct"]):
        parts.append("L4V against the released-faithful GA " + _interval(
            {k: t.at["GA released", f"l4v_{k}"] for k in ("reduction_pct", "ci_low", "ci_high")}))
    rep = ctx.get("repaired")
    if rep is not None and len(rep):
        r = rep[(rep.setting == setting) & (rep.arm == attribution.REPAIRED)]
        if len(r):
            # readings that measure the same thing (GA is not the strongest in either) are said once
            said = {}
            for x in r.itertuples():
                said.setdefault(f"{_interval(x._asdict())} vs {x.against.upper()} ({x.lowest})", []).append(
                    evidence.REPAIRED_READINGS[x.reading][2])
            parts.append(f"{attribution.REPAIRED} against the strongest paper comparator " + ", ".join(
                f"{' and '.join(who)}: {what}" for what, who in said.items()) + f" (paper: {r.paper.iloc[0]})")
    where = f"attribution study at {setting}" + (_ELSEWHERE.get(key, "") if parts else "")
    return f"{where}: " + "; ".join(parts) if parts else ""


def why(claim, verdict_here: str, ctx, measured: dict | None = None) -> str:
    """The measured cause of a claim that is not reproduced, or "unknown".  A band of several
    parts first names the parts outside it (``outside``): a claim that fails on one of four
    quantities reads differently from one that fails on all."""
    if verdict_here != "not reproduced":
        return ""
    parts = []
    outside = getattr(claim.band, "outside", None)
    if outside is not None and measured is not None and measured.get("value") is not None:
        off = outside(measured["value"])
        if off:
            parts.append("outside its band: " + ", ".join(off) + (
                " (a wall-clock time: the paper's on its GPU, this one on this machine's CPU)"
                if any(" seconds" in o for o in off) else ""))
    v2 = second_verdict(claim, ctx)
    if v2:
        m = ctx["second"][claim.id]
        if v2 == "incomplete":
            parts.append(f"against the released-faithful GA: incomplete ({len(m['missing'])} missing; "
                         f"provisional: {m['summary']})")
        else:
            parts.append(f"{v2} against the released-faithful GA: {m['summary']}")
    sweep = CLAIM_SWEEP.get(claim.id)
    if claim.id in evidence.LOWEST.values():
        parts.append(_lowest_clause(ctx["stats"]["here"].get(sweep), sweep))
    if claim.id in evidence.REDUCTION.values():
        st = ctx["stats"]["here"].get(sweep)
        if st is not None and len(st):
            parts.append("L4V's reduction as run here: " + "; ".join(
                f"{_PARAM[sweep]}={r['value']:g}: {_interval(r)} vs {r['against'].upper()}" for r in st.to_dict("records")))
    if claim.id in CLAIM_SWEEP and claim.id not in _NO_GA | _RATE_CLAIMS or claim.id == _HEADLINE:
        parts.append(_attribution_clause(sweep or _HEADLINE, ctx))
    if claim.cause is not None and measured is not None:
        parts.append(claim.cause(measured["value"], ctx))
    parts = [p for p in parts if p]
    return "; ".join(parts) if parts else "unknown"


# ---------------------------------------------------------------------------
# the sections after the claims table
# ---------------------------------------------------------------------------

def _cells(r) -> list:
    if r is None:
        return ["–"] * 5
    return [f"{r['against'].upper()} {r['median_b']:g}", _interval(r), f"{r['better']}/{r['tie']}/{r['worse']}",
            f"{r['wilcoxon_p']:.2g}", r["lowest"]]


def _sweep_tables(ctx) -> str:
    out = []
    for name, title in sweeps.SWEEP_PARAM.items():
        here, rel = ctx["stats"]["here"].get(name), ctx["stats"]["released"].get(name)
        if here is None or not len(here):
            out.append(f"**{name}**: no finished shards.\n")
            continue
        rel = {} if rel is None or not len(rel) else {r["value"]: r for r in rel.to_dict("records")}
        ids = [c for c, s in CLAIM_SWEEP.items() if s == name and (c in evidence.LOWEST.values()
                                                                    or c in evidence.REDUCTION.values())]
        rows = []
        for r in here.to_dict("records"):
            r2 = rel.get(r["value"])
            if r2 is not None and r2["missing"]:
                r2 = {**r2, "lowest": f"{r2['lowest']} (without {', '.join(m.upper() for m in r2['missing'])})"}
            rows.append([f"{r['value']:g}", f"{r['median_a']:g}", *_cells(r), *_cells(r2)])
        out.append(f"**{name}** ({', '.join(ids)}; {_PARAM[name]}):\n\n" + markdown(rows, [
            _PARAM[name], "L4V", "strongest (here)", "reduction [95 % CI]", "L4V better/tie/worse", "Wilcoxon p",
            "L4V lowest?", "strongest (released GA)", "reduction [95 % CI]", "better/tie/worse", "p",
            "L4V lowest?"]) + "\n")
    return "\n".join(out)


def _repaired(ctx) -> str:
    t = ctx.get("repaired")
    if t is None or not len(t):
        return "No finished shards of the repaired L4V and the sweep at the attribution settings yet.\n"
    rows = markdown([[r["setting"], evidence.REPAIRED_READINGS[r["reading"]][2], r["arm"], f"{r['median_a']:g}",
                      *_cells(r), r["paper"]] for r in t.to_dict("records")],
                    ["setting", "comparators", "L4V arm", "median", "strongest", "reduction [95 % CI]",
                     "better/tie/worse", "Wilcoxon p", "L4V lowest?", "paper"])
    return ("At the attribution study's three settings, the paper's L4V (the claims' one) and the repaired L4V "
            f"(`{attribution.REPAIRED}`: the best training rollout's policy, the heading without the seam at ±π, "
            "no early stop) against the strongest paper comparator of the broad sweep there, paired on the "
            f"sweep's layouts ({'/'.join(str(n) for n in sorted(set(t.n)))} of them; checked: the study's settings "
            "are the sweep's worlds and seed), as run here and with "
            "GA replaced by the released-faithful GA, and against only what the released code contains (no MPC). "
            "*paper*: the reduction the paper states there. The claims "
            "keep the paper's L4V.\n\n" + rows + "\n" + _mpc_note(t))


def _mpc_note(t) -> str:
    """Where MPC is what stands against the repaired L4V once GA is the released-faithful one:
    the released code has no MPC (no code, CSV or figure), so its numbers cannot be traced."""
    r = t[(t.reading == "released") & (t.arm == attribution.REPAIRED) & (t.against == "mpc")]
    if not len(r):
        return ""
    text = (f"\nWith GA as released, the strongest paper comparator left against the repaired L4V is MPC at "
            f"{', '.join(r.setting)}. The released code contains no MPC (no code, result table or figure; "
            "`docs/methods.md`), so the paper's MPC numbers cannot be traced to a run; this artifact's MPC, the "
            "plain reading of the paper's one sentence on it, is the only one measured.")
    own = t[(t.reading == "released, no MPC") & t.setting.isin(r.setting)].set_index(["setting", "arm"])
    if len(own):
        text += (" Against the comparators the released code contains, L4V's reduction there is " + "; ".join(
            f"{s}: {_interval(own.loc[(s, 'L4V')])} (repaired {_interval(own.loc[(s, attribution.REPAIRED)])}), "
            f"paper {own.loc[(s, 'L4V'), 'paper']}" for s in r.setting
            if (s, "L4V") in own.index and (s, attribution.REPAIRED) in own.index) + ".")
    return text + "\n"


def _same_setting(ctx) -> str:
    t = evidence.same_setting(ctx["data"])
    if not len(t):
        return "No finished shards at eta = 0.5 and sigma² = 0.2 yet.\n"
    rows = markdown([[r["method"], r["layouts"], r["identical"], f"{r['median_eta_0.5']:g}",
                      f"{r['median_sigma2_0.2']:g}"] for r in t.to_dict("records")],
                    ["method", "layouts", "identical rows", "median at eta = 0.5", "median at sigma² = 0.2"])
    here = {n: ctx["stats"]["here"].get(n) for n in ("sweep_gain", "sweep_noise")}
    measured = []
    for label, (name, value, cid, paper) in evidence.PAPER_REDUCTIONS.items():
        st = here[name]
        r = st[st.value == value].to_dict("records") if st is not None and len(st) else []
        released = evidence.paper_reduction_released(sweeps.released_summary(), sweeps.SWEEP_PARAM[name], value)
        stated = f"{paper:g} % (stated, {cid})" if paper is not None else \
            f"{_pct(released)} % (from its released medians; the top of {cid}'s 14-41 %)"
        measured.append([label, stated, f"{_pct(released)} %", _interval(r[0]) if r else "–"])
    ours = t[t.method != "ga (released-faithful)"]
    same = bool((ours.identical == ours.layouts).all())
    return ("The rate depends on eta / sigma² only, so eta = 0.5 (gain sweep, sigma² = 0.1) and sigma² = 0.2 "
            "(noise sweep, eta = 1) are one physical setting. Checked on the rows (every layout; completion, "
            "success, delivered, rate, energy, path): " + ("**identical for every method run here**" if same else
                                                          "**not identical** (see the table)") +
            ". The released-faithful GA's fitness drops sigma², so for it they are two problems.\n\n"
            + rows + "\n\nThe paper's two reductions there, side by side:\n\n"
            + markdown(measured, ["setting", "paper", "paper's released medians", "measured here (L4V vs strongest)"])
            + "\n")


def _power(ctx) -> str:
    t = evidence.power_table(ctx["data"])
    if not len(t):
        return "No finished power shards yet.\n"
    rows = []
    for r in t.to_dict("records"):
        ten = {k[:-3]: v for k, v in r.items() if k.endswith("_10")}
        full = {k[:-4]: v for k, v in r.items() if k.endswith("_all")}
        rows.append([r["sweep"], f"{_PARAM[r['sweep']]}={r['value']:g}", ten["against"].upper(), _interval(ten),
                     ten["lowest"], full["n"], full["against"].upper(), _interval(full),
                     f"{full['better']}/{full['tie']}/{full['worse']}", f"{full['wilcoxon_p']:.2g}", full["lowest"]])
    rows = markdown(rows, ["sweep", "setting", "10 layouts: vs", "reduction [95 % CI]", "L4V lowest?", "all layouts: n",
                           "vs", "reduction [95 % CI]", "better/tie/worse", "Wilcoxon p", "L4V lowest?"])
    return ("L4V against the stronger of GA and MPC (the paper comparators the power experiments run) at the "
            "default and both ends of each sweep, on the paper protocol's 10 layouts and on every layout computed "
            "so far (up to 50; only layouts every method has run are paired). The claims keep their 10-layout "
            "verdicts. \"L4V lowest?\" reads the interval of the reduction of the median; the Wilcoxon signed-rank "
            "p-value tests the layouts' paired differences, so a small p beside an interval that reaches 0 says "
            "that L4V is shorter (or longer) on most layouts by margins that leave the medians within noise.\n\n" + rows + "\n")


def sections(ctx, profile: str = "paper", *, data_root=None) -> str:
    return ("\n## Paired statistics of the comparative claims\n\nEvery setting of the four sweeps, L4V against the "
            "strongest paper comparator there (the lowest median), paired by layout: the reduction "
            "100 (1 - L4V / strongest) % with its 95 % bootstrap interval (10,000 resamples of the layouts), the "
            "layouts where L4V is better / tied / worse, and the Wilcoxon signed-rank p-value. \"L4V lowest?\" "
            "reads the setting against every comparator: *lowest* (every interval excludes 0), *lowest, within "
            "noise*, *not lowest, within noise* (a tie, not a reversal), or a *reversal* beyond noise. Left: as run "
            "here; right: with GA replaced by the released-faithful GA (`released_ga_*`; a setting without its "
            "shard names what is absent). A forest plot of every quantitative claim, band and interval, is "
            f"`figures/{profile}/claims_forest.png` (`notebooks/attribution.ipynb`).\n\n" + _sweep_tables(ctx) +
            "\n## Does repairing L4V restore the comparison?\n\n" + _repaired(ctx) +
            "\n## One physical setting in two sweeps\n\n" + _same_setting(ctx) +
            "\n## More layouts: the power experiments\n\n" + _power(ctx))
