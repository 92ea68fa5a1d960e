"""The page to read first: ``notebooks/executed/<profile>/index.html``, a reproduction summary.
For each paper figure or table (``pages.PAPER_ITEMS``): the figures its page saved, its claims
with their readings and pre-registered verdicts (computed from the shards, as ``CLAIMS.md``),
and links to the rendered page, its notebook and the claim's section of the report.  The head
names the commit and profile it was generated from."""
from __future__ import annotations

import html
import os
import re
from pathlib import Path

from paper_artifact.runs import pages
from paper_artifact.files import ROOT, atomic_write

_SAVED = re.compile(r"^saved figure: (.*)$", re.M)   # what plots.save prints

__all__ = ["write_index", "rows"]

_STYLE = ("body{font-family:sans-serif;max-width:64em;margin:2em auto;line-height:1.35}"
          "img{width:30em;max-width:100%;border:1px solid #ccc;margin:.3em 0}"
          "table{border-collapse:collapse;font-size:.92em}td,th{border:1px solid #ccc;padding:.2em .5em;"
          "text-align:left;vertical-align:top}.figs{display:flex;flex-wrap:wrap;gap:.8em}"
          ".fig{max-width:31em}")


def rows(profile: str, *, data_root=None) -> dict:
    """``{page: [(claim id, statement, reading, verdict)]}`` from the claims judged on the shards."""
    from paper_artifact.report import claims as claims_md
    judged, _ = claims_md.judged(profile, data_root=data_root)
    out = {}
    for r in judged:
        c = r["claim"]
        out.setdefault(c.notebook, []).append((c.id, c.statement, r["reading"], r["verdict"]))
    return out


def write_index(profile: str, *, out_root: Path | None = None, root: Path = ROOT, data_root=None) -> Path:
    from paper_artifact.runs import provenance
    from paper_artifact.areas.notebook import profile_note
    out_dir = Path(out_root or root / "notebooks" / "executed") / profile
    report = root / "CLAIMS.md" if profile == "paper" else root / "data" / profile / "CLAIMS.md"
    by_page = rows(profile, data_root=data_root)
    commit = provenance.git_commit()

    def rel(p: Path) -> str:
        return html.escape(os.path.relpath(p, out_dir))

    esc = html.escape
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>L4V artifact: reproduction summary "
             f"({esc(profile)})</title><style>{_STYLE}</style></head><body>",
             f"<h1>L4V artifact: reproduction summary</h1><p>Profile <code>{esc(profile)}</code>, commit "
             f"<code>{esc(str(commit)[:12])}</code>. Each paper figure or table below: the figures as "
             "regenerated, its claims with their readings (computed from the committed shards, as in "
             f"<a href='{rel(report)}'>{esc(report.name)}</a>), and the rendered page that shows how each "
             "number was made.</p>"]
    note = profile_note(profile)
    if note:
        headline, rest = note.split(". ", 1)
        parts.append(f"<p><b>{esc(headline)}.</b> {esc(rest)}</p>")
    for name in pages.NOTEBOOKS:
        nb = out_dir / f"{name}.ipynb"
        src = pages.source(name)
        parts.append(f"<h2>{esc(pages.PAPER_ITEMS.get(name, name))}</h2><p>Page "
                     + (f"<a href='{name}.html'>{name}.html</a> · <a href='{name}.ipynb'>{name}.ipynb</a>"
                        if nb.exists() else f"{name} (not rendered yet)")
                     + f" · source <a href='{rel(root / 'notebooks' / src)}'>notebooks/{src}</a></p>")
        figs = [root / p for _, paths in (saved_figures(nb) if nb.exists() else []) for p in paths if p.endswith(".png")]
        if figs:
            parts.append("<div class='figs'>" + "".join(
                f"<div class='fig'><a href='{rel(png)}'><img src='{rel(png)}' alt='{esc(png.stem)}'></a><br>"
                f"<code>{esc(png.stem)}</code> · <a href='{rel(png.with_suffix('.pdf'))}'>PDF</a></div>"
                for png in figs) + "</div>")
        claims_here = by_page.get(name, [])
        if claims_here:
            parts.append("<table><tr><th>claim</th><th>statement</th><th>reading</th><th>verdict</th></tr>" + "".join(
                f"<tr><td><a href='{rel(report)}#{cid.lower()}'>{cid}</a></td><td>{esc(st)}</td>"
                f"<td><b>{esc(rd)}</b></td><td>{esc(v)}</td></tr>" for cid, st, rd, v in claims_here) + "</table>")
    parts.append("</body></html>\n")
    path = out_dir / "index.html"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda t: Path(t).write_text("\n".join(parts)))
    return path


def saved_figures(nb) -> list[tuple[int, list[str]]]:
    """``[(cell index, [figure paths])]``: the figures each code cell of an executed
    notebook saved, read from the lines ``plots.save`` prints."""
    import nbformat
    nb = nbformat.read(nb, as_version=4) if isinstance(nb, (str, Path)) else nb
    out = []
    for i, cell in enumerate(nb.cells):
        text = "".join(o.get("text", "") for o in cell.get("outputs", []) if o.get("output_type") == "stream")
        paths = [p.strip() for line in _SAVED.findall(text) for p in line.split(",")]
        if paths:
            out.append((i, paths))
    return out
