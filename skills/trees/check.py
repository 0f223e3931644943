"""The checks both tree formats pass, and the build of a checked node.

A tree file (YAML or BehaviorTree.CPP XML) is read into :class:`Element` values (type,
attributes with their lines, children) by its own reader; :func:`build_node` checks each one
(type, name, ports, arguments, children) and builds the py_trees node. So an error names the
file, the line and the valid choices whichever format a tree is written in.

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
from py_trees.parsers.behaviour_tree_xml import XMLParserError
from py_trees.ports import CONST_PREFIX, DOT_REPLACEMENT
from py_trees.ports_utils import convert_str_to_type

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
UUID = re.compile(r"_[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")
_LITERAL_TYPES = (str, bool, int, float)
_NOT_OFFERED = {
    "Timeout": "py_trees' Timeout counts wall-clock time; every node takes a 'timeout' in "
    "robot time",
    "SubTree": "write the subtree's nodes in place",
}

# what py_trees' parser raises, documented or not (NotImplementedError is a RuntimeError,
# ElementTree's ParseError a SyntaxError)
PARSER_ERRORS = (
    ValueError,
    LookupError,
    TypeError,
    RuntimeError,
    AssertionError,
    SyntaxError,
    XMLParserError,
)
LOG = py_trees.logging.Logger("trees")
Values = dict[str, tuple[str, int]]  # key -> (text, line) of a node's ports or arguments


def node_types() -> list[str]:
    """Return every type a tree may use."""
    return [*COMPOSITES, *DECORATORS, *NODE_TYPES]


class File:
    """The tree file errors point into."""

    def __init__(self, path: Path):
        self.path = path

    def error(self, line: int, message: str) -> ConfigError:
        return ConfigError(f"{self.path}:{line}: {message}")


def choices(word: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(word, valid, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return f"; valid: {', '.join(valid)}{hint}"


def check_kind(kind: str, line: int, f: File) -> None:
    if kind not in node_types():
        why = f" ({_NOT_OFFERED[kind]})" if kind in _NOT_OFFERED else ""
        raise f.error(line, f"unknown node type '{kind}'{why}{choices(kind, node_types())}")


def _check_name(name: str, line: int, f: File) -> None:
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


def _literal(text: str, t, line: int, f: File, what: str):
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


def _remap(cls, key: str, text: str, line: int, f: File, where: str) -> str:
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


def _leaf(kind: str, values: Values, line: int, f: File, where: str) -> dict[str, str]:
    """Check a node's ports; return its port remappings."""
    cls = NODE_TYPES[kind]
    remap = {k: _remap(cls, k, text, at, f, where) for k, (text, at) in values.items()}
    for port, info in cls.input_ports().items():
        if info.required and not info.has_default and port not in remap:
            about = f" ({info.description})" if info.description else ""
            raise f.error(line, f"{where}: missing required '{port}'{about}")
    return remap


def _arguments(kind: str, values: Values, line: int, f: File, where: str) -> dict:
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


def check_keys(kind: str, lines: dict[str, int], f: File, where: str, child: str) -> None:
    allowed = _allowed(kind)
    for key, line in lines.items():
        if key not in allowed:
            valid = ["name", *allowed, *([child] if child else [])]
            raise f.error(line, f"{where}: unknown key '{key}'{choices(key, valid)}")


def node_label(kind: str, name: str | None) -> str:
    return f"{kind} '{name}'" if name is not None else kind


class Element(typing.NamedTuple):
    """A tree node of either format: ``attrs`` maps each key (``name`` too) to (text, line)."""

    tag: str
    attrs: Values
    line: int
    children: list  # raw children, each turned into an Element by the format's reader


def _claim_name(e: Element, f: File, siblings: set[str], named: set[str], prefix: str):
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


def build_node(raw, read, f: File, siblings: set[str], named: set[str], prefix: str, build: bool):
    """Check a node and its children in file order; return its py_trees tree if ``build``.

    ``read`` turns a raw node of the file's format into an :class:`Element`.
    """
    e: Element = read(raw)
    kind, line = e.tag, e.line
    check_kind(kind, line, f)
    name, dotted = _claim_name(e, f, siblings, named, prefix)
    where = node_label(kind, name)
    values = {k: v for k, v in e.attrs.items() if k != "name"}
    check_keys(kind, {k: at for k, (_, at) in values.items()}, f, where, "")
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
    children = [build_node(c, read, f, names, named, inner, build) for c in e.children]
    if not build:
        return None
    if kind in DECORATORS:
        return DECORATORS[kind](name=dotted, child=children[0], **kwargs)
    return COMPOSITES[kind](name=dotted, children=children, **kwargs)
