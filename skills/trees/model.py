"""BehaviorTree.CPP's node model (``<TreeNodesModel>``) of the skill's nodes, made from the node
classes: what Groot2 shows in its palette and checks a tree against.

Each node is written as BT.CPP's ``writeTreeNodesModelXML`` writes one (``xml_parsing.cpp``):
``<Action ID="...">`` or ``<Condition ID="...">``, then each port as ``<input_port>`` or
``<output_port>`` with its ``name``, ``type``, ``default`` (where it has one) and its description
as the text. BT.CPP's own controls and decorators are not listed, as BT.CPP leaves them out:
Groot2 knows them. ``skills model`` prints the model or rewrites it in tree files; a test checks
that the shipped trees hold the model the node classes make.
"""

from __future__ import annotations

import enum
import re
import typing
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from skills.errors import ConfigError
from skills.nodes import NODE_TYPES

# C++'s names for the types a BT.CPP user knows; the others by their Python name
_CPP = {float: "double", int: "int", bool: "bool", str: "std::string"}
_BLOCK = re.compile(r"(?P<indent>[ \t]*)<TreeNodesModel\s*(?:/>|>.*?</TreeNodesModel>)", re.S)


def type_name(t) -> str:
    """Return the ``type`` a port of Python type ``t`` is listed with."""
    args = set(typing.get_args(t) or (t,))
    if args <= {float, int}:
        return "int" if args == {int} else "double"
    if isinstance(t, type) and issubclass(t, enum.Enum):  # written as a member's name
        return "std::string"
    if t in _CPP:
        return _CPP[t]
    return f"{t.__module__}.{t.__qualname__}" if isinstance(t, type) else str(t)


def default_text(value) -> str:
    """Return a default as a tree file would write it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, enum.Enum):
        return value.name
    return str(value)


def _port(direction: str, name: str, info) -> str:
    attrs = f"name={quoteattr(name)} type={quoteattr(type_name(info.data_type))}"
    if direction == "input" and info.has_default and info.default_value is not None:
        attrs += f" default={quoteattr(default_text(info.default_value))}"
    return f"<{direction}_port {attrs}>{escape(info.description or '')}</{direction}_port>"


def tree_nodes_model(indent: str = "  ") -> str:
    """Return the ``<TreeNodesModel>`` element of every skill node, ``indent`` before it."""
    lines = [f"{indent}<TreeNodesModel>"]
    for kind, cls in NODE_TYPES.items():
        lines.append(f"{indent}  <{cls.MODEL} ID={quoteattr(kind)}>")
        for name, info in cls.input_ports().items():
            lines.append(f"{indent}    {_port('input', name, info)}")
        for name, info in cls.output_ports().items():
            lines.append(f"{indent}    {_port('output', name, info)}")
        lines.append(f"{indent}  </{cls.MODEL}>")
    lines.append(f"{indent}</TreeNodesModel>")
    return "\n".join(lines)


def with_model(text: str, path: Path) -> str:
    """Return a tree file's text with its ``<TreeNodesModel>`` made from the node classes (put
    before ``</root>`` if it has none).

    Raises:
        ConfigError: the file has no ``</root>``.
    """
    found = _BLOCK.search(text)
    if found:
        model = tree_nodes_model(found.group("indent"))
        return text[: found.start()] + model + text[found.end() :]
    end = text.rfind("</root>")
    if end < 0:
        raise ConfigError(f"{path}: no </root>: not a BehaviorTree.CPP tree file")
    return text[:end] + tree_nodes_model() + "\n" + text[end:]
