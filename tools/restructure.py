#!/usr/bin/env python3
"""Lay ``paper_artifact/`` out in the six wings of DESIGN.md ("Layers: six wings").

Run from the root of a clean checkout of the flat layout:  python tools/restructure.py
(``--dry-run``: check the mapping and the moves, change nothing).  Its MOVES and TEXT_EDITS
name code of the flat layout as it is; where the code has changed since they were written, the
dry run says which entry no longer matches.

Steps, each deterministic:
1. every module of ``paper_artifact/`` must be in MAPPING (else: stop, listing the missing ones);
2. cycle-breaking code moves on the flat layout (MOVES, TEXT_EDITS): a top-level function,
   class or constant is cut from one module and appended to another, with the imports it needs;
3. ``git mv`` of every module to its wing;
4. the wings' ``__init__.py`` and the commands' ``__main__.py``;
5. every import of the package in paper_artifact/, tests/, benchmarks/, tools/ and the
   notebooks' code cells rewritten (located with ast, edited by line) to absolute
   ``paper_artifact.<wing>...`` imports; attribute uses of moved names follow them;
6. dotted names in strings and docs (``python -m paper_artifact.X`` commands, module paths).
"""
from __future__ import annotations

import argparse
import ast
import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

PKG = "paper_artifact"

# old module (flat layout, dotted under paper_artifact) -> new dotted path.  "x.*": every
# submodule of x keeps its path.  A module another branch adds needs one line here.
MAPPING = {
    "": "",                                        # the package's __init__
    "files": "files",                              # paths and atomic writes: the base of every wing
    # world: the model
    "world": "world.model",
    "scenarios": "world.scenarios",
    "bounds": "world.bounds",
    "energy": "world.energy",
    "fleet": "world.fleet",
    "obstacle": "world.obstacle",
    "faults": "world.faults",
    "solution": "world.solution",
    "deploy": "world.deploy",
    "adjoint": "world.adjoint",
    # methods: one file per algorithm, the batched nets
    "methods": "methods",
    "methods.*": "methods.*",
    "nets": "methods.nets",
    # runs: specs, shards, manifest, provenance, run log, CLI, the executor
    "provenance": "runs.provenance",
    "cli": "runs.cli",
    "runlog": "runs.runlog",
    "specs": "runs.specs",
    "shard": "runs.shard",
    "manifest": "runs.manifest",
    "experiments": "runs.experiments",
    "schedule": "runs.schedule",
    "pages": "runs.pages",
    "consistency": "runs.consistency",
    "deployment": "runs.deployment",               # made by MOVES
    # claims: the claim type and registry, bands, statistics, records, the judge and the guard
    "claims": "claims.registry",
    "bands": "claims.bands",
    "stats": "claims.stats",
    "records": "claims.records",
    "judge": "claims.judge",
    "guard": "claims.guard",
    "claims_fig4": "claims.fig4",
    "claims_stress": "claims.stress",
    "claims_structural": "claims.structural",
    # areas: one folder per paper figure or table, each with its claims
    "plots": "areas.plots",                        # figure style shared by the areas
    "notebook": "areas.notebook",                  # what every notebook shows around its content
    "theory": "areas.l4v_default.theory",
    "area_l4v_default": "areas.l4v_default.claims",
    "sweeps": "areas.sweeps.results",
    "sweep_page": "areas.sweeps.page",
    "area_sweeps": "areas.sweeps.claims",
    "compute": "areas.tab_compute.compute",
    "area_tab_compute": "areas.tab_compute.claims",
    "alloc_energy": "areas.fig_alloc_energy.alloc_energy",
    "experiments_alloc_energy": "areas.fig_alloc_energy.experiments",
    "alloc_figures": "areas.fig_alloc_energy.figures",
    "area_fig_alloc_energy": "areas.fig_alloc_energy.claims",
    "trajfig": "areas.fig_traj.figure",
    "area_fig_traj": "areas.fig_traj.claims",
    "stress": "areas.fig_stress.stress",
    "structural": "areas.fig_stress.structural",
    "experiments_stress": "areas.fig_stress.experiments_stress",
    "experiments_structural": "areas.fig_stress.experiments_structural",
    "stress_figures": "areas.fig_stress.figures",
    "area_fig_stress": "areas.fig_stress.claims",
    "attribution": "areas.attribution.attribution",
    "experiments_attribution": "areas.attribution.experiments",
    "evidence": "areas.attribution.evidence",
    "area_attribution": "areas.attribution.claims",
    # report: on top
    "claims_md": "report.claims",                  # CLAIMS.md, --json, --check
    "evidence_report": "report.evidence",
    "forest": "report.forest",
    "report": "report.tables",
    "run": "report.run",
    "verify": "report.verify",
    "audit": "report.audit",
    "summary": "report.summary",
}

# `python -m paper_artifact.X` commands: old X -> the module to run now.  claims and report
# keep their names through a __main__.py in their wing.
COMMANDS = {"claims": "claims", "report": "report", "experiments": "runs.experiments",
            "manifest": "runs.manifest", "schedule": "runs.schedule", "run": "report.run",
            "verify": "report.verify"}
MAINS = {"claims": "report.claims", "report": "report.tables"}     # wing -> module whose main() it runs

