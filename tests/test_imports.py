"""The static import graph of ``sim_core`` and ``server``: no cycle, imports only downwards through the layers
(``LAYERS``), and nothing private of a package imported from outside it.

Every ``import`` and ``from ... import`` of the packages' modules counts, at module level or inside a function
(an import inside a function is a cycle postponed, not one avoided); only imports under ``if TYPE_CHECKING:``
are left out, since they never run. An import of ``a.b.c`` is an edge to ``a.b.c`` alone, not to the packages
``a`` and ``a.b`` that Python initialises on the way.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("sim_core", "server")

# cycles through modules of other engineers' work, to be broken at merge: each entry the exact set of modules of
# one strongly connected component (the test fails once the component changes, fixed or grown)
KNOWN_CYCLES: tuple[frozenset[str], ...] = ()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    """Every module of the packages by its dotted name."""
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))}


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    """The import statements of ``tree`` at any depth, except those under ``if TYPE_CHECKING:``."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If) and _type_checking(node):
            for other in node.orelse:
                yield from _imports(ast.Module(body=[other], type_ignores=[]))
        else:
            yield from _imports(node)


def imported(name: str, path: Path) -> list[tuple[str, int]]:
    """What module ``name`` imports, as written, with its lines: ``import a.b`` gives ``a.b``; ``from a import b``
    gives ``a.b`` (relative imports resolved)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: list[tuple[str, int]] = []
    for node in _imports(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno) for alias in node.names]
            continue
        base = node.module or ""
        if node.level:
            parts = package.split(".")
            base = ".".join([*parts[: len(parts) - node.level + 1], *([base] if base else [])])
        out += [(f"{base}.{alias.name}", node.lineno) for alias in node.names]
    return out


def graph() -> dict[str, dict[str, int]]:
    """Module -> the package modules it imports -> the line of its (first) import of each.

    ``a.b.c`` stands for the longest of ``a.b.c``, ``a.b``, ``a`` that is a module: ``from pkg import name``
    imports the submodule ``pkg.name`` if there is one, else (a name defined in) ``pkg``.
    """
    mods = modules()
    edges: dict[str, dict[str, int]] = {}
    for name, path in mods.items():
        out = edges.setdefault(name, {})
        for dotted, line in imported(name, path):
            parts = dotted.split(".")
            target = next((t for t in (".".join(parts[:n]) for n in range(len(parts), 0, -1)) if t in mods), None)
            if target is not None and target != name:
                out.setdefault(target, line)
    return edges


def components(edges: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module, or of one that imports itself (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in edges.get(v, {}):
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def cycle_in(comp: list[str], edges: dict[str, dict[str, int]]) -> list[str]:
    """One cycle through the component's first module, as ``a -> b -> ... -> a``, by a breadth-first search."""
    members = set(comp)
    start = comp[0]
    came_from: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in edges[v]:
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(came_from[path[-1]])
                    return [start, *reversed(path[:-1]), start] if v != start else [start, start]
                if w in members and w not in came_from:
                    came_from[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no cycle found in {comp}")


def _describe(cycle: list[str], edges: dict[str, dict[str, int]]) -> str:
    return " -> ".join(f"{a} (line {edges[a][b]})" for a, b in zip(cycle, cycle[1:], strict=False)) + \
        f" -> {cycle[-1]}"


def test_the_graph_sees_module_level_function_local_and_relative_imports() -> None:
    edges = graph()
    assert "server.cli.errors" in edges["server.cli.files"]  # `from .errors import CliError`, module level
    assert "server.store" in edges["server.cli.files"]  # `from ..store import ...`, inside a function
    assert "server.cli.run" in edges["server.cli.commands"]  # `from . import run`, inside a function
    assert "sim_core" in edges["server.cli.run"]  # `import sim_core`
    assert "sim_core.sweep" not in edges["server.cli.files"]  # only under TYPE_CHECKING there


def test_the_cycle_finder_finds_a_cycle_and_names_its_imports() -> None:
    edges = {"a": {"b": 3}, "b": {"c": 7}, "c": {"a": 1, "d": 2}, "d": {}, "e": {"e": 5}}
    comps = components(edges)
    assert comps == [["a", "b", "c"], ["e"]]
    assert _describe(cycle_in(comps[0], edges), edges) == "a (line 3) -> b (line 7) -> c (line 1) -> a"
    assert cycle_in(comps[1], edges) == ["e", "e"]


def test_no_import_cycle_in_sim_core_or_server() -> None:
    edges = graph()
    found = [frozenset(c) for c in components(edges)]
    new = [c for c in found if c not in KNOWN_CYCLES]
    gone = [c for c in KNOWN_CYCLES if c not in found]
    message = "\n".join(f"import cycle: {_describe(cycle_in(sorted(c), edges), edges)} (modules in the circle: "
                        f"{', '.join(sorted(c))})" for c in new)
    assert not new, message
    assert not gone, f"known cycles no longer there (remove them from KNOWN_CYCLES): {[sorted(c) for c in gone]}"


@pytest.mark.parametrize("package", ["server"])
def test_nothing_private_of_sim_core_is_imported_from_outside_it(package: str) -> None:
    private = []
    for name, path in modules().items():
        if not name.startswith(package):
            continue
        for target, line in imported(name, path):
            parts = target.split(".")
            if parts[0] == "sim_core" and any(p.startswith("_") for p in parts[1:]):
                private.append(f"{path.relative_to(REPO)}:{line} imports {target}")
    assert not private, "private sim_core names imported (make them public in sim_core/__init__.py):\n" + \
        "\n".join(private)


# The layers of the code, lowest first: a module may import from its own layer and the ones below it, never from
# one above (the core knows nothing of the server; the store, recordings and workers nothing of the services that
# orchestrate them; the services nothing of the routes; nothing below the command line of the command line).
# Each entry: the layer's packages and modules, by dotted prefix; a module belongs to the longest prefix it has.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("sim_core",),
    ("server", "server.access", "server.config", "server.errors", "server.models"),
    ("server.store", "server.recording", "server.lessons"),
    ("server.workers",),
    ("server.services",),
    ("server.api", "server.middleware", "server.web"),
    ("server.main",),
    ("server.cli",),
)


