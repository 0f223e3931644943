"""From a tree file's nodes to the py_trees tree, in two steps both formats share.

:func:`check_tree` walks the nodes in file order, checks each (:mod:`.check`) and expands every
``SubTree`` in place (:mod:`.subtrees`), into one flat BehaviorTree.CPP element tree: no
subtrees, every key resolved, every literal checked. :func:`behaviours` builds the py_trees
tree of that, for both formats: a YAML and an XML file with the same text make the same tree.
"""

from __future__ import annotations

import typing
import xml.etree.ElementTree as ET

import py_trees
from py_trees.ports import CONST_PREFIX, DOT_REPLACEMENT

from skills.nodes import NODE_TYPES
from skills.trees import subtrees
from skills.trees.check import (
    SUBTREE,
    File,
    arguments,
    check_keys,
    check_kind,
    claim_name,
    leaf,
    node_label,
)
from skills.trees.controls import BUILTINS, MANY, NONE, ONE, REFUSED, SCRIPT_ATTRIBUTES
from skills.trees.subtrees import Definition, Library, Scope, Source

MAX_BUILT = 5000  # nodes of a tree, its subtrees expanded (insert.yaml has 9; 100 uses of 40: 4000)


class KeyUse(typing.NamedTuple):
    """A port wired to a blackboard key, where the tree file says so."""

    key: str  # as built (a subtree instance's private key in its namespace)
    written: str  # as the file writes it, without its braces
    writes: bool  # an output port
    node: str  # the node, as messages name it ("MoveToPose 'go'")
    port: str
    data_type: typing.Any  # the port's type
    file: File
    line: int


class _Walk:
    """What the walks of one tree file share: its subtrees, those checked, the nodes so far (all
    walks together: unused subtrees are checked too, and must not multiply the cost); and what
    one walk (the tree, or an unused subtree on its own) has: names and instances."""

    def __init__(self, library: Library):
        self.library = library
        self.expanded: set[str] = set()  # subtrees checked (used, or on their own)
        self.nodes = 0
        self.uses: list[KeyUse] | None = None  # the keys the tree's ports use, if recorded
        self.begin(None)

    def begin(self, tree_id: str | None) -> None:
        """Start a walk of the tree (its id, if it has one) or of a subtree on its own."""
        self.named: set[str] = set()
        self.stack: list[str] = [tree_id] if tree_id else []  # being expanded, outermost first
        self.sites: list[tuple[File, int]] = []  # the SubTree nodes that use them
        self.counts: dict[str, int] = {}
        if tree_id:
            self.expanded.add(tree_id)

    def count(self, f: File, line: int) -> None:
        self.nodes += 1
        if self.nodes > MAX_BUILT:
            f, line = self.sites[0] if self.sites else (f, line)
            raise f.error(
                line,
                f"the tree expands to more than {MAX_BUILT} nodes (each use of a subtree copies "
                "its nodes, and subtrees used in subtrees multiply)",
            )


def check_tree(
    root, source: Source, library: Library, main_id: str | None = None, uses: list | None = None
) -> ET.Element:
    """Check a tree and every subtree it may use; return the tree, its subtrees expanded.

    Args:
        root: the tree's root node, raw (for ``source.read``).
        source: the file it is in.
        library: every subtree, by id; those the tree does not use are checked on their own.
        main_id: the tree's own id, if it has one (an XML ``BehaviorTree``), so that a
            subtree using it is refused as a recursion.
        uses: a list to append the tree's :class:`KeyUse` to, in file order (those of
            subtrees the tree does not use are left out).

    Raises:
        ConfigError: at the file and line to edit.
    """
    walk = _Walk(library)
    walk.begin(main_id)
    walk.uses = uses
    flat = _node(root, source, Scope(), set(), "", walk)
    walk.uses = None
    for tree_id, definition in library.items():
        if tree_id not in walk.expanded:  # unused: still checked, as if used without remaps
            walk.begin(tree_id)
            _node(definition.root, definition.source, Scope(), set(), "", walk)
    return flat