PACKAGES = {   # new package -> its docstring
    "world": "The model: the world (one rate formula), scenarios and random streams, energy, fleet,\n"
             "obstacle, faults, the certified lower bound, Solution and the one scorer.",
    "runs": "Running experiments: specs and profiles, shards, the manifest, provenance, the run log,\n"
            "the CLI and the executor.  Areas add their experiments (``specs``) without being imported.",
    "claims": "The claim type and registry, band kinds, paired statistics, benchmark records, the judge\n"
              "(every claim from the shards) and the guard against the committed baseline.  Areas\n"
              "register their claims without being imported here by name.",
    "areas": "One folder per paper figure or table: its experiments, its claims with their measures\n"
             "(``claims.py``), its figures.",
    "areas.l4v_default": "Sec. VI-A and IV-V: the default configuration and the theory checks.",
    "areas.sweeps": "Fig. 2 and 3: the sweeps over area, noise, density and gain, and the headline.",
    "areas.tab_compute": "Sec. VI-G: the compute table.",
    "areas.fig_alloc_energy": "Fig. 4: allocation under fading and the energy weight.",
    "areas.fig_traj": "Fig. 5: one shared instance, every method's trajectory.",
    "areas.fig_stress": "Fig. 6: frozen deployment, the smoothness weight, the structural extensions.",
    "areas.attribution": "Why the comparative claims fail: one arm per released deviation, and the\n"
                         "artifact's own hypotheses X1-X3.",
    "report": "On top: CLAIMS.md, the README's tables, the forest plot, verify, the audit, the render driver.",
}
# files written for the wings (the checker and its test): left as they are
OWN_FILES = {"tools/import_graph.py", "tests/test_layers.py"}
PACKAGE_DOC = '''"""Reproducible artifact of "Learn for Variation: Efficient AAV Trajectory Learning
through a Differentiable Wireless World Model" (L4V).

Six wings, bottom to top, each importing only its own and those below (``tools/import_graph.py``
checks it; ``tests/test_layers.py`` asserts it): ``world`` (the model, scenarios, energy, fleet,
obstacle, faults, the lower bound, the scorer), ``methods`` (one file per algorithm, the
batched nets, the registry), ``runs`` (specs, shards, the manifest, provenance, the executor),
``claims`` (the claim type and registry, bands, statistics, records), ``areas`` (one module or
folder per paper figure or table) and ``report`` (CLAIMS.md, the README's tables, verify, the
render driver).  ``files`` (paths and atomic writes) sits below them all.
"""'''
WINGS = ("world", "methods", "runs", "claims", "areas", "report")

# Cycle-breaking moves on the flat layout: (from, names, to).  A name is a top-level def,
# class or assignment; "__main__" is the `if __name__ == "__main__":` block.  The imports
# the moved code needs come with it; what stays behind and uses a moved name imports it.
MOVES = [
    # the executor runs deployment shards: runs/ must not import the Fig. 6 area
    ("experiments_stress", ["TRAINED", "deploys", "training_shard", "solve"], "deployment"),
    ("experiments_stress", ["pretrained"], "experiments"),
    # a figure names its notebook without importing the notebook helpers
    ("notebook", ["made_by"], "plots"),
]
COPIES = []
NEW_DOCS = {
    "deployment": "Deployment shards: a shard whose options carry ``deploy`` executes the trained policies of\n"
                  "its training shard (or a planner) frozen under that condition (``deploy.py``).",
}
DROP_IMPORTS = []
# names re-exported by a module, read from where they are defined (to cut an import)
REDIRECTS = {"manifest": {("experiments", "EXPERIMENTS"): "specs", ("experiments", "shards"): "shard",
                          ("experiments", "PROFILES"): "specs"}}
# exact text edits (file, old, new, count) on the flat layout, before the moves
TEXT_EDITS = [
    # plots names the notebook of a figure itself (made_by moves there)
    ("paper_artifact/areas/plots.py", "    from .notebook import made_by as source_of\n", "", 1),
    ("paper_artifact/areas/plots.py", "made_by = source_of(notebook) if notebook else", "by = made_by(notebook) if notebook else", 1),
    ("paper_artifact/areas/plots.py", '"Subject": f"{made_by}, profile {profile}"', '"Subject": f"{by}, profile {profile}"', 1),
    # the paper's comparators from the method registry, not from the sweeps area
    ("paper_artifact/claims/stats.py", "    from .sweeps import COMPARATORS\n    against = tuple(against) if against is not None else COMPARATORS\n",
     "    from .methods import names\n    against = tuple(against) if against is not None else names(\"comparators\")\n", 1),
    ("paper_artifact/runs/shard.py", "(``experiments_stress.pretrained``)", "(``experiments.pretrained``)", 1),
    # the areas add their experiments: specs imports no area
    ("paper_artifact/runs/specs.py", "from . import experiments_alloc_energy as _fig4\n"
                                "from . import experiments_attribution as _attribution\n"
                                "from . import experiments_stress as _stress\n"
                                "from . import experiments_structural as _fig6s\n", "", 1),
    ("paper_artifact/runs/specs.py", "their own experiments from ``experiments_<area>.py``.",
     "their own experiments: each ``experiments*`` module under ``areas/`` has a ``specs(Experiment)``.", 1),
]
TEXT_EDITS += [
    # a change to the code: the world model's file
    ("tests/test_integrity.py", 'repo / "paper_artifact" / "world.py"', 'repo / "paper_artifact" / "world" / "model.py"', 1),
]
SPECS_AREAS = re.compile(r"^ *\*\*_(fig4|stress|fig6s|attribution)\.specs\(Experiment\),[^\n]*\n", re.M)
SPECS_HOOK = '''

def _area_specs() -> dict:
    """The experiments the areas add: every module ``areas/**/experiments*.py`` defines
    ``specs(Experiment)``.  Found by name, so runs/ imports no area."""
    import importlib
    import pkgutil
    areas = importlib.import_module(__name__.rsplit(".", 2)[0] + ".areas")
    out = {}
    for info in sorted(pkgutil.walk_packages(areas.__path__, areas.__name__ + "."), key=lambda i: i.name):
        if info.name.rpartition(".")[2].startswith("experiments"):
            out.update(importlib.import_module(info.name).specs(Experiment))
    return out


EXPERIMENTS.update(_area_specs())
'''


