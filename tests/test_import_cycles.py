"""No import cycles between the package's modules.

Every ``import`` statement of every module under ``src/doublecover`` counts,
at module level, inside functions and under ``TYPE_CHECKING`` alike: a
function-level import hides a cycle from the interpreter, not from the
design (the stages are layered, see STYLE.md point 1).  Relative imports are
resolved against the importing module.  Importing a submodule is an edge to
that submodule only, not to its parent packages; and a package's
``__init__`` importing its own submodules (re-exports, a lazily loaded
registry) is no edge, since Python runs that ``__init__`` before any of its
submodules anyway: a package and its children are one unit upwards.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

PACKAGE = "doublecover"
SRC = Path(__file__).resolve().parents[1] / "src" / PACKAGE

#: Cycles known today, each as the set of its modules.  Remove an entry when
#: its cycle is fixed: the test fails while a listed cycle no longer exists,
#: so the list cannot go stale, and it fails on any cycle not listed.
EXPECTED_CYCLES: list[frozenset[str]] = []


def module_name(path: Path, root: Path = SRC) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_modules(root: Path = SRC) -> dict[str, Path]:
    """Every module of the package at ``root``, by dotted name."""
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def _resolve(importer: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = importer.split(".")
    # A package's own module is its __init__: level 1 is the package itself.
    drop = node.level - 1 if is_package else node.level
    if drop:
        base = base[:-drop]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(name: str, path: Path, modules: set[str]) -> set[str]:
    """The package modules that ``name`` imports anywhere in its source."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_package = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(name, is_package, node)
            # ``from pkg import sub`` imports the submodule pkg.sub when it exists.
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                       for a in node.names]
        else:
            continue
        for t in targets:
            # ``import a.b.c`` for a non-module name: the longest module prefix.
            while t and t not in modules:
                t = t.rpartition(".")[0]
            if t and t != name and not (is_package and t.startswith(name + ".")):
                out.add(t)
    return out


def import_graph(root: Path = SRC) -> nx.DiGraph:
    modules = package_modules(root)
    g = nx.DiGraph()
    g.add_nodes_from(modules)
    for name, path in modules.items():
        g.add_edges_from((name, t) for t in imports_of(name, path, set(modules)))
    return g


def import_cycles(root: Path = SRC) -> list[frozenset[str]]:
    """The strongly connected components of more than one module."""
    return [frozenset(c) for c in nx.strongly_connected_components(import_graph(root))
            if len(c) > 1]


def test_the_scanner_sees_function_level_and_relative_imports(tmp_path) -> None:
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from .a import f\nimport q\n")
    (pkg / "a.py").write_text("def f():\n    from . import b\n    from .b import g\n")
    (pkg / "b.py").write_text("import p.a.f\nfrom p import x\n")
    names = {"p", "p.a", "p.b"}
    assert imports_of("p", pkg / "__init__.py", names) == set()  # own child, outside package
    assert imports_of("p.a", pkg / "a.py", names) == {"p.b"}
    assert imports_of("p.b", pkg / "b.py", names) == {"p.a", "p"}
    assert import_cycles(pkg) == [frozenset({"p.a", "p.b"})]


def test_the_package_is_scanned() -> None:
    g = import_graph()
    assert "doublecover.pipeline" in g and "doublecover.routing.hcmr" in g
    # Only a function-level import (inside bench.runner._plan) makes this edge.
    assert g.has_edge("doublecover.bench.runner", "doublecover.metrics")


def test_no_import_cycles() -> None:
    found = import_cycles()
    new = [sorted(c) for c in found if c not in EXPECTED_CYCLES]
    assert not new, f"import cycle(s) between modules: {new}"
    gone = [sorted(c) for c in EXPECTED_CYCLES if c not in found]
    assert not gone, f"expected cycle(s) no longer exist, remove them from EXPECTED_CYCLES: {gone}"
