"""The package's import structure: no import cycles, and the contracts in pyproject.toml hold.

The cycle checks build cartesio_cli's import graph with grimp (as ``lint-imports`` does,
without the imports under ``if TYPE_CHECKING:``, which never run) and look for strongly
connected components: between modules, and between the sibling modules and subpackages of
every package (``repl`` <-> ``viz`` is a cycle even when no two modules import each other).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest
from conftest import ROOT

grimp = pytest.importorskip("grimp", reason="grimp comes with import-linter (the dev extra)")

PACKAGE = "cartesio_cli"


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    """The import graph of the package, TYPE_CHECKING imports left out."""
    return grimp.build_graph(PACKAGE, exclude_type_checking_imports=True, cache_dir=None)


def cycles(edges: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan, iterative), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, targets = work[-1]
            target = next(targets, None)
            if target is not None:
                if target not in index:
                    index[target] = low[target] = len(index)
                    stack.append(target)
                    on_stack.add(target)
                    work.append((target, iter(sorted(edges.get(target, ())))))
                elif target in on_stack:
                    low[node] = min(low[node], index[target])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return sorted(found)


def describe(found: list[list[str]]) -> str:
    return "; ".join(" <-> ".join(component) for component in found)


def test_cycles_finds_a_cycle() -> None:
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(edges) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_cycle_between_modules(graph: grimp.ImportGraph) -> None:
    edges = {m: graph.find_modules_directly_imported_by(m) for m in graph.modules}
    found = cycles(edges)
    assert not found, f"import cycles between modules: {describe(found)}"


def sibling_cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Cycles between the children of each package (each child with its descendants)."""
    found = []
    for package in sorted(m for m in graph.modules if graph.find_children(m)):
        children = graph.find_children(package)
        owner = {}
        for child in children:
            owner[child] = child
            for descendant in graph.find_descendants(child):
                owner[descendant] = child
        edges: dict[str, set[str]] = {child: set() for child in children}
        for module, child in owner.items():
            for imported in graph.find_modules_directly_imported_by(module):
                other = owner.get(imported)
                if other is not None and other != child:
                    edges[child].add(other)
        found += cycles(edges)
    return found


def test_sibling_cycles_finds_a_package_cycle() -> None:
    """The shape issue 15 removed: repl.command -> viz, viz.markers -> repl.streaming."""
    toy = grimp.ImportGraph()
    for name in ("p", "p.repl", "p.repl.command", "p.repl.streaming", "p.viz", "p.viz.markers"):
        toy.add_module(name)
    toy.add_import(importer="p.repl.command", imported="p.viz")
    toy.add_import(importer="p.viz.markers", imported="p.repl.streaming")
    assert cycles({m: toy.find_modules_directly_imported_by(m) for m in toy.modules}) == []
    assert sibling_cycles(toy) == [["p.repl", "p.viz"]]


def test_no_cycle_between_siblings(graph: grimp.ImportGraph) -> None:
    """Within every package, its children (descendants folded in) import without cycles."""
    found = sibling_cycles(graph)
    assert not found, f"import cycles between sibling packages/modules: {describe(found)}"


def test_lint_imports() -> None:
    """The layers, independence and acyclic contracts of pyproject.toml hold."""
    pytest.importorskip("importlinter", reason="import-linter is not installed (the dev extra)")
    command = Path(sys.executable).with_name("lint-imports")
    if not command.exists():
        pytest.skip(f"import-linter is installed but {command} is missing")
    done = subprocess.run(
        [str(command), "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