def die(msg: str):
    sys.exit(f"restructure: {msg}")


def git(*args, check=True) -> str:
    r = subprocess.run(["git", *args], capture_output=True, text=True)
    if check and r.returncode:
        die(f"git {' '.join(args)} failed: {r.stderr.strip()}")
    return r.stdout


def new_of(old: str) -> str:
    if old in MAPPING:
        return MAPPING[old]
    for k, v in MAPPING.items():
        if k.endswith(".*") and old.startswith(k[:-1]):
            return v[:-1] + old[len(k) - 1:]
    raise KeyError(old)


def module_of(path: Path) -> str:
    parts = path.with_suffix("").relative_to(PKG).parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def path_of(new: str, is_pkg: bool) -> Path:
    parts = new.split(".") if new else []
    return Path(PKG, *parts, "__init__.py") if is_pkg or not parts else Path(PKG, *parts[:-1], parts[-1] + ".py")


# ---------------------------------------------------------------------------------------
# step 2: moves on the flat layout
# ---------------------------------------------------------------------------------------

def _flat(mod: str) -> Path:
    return Path(PKG, "__init__.py") if mod == "" else Path(PKG, *mod.split(".")).with_suffix(".py")


def _node_name(node) -> str | None:
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return node.name
    if isinstance(node, (ast.Assign, ast.AnnAssign)):
        t = node.targets[0] if isinstance(node, ast.Assign) else node.target
        return t.id if isinstance(t, ast.Name) else None
    if isinstance(node, ast.If) and "__name__" in ast.unparse(node.test):
        return "__main__"
    return None


def _span(lines, node) -> tuple[int, int]:
    """0-based [start, end) of a top-level node with its decorators and the comment lines right above."""
    start = min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])]) - 1
    while start > 0 and lines[start - 1].startswith("#"):
        start -= 1
    return start, node.end_lineno


def _bindings(tree) -> dict:
    """name -> source text of a top-level import binding just that name."""
    out = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            for a in node.names:
                alias = f" as {a.asname}" if a.asname else ""
                out[a.asname or a.name] = f"from {'.' * node.level}{node.module or ''} import {a.name}{alias}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                out[a.asname or a.name.split(".")[0]] = f"import {a.name}" + (f" as {a.asname}" if a.asname else "")
    return out


