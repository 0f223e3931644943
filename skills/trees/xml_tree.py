"""BehaviorTree.CPP XML trees (Groot2's format) to the same py_trees tree as the YAML ones.

The file is checked with the checks both formats pass (:mod:`skills.trees.check`) first, then
built by py_trees' own XML parser (``py_trees.parsers.behaviour_tree_xml``), so both formats
fail alike and build alike.
"""

from __future__ import annotations

import re
from pathlib import Path
from xml.parsers import expat

import py_trees
from py_trees.parsers.behaviour_tree_xml import parse_behaviour_tree_xml

from skills.config import MAX_DEPTH, MAX_NODES, read_input
from skills.nodes import NODE_TYPES
from skills.trees.check import LOG, PARSER_ERRORS, Element, File, build_node


def _attribute_line(lines: list[str], start: int, name: str) -> int:
    """Return the line an attribute is written on (expat only gives the element's)."""
    pattern = re.compile(rf"(?<![\w:.-]){re.escape(name)}\s*=")
    for i in range(start - 1, min(len(lines), start + 20)):
        if pattern.search(lines[i]):
            return i + 1
    return start


def _read_xml(f: File) -> Element:
    """Parse the file into elements with their lines (ElementTree keeps none)."""
    data = read_input(f.path)
    parser = expat.ParserCreate(namespace_separator="}")  # as ElementTree, which py_trees uses
    stack = [Element("", {}, 0, [])]
    lines = data.decode("utf-8", "replace").splitlines()
    count = [0]

    def start(tag: str, attrs: dict[str, str]) -> None:
        line = parser.CurrentLineNumber
        count[0] += 1
        if count[0] > MAX_NODES:
            raise f.error(line, f"more than {MAX_NODES} elements; a tree file has a few hundred")
        if len(stack) > MAX_DEPTH:
            raise f.error(line, f"nested more than {MAX_DEPTH} deep")
        located = {k: (v, _attribute_line(lines, line, k)) for k, v in attrs.items()}
        stack.append(Element(tag, located, line, []))
        stack[-2].children.append(stack[-1])

    def doctype(*args) -> None:
        raise f.error(
            parser.CurrentLineNumber,
            "a <!DOCTYPE> is not allowed in a tree file (no DTDs, no entities)",
        )

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda tag: stack.pop()
    parser.StartDoctypeDeclHandler = doctype
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise f.error(exc.lineno, f"invalid XML: {expat.ErrorString(exc.code)}") from None
    except LookupError as exc:  # an <?xml encoding="..."?> Python does not know
        raise f.error(1, f"invalid XML: {exc}") from None
    return stack[0].children[0]


def _main_tree(root: Element, f: File) -> tuple[str, Element]:
    if root.tag != "root":
        raise f.error(root.line, f"the top element must be <root>, got <{root.tag}>")
    trees = {}
    for element in root.children:
        if element.tag not in ("BehaviorTree", "TreeNodesModel"):
            valid = "; valid: BehaviorTree, TreeNodesModel"
            raise f.error(element.line, f"unknown element <{element.tag}> in <root>{valid}")
        if element.tag == "BehaviorTree":
            if not element.attrs.get("ID", ("",))[0]:
                raise f.error(element.line, "a <BehaviorTree> needs an ID")
            trees[element.attrs["ID"][0]] = element
    main = root.attrs.get("main_tree_to_execute", ("",))[0]
    main = main or (next(iter(trees)) if len(trees) == 1 else "")
    if main not in trees:
        given = f"'{main}' is not one of the BehaviorTree IDs" if main else "is not given"
        raise f.error(root.line, f"main_tree_to_execute {given}; valid: {', '.join(trees)}")
    if len(trees[main].children) != 1:
        raise f.error(trees[main].line, f"<BehaviorTree ID='{main}'> needs exactly one root node")
    return main, trees[main].children[0]


def load_xml_tree(path: str | Path) -> py_trees.behaviour.Behaviour:
    """Build the tree of a BehaviorTree.CPP XML file with py_trees' parser.

    The file is first checked as a YAML tree is (py_trees' parser takes more types and lets
    missing ports, output literals and bad ``memory`` pass), so both formats fail alike.

    Args:
        path: the XML file; its ``main_tree_to_execute`` (or its only tree) is built.

    Returns:
        The root of the tree, as :func:`load_tree`.

    Raises:
        ConfigError: ``file:line:`` with the valid choices, for unreadable XML, unknown
            elements, types or ports, and values that do not convert.
    """
    f = File(Path(path))
    try:
        main, top = _main_tree(_read_xml(f), f)
        build_node(top, lambda e: e, f, set(), set(), "", False)
    except RecursionError:
        raise f.error(1, "the tree is nested too deeply") from None
    logger = _ParseLogger()
    try:
        root = parse_behaviour_tree_xml(
            str(f.path), main_tree_id=main, node_registry=dict(NODE_TYPES), logger=logger
        )
    except PARSER_ERRORS as exc:  # a backstop: the checks above give a line and the choices
        raise f.error(top.line, f"py_trees cannot build the tree: {exc}") from None
    logger.strict = False
    return root


class _ParseLogger:
    """Raise on py_trees' warnings while parsing (a failed conversion is only a warning), then
    forward them: the parsed nodes keep this logger for their port messages."""

    def __init__(self):
        self.strict = True

    def _say(self, level: str, msg: str) -> None:
        if self.strict and level in ("warning", "error"):
            raise ValueError(msg)
        if not self.strict:
            getattr(LOG, level)(msg)

    def debug(self, msg: str) -> None:
        self._say("debug", msg)

    def info(self, msg: str) -> None:
        self._say("info", msg)

    def warning(self, msg: str) -> None:
        self._say("warning", msg)

    def error(self, msg: str) -> None:
        self._say("error", msg)
