"""The package is laid out in the six wings of the design (DESIGN.md, "Layers"): each wing
imports only the wings below it, the import graph has no cycle (imports inside functions
count), the top of ``paper_artifact/`` holds the wings and little else, and nothing outside
``methods/`` uses a private helper of a method."""
import ast
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("import_graph", ROOT / "tools" / "import_graph.py")
G = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("import_graph", G)
_spec.loader.exec_module(G)

MODULES = G.modules()
GRAPH = G.graph()


def test_every_module_is_in_a_wing():
    for name in MODULES:
        G.wing(name)               # raises, naming the module, for one outside the wings


def test_the_import_graph_has_no_cycle():
    assert G.cycles(GRAPH) == []


def test_each_wing_imports_only_the_wings_below_it():
    assert G.upward(GRAPH) == []


def test_the_top_of_the_package_is_the_six_wings():
    top = sorted(p.name for p in G.PACKAGE.iterdir() if p.name != "__pycache__")
    assert len(top) <= 8, top
    assert {"__init__.py", *G.WINGS} <= set(top), top
    assert all((G.PACKAGE / w / "__init__.py").exists() for w in G.WINGS)


def _graph_of(tmp_path: Path, files: dict) -> dict:
    root = tmp_path / "paper_artifact"
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return G.graph(root)


def test_the_checker_finds_a_cycle_through_a_function_level_import(tmp_path):
    g = _graph_of(tmp_path, {"__init__.py": "", "world/__init__.py": "", "world/a.py": "from . import b\n",
                   "world/b.py": "def f():\n    from .a import x\n"})
    assert G.cycles(g) == [["world.a", "world.b"]]


def test_the_checker_finds_an_upward_import_and_ignores_type_only_ones(tmp_path):
    g = _graph_of(tmp_path, {"__init__.py": "", "world/__init__.py": "", "runs/__init__.py": "", "runs/s.py": "",
                   "world/m.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                 "    from paper_artifact.runs import s\n"
                                 "def f():\n    import paper_artifact.runs.s as s\n"})
    up = G.upward(g)
    assert len(up) == 1 and "paper_artifact.world.m (wing world) imports paper_artifact.runs.s" in up[0]
    assert "line 5" in up[0]


def test_a_command_may_import_any_wing(tmp_path):
    g = _graph_of(tmp_path, {"__init__.py": "", "claims/__init__.py": "", "report/__init__.py": "", "report/c.py": "",
                   "claims/__main__.py": "from paper_artifact.report import c\n"})
    assert G.upward(g) == [] and G.wing("claims.__main__") == len(G.WINGS)


PUBLIC = [(m, p) for m, p in MODULES.items() if not m.startswith("methods")]


@pytest.mark.parametrize("name, path", PUBLIC, ids=[m or "__init__" for m, _ in PUBLIC])
def test_nothing_outside_methods_uses_a_private_helper_of_a_method(name, path):
    tree = ast.parse(path.read_text())
    aliases = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("paper_artifact.methods"):
            private = [a.name for a in node.names if a.name.startswith("_")]
            assert not private, f"paper_artifact.{name} imports {private} from {node.module} (line {node.lineno})"
            aliases |= {a.asname or a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module == "paper_artifact":
            aliases |= {a.asname or a.name for a in node.names if a.name == "methods"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            assert not node.attr.startswith("_"), (f"paper_artifact.{name} uses {node.value.id}.{node.attr}, "
                                                   f"a private helper of a method (line {node.lineno})")


def _id_literals(path: Path, ids: set) -> set:
    return {n.value for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in ids}


def test_each_claim_id_is_written_in_exactly_one_module_its_areas():
    from paper_artifact.claims import registry
    ids = {c.id for c in registry.CLAIMS + registry.OWN}
    where = {}
    for name, path in MODULES.items():
        for cid in _id_literals(path, ids):
            where.setdefault(cid, set()).add(name)
    assert set(where) == ids, f"claims declared nowhere: {sorted(ids - set(where))}"
    several = {cid: sorted(m) for cid, m in where.items() if len(m) > 1}
    assert not several, f"claim ids written in more than one module: {several}"
    assert all(m.startswith("areas.") and m.endswith(".claims") for ms in where.values() for m in ms), where


def test_the_id_check_can_fail(tmp_path):
    p = tmp_path / "m.py"
    p.write_text('"""S1 in prose is not a literal."""\nx = {"S1": 1, "T9": 2}\n')
    assert _id_literals(p, {"S1", "T2"}) == {"S1"}