def _loads(nodes) -> set:
    """Free names of top-level nodes: those read, less a function's own arguments and locals."""
    out = set()
    for node in nodes:
        names = {n.id for n in ast.walk(node) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}
        local = set()
        for fn in ast.walk(node):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                a = fn.args
                local |= {x.arg for x in a.args + a.kwonlyargs + a.posonlyargs} | {x.arg for x in (a.vararg, a.kwarg) if x}
                local |= {n.id for n in ast.walk(fn) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
                local |= {(x.asname or x.name).split(".")[0] for n in ast.walk(fn)
                          if isinstance(n, (ast.Import, ast.ImportFrom)) for x in n.names}
        out |= names - local
    return out


def _merged(imports) -> list[str]:
    """``from X import a`` lines of one X as one line; ``import X`` lines as they are."""
    froms, plain = {}, []
    for i in imports:
        m = re.match(r"from (\S+) import (.+)$", i)
        if m:
            froms.setdefault(m.group(1), []).extend(n.strip() for n in m.group(2).split(","))
        else:
            plain.append(i)
    return sorted(set(plain)) + [f"from {k} import {', '.join(sorted(set(v), key=str.lower))}" for k, v in sorted(froms.items())]


def _insert_imports(text: str, imports: list[str]) -> str:
    """Add import lines: the standard library's and third parties' after the last such
    top-level import, the package's (relative) after the last top-level import."""
    imports = [i for i in dict.fromkeys(imports) if i not in text.splitlines()]
    if not imports:
        return text
    tree = ast.parse(text)
    last = last_lib = 0
    for node in tree.body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            last = node.end_lineno
            if not (isinstance(node, ast.ImportFrom) and node.level):
                last_lib = node.end_lineno
        elif last == 0 and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            last = last_lib = node.end_lineno
        elif last:
            break
    ours = _merged(i for i in imports if i.startswith("from ."))
    libs = _merged(i for i in imports if not i.startswith("from ."))
    lines = text.splitlines(keepends=True)
    pkg_block = [i + "\n" for i in ours]
    lib_block = [i + "\n" for i in libs]
    if last_lib == last:              # no relative import yet: a blank line between the groups
        pkg_block = (["\n"] if pkg_block else []) + pkg_block
        return "".join(lines[:last] + lib_block + pkg_block + lines[last:])
    return "".join(lines[:last_lib] + lib_block + lines[last_lib:last] + pkg_block + lines[last:])


def _set_all(text: str, remove=(), add=()) -> str:
    tree = ast.parse(text)
    for node in tree.body:
        if isinstance(node, ast.Assign) and _node_name(node) == "__all__" and isinstance(node.value, ast.List):
            names = [e.value for e in node.value.elts if e.value not in remove] + [n for n in add if not n.startswith("_")]
            lines = text.splitlines(keepends=True)
            body = textwrap.fill(", ".join(json.dumps(n) for n in dict.fromkeys(names)), 108,
                                 initial_indent="__all__ = [", subsequent_indent="           ")
            return "".join(lines[:node.lineno - 1]) + body + "]\n" + "".join(lines[node.end_lineno:])
    return text


def move(src: str, names: list[str], dst: str, copy=False):
    sp, dp = _flat(src), _flat(dst)
    stext = sp.read_text()
    stree = ast.parse(stext)
    lines = stext.splitlines(keepends=True)
    found = {_node_name(n): n for n in stree.body if _node_name(n)}
    missing = [n for n in names if n not in found]
    if missing:
        die(f"move: {', '.join(missing)} not found at the top level of {sp} (update MOVES)")
    nodes = sorted((found[n] for n in names), key=lambda n: n.lineno)
    spans = [_span(lines, n) for n in nodes]
    chunk = "\n\n\n".join("".join(lines[a:b]).rstrip("\n") for a, b in spans) + "\n"
    # an import of the destination inside the moved code: the names are local there now
    dmod = dst.rpartition(".")[2]
    chunk = re.sub(rf"^ *from \. import {dmod}\n", "", chunk, flags=re.M)
    chunk = re.sub(rf"\b{dmod}\.(?=[A-Za-z_])", "", chunk)
    # what the moved code uses from its old module
    binds = _bindings(stree)
    used = _loads(nodes)
    if dp.exists():
        defined = {_node_name(n) for n in ast.parse(dp.read_text()).body}
        # a module the moved code reads under a name the destination defines otherwise
        for u in sorted(used & defined & set(binds)):
            if binds[u].startswith("from . import ") and " as " not in binds[u]:
                binds[f"_{u}"] = f"{binds[u]} as _{u}"
                chunk = re.sub(rf"\b{u}\.(?=[A-Za-z_])", f"_{u}.", chunk)
                used.add(f"_{u}")
        used -= defined
    bound = {n.id for node in stree.body if isinstance(node, (ast.Assign, ast.AnnAssign))
             for t in (node.targets if isinstance(node, ast.Assign) else [node.target])
             for n in ast.walk(t) if isinstance(n, ast.Name)}
    staying = ({k for k in found if k != "__main__"} | bound) - set(names)
    need = [binds[u] for u in sorted(used) if u in binds]
    moved_to = {n: d for s, ns, d in MOVES if s == src for n in ns}
    need += [f"from .{moved_to[u] if u in moved_to and moved_to[u] != dst else src} import {u}"
             for u in sorted(used & (staying | set(moved_to))) if u not in names and moved_to.get(u) != dst]
    if dp.exists():
        dtext = dp.read_text()
        dnames = {_node_name(n) for n in ast.parse(dtext).body}
        clash = [n for n in names if n in dnames and n != "__main__"]
        if clash:
            die(f"move: {', '.join(clash)} already defined in {dp}")
        need = [i for i in need if not i.endswith(f" import {dmod}")]
    else:
        dtext = f'"""{NEW_DOCS[dst]}"""\nfrom __future__ import annotations\n\n'
    dtext = _insert_imports(dtext, [i for i in need if not i.startswith(f"from .{dst} import")])
    if "__main__" in names or not re.search(r'^if __name__ == "__main__":', dtext, re.M):
        dtext = dtext.rstrip("\n") + "\n\n\n" + chunk
    else:       # keep the destination's command block last
        i = re.search(r'^if __name__ == "__main__":', dtext, re.M).start()
        dtext = dtext[:i] + chunk + "\n\n" + dtext[i:]
    dtext = _set_all(dtext, add=[n for n in names if n != "__main__"])
    dp.write_text(dtext)
    if copy:
        return
    for a, b in reversed(spans):
        del lines[a:b]
    stext = re.sub(r"\n{4,}", "\n\n\n", "".join(lines)).rstrip("\n") + "\n"
    sp.write_text(_set_all(stext, remove=names))


def back_imports():
    """What stays behind after all the moves and still uses a moved name imports it."""
    for src in dict.fromkeys(s for s, _, _ in MOVES):
        sp = _flat(src)
        text = sp.read_text()
        rest = ast.parse(text)
        left = _loads([n for n in rest.body if not (isinstance(n, ast.Assign) and _node_name(n) == "__all__")])
        need = [f"from .{d} import {n}" for s, ns, d in MOVES if s == src for n in ns if n in left and n != "__main__"]
        if need:
            sp.write_text(_insert_imports(text, need))


def drop_import(mod: str, func: str, alias: str):
    p = _flat(mod)
    text = p.read_text()
    tree = ast.parse(text)
    lines = text.splitlines(keepends=True)
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == func:
            for sub in ast.walk(node):
                if isinstance(sub, ast.ImportFrom) and [a.name for a in sub.names] == [alias]:
                    # what the function read from there is defined here now
                    for i in range(node.lineno - 1, node.end_lineno):
                        lines[i] = re.sub(rf"\b{alias}\.(?=[A-Za-z_])", "", lines[i])
                    del lines[sub.lineno - 1:sub.end_lineno]
                    p.write_text("".join(lines))
                    return
    die(f"drop_import: no 'from . import {alias}' in {mod}.{func}")


def text_edits():
    for f, old, new, count in TEXT_EDITS:
        p = Path(f)
        text = p.read_text()
        if text.count(old) != count:
            die(f"text edit: {f} holds {text.count(old)} (expected {count}) of {old[:70]!r}")
        p.write_text(text.replace(old, new))
    p = Path(PKG, "specs.py")
    text, n = SPECS_AREAS.subn("", p.read_text())
    if n != 4:
        die(f"specs.py: expected the 4 area spec lines in EXPERIMENTS, found {n}")
    p.write_text(text.rstrip("\n") + "\n" + SPECS_HOOK)


# ---------------------------------------------------------------------------------------
# step 5: imports
# ---------------------------------------------------------------------------------------

class Rewriter:
    """Rewrites the package imports of one source text (a file or a notebook cell) whose
    module, in the old layout, is ``old`` (None outside the package)."""

    def __init__(self, old_modules: set, moved: dict):
        self.old = old_modules           # every old module name (with those MOVES made)
        self.moved = moved               # (old module, name) -> old module it lives in now

    def _resolve(self, node, here: str | None, is_pkg: bool):
        """The old absolute module a from-import reads from, or None when not of the package."""
        if node.level:
            if here is None:
                return None
            base = here.split(".") if here else []
            base = base if is_pkg else base[:-1]
            base = base[:len(base) - node.level + 1]
            return ".".join(base + ([node.module] if node.module else []))
        mod = node.module or ""
        if mod == PKG:
            return ""
        if mod.startswith(PKG + "."):
            return mod[len(PKG) + 1:]
        return None

    def _split(self, new: str):
        parent, _, leaf = new.rpartition(".")
        return (f"{PKG}.{parent}" if parent else PKG), leaf

    def rewrite(self, text: str, here: str | None = None, is_pkg: bool = False, redirects=None) -> str:
        tree = ast.parse(text)
        redirects = {**self.moved, **(redirects or {})}
        lines = text.splitlines(keepends=True)
        edits = []                        # (line0, col0, line1, col1, new text)
        aliases = {}                      # local name -> old module it is bound to
        binders = {}                      # local name -> import node
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                target = self._resolve(node, here, is_pkg)
                if target is None:
                    continue
                for a in node.names:
                    sub = f"{target}.{a.name}" if target else a.name
                    if sub in self.old:
                        aliases[a.asname or a.name] = sub
                        binders.setdefault(a.asname or a.name, []).append(node)
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith(PKG + ".") and a.asname:
                        aliases[a.asname] = a.name[len(PKG) + 1:]
                        binders.setdefault(a.asname, []).append(node)
        # attribute uses of moved names: alias.name -> the module that holds it now
        extra = {}                        # import node -> lines to add after it
        rewritten = {}
        uses = {}
        found = []                        # (alias Name node, attribute, node whose span is replaced, text after)
        for node in ast.walk(tree):
            if isinstance(node, ast.Name) and node.id in aliases:
                uses[node.id] = uses.get(node.id, 0) + 1
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
                found.append((node.value, node.attr, node, True))
            # monkeypatch.setattr(module, "name", ...): the module that holds the name now
            if isinstance(node, ast.Call) and len(node.args) >= 2 and isinstance(node.args[0], ast.Name) \
                    and node.args[0].id in aliases and isinstance(node.args[1], ast.Constant) \
                    and isinstance(node.args[1].value, str) \
                    and (getattr(node.func, "attr", None) or getattr(node.func, "id", None)) == "setattr":
                found.append((node.args[0], node.args[1].value, node.args[0], False))
        for v, attr, span, dotted_use in found:
            key = (aliases[v.id], attr)
            if key not in redirects:
                continue
            dst = redirects[key]
            if dst == here and dotted_use:
                new = attr
            else:
                leaf = dst.rpartition(".")[2]
                top = sorted(k for k, m in aliases.items() if m == dst and any(b in tree.body for b in binders[k]))
                local = top[0] if top else (leaf if leaf not in aliases else f"_{leaf}")
                if not top:
                    parent, nl = self._split(new_of(dst))
                    b = self._binder(tree, binders[v.id], v)
                    line = f"from {parent} import {nl}" + (f" as {local}" if local != nl else "")
                    lst = extra.setdefault(id(b), (b, []))[1]
                    if line not in lst:
                        lst.append(line)
                new = f"{local}.{attr}" if dotted_use else local
            edits.append((v.lineno - 1, _ch(lines[v.lineno - 1], v.col_offset), span.end_lineno - 1,
                          _ch(lines[span.end_lineno - 1], span.end_col_offset), new))
            rewritten[v.id] = rewritten.get(v.id, 0) + 1
        dead = {a for a, n in rewritten.items() if n == uses.get(a)}
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                new = self._render(node, here, is_pkg, dead, redirects)
                adds = extra.get(id(node), (None, []))[1]
                if new is None and not adds:
                    continue
                l0, l1 = node.lineno - 1, node.end_lineno - 1
                c0, c1 = _ch(lines[l0], node.col_offset), _ch(lines[l1], node.end_col_offset)
                body = new if new is not None else [ast.unparse(node)]
                out = body + [s for s in adds if s not in body]
                shared = lines[l0][:c0].strip() or lines[l1][c1:].strip()[:1] not in ("", "#")
                if out:                   # one statement per line, or "; " on a line shared with others
                    edits.append((l0, c0, l1, c1, ("; " if shared else "\n" + lines[l0][:c0]).join(out)))
                elif shared or self._alone(tree, node):
                    edits.append((l0, c0, l1, c1, "pass"))
                else:                     # the whole line goes
                    edits.append((l0, 0, l1, len(lines[l1]), ""))
        # dotted module names in string constants ("paper_artifact.plots.save")
        inside = {id(c) for n in ast.walk(tree) if isinstance(n, ast.JoinedStr) for c in ast.walk(n) if c is not n}
        for node in ast.walk(tree):
            if id(node) in inside or not (isinstance(node, ast.JoinedStr) or
                                          (isinstance(node, ast.Constant) and isinstance(node.value, str))):
                continue
            l0, l1 = node.lineno - 1, node.end_lineno - 1
            c0, c1 = _ch(lines[l0], node.col_offset), _ch(lines[l1], node.end_col_offset)
            seg = lines[l0][c0:] if l0 != l1 else lines[l0][c0:c1]
            if l0 != l1:
                seg += "".join(lines[l0 + 1:l1]) + lines[l1][:c1]
            if PKG not in seg:
                continue
            new = self._code_string(node, seg, c0) if isinstance(node, ast.Constant) else None
            new = dotted(seg) if new is None else new
            if new != seg:
                edits.append((l0, c0, l1, c1, new))
        return apply_edits(lines, edits)

    def _code_string(self, node, seg: str, col: int) -> str | None:
        """A string holding Python code that imports the package (``python -c`` code, a probe
        script): the code rewritten like a file; None for any other string."""
        try:
            code = ast.parse(node.value)
        except SyntaxError:
            return None
        if not any(isinstance(n, ast.Import) and any(a.name.startswith(PKG) for a in n.names) or
                   isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == PKG for n in ast.walk(code)):
            return None
        new = self.rewrite(node.value)
        if new == node.value:
            return seg
        m = re.fullmatch(r'([rR]?)("""|\'\'\')(.*)\2', seg, re.S)
        if m and m.group(3) == node.value:
            return m.group(1) + m.group(2) + new + m.group(2)
        if "\n" not in seg and re.fullmatch(r"""[rR]?("[^"\\]*"|'[^'\\]*')""", seg):
            return _literal(new)
        # several literals one after another: each that holds an import of its own, rewritten
        import io
        import tokenize
        out, pos = [], 0
        flat = seg
        for tok in tokenize.generate_tokens(io.StringIO(seg).readline):
            if tok.type != tokenize.STRING:
                continue
            start = _offset(flat, tok.start)
            end = _offset(flat, tok.end)
            value = ast.literal_eval(tok.string)
            try:
                part = self.rewrite(value) if PKG in value else value
            except SyntaxError:
                part = value
            out.append(flat[pos:start] + (_literal(part) if part != value else tok.string))
            pos = end
        return "".join(out) + flat[pos:]

    @staticmethod
    def _binder(tree, nodes, use):
        """The import binding ``use``'s name in its scope: one in the enclosing function, else the module's."""
        inner = [b for b in nodes if b not in tree.body]
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)) and fn.lineno <= use.lineno <= fn.end_lineno:
                here = [b for b in inner if fn.lineno <= b.lineno <= fn.end_lineno]
                if here:
                    return max(here, key=lambda b: b.lineno)
        top = [b for b in nodes if b in tree.body]
        return (top or nodes)[0]

    @staticmethod
    def _alone(tree, target) -> bool:
        for node in ast.walk(tree):
            for field in ("body", "orelse", "finalbody"):
                body = getattr(node, field, None)
                if isinstance(body, list) and target in body:
                    return len(body) == 1
        return False

    def _render(self, node, here, is_pkg, dead, redirects):
        """The new import statement(s) as lines, or None when ``node`` is not the package's."""
        if isinstance(node, ast.Import):
            if not any(a.name.startswith(PKG + ".") for a in node.names):
                return None
            names = []
            for a in node.names:
                if a.asname in dead:
                    continue
                name = f"{PKG}.{new_of(a.name[len(PKG) + 1:])}" if a.name.startswith(PKG + ".") else a.name
                names.append(name + (f" as {a.asname}" if a.asname else ""))
            return [f"import {', '.join(names)}"] if names else []
        target = self._resolve(node, here, is_pkg)
        if target is None:
            return None
        groups = {}                       # new module (as "from X import") -> [alias text]
        for a in node.names:
            local = a.asname or a.name
            if local in dead:
                continue
            sub = f"{target}.{a.name}" if target else a.name
            if sub in self.old:           # a module: from <its new parent> import <its new leaf>
                parent, leaf = self._split(new_of(sub))
                groups.setdefault(parent, []).append(leaf + (f" as {local}" if local != leaf else ""))
                continue
            src = redirects.get((target, a.name), target)
            if src == here:
                continue                  # defined in this module now
            groups.setdefault(f"{PKG}.{new_of(src)}" if src else PKG, []).append(
                a.name + (f" as {a.asname}" if a.asname else ""))
        out = []
        for mod, names in groups.items():
            line = f"from {mod} import {', '.join(names)}"
            if len(line) + node.col_offset > 110 and len(names) > 1:
                line = textwrap.fill(", ".join(names), 110 - node.col_offset, initial_indent=f"from {mod} import (",
                                     subsequent_indent=" " * len(f"from {mod} import (")) + ")"
                line = line.replace("\n", "\n" + " " * node.col_offset)
            out.append(line)
        return out


