"""What a reader sees first, checked by rule: the README's first screen, CLAIMS.md's
at-a-glance table and a section per claim."""
import re

from tests._markdown import squeeze
from paper_artifact.claims import registry as claims
from paper_artifact.files import ROOT

README = (ROOT / "README.md").read_text()
REPORT = squeeze((ROOT / "CLAIMS.md").read_text())


def test_first_screen_holds_the_verdicts_the_setup_and_the_run_times():
    first = "\n".join(README.splitlines()[:40])
    assert "<!-- claims:start -->" in first and "<!-- claims:end -->" in first
    assert "git clone" in first and "./run_tests.sh" in first
    for cmd in ("--profile paper --no-compute", "--profile quick --workers 2", "--profile paper --workers 2"):
        row = next(line for line in first.splitlines() if cmd in line)
        assert re.search(r"\d+(\.\d+)? (s|min|h|core-hours)", row), f"no measured time beside {cmd}"
    assert "simulated" in next(line for line in first.splitlines() if "--profile paper --workers 2" in line)
    assert "notebooks/executed/paper/index.html" in first and "CLAIMS.md" in first and "docs/findings.md" in first


def test_first_screen_outcome_is_plain_sentences():
    intro = README.split("<!-- claims:start -->")[0].split("\n\n", 1)[1]
    sentences = [s for s in re.split(r"(?<=[.:])\s+(?=[A-Z])", " ".join(intro.split())) if s]
    assert 2 <= len(sentences) <= 8
    assert max(len(s.split()) for s in sentences) < 35, max(sentences, key=lambda s: len(s.split()))


def _glance_rows():
    table = REPORT.split("| id | claim |", 1)[1].split("\n\n", 1)[0]
    return ["| id | claim |" + table.splitlines()[0]] + table.splitlines()[2:]


def test_claims_table_at_a_glance():
    first = next(line for line in REPORT.splitlines() if line.startswith("|"))
    assert first == "| id | claim | paper | measured | reading | details |", "the glance table is not the first"
    rows = _glance_rows()
    cells = [[c.strip() for c in r.strip("|").split(" | ")] for r in rows]
    assert all(len(c) <= 6 for c in cells), "more than six columns"
    assert max(len(x) for c in cells for x in c) <= 160
    assert [c[0] for c in cells[1:]] == [c.id for c in claims.CLAIMS]
    assert all(c[4].strip("*") in claims.READINGS for c in cells[1:])


def test_every_claim_has_its_own_section():
    for c in claims.CLAIMS + claims.OWN:
        assert f'<a id="{c.id.lower()}"></a>\n### {c.id}:' in REPORT, c.id
        assert f"](#{c.id.lower()})" in REPORT
    assert "unknown" not in REPORT.split("## Claim by claim")[1].split("## Paired")[0]


def test_summary_page_lists_every_figure_and_claim():
    """The gallery is the reproduction summary: every paper figure or table with its figures, its
    claims with their readings, links to its page; it names the commit it was generated from."""
    import html
    from paper_artifact.runs import pages
    from paper_artifact.report import run
    out = ROOT / "notebooks" / "executed" / "paper"
    page = (out / "index.html").read_text()
    assert re.search(r"commit <code>[0-9a-f]{12}</code>", page)
    for name in pages.NOTEBOOKS:
        assert html.escape(pages.PAPER_ITEMS[name]) in page and f"href='{name}.html'" in page
        for _, paths in run.saved_figures(out / f"{name}.ipynb"):
            assert all(p.rsplit("/", 1)[-1] in page for p in paths if p.endswith(".png")), name
    for c in claims.CLAIMS + claims.OWN:
        assert f"#{c.id.lower()}'>{c.id}</a>" in page, c.id
    assert "notebooks/executed/paper/index.html" in README