def layer_of(module: str) -> int:
    """The layer of ``module``: that of the longest prefix of it in ``LAYERS``."""
    best = (-1, -1)
    for level, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if module == prefix or module.startswith(prefix + "."):
                best = max(best, (len(prefix), level))
    assert best[1] >= 0, f"{module} is in no layer of LAYERS: add its package there"
    return best[1]


def test_the_layers_put_each_module_where_the_docs_say() -> None:
    assert layer_of("sim_core.analysis") < layer_of("server.store.runs") < layer_of("server.workers.pool")
    assert layer_of("server.workers.pool") < layer_of("server.services.runs") < layer_of("server.api.routes.runs")
    assert layer_of("server") == layer_of("server.config") < layer_of("server.main") < layer_of("server.cli.serve")


def test_imports_go_only_downwards_through_the_layers() -> None:
    upwards = [f"{modules()[a].relative_to(REPO)}:{line} imports {b} (layer {layer_of(b)}, above its own {layer_of(a)})"
               for a, targets in graph().items() for b, line in targets.items() if layer_of(b) > layer_of(a)]
    assert not upwards, "imports up through the layers (see LAYERS):\n" + "\n".join(upwards)


def _package(module: str, path: Path) -> str:
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


def test_nothing_private_is_imported_from_another_package() -> None:
    """A ``_name`` (a module or a name in one) is its package's own: only modules of that package (or of a package
    inside it) import it."""
    mods = modules()
    private = []
    for name, path in mods.items():
        mine = _package(name, path)
        for target, line in imported(name, path):
            parts = target.split(".")
            for i, part in enumerate(parts[1:], start=1):
                if part.startswith("_") and not part.startswith("__"):
                    owner = ".".join(parts[:i])  # the package (or module) the private name belongs to
                    owner_pkg = owner if owner in mods and mods[owner].name == "__init__.py" else \
                        owner.rpartition(".")[0] if owner in mods else owner
                    if not (mine == owner_pkg or mine.startswith(owner_pkg + ".")):
                        private.append(f"{path.relative_to(REPO)}:{line} imports {target}")
                    break
    assert not private, "private names imported from another package:\n" + "\n".join(private)