def _literal(text: str) -> str:
    """A string literal for ``text``, in double quotes where it allows."""
    r = repr(text)
    return '"' + r[1:-1].replace("\\'", "'") + '"' if r.startswith("'") and '"' not in text else r


def _offset(text: str, rowcol) -> int:
    row, col = rowcol
    return sum(len(l) for l in text.splitlines(keepends=True)[:row - 1]) + col


def _ch(line: str, col: int) -> int:
    """ast's column (UTF-8 bytes) as a column in characters."""
    return len(line.encode()[:col].decode("utf-8", "ignore"))


def apply_edits(lines, edits) -> str:
    lines = list(lines)
    for l0, c0, l1, c1, new in sorted(edits, key=lambda e: (e[0], e[1]), reverse=True):
        head, tail = lines[l0][:c0], lines[l1][c1:]
        lines[l0:l1 + 1] = [head + new + tail]
    return "".join(lines)


_OLD_SORTED: list = []


def dotted(text: str) -> str:
    """``paper_artifact.<old module>[.rest]`` -> its new path, in free text; commands first."""
    def command(m):
        return f"-m {PKG}.{COMMANDS[m.group(1)]}" if m.group(1) in COMMANDS else m.group(0)
    text = re.sub(rf"-m {PKG}\.([a-z_]+)\b(?!\.)", command, text)

    def token(m):
        if m.start() >= 3 and text[m.start() - 3:m.start()] == "-m ":
            return m.group(0)
        name = m.group(1)
        for old in _OLD_SORTED:
            if name == old or name.startswith(old + "."):
                return f"{PKG}.{new_of(old)}{name[len(old):]}"
        return m.group(0)
    text = re.sub(rf"\b{PKG}\.([A-Za-z_][\w.]*[\w])", token, text)

    def path(m):
        old = m.group(1).replace("/", ".")
        try:
            return f"{PKG}/{path_of(new_of(old), False).relative_to(PKG).as_posix()}"
        except KeyError:
            return m.group(0)
    return re.sub(rf"\b{PKG}/([a-z_/]+)\.py\b", path, text)


