"""The checks both tree formats pass, node by node.

A tree file (YAML or BehaviorTree.CPP XML) is read into :class:`Element` values (type,
attributes with their lines, children) by its own reader; :mod:`skills.trees.build` walks them,
checking each one here (type, name, ports, arguments), so an error names the file, the line and
the valid choices whichever format a tree is written in.

The controls and decorators are BT.CPP's built-ins, built as py_trees' (:mod:`.controls`).
"""

from __future__ import annotations

import difflib
import enum
import math
import re
import typing
from pathlib import Path

from py_trees.ports import CONST_PREFIX, DOT_REPLACEMENT
from py_trees.ports_utils import convert_str_to_type

from skills.errors import ConfigError
from skills.nodes import NODE_TYPES
from skills.trees.controls import BUILTINS, MANY, ONE, REFUSED

# the built-ins by the children they take (BT.CPP's names and py_trees' own, .controls)
COMPOSITES = [k for k, b in BUILTINS.items() if b.children == MANY]
DECORATORS = [k for k, b in BUILTINS.items() if b.children == ONE]
KEY = re.compile(r"^\{([A-Za-z_][A-Za-z0-9_]*(?:/[A-Za-z_][A-Za-z0-9_]*)*)\}$")
UUID = re.compile(r"_[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")
_LITERAL_TYPES = (str, bool, int, float)
SUBTREE = "SubTree"

Values = dict[str, tuple[str, int]]  # key -> (text, line) of a node's ports or arguments


def node_types() -> list[str]:
    """Return every type a tree may use."""
    return [*BUILTINS, SUBTREE, *NODE_TYPES]


class File:
    """The tree file errors point into."""

    def __init__(self, path: Path):
        self.path = path

    def error(self, line: int, message: str) -> ConfigError:
        return ConfigError(f"{self.path}:{line}: {message}")


