"""One computation per claim: each page's notebook shows the claims ``judge.page`` computes
from the shards (each claim's own measure), and measures none on its own, so a notebook, CLAIMS.md
and pytest cannot disagree."""
import ast
import json
from pathlib import Path

import pytest

from paper_artifact.claims import registry as claims, judge
from paper_artifact.runs import pages

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
# calls that would measure a claim outside judge.page
MEASURING = {"MEASURES", "notebook_claims", "measure_claims", "with_headline"}


def _code(source: str) -> ast.Module:
    cells = json.loads((NOTEBOOKS / source).read_text())["cells"]
    src = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    return ast.parse("\n".join(line for line in src.splitlines() if not line.lstrip().startswith(("%", "!"))))


def _names(tree) -> set:
    return {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)} | \
        {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}


def _shows_its_page(tree, page: str) -> bool:
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "page"
                and isinstance(node.func.value, ast.Name) and node.func.value.id == "judge" and node.args):
            key = node.args[0]
            if isinstance(key, ast.Constant) and key.value == page:
                return True
            if isinstance(key, ast.Name) and key.id == "page" and pages.source(page) == "sweeps.ipynb":
                return True     # the sweep template: its page parameter names the page
    return False


@pytest.mark.parametrize("page", pages.NOTEBOOKS)
def test_a_page_shows_the_claims_judge_computes(page):
    tree = _code(pages.source(page))
    assert _shows_its_page(tree, page), f"{pages.source(page)} does not show judge.page({page!r}, profile)"
    assert not MEASURING & _names(tree), f"{pages.source(page)} measures a claim itself: {MEASURING & _names(tree)}"


def test_every_claim_belongs_to_a_page_and_every_page_shows_claims():
    assert {c.notebook for c in claims.CLAIMS + claims.OWN} == set(pages.NOTEBOOKS)
    with pytest.raises(ValueError, match="page 'nowhere' shows no claim"):
        judge.page("nowhere", "paper")


def test_the_check_can_fail():
    tree = ast.parse("from paper_artifact.areas.fig_stress import stress as s\nfrom paper_artifact.claims import judge\nclaims = s.notebook_claims(t, [], t, [])")
    assert not _shows_its_page(tree, "fig_stress") and "notebook_claims" in _names(tree)
    assert _shows_its_page(ast.parse("claims = judge.page('fig_stress', profile)"), "fig_stress")
