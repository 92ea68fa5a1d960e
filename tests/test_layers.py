"""The import graph follows the layer list of the design (DESIGN.md, "Layers"): no module of
``paper_artifact`` imports one of a layer above its own, at module level or inside a
function, and nothing outside ``methods/`` imports a private helper of a method."""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "paper_artifact"

# Bottom to top; a module may import its own layer and those below.  The design's list,
# with every other module placed where it belongs (a new module must be placed here).
LAYERS = [
    ("world", ["world", "scenarios", "bounds", "energy", "fleet", "obstacle"]),
    ("files", ["files", "provenance", "cli", "runlog", "records"]),                     # paths, atomic writes, provenance
    ("nets", ["nets"]),
    ("solution", ["solution"]),
    ("methods", ["methods", "methods.*", "methods.rl.*", "adjoint", "theory", "faults", "deploy"]),  # and the theory of L4V
    ("experiments", ["experiments", "specs", "shard", "experiments_alloc_energy", "experiments_stress", "experiments_structural", "experiments_attribution", "manifest", "consistency", "verify", "audit", "compute", "pages", "schedule"]),
    ("measures", ["measures", "sweeps", "stats", "alloc_energy", "attribution", "stress", "structural", "evidence"]),
    ("claims", ["bands", "claims", "claims_fig4", "claims_stress", "claims_structural", "guard", "report", "evidence_report", "judge"]),
    ("plots", ["plots", "notebook", "sweep_page", "trajfig", "stress_figures", "alloc_figures", "forest"]),               # figures and notebook helpers
    ("run", ["run", "summary"]),                                                        # renders the notebooks
]


def _modules():
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = p.with_suffix("").relative_to(PACKAGE).parts
        yield ".".join(parts[:-1] if parts[-1] == "__init__" else parts), p


def _layer(name: str) -> int:
    for i, (_, members) in enumerate(LAYERS):
        for m in members:
            if name == m or (m.endswith(".*") and name.startswith(m[:-1]) and "." not in name[len(m) - 1:]):
                return i
    if name == "":                              # the package's own __init__
        return 0
    raise AssertionError(f"module paper_artifact.{name} is in no layer of tests/test_layers.py: place it there")


def _imports(name: str, path: Path):
    """``(imported module, names, line)`` of every import of the package in one module."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    known = {m for m, _ in _modules()}
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            elif (node.module or "").startswith("paper_artifact"):
                target = node.module[len("paper_artifact."):] if "." in node.module else ""
            else:
                continue
            for alias in node.names:      # "from . import sweeps" imports the module sweeps
                sub = f"{target}.{alias.name}".lstrip(".")
                yield (sub, [], node.lineno) if sub in known else (target, [alias.name], node.lineno)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("paper_artifact."):
                    yield alias.name[len("paper_artifact."):], [], node.lineno


MODULES = list(_modules())


@pytest.mark.parametrize("name, path", MODULES, ids=[m or "__init__" for m, _ in MODULES])
def test_no_module_imports_a_layer_above_its_own(name, path):
    mine = _layer(name)
    for target, _, line in _imports(name, path):
        theirs = _layer(target)
        assert theirs <= mine, (f"paper_artifact.{name} (layer {LAYERS[mine][0]}) imports paper_artifact.{target} "
                                f"(layer {LAYERS[theirs][0]}, above it) at line {line}")


@pytest.mark.parametrize("name, path", [(m, p) for m, p in MODULES if not m.startswith("methods")],
                         ids=[m or "__init__" for m, _ in MODULES if not m.startswith("methods")])
def test_nothing_outside_methods_uses_a_private_helper_of_a_method(name, path):
    aliases = set()
    for target, names, line in _imports(name, path):
        if target.startswith("methods"):
            private = [n for n in names if n.startswith("_")]
            assert not private, f"paper_artifact.{name} imports {private} from paper_artifact.{target} (line {line})"
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):                 # the names the method modules are bound to here
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in ("methods", ""):
            full = node.module or ""
            for alias in node.names:
                if full.startswith("methods") or alias.name == "methods":
                    aliases.add(alias.asname or alias.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            assert not node.attr.startswith("_"), (f"paper_artifact.{name} uses {node.value.id}.{node.attr}, "
                                                   f"a private helper of a method (line {node.lineno})")


def test_every_module_has_a_layer_and_the_layers_are_the_designs():
    for name, _ in MODULES:
        _layer(name)
    order = [layer for layer, _ in LAYERS]
    # the design's list, in its order
    for below, above in (("world", "files"), ("files", "nets"), ("nets", "solution"), ("solution", "methods"),
                         ("methods", "experiments"), ("experiments", "measures"), ("measures", "claims"),
                         ("claims", "plots")):
        assert order.index(below) < order.index(above)
