"""The package's layers, checked over its import graph (docs/architecture.md, "Layers").

Every module of ``python/robomem`` belongs to one layer. A module may import from its
own layer and the layers below, never from one above, and no modules import each other
in a cycle (nor do the folders). Every import counts: at the top of a module, inside a
function (imported when first used), or only for type checking. The graph is read from
the source with :mod:`ast`, not by importing, so optional extras need not be installed.

``KNOWN`` lists upward imports allowed for a while, each with its reason (none now); a
pair in it that no longer exists fails too, so the list only shrinks.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "robomem"

# Bottom to top. A name is a module or a folder (every module under it).
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("base", ("errors", "_skips", "_json", "_quaternion", "model")),
    ("io", ("io", "samples")),
    ("kb", ("kb",)),
    ("extract", ("extract", "timespan")),
    # metrics, preprocess and cluster: the old paths of modules now in shapes/, deprecated
    # for one release.
    (
        "shapes",
        ("shapes", "distributed", "average", "kinematics", "metrics", "preprocess", "cluster"),
    ),
    ("pipeline", ("learn", "recall", "ingest", "sim")),
    ("plan", ("plan",)),
    ("analysis", ("analysis",)),
    ("report", ("report", "report_analysis")),
    ("service", ("serve", "ros", "client")),
    ("cli", ("cli",)),
]

# (importer, imported) pairs allowed to go upward for a while, and why.
KNOWN: dict[tuple[str, str], str] = {}

# The package's own __init__ is its curated public API: it may name any layer.
EXEMPT = {""}


def modules() -> dict[str, Path]:
    """Module name relative to robomem ("" for the package, "io.bags", ...) → file."""
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def _resolve(name: str, known: dict[str, Path]) -> str | None:
    """The robomem module that ``name`` (absolute, ``robomem.…``) is or lies in."""
    if name != "robomem" and not name.startswith("robomem."):
        return None
    name = name[len("robomem.") :] if name != "robomem" else ""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name


def import_graph(known: dict[str, Path]) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = defaultdict(set)
    for name, path in known.items():
        is_package = path.name == "__init__.py"
        here = ["robomem", *name.split(".")] if name else ["robomem"]
        if not is_package:
            here = here[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[: len(here) - node.level + 1]
                    target = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    target = node.module or ""
                targets = [target, *(f"{target}.{alias.name}" for alias in node.names)]
            elif isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                continue
            for target in targets:
                resolved = _resolve(target, known)
                # "from robomem import errors" names robomem.errors; the package itself
                # (for its lazily imported names) is not an edge.
                if resolved is not None and resolved not in ("", name):
                    graph[name].add(resolved)
    return graph


def layer_of(name: str) -> int:
    matches = [
        index
        for index, (_, members) in enumerate(LAYERS)
        for member in members
        if name == member or name.startswith(member + ".")
    ]
    if len(matches) != 1:
        raise LookupError(f"robomem.{name} is in {len(matches)} layers: place it in LAYERS")
    return matches[0]


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    nodes = sorted(set(graph) | {m for targets in graph.values() for m in targets})
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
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
    return found


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph(modules())


def test_the_graph_is_read() -> None:
    # An independent look at a few edges, by reading the files' text.
    graph = import_graph(modules())
    assert "errors" in graph["model"]
    assert "io.bags" in graph["io.motion"]
    assert (PACKAGE / "io" / "motion.py").read_text().count("robomem.io.bags") >= 1
    assert len(modules()) > 50


def test_every_module_is_in_one_layer() -> None:
    for name in modules():
        if name not in EXEMPT:
            layer_of(name)


def test_no_module_imports_a_higher_layer(graph: dict[str, set[str]]) -> None:
    upward = sorted(
        (importer, imported)
        for importer, targets in graph.items()
        if importer not in EXEMPT
        for imported in targets
        if layer_of(imported) > layer_of(importer)
    )
    new = [
        f"robomem.{a} ({LAYERS[layer_of(a)][0]}) imports robomem.{b} ({LAYERS[layer_of(b)][0]})"
        for a, b in upward
        if (a, b) not in KNOWN
    ]
    assert new == []
    assert sorted(KNOWN) == [pair for pair in upward if pair in KNOWN], "KNOWN is stale"


def test_no_cycles_between_modules(graph: dict[str, set[str]]) -> None:
    assert cycles(graph) == []


def test_no_cycles_between_folders(graph: dict[str, set[str]]) -> None:
    def folder(name: str) -> str:
        return name.split(".")[0]

    folders: dict[str, set[str]] = defaultdict(set)
    for importer, targets in graph.items():
        for imported in targets:
            if (
                folder(importer) != folder(imported)
                and importer not in EXEMPT
                and (importer, imported) not in KNOWN
            ):
                folders[folder(importer)].add(folder(imported))
    assert cycles(folders) == []


def test_the_checks_can_fail() -> None:
    # Hand-made graphs: a cycle of three, a self-contained chain, and an upward import.
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": {"c"}}) == []
    assert layer_of("kb.store") < layer_of("cluster") < layer_of("learn")
    assert layer_of("io.store") < layer_of("learn")
    with pytest.raises(LookupError, match="place it in LAYERS"):
        layer_of("nowhere")