def _node(raw, src: Source, scope: Scope, siblings: set[str], prefix: str, walk: _Walk):
    """Check a node and its children in file order; return it as a flat element."""
    e = src.read(raw)
    kind, line, f = e.tag, e.line, src.file
    check_kind(kind, line, f)
    if kind == SUBTREE:
        return _instance(e, src, scope, siblings, prefix, walk)
    walk.count(f, line)
    name, given, dotted = claim_name(e, f, siblings, walk.named, prefix, scope)
    where = node_label(kind, name)
    values = {k: v for k, v in e.attrs.items() if k != "name"}
    for key, (_, at) in values.items():
        if key in SCRIPT_ATTRIBUTES:
            raise f.error(at, f"{where}: BT.CPP's '{key}' is not offered: {REFUSED['Script']}")
    check_keys(kind, {k: at for k, (_, at) in values.items()}, f, where, "")
    named = {"name": given} if given is not None else {}
    count = len(e.children)
    if kind in NODE_TYPES:
        ports = leaf(kind, values, line, f, where, scope)
        if count:
            raise f.error(line, f"{where}: a {kind} has no children")
        if walk.uses is not None:
            _record(walk.uses, kind, where, ports, values, f)
        return ET.Element(kind, {**named, **ports})
    builtin = BUILTINS[kind]
    if builtin.children == NONE and count:
        raise f.error(line, f"{where}: a {kind} has no children")
    if builtin.children == ONE and count != 1:
        raise f.error(line, f"{where}: a decorator takes exactly one child, got {count}")
    if builtin.children == MANY and not count:
        raise f.error(line, f"{where}: needs child nodes")
    kwargs = arguments(kind, values, line, f, where, count)
    texts = {k: str(v).lower() if isinstance(v, bool) else str(v) for k, v in kwargs.items()}
    element = ET.Element(kind, {**named, **texts})
    inner = dotted if given is not None else prefix
    names: set[str] = set()
    element.extend([_node(c, src, scope, names, inner, walk) for c in e.children])
    if kind == "Parallel":
        _one_arm(element, e.children, src, where)
    return element


def _one_arm(element: ET.Element, raw: list, src: Source, where: str) -> None:
    """Refuse a Parallel two of whose children command the arm: they would take turns."""
    moving = []
    for child, flat in zip(raw, element, strict=True):
        motions = [
            n.tag for n in flat.iter() if n.tag in NODE_TYPES and NODE_TYPES[n.tag].MOVES_ARM
        ]
        if motions:
            moving.append((child, motions[0]))
    if len(moving) > 1:
        (_, first), (second_raw, second) = moving[:2]
        line = src.read(second_raw).line
        raise src.file.error(
            line,
            f"{where}: its children both command the arm ({first} and {second}): a "
            "Parallel ticks them in turn, and each would override the other's motion; at most "
            "one child of a Parallel may move the arm (the others check, as IsInserted does)",
        )


def _record(uses: list, kind: str, where: str, ports: dict, values: dict, f: File) -> None:
    cls = NODE_TYPES[kind]
    for port, text in ports.items():
        if text.startswith("{"):  # a key (a literal holds no braces: parse_key)
            writes = port in cls.output_ports()
            info = (cls.output_ports() if writes else cls.input_ports())[port]
            written, line = values[port]
            use = KeyUse(
                text[1:-1], written.strip()[1:-1], writes, where, port, info.data_type, f, line
            )
            uses.append(use)


def _instance(e, src: Source, scope: Scope, siblings: set[str], prefix: str, walk: _Walk):
    """Expand a ``SubTree`` node: its subtree's nodes, in a scope of their own."""
    f, line = src.file, e.line
    values = {k: v for k, v in e.attrs.items() if k != "name"}
    label = subtrees.label(e.attrs["name"][0] if "name" in e.attrs else None)
    if e.children:
        raise f.error(line, f"{label}: a {SUBTREE} has no children (its subtree is its nodes)")
    tree_id = subtrees.subtree_id(values, src, line, label, walk.library)
    subtrees.check_recursion(tree_id, walk.stack, f, line, label)
    name, _, _ = claim_name(e, f, siblings, walk.named, prefix, scope, default=tree_id)
    autoremap = subtrees.autoremap(values, f, label)
    inner = Scope(
        scope,
        namespace=subtrees.namespace(walk.counts, scope, tree_id),
        path=scope.name(name or tree_id),
        remaps=subtrees.remaps(values, f, label, scope),
        autoremap=autoremap,
    )
    definition: Definition = walk.library[tree_id]
    walk.expanded.add(tree_id)
    walk.stack.append(tree_id)
    walk.sites.append((f, line))
    body = _node(definition.root, definition.source, inner, siblings, prefix, walk)
    walk.stack.pop()
    walk.sites.pop()
    subtrees.check_used(values, inner, f, label, tree_id)
    return body


def _target(text: str) -> str:
    """Return the blackboard key a flat port value is wired to, as py_trees' parser does."""
    if text.startswith("{"):
        return "/" + text[1:-1]
    return "/" + CONST_PREFIX + text.replace(".", DOT_REPLACEMENT)


def behaviours(element: ET.Element, prefix: str = "") -> py_trees.behaviour.Behaviour:
    """Build the py_trees tree of a flat element tree from :func:`check_tree`."""
    kind, name = element.tag, element.get("name")
    own = name or kind
    dotted = f"{prefix}.{own}" if prefix else own
    values = {k: v for k, v in element.attrib.items() if k != "name"}
    if kind in NODE_TYPES:
        node = NODE_TYPES[kind](name=dotted, behaviour_class_name=kind)
        remap = {port: _target(text) for port, text in values.items()}
        node.setup_ports(port_remappings=remap, subtree_namespace="/")
        return node
    inner = dotted if name is not None else prefix
    children = [behaviours(c, inner) for c in element]
    builtin = BUILTINS[kind]
    args = {k: (v == "true" if builtin.args[k].type is bool else int(v)) for k, v in values.items()}
    return builtin.build(dotted, children, **args)
