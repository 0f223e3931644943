"""Skill trees from YAML files (ours), checked and built by :mod:`skills.trees.build`.

A node is its ``type``, an optional ``name``, its ports (a literal, converted to the port's type,
or a ``{blackboard_key}`` shared between nodes) and, for a composite or decorator, its children;
a port the tree leaves out falls back to its default or the cell's value. A file's
``subtrees:`` names trees its ``SubTree`` nodes use (:mod:`skills.trees.subtrees`), written in
place or in a file of their own. The format: ``docs/trees.md``.
"""

from __future__ import annotations

import os
from pathlib import Path

import py_trees
import yaml

from skills.config import compose
from skills.errors import ConfigError
from skills.nodes import NODE_TYPES
from skills.trees.build import behaviours, check_tree
from skills.trees.check import (
    DECORATORS,
    SUBTREE,
    Element,
    File,
    check_keys,
    check_kind,
    choices,
    node_label,
    node_types,
)
from skills.trees.controls import BUILTINS, NONE
from skills.trees.subtrees import Definition, Library, Source
from skills.trees.xml_tree import load_xml_tree

TOP_KEYS = ["tree", "description", "subtrees"]


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1


def _mapping(node: yaml.Node, f: File, what: str) -> dict[str, tuple[yaml.Node, yaml.Node]]:
    if not isinstance(node, yaml.MappingNode):
        raise f.error(_line(node), f"{what} must be a mapping of keys to values, got {_kind(node)}")
    out = {}
    for k, v in node.value:
        if not isinstance(k, yaml.ScalarNode):
            raise f.error(_line(k), f"{what}: keys must be plain names")
        if k.value in out:
            raise f.error(_line(k), f"{what}: '{k.value}' is given twice")
        out[k.value] = (k, v)
    return out


def _kind(node: yaml.Node) -> str:
    if isinstance(node, yaml.SequenceNode):
        return "an empty list" if not node.value else "a list"
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    return "nothing" if node.tag.endswith(":null") else f"'{node.value}'"


def _text(node: yaml.Node, f: File, what: str) -> str:
    """Return a scalar's text as written ('' for null): the same text an XML attribute holds."""
    if isinstance(node, yaml.ScalarNode):
        return "" if node.tag.endswith(":null") else str(node.value)
    hint = ""
    if isinstance(node, yaml.MappingNode) and node.flow_style and len(node.value) == 1:
        hint = f'; quote a blackboard key: "{{{node.value[0][0].value}}}"'
    raise f.error(_line(node), f"{what} must be a single value, not {_kind(node)}{hint}")


def _yaml_element(node: yaml.Node, f: File) -> Element:
    """Read a YAML tree node: ``type``, ``name``, its ports or arguments, ``child(ren)``."""
    items = _mapping(node, f, "a tree node")
    if "type" not in items:
        raise f.error(_line(node), f"a tree node needs 'type'; valid: {', '.join(node_types())}")
    type_node = items.pop("type")[1]
    kind = _text(type_node, f, "type")
    check_kind(kind, _line(type_node), f)
    where = node_label(kind, _text(items["name"][1], f, "name") if "name" in items else None)
    key, other = ("child", "children") if kind in DECORATORS else ("children", "child")
    if kind in BUILTINS and BUILTINS[kind].children == NONE:
        key = other = ""
    if kind == SUBTREE:
        for extra in ("children", "child"):
            if extra in items:
                at = _line(items[extra][0])
                raise f.error(
                    at, f"{where}: a {SUBTREE} has no children (its subtree is its nodes)"
                )
    if kind in NODE_TYPES or kind == SUBTREE:
        key = other = ""
    elif other in items:
        raise f.error(_line(items[other][0]), f"{where}: use '{key}', not '{other}'")
    if kind != SUBTREE:  # a SubTree's keys are its subtree's, checked once it is expanded
        lines = {k: _line(kn) for k, (kn, _) in items.items() if k not in ("name", key)}
        check_keys(kind, lines, f, where, key)
    attrs = {k: (_text(v, f, f"{where}: {k}"), _line(v)) for k, (_, v) in items.items() if k != key}
    if not key:
        return Element(kind, attrs, _line(type_node), [])
    if key not in items:
        what = "one node" if key == "child" else "a list of nodes"
        raise f.error(_line(node), f"{where}: needs '{key}' ({what})")
    vnode = items[key][1]
    if key == "child" and not isinstance(vnode, yaml.MappingNode):
        raise f.error(_line(vnode), f"{where}: 'child' must be one node, got {_kind(vnode)}")
    if key == "children" and (not isinstance(vnode, yaml.SequenceNode) or not vnode.value):
        raise f.error(
            _line(vnode), f"{where}: 'children' must be a list of nodes, got {_kind(vnode)}"
        )
    return Element(kind, attrs, _line(node), [vnode] if key == "child" else vnode.value)


