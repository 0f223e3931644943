"""The package's layers, read from its source: no import cycles, no private names across
modules, nothing below the nodes on py_trees, the foundations apart from the applications."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "skills"
BELOW_NODES = ("control", "robot", "sim", "vision", "rl")  # pure maths, backends, scene


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        found[name] = path
    return found


MODULES = _modules()


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(module, names, line) of every import at module level (not inside a function)."""
    tree = ast.parse(path.read_text())
    found = []
    for node in tree.body:
        if isinstance(node, ast.Import):
            found += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.append((node.module, [a.name for a in node.names], node.lineno))
    return found


def _edges(name: str) -> set[str]:
    """The skills modules ``name`` imports at its top (a name that is a submodule counts)."""
    out = set()
    for module, names, _ in _imports(MODULES[name]):
        if not module.startswith("skills"):
            continue
        targets = [f"{module}.{n}" for n in names if f"{module}.{n}" in MODULES] or [module]
        out |= {t for t in targets if t in MODULES and not name.startswith(t + ".")}
    return out - {name}


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle of ``graph`` (module: the modules it imports), or []."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return []

    for name in graph:
        if name not in state and (found := visit(name)):
            return found
    return []


def test_the_package_imports_without_a_cycle():
    assert _cycle({name: _edges(name) for name in MODULES}) == []


def test_the_cycle_check_finds_a_cycle():
    """The check itself: a three-module ring is found, a chain is not."""
    ring = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycle(ring) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) == []


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_module_imports_another_modules_private_names(name):
    private = [
        f"line {line}: {module}.{n}"
        for module, names, line in _imports(MODULES[name])
        if module.startswith("skills")
        for n in names
        if n.startswith("_")
    ]
    assert private == []


@pytest.mark.parametrize("layer", BELOW_NODES)
def test_nothing_below_the_nodes_imports_py_trees(layer):
    users = [
        str(path.relative_to(PACKAGE.parent))
        for path in sorted((PACKAGE / layer).rglob("*.py"))
        if any(m.split(".")[0] == "py_trees" for m, _, _ in _imports(path))
    ]
    assert users == []


def test_the_foundations_import_no_application():
    """Top-level modules and the layers below the nodes never import ``skills.apps``."""
    users = [
        name
        for name in MODULES
        if not name.startswith(("skills.apps", "skills.__main__"))
        and any(m.startswith("skills.apps") for m, _, _ in _imports(MODULES[name]))
    ]
    assert users == []
