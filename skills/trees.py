"""Skill trees from files: YAML (ours) or BehaviorTree.CPP XML (Groot2), to the same py_trees tree.

A node is its ``type``, an optional ``name``, its ports (a literal, converted to the port's type,
or a ``{blackboard_key}`` shared between nodes) and, for a composite or decorator, its children;
a port the tree leaves out falls back to its default or the cell's value. Both formats offer the
same types and pass the same checks, so an error names the file, the line and the valid choices
whichever format a tree is written in. The format: ``docs/trees.md``.

py_trees' ``Timeout`` decorator is not offered: it measures wall-clock time, which in a
simulation running many times faster than real time means nothing. Each node takes a
``timeout`` in robot time instead.
"""

from __future__ import annotations

import difflib
import enum
import math
import re
import typing
from pathlib import Path

import py_trees
import yaml
from py_trees.parsers.behaviour_tree_xml import XMLParserError
from py_trees.ports import CONST_PREFIX, DOT_REPLACEMENT
from py_trees.ports_utils import convert_str_to_type

from skills.config import compose
from skills.errors import ConfigError
from skills.nodes import NODE_TYPES

COMPOSITES = {
    "Sequence": py_trees.composites.Sequence,
    "Selector": py_trees.composites.Selector,
    "Fallback": py_trees.composites.Selector,
}
DECORATORS = {"Retry": py_trees.decorators.Retry, "Inverter": py_trees.decorators.Inverter}
DECORATOR_ARGS = {"Retry": {"num_failures": int}, "Inverter": {}}
KEY = re.compile(r"^\{([A-Za-z_][A-Za-z0-9_]*(?:/[A-Za-z_][A-Za-z0-9_]*)*)\}$")
_UUID = re.compile(r"_[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")
_LITERAL_TYPES = (str, bool, int, float)
_NOT_OFFERED = {
    "Timeout": "py_trees' Timeout counts wall-clock time; every node takes a 'timeout' in "
    "robot time",
    "SubTree": "write the subtree's nodes in place",
}

# what py_trees' parser raises, documented or not (NotImplementedError is a RuntimeError,
# ElementTree's ParseError a SyntaxError)
_PARSER_ERRORS = (
    ValueError,
    LookupError,
    TypeError,
    RuntimeError,
    AssertionError,
    SyntaxError,
    XMLParserError,
)
_LOG = py_trees.logging.Logger("trees")
Values = dict[str, tuple[str, int]]  # key -> (text, line) of a node's ports or arguments


def node_types() -> list[str]:
    """Return every type a tree may use."""
    return [*COMPOSITES, *DECORATORS, *NODE_TYPES]


class _File:
    """The tree file errors point into."""

    def __init__(self, path: Path):
        self.path = path

    def error(self, line: int, message: str) -> ConfigError:
        return ConfigError(f"{self.path}:{line}: {message}")