def _tree_file(path: Path) -> tuple[File, dict]:
    """Read a tree file's top level: ``tree`` (required), ``description``, ``subtrees``."""
    doc, _ = compose(path)
    f = File(path)
    if doc is None:
        raise f.error(1, "empty file; a tree file holds 'tree:' and its nodes")
    top = _mapping(doc, f, "a tree file")
    for key, (knode, vnode) in top.items():
        if key not in TOP_KEYS:
            raise f.error(_line(knode), f"unknown key '{key}'{choices(key, TOP_KEYS)}")
        if key == "description":
            _text(vnode, f, key)
    if "tree" not in top:
        raise f.error(_line(doc), "a tree file needs 'tree:'")
    return f, top


def _source(f: File) -> Source:
    return Source(f, lambda n: _yaml_element(n, f), "id")


class _Files:
    """The tree files a tree's subtrees come from, each read once (by its resolved path)."""

    def __init__(self, library: Library):
        self.library = library
        self.read: dict[Path, tuple[File, dict]] = {}

    def add_subtrees(self, f: File, top: dict) -> None:
        """Add a tree file's ``subtrees:`` (and theirs, from their files) to the library."""
        if "subtrees" not in top:
            return
        for name, (knode, vnode) in _mapping(top["subtrees"][1], f, "subtrees").items():
            where, line = f"subtrees: {name}", _line(knode)
            if not name.strip():
                raise f.error(line, "subtrees: a subtree's name must not be empty")
            items = _mapping(vnode, f, where) if isinstance(vnode, yaml.MappingNode) else {}
            if "type" in items:
                self.library.add(name, Definition(vnode, _source(f), f"{f.path}:{line}"), f, line)
            elif "file" in items:
                for key, (extra, _) in items.items():
                    if key != "file":
                        raise f.error(_line(extra), f"{where}: unknown key '{key}'; valid: file")
                self._add_file(name, items["file"][1], f, line)
            else:
                got = "a mapping without 'type' or 'file'" if items else _kind(vnode)
                raise f.error(
                    _line(vnode),
                    f"{where} must be a tree node (with 'type') or {{file: other.yaml}}, got {got}",
                )

    def _add_file(self, name: str, vnode: yaml.Node, f: File, line: int) -> None:
        """Add the ``tree:`` of another tree file (relative to ``f``) as subtree ``name``."""
        where, text = f"subtrees: {name}", _text(vnode, f, f"subtrees: {name}: file")
        at = _line(vnode)
        path = f.path.parent / text
        if path.suffix.lower() == ".xml":
            raise f.error(at, f"{where}: '{text}' is XML; a YAML tree's subtrees are YAML files")
        if not os.path.exists(path):  # False for a name the system cannot even look up
            raise f.error(at, f"{where}: file '{text}' does not exist ({path})")
        resolved = path.resolve()
        first = resolved not in self.read
        if first:
            try:
                self.read[resolved] = _tree_file(path)
            except ConfigError as exc:
                raise f.error(at, f"{where}: '{text}' is not a tree file: {exc}") from None
        other, top = self.read[resolved]
        self.library.add(
            name, Definition(top["tree"][1], _source(other), f"{f.path}:{line}"), f, line
        )
        if first:
            self.add_subtrees(other, top)


def load_tree(path: str | Path, uses: list | None = None) -> py_trees.behaviour.Behaviour:
    """Build the py_trees tree of a YAML (``.yaml``) or BehaviorTree.CPP XML (``.xml``) file.

    Building reads the file (and those its subtrees come from) and nothing else, and needs no
    robot. Clear the blackboard before, not after: the tree's literals are stored on it.

    Args:
        path: the tree file.
        uses: a list to append the tree's blackboard keys to, where each is written
            (:class:`.build.KeyUse`; :mod:`.lint` reads them).

    Returns:
        The root of the tree, its ports set up; ``tree.setup(...)`` is still to be called.

    Raises:
        ConfigError: naming file, line and the valid choices.
    """
    path = Path(path)
    if path.suffix.lower() == ".xml":
        return load_xml_tree(path, uses)
    f, top = _tree_file(path)
    files = _Files(Library())
    files.read[path.resolve()] = (f, top)
    try:
        files.add_subtrees(f, top)
        return behaviours(check_tree(top["tree"][1], _source(f), files.library, uses=uses))
    except RecursionError:
        raise f.error(1, "the tree is nested too deeply") from None
