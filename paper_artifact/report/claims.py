"""``CLAIMS.md``, the README's tally and ``--json``: every claim of the registry judged from
the shards, and the command

    python -m paper_artifact.claims [--profile P] [--check | --json | --update-baseline]

which writes the report (``CLAIMS.md`` and the README's table of readings for the paper
profile; ``data/<profile>/CLAIMS.md`` otherwise); ``--json`` prints every claim with its
parts; ``--check`` compares every claim's verdict and value with the committed baseline and
``--update-baseline`` records today's as the new baseline (``guard.py``).
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from paper_artifact.claims import registry
from paper_artifact.report import evidence as evidence_report
from paper_artifact.claims.registry import READINGS, reading, verdict
from paper_artifact.files import ROOT, atomic_write, data_folder
from paper_artifact.report.tables import markdown
from paper_artifact.claims.judge import measurement

__all__ = ["judged", "as_json", "report", "tally", "write_report", "main"]


def _md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        return "nan" if x != x else f"{x:.3g}"
    if isinstance(x, dict):
        if "holds" in x and "of" in x:
            return f"{x['holds']} of {x['of']}"
        return ", ".join(f"{k} {'/'.join(_fmt(u) for u in v.values()) if isinstance(v, dict) else _fmt(v)}"
                         for k, v in x.items() if not isinstance(v, list) and v != {})
    return str(x)


def _cut(text: str, n: int = 110) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[:n - 1].rsplit(" ", 1)[0] + " …"


def judged(profile: str = "paper", *, data_root=None) -> tuple[list[dict], dict]:
    """Every claim (the paper's, then the artifact's own), judged from the shards: id,
    statement, paper, verdict, reading, direction, summary, the measurement and its parts."""
    ctx = evidence_report.context(profile, data_root=data_root)
    out = []
    for c in registry.CLAIMS + registry.OWN:
        m = measurement(c, profile, data_root=data_root)
        r, direction = reading(c, m, ctx)
        parts = c.parts(None if m is None else m["value"], () if m is None else m.get("beside", ()))
        out.append({"claim": c, "m": m, "verdict": verdict(c, m), "reading": r, "direction": direction,
                    "parts": parts, "second": evidence_report.second_cell(c, ctx),
                    "why": evidence_report.why(c, verdict(c, m), ctx, m)})
    return out, ctx


def _plain(x):
    """JSON-ready: numpy scalars as Python numbers."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        return x.item()
    return x


def as_json(profile: str = "paper", *, data_root=None) -> list[dict]:
    """``[{"id", "verdict", "reading", "direction", "parts": [{"statement", "paper",
    "measured", "band", "holds", "judged"}]}]``, one object per claim."""
    rows, _ = judged(profile, data_root=data_root)
    return [_plain({"id": r["claim"].id, "statement": r["claim"].statement, "verdict": r["verdict"],
                    "reading": r["reading"], "direction": r["direction"],
                    "parts": [{"statement": p.name, "paper": p.paper, "measured": p.measured, "band": p.band,
                               "holds": p.holds, "judged": p.judged} for p in r["parts"]]}) for r in rows]


def _anchor(cid: str) -> str:
    return cid.lower()


def _section(r: dict) -> str:
    c, m = r["claim"], r["m"]
    src = "" if c.notebook is None else f" Page: [`{c.notebook}`](notebooks/executed/paper/{c.notebook}.html)" + (
        f", figure `{c.figure}`." if c.figure else ".")
    lines = [f'<a id="{_anchor(c.id)}"></a>', f"### {c.id}: {_md(c.statement)}", "",
             f"Paper ({c.where}): {_md(c.paper)}. Pre-registered verdict: **{r['verdict']}**; reading: "
             f"**{r['reading']}**" + (f" ({r['direction']})" if r["direction"] and r["direction"] != "inside" else "")
             + "." + src, ""]
    if m is not None:
        lines += [f"Measured: {_md(m['summary'])}"
                  + (f" (provisional; missing: {', '.join(m['missing'])})" if m.get("missing") else ""), ""]
    rows = [p for p in r["parts"]]
    if rows:
        lines += [markdown([[p.name, _fmt(p.paper), _fmt(p.measured), p.band,
                             "-" if p.holds is None else ("yes" if p.holds else "**no**")] for p in rows],
                           ["part", "paper", "measured", "band", "holds"]), ""]
    if r["second"] not in ("", "–"):
        lines += [f"Against the released-faithful GA: {r['second']}.", ""]
    if r["why"]:
        lines += [f"Cause (measured): {_md(r['why'])}", ""]
    return "\n".join(lines) + "\n"