def rewrite_notebook(p: Path, rw: Rewriter):
    raw = p.read_text()
    nb = json.loads(raw)
    changed = False
    for cell in nb["cells"]:
        src = "".join(cell["source"])
        if cell["cell_type"] == "code":
            try:
                new = rw.rewrite(src)
            except SyntaxError:
                print(f"  note: {p} has a code cell that does not parse; left as it is")
                continue
        else:
            new = dotted(src)
        if new != src:
            cell["source"] = new.splitlines(keepends=True)
            changed = True
    if changed:
        p.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n")


def rewrite_markdown(p: Path, rw: Rewriter):
    text = p.read_text()
    parts = re.split(r"(```python\n.*?```)", text, flags=re.S)
    out = []
    for part in parts:
        if part.startswith("```python\n"):
            code = part[len("```python\n"):-3]
            try:
                code = rw.rewrite(code)
            except SyntaxError:
                code = dotted(code)
            out.append("```python\n" + code + "```")
        else:
            out.append(dotted(part))
    new = "".join(out)
    if new != text:
        p.write_text(new)


def relayout(p: Path):
    """The "## Layout" block of docs/api.md in wing order, one column for the descriptions,
    with a line for each module the moves made."""
    text = p.read_text()
    m = re.search(r"(## Layout\n\n```\n)(.*?)(```)", text, re.S)
    if not m:
        return
    entries = []
    for line in m.group(2).splitlines():
        if line.startswith(" ") and entries:
            entries[-1][1].append(line.strip())
        else:
            path, desc = re.match(r"(\S+)\s*(.*)$", line).groups()
            entries.append([path, [desc]])
    for old, doc in NEW_DOCS.items():
        path = f"{PKG}/{path_of(new_of(old), False).relative_to(PKG).as_posix()}"
        if all(e[0] != path for e in entries):
            entries.append([path, [doc.replace("\n", " ").split(". ")[0].split(": ")[0]]])
    order = {w: i for i, w in enumerate(WINGS)}

    def key(e):
        parts = e[0].split("/")
        if parts[0] != PKG:
            return (2, 0, "")
        return (1, order.get(parts[1], -1) if len(parts) > 2 else -1, e[0])
    entries.sort(key=key)
    width = max(len(e[0]) for e in entries) + 2
    body = []
    for path, desc in entries:
        body.append(path.ljust(width) + desc[0])
        body += [" " * width + d for d in desc[1:]]
    p.write_text(text[:m.start(2)] + "\n".join(body) + "\n" + text[m.end(2):])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dry-run", action="store_true", help="check the mapping and the moves, change nothing")
    args = ap.parse_args()
    if not Path(PKG, "__init__.py").exists() or not Path(".git").exists():
        die("run from the root of the repository (paper_artifact/ and .git/ here)")
    if Path(PKG, "runs").exists():
        die(f"{PKG}/runs exists: the layout is already the wings'")
    dirty = [l for l in git("status", "--porcelain", "--untracked-files=no").splitlines()]
    if dirty and not args.dry_run:
        die("the working tree has uncommitted changes: commit or stash them first")
    files = sorted(Path(f) for f in git("ls-files", PKG).splitlines() if f.endswith(".py"))
    old = {module_of(f): f for f in files}
    missing = []
    for m in old:
        try:
            new_of(m)
        except KeyError:
            missing.append(m)
    if missing:
        die("modules in no wing of MAPPING (add a line for each):\n  " + "\n  ".join(f"{PKG}.{m}" for m in missing))
    made = {d for _, _, d in MOVES if d not in old}
    for m in sorted(MAPPING):
        if not m.endswith(".*") and m not in old and m not in made:
            print(f"  note: MAPPING names {m!r}, which is not in the tree")
    for src, names, _ in MOVES + COPIES:
        tree = ast.parse(old[src].read_text())
        have = {_node_name(n) for n in tree.body}
        lost = [n for n in names if n not in have]
        if lost:
            die(f"move: {', '.join(lost)} not found at the top level of {old[src]} (update MOVES)")
    for f, old_text, _, count in TEXT_EDITS:      # every edit must apply before anything changes
        n = Path(f).read_text().count(old_text) if Path(f).exists() else 0
        if n != count:
            die(f"text edit: {f} holds {n} (expected {count}) of {old_text[:70]!r} (update TEXT_EDITS)")
    if len(SPECS_AREAS.findall(Path(PKG, "specs.py").read_text())) != 4:
        die("specs.py: expected the 4 area spec lines in EXPERIMENTS (update SPECS_AREAS)")
    if args.dry_run:
        print("mapping and moves check out")
        return

    # 2. moves on the flat layout
    text_edits()
    for src, names, dst in MOVES:
        if (src, dst) in {(s, d) for s, _, d in COPIES} and not _flat(dst).exists():
            move(src, [n for s, ns, d in COPIES if (s, d) == (src, dst) for n in ns], dst, copy=True)
        move(src, names, dst)
    back_imports()
    for mod, func, alias in DROP_IMPORTS:
        drop_import(mod, func, alias)
    for d in made:
        git("add", str(_flat(d)))
    old.update({d: _flat(d) for d in made})
    moved = {(s, n): d for s, ns, d in MOVES for n in ns if n != "__main__"}

    # 3. git mv
    is_pkg = {m: p.name == "__init__.py" for m, p in old.items()}
    where = {}                                        # new path -> old module
    for m, p in sorted(old.items()):
        dest = path_of(new_of(m), is_pkg[m])
        where[dest] = m
        if dest != p:
            dest.parent.mkdir(parents=True, exist_ok=True)
            git("mv", str(p), str(dest))

    # 4. packages and commands
    for pkg, doc in PACKAGES.items():
        init = Path(PKG, *pkg.split("."), "__init__.py")
        if not init.exists():
            init.parent.mkdir(parents=True, exist_ok=True)
            init.write_text(f'"""{doc}"""\n')
            git("add", str(init))
    for wing in WINGS:
        init = Path(PKG, wing, "__init__.py")
        if not init.exists():
            die(f"wing {wing}/ has no __init__.py")
    for wing, target in MAINS.items():
        parent, leaf = target.rsplit(".", 1)
        p = Path(PKG, wing, "__main__.py")
        p.write_text(f'"""``python -m {PKG}.{wing}``: runs ``{PKG}.{target}.main``."""\n'
                     f"from {PKG}.{parent} import {leaf}\n\nraise SystemExit({leaf}.main())\n")
        git("add", str(p))

    # 5 and 6. imports, strings, docs
    _OLD_SORTED[:] = sorted((m for m in old if m), key=len, reverse=True)
    rw = Rewriter(set(old) - {""}, moved)
    for p in sorted(Path(PKG).rglob("*.py")):
        m = where.get(p)
        text = p.read_text()
        new = rw.rewrite(text, m, is_pkg.get(m, False), REDIRECTS.get(m)) if m is not None else text
        if new != text:
            p.write_text(new)
    for folder in ("tests", "benchmarks", "tools"):
        for p in sorted(Path(folder).rglob("*.py")) if Path(folder).is_dir() else []:
            if p.as_posix() in OWN_FILES:
                continue
            text = p.read_text()
            new = rw.rewrite(text)
            if new != text:
                p.write_text(new)
    for p in sorted(Path("notebooks").glob("*.ipynb")):
        rewrite_notebook(p, rw)
    for p in [Path("run_all.sh"), Path("run_tests.sh"), Path("pyproject.toml"), *sorted(Path("tools").glob("*.sh"))]:
        if p.exists():
            text = p.read_text()
            if dotted(text) != text:
                p.write_text(dotted(text))
    for p in [*sorted(Path(".").glob("*.md")), *sorted(Path("docs").glob("*.md"))]:
        rewrite_markdown(p, rw)
    init = Path(PKG, "__init__.py")
    text = init.read_text()
    doc = ast.get_docstring(ast.parse(text), clean=False)
    if doc is not None:
        end = ast.parse(text).body[0].end_lineno
        init.write_text(PACKAGE_DOC + "\n" + "".join(text.splitlines(keepends=True)[end:]))
    if Path("docs/api.md").exists():
        relayout(Path("docs/api.md"))
    print(f"moved {sum(1 for d, m in where.items() if d != old[m])} modules into {', '.join(WINGS)}")


if __name__ == "__main__":
    main()
