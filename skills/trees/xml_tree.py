"""BehaviorTree.CPP XML trees (Groot2's format) to the same py_trees tree as the YAML ones.

A file holds ``<BehaviorTree ID=...>`` elements, any of which a ``<SubTree ID=...>`` may use, and
``<include path=...>`` elements that bring in the trees of other files. The tree to run is checked
and its subtrees expanded as a YAML tree is (:mod:`skills.trees.build`), then built by py_trees'
own XML parser (``py_trees.parsers.behaviour_tree_xml``), so both formats fail alike and build
alike.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from xml.parsers import expat

import py_trees
from py_trees.parsers.behaviour_tree_xml import build_tree_from_xml

from skills.config import MAX_DEPTH, MAX_NODES, read_input
from skills.errors import ConfigError
from skills.nodes import NODE_TYPES
from skills.trees.build import check_tree
from skills.trees.check import LOG, PARSER_ERRORS, Element, File, choices
from skills.trees.subtrees import Definition, Library, Source

ROOT_ELEMENTS = ["BehaviorTree", "TreeNodesModel", "include"]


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


def _check_root(root: Element, f: File) -> None:
    if root.tag != "root":
        raise f.error(root.line, f"the top element must be <root>, got <{root.tag}>")


def _library(root: Element, f: File, library: Library, read: set[Path]) -> list[str]:
    """Add a file's trees, and those of the files it includes, to ``library``; return the IDs
    of the file's own trees."""
    own = []
    for element in root.children:
        if element.tag == "include":
            _include(element, f, library, read)
        elif element.tag == "BehaviorTree":
            tree_id = _tree_id(element, f)
            definition = Definition(element.children[0], _source(f), f"{f.path}:{element.line}")
            library.add(tree_id, definition, f, element.line)
            own.append(tree_id)
        elif element.tag != "TreeNodesModel":
            valid = choices(element.tag, ROOT_ELEMENTS)
            raise f.error(element.line, f"unknown element <{element.tag}> in <root>{valid}")
    return own


def _tree_id(element: Element, f: File) -> str:
    for key, (_, at) in element.attrs.items():
        if key != "ID":
            raise f.error(at, f"unknown attribute '{key}' on <BehaviorTree>; valid: ID")
    tree_id = element.attrs.get("ID", ("",))[0]
    if not tree_id:
        raise f.error(element.line, "a <BehaviorTree> needs an ID")
    if len(element.children) != 1:
        raise f.error(element.line, f"<BehaviorTree ID='{tree_id}'> needs exactly one root node")
    return tree_id


def _include(element: Element, f: File, library: Library, read: set[Path]) -> None:
    """Add the trees of the file an ``<include path=...>`` names (relative to ``f``), once."""
    for key, (_, at) in element.attrs.items():
        if key != "path":
            raise f.error(at, f"unknown attribute '{key}' on <include>; valid: path")
    text, line = element.attrs.get("path", ("", element.line))
    if not text.strip() or element.children:
        raise f.error(line, "<include> takes a path (an XML tree file, relative to this one) only")
    where, path = f'<include path="{text}">', f.path.parent / text
    if not os.path.exists(path):  # False for a name the system cannot even look up
        raise f.error(line, f"{where}: file '{text}' does not exist ({path})")
    if path.resolve() in read:
        return
    read.add(path.resolve())
    other = File(path)
    try:
        root = _read_xml(other)
        _check_root(root, other)
    except ConfigError as exc:
        raise f.error(line, f"{where}: '{text}' is not a tree file: {exc}") from None
    _library(root, other, library, read)


def _main_tree(root: Element, f: File, own: list[str], library: Library) -> str:
    main = root.attrs.get("main_tree_to_execute", ("",))[0]
    main = main or (own[0] if len(own) == 1 else "")
    if main not in library:
        given = f"'{main}' is not one of the BehaviorTree IDs" if main else "is not given"
        raise f.error(root.line, f"main_tree_to_execute {given}; valid: {', '.join(library)}")
    return main


def _source(f: File) -> Source:
    return Source(f, lambda e: e, "ID")


def load_xml_tree(path: str | Path) -> py_trees.behaviour.Behaviour:
    """Build the tree of a BehaviorTree.CPP XML file with py_trees' parser.

    The file is first checked as a YAML tree is (py_trees' parser takes more types and lets
    missing ports, output literals and bad ``memory`` pass), and its subtrees expanded, so
    both formats fail alike.

    Args:
        path: the XML file; its ``main_tree_to_execute`` (or its only tree) is built.

    Returns:
        The root of the tree, as :func:`load_tree`.

    Raises:
        ConfigError: ``file:line:`` with the valid choices, for unreadable XML, unknown
            elements, types or ports, and values that do not convert.
    """
    f = File(Path(path))
    library = Library()
    try:
        root = _read_xml(f)
        _check_root(root, f)
        main = _main_tree(root, f, _library(root, f, library, {f.path.resolve()}), library)
        top = library[main]
        flat = check_tree(top.root, top.source, library, main)
    except RecursionError:
        raise f.error(1, "the tree is nested too deeply") from None
    logger = _ParseLogger()
    try:
        built = build_tree_from_xml(
            flat, {}, dict(NODE_TYPES), {}, logger=logger, subtree_namespace="/"
        )
    except PARSER_ERRORS as exc:  # a backstop: the checks above give a line and the choices
        raise top.source.file.error(
            top.root.line, f"py_trees cannot build the tree: {exc}"
        ) from None
    logger.strict = False
    return built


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
