"""One home per claim: every claim id of the registry has exactly one registered function
that measures it (``homes.HOMES``), and the notebook that records the claim calls that
function, so a notebook cannot measure a claim in a way of its own."""
import ast
import inspect
import json
from collections import Counter
from pathlib import Path

import pytest

from paper_artifact import claims, homes, measures, pages, sweep_page

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
ALL = claims.CLAIMS + claims.OWN
# a claim whose notebook reaches its home through a package helper (H1 needs all four sweeps,
# which the helper loads): the helper the notebook calls, which calls the home
VIA = {"H1": sweep_page.with_headline}


def _code(notebook: str) -> ast.Module:
    cells = json.loads((NOTEBOOKS / pages.source(notebook)).read_text())["cells"]
    src = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    return ast.parse("\n".join(line for line in src.splitlines() if not line.lstrip().startswith(("%", "!"))))


def _calls(tree: ast.AST, aliases: dict) -> set:
    """``(module, function)`` of every ``alias.function(...)`` and ``(module, "MEASURES", id)``
    of every ``alias.MEASURES[id](...)`` in ``tree``."""
    out = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id in aliases:
            out.add((aliases[f.value.id], f.attr))
        elif isinstance(f, ast.Name) and f.id in aliases:           # a name imported from a module
            out.add(aliases[f.id])
        if (isinstance(f, ast.Subscript) and isinstance(f.value, ast.Attribute) and f.value.attr == "MEASURES"
                and isinstance(f.slice, ast.Constant)):
            owner = f.value.value
            module = aliases.get(owner.id) if isinstance(owner, ast.Name) else None
            out.add((module, "MEASURES", f.slice.value))
    return out


def _aliases(tree: ast.AST) -> dict:
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module == "paper_artifact":
            out.update({a.asname or a.name: a.name for a in node.names})
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("paper_artifact."):
            out.update({a.asname or a.name: (node.module.split(".", 1)[1], a.name) for a in node.names})
    return out


def _reference(claim_id: str) -> tuple:
    fn = homes.home(claim_id)
    if measures.MEASURES.get(claim_id) is fn:
        return ("measures", "MEASURES", claim_id)
    return (fn.__module__.split(".", 1)[1], fn.__name__)


def test_every_claim_has_exactly_one_home():
    ids = [c.id for c in ALL]
    assert set(homes.HOMES) == set(ids), f"claims without a home: {sorted(set(ids) - set(homes.HOMES))}; " \
                                         f"homes of no claim: {sorted(set(homes.HOMES) - set(ids))}"
    registered = Counter([*measures.MEASURES, *(i for ids_ in homes.AREAS.values() for i in ids_)])
    assert [i for i, n in registered.items() if n > 1] == []
    with pytest.raises(ValueError, match="no registered measurement"):
        homes.home("S99")


@pytest.mark.parametrize("claim", ALL, ids=[c.id for c in ALL])
def test_the_notebook_of_a_claim_calls_its_home(claim):
    assert claim.notebook, f"claim {claim.id} names no notebook"
    tree = _code(claim.notebook)
    calls = _calls(tree, _aliases(tree))
    want = _reference(claim.id)
    if claim.id in VIA:
        helper = VIA[claim.id]
        assert (helper.__module__.split(".", 1)[1], helper.__name__) in calls
        inner = ast.parse(inspect.getsource(helper).strip())
        assert want in _calls(inner, {"measures": "measures"}), f"{helper.__name__} does not call {want}"
    else:
        assert want in calls, f"{pages.source(claim.notebook)} does not call the home of {claim.id}, {want}"


def test_the_check_can_fail():
    tree = ast.parse("from paper_artifact import stress as s\nclaims = {'R1': s.measure_R1(t, [])}")
    assert _calls(tree, _aliases(tree)) == {("stress", "measure_R1")}
    assert ("stress", "notebook_claims") not in _calls(tree, _aliases(tree))
