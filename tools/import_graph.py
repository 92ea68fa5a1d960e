"""The import graph of ``paper_artifact``: its cycles and the imports that go up the wings.

    python tools/import_graph.py [--edges]

The wings, bottom to top (DESIGN.md, "Layers"): world, methods, runs, claims, areas, report.
A module may import its own wing and those below.  Every import counts, at module level or
inside a function, except those under ``if TYPE_CHECKING:`` (they never run).  The
package's ``__init__.py`` re-exports the world model and counts as the world wing;
``files.py`` (paths and atomic writes, used by every wing) sits below the wings; a wing's
``__main__.py`` is the command ``python -m paper_artifact.<wing>``, which nothing imports,
so it sits above every wing.  Exit status 1 when there is a cycle or an upward import.
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "paper_artifact"
WINGS = ("world", "methods", "runs", "claims", "areas", "report")
BASE = ("files",)                        # below every wing


def modules(package: Path = PACKAGE) -> dict:
    """``{dotted name under the package: path}``; the package's own __init__ is ``""``."""
    out = {}
    for p in sorted(package.rglob("*.py")):
        parts = p.with_suffix("").relative_to(package).parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def wing(name: str) -> int:
    """The rank of a module's wing: -1 below the wings, len(WINGS) for a command."""
    if name in BASE:
        return -1
    if name == "":                       # the package's __init__: re-exports of the world model
        return 0
    first = name.split(".")[0]
    if first not in WINGS:
        raise ValueError(f"paper_artifact.{name} is in no wing (one of {', '.join(WINGS)})")
    return len(WINGS) if name.endswith("__main__") else WINGS.index(first)


def _type_only(tree) -> set:
    """ids of the import nodes under ``if TYPE_CHECKING:``."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            out |= {id(n) for b in node.body for n in ast.walk(b)}
    return out


def imports(name: str, path: Path, known: dict):
    """``(imported module, line, inside a function)`` for every package import of one module."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    skip = _type_only(tree)
    top = {id(n) for n in tree.body}
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            elif node.module == "paper_artifact" or (node.module or "").startswith("paper_artifact."):
                target = node.module[len("paper_artifact."):] if "." in node.module else ""
            else:
                continue
            for alias in node.names:          # "from . import sweeps" imports the module sweeps
                sub = f"{target}.{alias.name}" if target else alias.name
                yield (sub if sub in known else target), node.lineno, id(node) not in top
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("paper_artifact."):
                    yield alias.name[len("paper_artifact."):], node.lineno, id(node) not in top


def graph(package: Path = PACKAGE) -> dict:
    """``{module: {imported module: first line}}`` (self-imports left out)."""
    known = modules(package)
    out = {}
    for name, path in known.items():
        edges = out.setdefault(name, {})
        for target, line, _ in imports(name, path, known):
            if target != name:
                edges.setdefault(target, line)
    return out


def cycles(g: dict) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(g) + 100))
    try:
        for v in sorted(g):
            if v not in index:
                visit(v)
    finally:
        sys.setrecursionlimit(limit)
    return sorted(out)


def upward(g: dict) -> list[str]:
    """Each import of a module from a wing above its own, as a sentence."""
    out = []
    for name, edges in sorted(g.items()):
        for target, line in sorted(edges.items()):
            if target in g and wing(target) > wing(name):
                out.append(f"paper_artifact.{name} (wing {_wing_name(name)}) imports paper_artifact.{target} "
                           f"(wing {_wing_name(target)}) at line {line}")
    return out


def _wing_name(name: str) -> str:
    r = wing(name)
    return "base" if r < 0 else "command" if r == len(WINGS) else WINGS[r]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    g = graph()
    unplaced = []
    for name in g:
        try:
            wing(name)
        except ValueError as err:
            unplaced.append(str(err))
    if unplaced:
        print("\n".join(unplaced))
        return 1
    if "--edges" in argv:
        for name, edges in sorted(g.items()):
            print(f"{name or '__init__'} [{_wing_name(name)}]: {', '.join(sorted(e or '__init__' for e in edges))}")
    found, up = cycles(g), upward(g)
    for comp in found:
        print("cycle: " + " <-> ".join(f"paper_artifact.{m}" for m in comp))
    for line in up:
        print("upward: " + line)
    print(f"{len(g)} modules, {sum(len(e) for e in g.values())} imports, {len(found)} cycles, {len(up)} upward imports")
    return 1 if found or up else 0


if __name__ == "__main__":
    sys.exit(main())
