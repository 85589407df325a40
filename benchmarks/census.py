"""The import census of issue 20: which package imports which, cycles, and the cruise's
names in generic code.

Usage: python benchmarks/census.py        (prints the census; exit 1 if a rule is broken)

Rules (tests/test_architecture.py asserts them):
- the packages form layers, lowest first: core, problems, transcription, verify, families,
  sweeps; an import goes down or sideways within a package, never up;
- no cycle between the modules of a package;
- transcription's modules that the upper packages may call are the direct half's
  (collocation, optimize, its stored-orbit analysis and figures), never infrastructure,
  which lives in core;
- no cruise name (an identifier or string literal the code uses, not prose in comments or
  docstrings) outside problems/cruise*, except the builtin registry and the legacy format
  names (NAMING_THE_BUILTIN).
"""
from __future__ import annotations

import ast
import os
import re
import sys
from collections import defaultdict

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAYERS = ("core", "problems", "transcription", "verify", "families", "sweeps")
DIRECT_HALF = {"api", "run", "config", "nlp", "hessian", "guess", "analysis", "figures",
               "steady", "pi_test", "second_variation"}
CRUISE = re.compile(r"(?<![a-z])mach(?![a-z])|thrust|cruise|lambda_m|peak_alt|j_steady|altitude"
                    r"|vehicle|earth", re.IGNORECASE)
# Where generic code must name the cruise: the registry of builtin problems (its name is
# what a config writes) and the format names of files written before the tool was generic,
# which are still read.  Strings assigned to these names are not counted.
NAMING_THE_BUILTIN = re.compile(r"^(BUILTINS|DEFAULT_BUILTIN|LEGACY_\w+)$")
CRUISE_HOME = ("problems/cruise",)


def modules() -> dict:
    """{dotted module name: path} for every module of the layers."""
    out = {}
    for pkg in LAYERS:
        for name in sorted(os.listdir(os.path.join(ROOT, pkg))):
            if name.endswith(".py"):
                mod = pkg if name == "__init__.py" else f"{pkg}.{name[:-3]}"
                out[mod] = os.path.join(ROOT, pkg, name)
    return out


def _absolute(mod: str, node: ast.ImportFrom) -> list:
    if node.level == 0:
        base = node.module or ""
    else:
        parts = mod.split(".")
        pkg = parts if mod in LAYERS else parts[:-1]
        base = ".".join(pkg[:len(pkg) - node.level + 1] + ([node.module] if node.module else []))
    return [f"{base}.{a.name}" for a in node.names] + [base]


def imports(mods: dict) -> dict:
    """{module: set of project modules it imports} (function-level imports included)."""
    out = defaultdict(set)
    for mod, path in mods.items():
        tree = ast.parse(open(path).read(), path)
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = _absolute(mod, node)
            for n in names:
                while n and n not in mods:
                    n = n.rpartition(".")[0]
                if n and n != mod:
                    out[mod].add(n)
    return out


def upward(graph: dict) -> list:
    rank = {p: i for i, p in enumerate(LAYERS)}
    return sorted((a, b) for a, bs in graph.items() for b in bs
                  if rank[b.split(".")[0]] > rank[a.split(".")[0]])


def infrastructure_calls(graph: dict) -> list:
    """Upper packages importing a transcription module that is not the direct half's."""
    return sorted((a, b) for a, bs in graph.items() for b in bs
                  if b.startswith("transcription.") and not a.startswith("transcription")
                  and b.split(".")[1] not in DIRECT_HALF)


def cycles(graph: dict) -> list:
    """Module cycles within each package (the package's __init__ re-exports are lazy and
    not counted)."""
    found, state = [], {}

    def visit(m, stack):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if n in LAYERS or n.split(".")[0] != m.split(".")[0]:
                continue
            if state.get(n) == 1:
                found.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n, stack)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
    return found


def _docstrings(tree) -> set:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
    return out


def _registry_strings(tree) -> set:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and NAMING_THE_BUILTIN.match(t.id)
                                                for t in node.targets):
            out |= {id(c) for c in ast.walk(node.value) if isinstance(c, ast.Constant)}
    return out


def code_names(path: str):
    """(line, text) of every identifier and non-docstring string literal in a file."""
    tree = ast.parse(open(path).read(), path)
    docs = _docstrings(tree) | _registry_strings(tree)
    for node in ast.walk(tree):
        text = None
        if isinstance(node, ast.Name):
            text = node.id
        elif isinstance(node, ast.Attribute):
            text = node.attr
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
            text = node.name
        elif isinstance(node, ast.arg):
            text = node.arg
        elif isinstance(node, ast.keyword) and node.arg:
            text = node.arg
        elif isinstance(node, ast.alias):
            text = node.asname or node.name
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            text = node.value
        if text is not None:
            yield getattr(node, "lineno", 0), text


def cruise_names(mods: dict) -> list:
    out = []
    for mod, path in mods.items():
        rel = os.path.relpath(path, ROOT)
        if rel.startswith(CRUISE_HOME):
            continue
        for line, text in code_names(path):
            if CRUISE.search(text):
                out.append((rel, line, text if len(text) < 60 else text[:57] + "..."))
    return sorted(set(out))


def census() -> dict:
    mods = modules()
    graph = imports(mods)
    return {"modules": len(mods), "imports": sum(len(v) for v in graph.values()),
            "upward": upward(graph), "infrastructure": infrastructure_calls(graph),
            "cycles": cycles(graph), "cruise_names": cruise_names(mods), "graph": graph}


def main() -> int:
    c = census()
    between = defaultdict(int)
    for a, bs in c["graph"].items():
        for b in bs:
            if a.split(".")[0] != b.split(".")[0]:
                between[(a.split(".")[0], b.split(".")[0])] += 1
    print(f"{c['modules']} modules, {c['imports']} imports between them")
    for (a, b), n in sorted(between.items()):
        print(f"  {a:>13} -> {b:<13} {n}")
    for key in ("upward", "infrastructure", "cycles", "cruise_names"):
        print(f"{key}: {len(c[key])}")
        for item in c[key]:
            print("  ", item)
    return 1 if any(c[k] for k in ("upward", "infrastructure", "cycles", "cruise_names")) else 0


if __name__ == "__main__":
    sys.exit(main())
