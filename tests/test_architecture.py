"""The layering of docs/ARCHITECTURE.md, checked on the source with `ast` (no imports run): no import cycle, no
module that uses another module's _private names, every Warp kernel in kernels/, and sim/ independent of the
planner. Function-level (lazy) imports count like top-level ones."""

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = {"warpgrasp": os.path.join(ROOT, "warpgrasp"), "warpgrasp.kernels": os.path.join(ROOT, "kernels")}


def _modules():
    """{module name: path} of every module of the package (kernels/ installs as warpgrasp.kernels)."""
    found = {}
    for base, folder in PACKAGES.items():
        for dirpath, _, files in os.walk(folder):
            for f in files:
                if not f.endswith(".py"):
                    continue
                rel = os.path.relpath(os.path.join(dirpath, f), folder)[:-3].split(os.sep)
                if rel[-1] == "__init__":
                    rel = rel[:-1]
                found[".".join([base] + rel)] = os.path.join(dirpath, f)
    return found


MODULES = _modules()


def _resolve(module: str, is_package: bool, level: int, target: str | None) -> str:
    if level == 0:
        return target or ""
    parts = module.split(".")
    if not is_package:
        parts = parts[:-1]
    parts = parts[: len(parts) - (level - 1)]
    return ".".join(parts + ([target] if target else []))


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _scan(module: str, path: str):
    """(imported modules of ours, private names used from other modules, Warp kernels defined here)."""
    tree = ast.parse(open(path).read(), path)
    is_package = path.endswith("__init__.py")
    imports, private, kernels = set(), [], []
    aliases = {}  # local name -> module of ours it refers to
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            source = _resolve(module, is_package, node.level, node.module)
            if not source.startswith("warpgrasp"):
                continue
            for a in node.names:
                full = f"{source}.{a.name}"
                if full in MODULES:  # `from . import planner`: a submodule
                    imports.add(full)
                    aliases[a.asname or a.name] = full
                else:
                    imports.add(source)
                    if _is_private(a.name) and source != module:
                        private.append(f"from {source} import {a.name}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("warpgrasp"):
                    imports.add(a.name)
                    if a.asname:
                        aliases[a.asname] = a.name
        elif isinstance(node, ast.FunctionDef):
            for dec in node.decorator_list:
                target = dec.func if isinstance(dec, ast.Call) else dec
                if isinstance(target, ast.Attribute) and target.attr == "kernel":
                    kernels.append(node.name)
    for node in ast.walk(tree):  # planner._assemble style access through a module alias
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and _is_private(node.attr) and aliases[node.value.id] != module):
            private.append(f"{aliases[node.value.id]}.{node.attr}")
    return {m for m in imports if m in MODULES and m != module}, private, kernels


SCANS = {m: _scan(m, p) for m, p in MODULES.items()}


def _cycles(graph):
    """Strongly connected components of more than one module (Tarjan), plus self-loops."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_scan_sees_the_package():
    assert "warpgrasp.search" in MODULES and "warpgrasp.kernels.energies" in MODULES
    assert "warpgrasp.search" in SCANS["warpgrasp.planner"][0]  # the planner is a front-end of the engine
    assert SCANS["warpgrasp.kernels.energies"][2]  # kernels are found where they are


def test_no_import_cycles():
    # The package's __init__ re-exports its submodules' names; edges into it would make every module a cycle.
    graph = {m: {t for t in s[0] if t != "warpgrasp"} for m, s in SCANS.items()}
    assert _cycles(graph) == []


def test_no_private_names_across_modules():
    bad = {m: s[1] for m, s in SCANS.items() if s[1]}
    assert bad == {}


def test_every_kernel_lives_in_kernels():
    bad = {m: s[2] for m, s in SCANS.items() if s[2] and not m.startswith("warpgrasp.kernels")}
    assert bad == {}


def test_kernels_import_nothing_above_them():
    bad = {m: sorted(t for t in s[0] if not t.startswith("warpgrasp.kernels"))
           for m, s in SCANS.items() if m.startswith("warpgrasp.kernels")}
    assert {m: v for m, v in bad.items() if v} == {}


@pytest.mark.parametrize("low", ["warpgrasp.types", "warpgrasp.rotations"])
def test_core_types_import_nothing_above_them(low):
    assert {t for t in SCANS[low][0] if not t.startswith("warpgrasp.kernels") and t != "warpgrasp.errors"} == set()


def test_sim_never_imports_the_planner():
    bad = {m: sorted(t for t in s[0] if t == "warpgrasp.planner" or t.startswith("warpgrasp.planner."))
           for m, s in SCANS.items() if m.startswith("warpgrasp.sim")}
    assert {m: v for m, v in bad.items() if v} == {}


def test_search_engine_is_below_its_front_ends():
    front_ends = ("warpgrasp.planner", "warpgrasp.scene", "warpgrasp.gendex", "warpgrasp.datasets", "warpgrasp.sim",
                  "warpgrasp.torch", "warpgrasp.cvae", "warpgrasp.viz", "warpgrasp.cli")
    for low in ("warpgrasp.search", "warpgrasp.checks"):
        assert {t for t in SCANS[low][0] if t.startswith(front_ends)} == set(), low