def _counts(rows) -> dict:
    by = {}
    for r in rows:
        by.setdefault(r["reading"], []).append(r["claim"].id)
    return {k: by[k] for k in READINGS if k in by}


def report(profile: str = "paper", *, data_root=None) -> str:
    """The claims report as Markdown: one short row per claim (id, claim, paper, measured,
    reading, link), then a section per claim with its parts, band, second verdict and cause,
    then the statistics behind the comparative claims."""
    rows, ctx = judged(profile, data_root=data_root)
    paper_rows = [r for r in rows if not r["claim"].own]
    verdicts = {}
    for r in paper_rows:
        verdicts[r["verdict"]] = verdicts.get(r["verdict"], 0) + 1
    counts = _counts(paper_rows)
    head = (f"The paper's {len(paper_rows)} checkable claims against this artifact's `{profile}`-profile results, each "
            "computed from the committed shards by `python -m paper_artifact.claims` (which writes this file). "
            "Pre-registered verdicts: " + ", ".join(f"{n} {k}" for k, n in sorted(verdicts.items())) + ".\n\n"
            "Reading, by rule: *reproduced* (inside its pre-registered band); *stronger than stated* (outside, "
            "on the side that favours the paper's conclusion: it stands, the number differs); *weaker than "
            "stated* (outside on the other side); *fails* (a yes/no part does not hold); *within noise* (an "
            "\"L4V lowest\" claim whose failing settings are all ties within their paired intervals). "
            "Readings: " + "; ".join(f"{k} {len(v)}" for k, v in counts.items()) + ". The reading categories were "
            "added after the results ([`reference/preregistration.md`](reference/preregistration.md), "
            "2026-12-22); the bands and verdicts are the pre-registered ones.\n\n")
    def row(r, paper_width):
        c, m = r["claim"], r["m"]
        got = "-" if m is None else _cut(_fmt(m["value"]), 100)
        return [c.id, _cut(c.statement, 100), _cut(c.paper, paper_width), got, f"**{r['reading']}**",
                f"[{c.id}](#{_anchor(c.id)})"]
    table = markdown([row(r, 40) for r in paper_rows], ["id", "claim", "paper", "measured", "reading", "details"])
    own = [r for r in rows if r["claim"].own]
    own_table = markdown([row(r, 100) for r in own], ["id", "hypothesis", "target", "measured", "reading", "details"])
    moves = (data_folder(data_root) / profile / "claims-moves.md")
    moved = f"\n## Moves from the previous baseline\n\n{moves.read_text()}" if moves.exists() else ""
    return (head + table + "\n" + moved + "\n## The artifact's own hypotheses (X1-X3)\n\nNot claims of the paper: "
            "pre-registered by this artifact (bands fixed 2026-12-16).\n\n" + own_table + "\n"
            "\n## Claim by claim\n\n" + "\n".join(_section(r) for r in rows)
            + evidence_report.sections(ctx, profile, data_root=data_root))