def close_match(word: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(word, valid, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def choices(word: str, valid: list[str]) -> str:
    return f"; valid: {', '.join(valid)}{close_match(word, valid)}"


def check_kind(kind: str, line: int, f: File) -> None:
    if kind in REFUSED:
        raise f.error(line, f"BT.CPP's '{kind}' is not offered: {REFUSED[kind]}")
    if kind not in node_types():
        raise f.error(line, f"unknown node type '{kind}'{choices(kind, node_types())}")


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


def parse_key(text: str, line: int, f: File, what: str) -> str | None:
    """Return the key a ``{key}`` value names, or None for a literal.

    Raises:
        ConfigError: the value is empty, or has braces but is not a key.
    """
    if not text.strip():
        raise f.error(line, f"{what} has no value")
    if "{" not in text and "}" not in text:
        return None
    match = KEY.match(text)
    if not match or CONST_PREFIX in text:
        raise f.error(
            line,
            f"{what}: '{text}' is not a blackboard key; write '{{name}}' "
            "(letters, digits and _, parts joined by /)",
        )
    return match.group(1)


def check_literal(cls, port: str, text: str, line: int, f: File, where: str, via=None) -> None:
    """Check a literal a port reads: written on the node, or ``via`` a SubTree's remap (an
    object with the ``label`` of that SubTree and the ``key`` it remaps)."""
    what = f"{via.label}: {via.key}, read by {where} as {port}," if via else f"{where}: {port}"
    if port in cls.output_ports():
        if via:
            raise f.error(
                line,
                f"{via.label}: {via.key} is the value '{text}', but {where} writes it (output "
                f"'{port}'); remap it to a blackboard key like '{{{via.key}}}'",
            )
        raise f.error(line, f"{where}: output '{port}' needs a blackboard key like '{{{port}}}'")
    port_type = cls.input_ports()[port].data_type
    if not _takes_literal(port_type):
        raise f.error(line, f"{what} takes a blackboard key like '{{{port}}}', not a value")
    value = _literal(text, port_type, line, f, what)
    if port in cls.LIMITS and isinstance(value, (int, float)) and not isinstance(value, bool):
        lo, hi = cls.LIMITS[port]  # a key's value is checked when the node reads it
        if not lo <= value <= hi:
            raise f.error(line, f"{what} must be in [{lo:g}, {hi:g}], got {text.strip()}")


def leaf(kind: str, values: Values, line: int, f: File, where: str, scope) -> dict[str, str]:
    """Check a node's ports; return each port's value as the built tree has it: a literal's
    text, or ``{key}`` with the key ``scope`` resolves it to (:class:`.subtrees.Scope`)."""
    cls = NODE_TYPES[kind]
    ports = {}
    for port, (text, at) in values.items():
        key = parse_key(text, at, f, f"{where}: {port}")
        if key is None:
            check_literal(cls, port, text, at, f, where)
            ports[port] = text
            continue
        bound = scope.resolve(key)
        if isinstance(bound, str):
            ports[port] = f"{{{bound}}}"
        else:  # a literal a SubTree put in place of the key
            check_literal(cls, port, bound.text, bound.line, bound.file, where, via=bound)
            ports[port] = bound.text
    for port, info in cls.input_ports().items():
        if info.required and not info.has_default and port not in ports:
            about = f" ({info.description})" if info.description else ""
            raise f.error(line, f"{where}: missing required '{port}'{about}")
    return ports


def arguments(kind: str, values: Values, line: int, f: File, where: str, count: int) -> dict:
    """Check a built-in's arguments (:data:`.controls.BUILTINS`), for ``count`` children;
    return its builder's keywords, each of its type."""
    builtin, kwargs = BUILTINS[kind], {}
    for name, arg in builtin.args.items():
        if name not in values:
            if arg.default is None:
                raise f.error(line, f"{where}: needs '{name}' ({arg.description})")
            kwargs[name] = arg.default
            continue
        text, at = values[name]
        kwargs[name] = _argument(text, arg, at, f, f"{where}: {name}")
    why = builtin.refuse(kwargs, count)
    if why:
        raise f.error(line, f"{where}: {why}")
    return kwargs


def _argument(text: str, arg, line: int, f: File, what: str):
    if arg.type is bool:
        if text.strip().lower() not in ("true", "false"):
            raise f.error(line, f"{what} must be true or false, got '{text}'")
        return text.strip().lower() == "true"
    least = f"a whole number >= {arg.low}" + (" or -1 (for ever)" if arg.endless else "")
    if not re.fullmatch(r"\s*-?[0-9]+\s*", text):
        raise f.error(line, f"{what} must be {least}, got '{text}'")
    value = int(text)
    if value < arg.low and not (arg.endless and value == -1):
        raise f.error(line, f"{what} must be {least}, got '{text}'")
    return value


def _allowed(kind: str) -> list[str]:
    """Return the keys a node of ``kind`` takes besides its name and children."""
    if kind in NODE_TYPES:
        return [*NODE_TYPES[kind].input_ports(), *NODE_TYPES[kind].output_ports()]
    return list(BUILTINS[kind].args)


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


def claim_name(
    e: Element,
    f: File,
    siblings: set[str],
    named: set[str],
    prefix: str,
    scope,
    default: str | None = None,
):
    """Return the node's own name (or None), the name the built node is given (None: py_trees'
    default) and its dotted name, as py_trees' XML parser names nodes: its named ancestors'
    names and its own (or its ``default``, or its type). Inside a subtree instance every node
    is named, after the instance (``scope.path``). Siblings must differ, and so must named
    nodes across the tree."""
    name, line = e.attrs.get("name", (None, e.line))
    if name is not None or default is not None:
        _check_name(name if name is not None else default, line, f)
    own = scope.name(name or default or e.tag)
    given = own if name is not None or scope.path else None
    dotted = f"{prefix}.{own}" if prefix else own
    if own in siblings or (given is not None and dotted in named):
        why = "side by side" if own in siblings else "under unnamed parents"
        raise f.error(line, f"two nodes named '{own}' {why}; rename one")
    siblings.add(own)
    if given is not None:
        named.add(dotted)
    return name, given, dotted