def _choices(word: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(word, valid, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return f"; valid: {', '.join(valid)}{hint}"


def _check_kind(kind: str, line: int, f: _File) -> None:
    if kind not in node_types():
        why = f" ({_NOT_OFFERED[kind]})" if kind in _NOT_OFFERED else ""
        raise f.error(line, f"unknown node type '{kind}'{why}{_choices(kind, node_types())}")


def _check_name(name: str, line: int, f: _File) -> None:
    if not name.strip():
        raise f.error(line, "name must not be empty")
    if "." in name:  # py_trees joins a node's name to its parents' with dots
        raise f.error(line, f"name must not contain '.', got '{name}'")


def _type_name(t) -> str:
    if set(typing.get_args(t) or (t,)) <= {float, int}:
        return "a whole number" if t is int else "a number"
    if isinstance(t, type) and issubclass(t, enum.Enum):  # py_trees converts by member name
        return "one of " + ", ".join(m.name for m in t)
    return {str: "text", bool: "true or false"}.get(t, getattr(t, "__name__", str(t)))


def _takes_literal(t) -> bool:
    args = typing.get_args(t) or (t,)
    return all(
        a in _LITERAL_TYPES or (isinstance(a, type) and issubclass(a, enum.Enum)) for a in args
    )


def _literal(text: str, t, line: int, f: _File, what: str):
    """Convert a literal as py_trees will (``setup_ports``), or raise naming what is allowed."""
    if DOT_REPLACEMENT in text:
        raise f.error(line, f"{what} must not contain '{DOT_REPLACEMENT}', got '{text}'")
    try:
        ok, value = convert_str_to_type(text, t)
    except (ValueError, TypeError):
        ok, value = False, None
    if not ok:
        raise f.error(line, f"{what} must be {_type_name(t)}, got '{text}'")
    if isinstance(value, float) and not math.isfinite(value):
        raise f.error(line, f"{what} must be a finite number, got '{text}'")
    return value


def _remap(cls, key: str, text: str, line: int, f: _File, where: str) -> str:
    """Return the blackboard key a port is wired to (a ``{key}`` or a constant's key)."""
    ports_in, ports_out = cls.input_ports(), cls.output_ports()
    if not text.strip():
        raise f.error(line, f"{where}: {key} has no value")
    if "{" in text or "}" in text:
        match = KEY.match(text)
        if not match or CONST_PREFIX in text:
            raise f.error(
                line,
                f"{where}: {key}: '{text}' is not a blackboard key; write '{{name}}' "
                "(letters, digits and _, parts joined by /)",
            )
        return "/" + match.group(1)
    if key in ports_out:
        raise f.error(line, f"{where}: output '{key}' needs a blackboard key like '{{{key}}}'")
    port_type = ports_in[key].data_type
    if not _takes_literal(port_type):
        raise f.error(line, f"{where}: {key} takes a blackboard key like '{{{key}}}', not a value")
    _literal(text, port_type, line, f, f"{where}: {key}")
    return "/" + CONST_PREFIX + text.replace(".", DOT_REPLACEMENT)


def _leaf(kind: str, values: Values, line: int, f: _File, where: str) -> dict[str, str]:
    """Check a node's ports; return its port remappings."""
    cls = NODE_TYPES[kind]
    remap = {k: _remap(cls, k, text, at, f, where) for k, (text, at) in values.items()}
    for port, info in cls.input_ports().items():
        if info.required and not info.has_default and port not in remap:
            about = f" ({info.description})" if info.description else ""
            raise f.error(line, f"{where}: missing required '{port}'{about}")
    return remap


def _arguments(kind: str, values: Values, line: int, f: _File, where: str) -> dict:
    """Check a composite's or decorator's arguments; return its constructor's keywords."""
    kwargs = {"memory": True} if kind in COMPOSITES else {}
    if kind in COMPOSITES and "memory" in values:
        text, at = values["memory"]
        if text.strip().lower() not in ("true", "false"):
            raise f.error(at, f"{where}: memory must be true or false, got '{text}'")
        kwargs["memory"] = text.strip().lower() == "true"
    for arg in DECORATOR_ARGS.get(kind, {}):  # each a count of tries
        if arg not in values:
            raise f.error(line, f"{where}: needs '{arg}' (a whole number > 0)")
        text, at = values[arg]
        if not re.fullmatch(r"\s*[0-9]+\s*", text) or int(text) < 1:
            raise f.error(at, f"{where}: {arg} must be a whole number > 0, got '{text}'")
        kwargs[arg] = int(text)
    return kwargs


def _allowed(kind: str) -> list[str]:
    """Return the keys a node of ``kind`` takes besides its name and children."""
    if kind in NODE_TYPES:
        return [*NODE_TYPES[kind].input_ports(), *NODE_TYPES[kind].output_ports()]
    return ["memory"] if kind in COMPOSITES else list(DECORATOR_ARGS[kind])


def _check_keys(kind: str, lines: dict[str, int], f: _File, where: str, child: str) -> None:
    allowed = _allowed(kind)
    for key, line in lines.items():
        if key not in allowed:
            valid = ["name", *allowed, *([child] if child else [])]
            raise f.error(line, f"{where}: unknown key '{key}'{_choices(key, valid)}")


def _where(kind: str, name: str | None) -> str:
    return f"{kind} '{name}'" if name is not None else kind


class _Element(typing.NamedTuple):
    """A tree node of either format: ``attrs`` maps each key (``name`` too) to (text, line)."""

    tag: str
    attrs: Values
    line: int
    children: list  # raw children, each turned into an _Element by the format's reader


def _claim_name(e: _Element, f: _File, siblings: set[str], named: set[str], prefix: str):
    """Return the node's own name (or None) and its dotted name, as py_trees' XML parser names
    nodes: its named ancestors' names and its own (or its type). Siblings must differ, and so
    must named nodes across the tree."""
    name, line = e.attrs.get("name", (None, e.line))
    if name is not None:
        _check_name(name, line, f)
    own = name or e.tag
    dotted = f"{prefix}.{own}" if prefix else own
    if own in siblings or (name is not None and dotted in named):
        why = "side by side" if own in siblings else "under unnamed parents"
        raise f.error(line, f"two nodes named '{own}' {why}; rename one")
    siblings.add(own)
    if name is not None:
        named.add(dotted)
    return name, dotted


def _node(raw, read, f: _File, siblings: set[str], named: set[str], prefix: str, build: bool):
    """Check a node and its children in file order; return its py_trees tree if ``build``.

    ``read`` turns a raw node of the file's format into an :class:`_Element`.
    """
    e: _Element = read(raw)
    kind, line = e.tag, e.line
    _check_kind(kind, line, f)
    name, dotted = _claim_name(e, f, siblings, named, prefix)
    where = _where(kind, name)
    values = {k: v for k, v in e.attrs.items() if k != "name"}
    _check_keys(kind, {k: at for k, (_, at) in values.items()}, f, where, "")
    count = len(e.children)
    if kind in NODE_TYPES:
        remap = _leaf(kind, values, line, f, where)
        if count:
            raise f.error(line, f"{where}: a {kind} has no children")
        if not build:
            return None
        behaviour = NODE_TYPES[kind](name=dotted, behaviour_class_name=kind)
        behaviour.setup_ports(port_remappings=remap, subtree_namespace="/")
        return behaviour
    kwargs = _arguments(kind, values, line, f, where)
    if kind in DECORATORS and count != 1:
        raise f.error(line, f"{where}: a decorator takes exactly one child, got {count}")
    if not count:
        raise f.error(line, f"{where}: needs child nodes")
    inner = (f"{prefix}.{name}" if prefix else name) if name is not None else prefix
    names: set[str] = set()
    children = [_node(c, read, f, names, named, inner, build) for c in e.children]
    if not build:
        return None
    if kind in DECORATORS:
        return DECORATORS[kind](name=dotted, child=children[0], **kwargs)
    return COMPOSITES[kind](name=dotted, children=children, **kwargs)


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1


def _mapping(node: yaml.Node, f: _File, what: str) -> dict[str, tuple[yaml.Node, yaml.Node]]:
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


def _text(node: yaml.Node, f: _File, what: str) -> str:
    """Return a scalar's text as written ('' for null): the same text an XML attribute holds."""
    if isinstance(node, yaml.ScalarNode):
        return "" if node.tag.endswith(":null") else str(node.value)
    hint = ""
    if isinstance(node, yaml.MappingNode) and node.flow_style and len(node.value) == 1:
        hint = f'; quote a blackboard key: "{{{node.value[0][0].value}}}"'
    raise f.error(_line(node), f"{what} must be a single value, not {_kind(node)}{hint}")


def _yaml_element(node: yaml.Node, f: _File) -> _Element:
    """Read a YAML tree node: ``type``, ``name``, its ports or arguments, ``child(ren)``."""
    items = _mapping(node, f, "a tree node")
    if "type" not in items:
        raise f.error(_line(node), f"a tree node needs 'type'; valid: {', '.join(node_types())}")
    type_node = items.pop("type")[1]
    kind = _text(type_node, f, "type")
    _check_kind(kind, _line(type_node), f)
    where = _where(kind, _text(items["name"][1], f, "name") if "name" in items else None)
    key, other = ("child", "children") if kind in DECORATORS else ("children", "child")
    if kind in NODE_TYPES:
        key = other = ""
    elif other in items:
        raise f.error(_line(items[other][0]), f"{where}: use '{key}', not '{other}'")
    lines = {k: _line(kn) for k, (kn, _) in items.items() if k not in ("name", key)}
    _check_keys(kind, lines, f, where, key)
    attrs = {k: (_text(v, f, f"{where}: {k}"), _line(v)) for k, (_, v) in items.items() if k != key}
    if not key:
        return _Element(kind, attrs, _line(type_node), [])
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
    return _Element(kind, attrs, _line(node), [vnode] if key == "child" else vnode.value)


def load_tree(path: str | Path) -> py_trees.behaviour.Behaviour:
    """Build the py_trees tree of a YAML (``.yaml``) or BehaviorTree.CPP XML (``.xml``) file.

    Building reads the file and nothing else, and needs no robot. Clear the blackboard before,
    not after: the tree's literals are stored on it.

    Args:
        path: the tree file.

    Returns:
        The root of the tree, its ports set up; ``tree.setup(...)`` is still to be called.

    Raises:
        ConfigError: naming file, line and the valid choices.
    """
    path = Path(path)
    if path.suffix.lower() == ".xml":
        return load_xml_tree(path)
    doc, _ = compose(path)
    f = _File(path)
    if doc is None:
        raise f.error(1, "empty file; a tree file holds 'tree:' and its nodes")
    top = _mapping(doc, f, "a tree file")
    for key, (knode, vnode) in top.items():
        if key not in ("tree", "description"):
            valid = _choices(key, ["tree", "description"])
            raise f.error(_line(knode), f"unknown key '{key}'{valid}")
        if key == "description":
            _text(vnode, f, key)
    if "tree" not in top:
        raise f.error(_line(doc), "a tree file needs 'tree:'")
    try:
        return _node(top["tree"][1], lambda n: _yaml_element(n, f), f, set(), set(), "", True)
    except RecursionError:
        raise f.error(1, "the tree is nested too deeply") from None


def load_xml_tree(path: str | Path) -> py_trees.behaviour.Behaviour:
    """Build the tree of a BehaviorTree.CPP XML file (:func:`skills.trees_xml.load_xml_tree`)."""
    from skills.trees_xml import load_xml_tree as load

    return load(path)


def motion_phases(root: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
    """Keep only the tree's motion nodes (``MOTION``: moves through free space, needing neither
    camera nor contact), in their places; composites and decorators left empty go too.

    For a robot with no camera and nothing to insert into (a first run on a real arm, or
    franky-sim): the same tree file, its moves only. A ``{board_correction}`` no node writes
    leaves the board where it was taught.

    Raises:
        ConfigError: the tree has no motion node.
    """
    kept = _keep_motion(root)
    if kept is None:
        raise ConfigError(f"the tree '{root.name}' has no motion node (MoveToPose, ...)")
    return kept


def _keep_motion(node):
    if isinstance(node, py_trees.composites.Composite):
        for child in list(node.children):
            if _keep_motion(child) is None:
                node.remove_child(child)
        return node if node.children else None
    if isinstance(node, py_trees.decorators.Decorator):
        return node if _keep_motion(node.decorated) is not None else None
    return node if getattr(node, "MOTION", False) else None


def structure(root: py_trees.behaviour.Behaviour) -> tuple:
    """Return a comparable description of a tree: types, base names, port wiring and constants.

    Names are compared without their dotted parents and without the id py_trees' parser gives
    an unnamed node. Call it before the blackboard is cleared: literals are read from it.

    Args:
        root: a tree built by :func:`load_tree` (or any py_trees tree of port nodes).

    Returns:
        Nested tuples: ``(type, name, memory, children)`` for a composite, ``(type, name,
        num_failures or None, (child,))`` for a decorator, ``(type, name, wiring)`` for a
        node, with ``(port, "=", repr(literal))`` or ``(port, "->", key)`` per given port.
    """
    base = _UUID.sub("", root.name).rpartition(".")[2]
    if isinstance(root, py_trees.composites.Composite):
        kind = "Selector" if isinstance(root, py_trees.composites.Selector) else type(root).__name__
        memory = getattr(root, "memory", None)
        return (kind, base, memory, tuple(structure(c) for c in root.children))
    if isinstance(root, py_trees.decorators.Decorator):
        extra = getattr(root, "num_failures", None)
        return (type(root).__name__, base, extra, (structure(root.decorated),))
    client = root.blackboard_client
    wiring = []
    for port in sorted({*root.input_ports(), *root.output_ports()}):
        target = client.remappings.get(client.absolute_name(port), "")
        if target.endswith(f"/{port}__const"):  # a literal, stored when the tree was built
            value = py_trees.blackboard.Blackboard.storage.get(target, "<cleared>")
            wiring.append((port, "=", repr(value)))
        elif str(root.id) not in target:  # an explicit key, not the node's own storage
            wiring.append((port, "->", target))
    return (type(root).__name__, base, tuple(wiring))