def tally(profile: str = "paper", *, data_root=None) -> str:
    """The readings as a small table, the claims named under each (the README's first screen)."""
    rows, _ = judged(profile, data_root=data_root)
    paper_rows = [r for r in rows if not r["claim"].own]
    meaning = {"reproduced": "inside the pre-registered band",
               "stronger than stated": "outside the band, on the side of the paper's conclusion",
               "weaker than stated": "outside the band, against the paper's conclusion",
               "fails": "a stated yes/no part does not hold",
               "within noise": "\"L4V lowest\" fails only on ties within the paired intervals",
               "incomplete": "a result it needs is missing", "no data": "nothing measured"}
    rows = [[f"**{k}**", len(ids), ", ".join(ids), meaning[k]] for k, ids in _counts(paper_rows).items()]
    return markdown(rows, [f"{len(paper_rows)} claims of the paper", "n", "which", "means"]) + "\n"


_START, _END = "<!-- claims:start -->", "<!-- claims:end -->"


def write_report(profile: str = "paper", *, data_root=None, root: Path | None = None) -> list[Path]:
    """``CLAIMS.md`` and the README's tally of it (paper profile), or
    ``data/<profile>/CLAIMS.md`` (other profiles, so a smoke run never touches the
    committed report)."""
    root = Path(root) if root is not None else ROOT
    text = report(profile, data_root=data_root)
    if profile != "paper":
        path = (Path(data_root) if data_root is not None else root / "data") / profile / "CLAIMS.md"
        atomic_write(path, lambda tmp: Path(tmp).write_text("# Claims\n\n" + text))
        return [path]
    out = [root / "CLAIMS.md"]
    atomic_write(out[0], lambda tmp: Path(tmp).write_text("# Claims\n\n" + text))
    readme = root / "README.md"
    if readme.exists():
        body = readme.read_text()
        if _START in body and _END in body:
            new = re.sub(re.escape(_START) + ".*?" + re.escape(_END),
                         lambda _: f"{_START}\n{tally(profile, data_root=data_root)}{_END}", body, flags=re.S)
            atomic_write(readme, lambda tmp: Path(tmp).write_text(new))
            out.append(readme)
    return out


def main(argv=None) -> int:
    from paper_artifact.runs.cli import Parser
    from paper_artifact.runs.experiments import PROFILES
    from paper_artifact.claims import guard
    ap = Parser(prog="python -m paper_artifact.claims")
    ap.add_argument("--profile", default="paper", choices=list(PROFILES))
    what = ap.add_mutually_exclusive_group()
    what.add_argument("--check", action="store_true",
                      help="compare every claim's verdict and value with the committed baseline, and every "
                           "measured record's shards with the committed ones; exit 1 if any moved or is stale")
    what.add_argument("--json", action="store_true", help="print every claim, its verdict, reading and parts as JSON")
    what.add_argument("--update-baseline", action="store_true",
                      help="accept today's verdicts and values as the baseline (data/<profile>/claims-baseline.json)")
    args = ap.parse_args(argv)
    try:
        if args.json:
            print(json.dumps(as_json(args.profile), indent=1, default=float, allow_nan=True))
            return 0
        if args.check:
            found, old = guard.problems(args.profile), guard.stale(args.profile)
            for line in found + old:
                print(line, file=sys.stderr)
            print(f"{len(registry.CLAIMS) + len(registry.OWN)} claims, {len(found)} moved from the baseline; "
                  f"{len(old)} stale record(s)")
            return 1 if found or old else 0
        gone = guard.lost(args.profile)
        if gone:      # an input went missing: a report now would drop what the baseline judged
            ap.exit(1, f"{ap.prog}: error: {len(gone)} claim(s) can no longer be judged, nothing written: "
                       + "; ".join(gone) + "\n")
        paths = [guard.update_baseline(args.profile)] if args.update_baseline else write_report(args.profile)
    except ValueError as err:          # a damaged or unknown measured record: one line, nothing written
        ap.exit(1, f"{ap.prog}: error: {' '.join(str(err).split())}\n")
    for p in paths:
        print(p.relative_to(ROOT) if p.is_relative_to(ROOT) else p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
