"""BehaviorTree.CPP XML trees (Groot2's format) to the same py_trees tree as the YAML ones.

A file holds ``<BehaviorTree ID=...>`` elements, any of which a ``<SubTree ID=...>`` may use, and
``<include path=...>`` elements that bring in the trees of other files. A node is written by its
type (``<MoveToPose .../>``) or, as BT.CPP also reads it, by its model's tag and an ``ID``
(``<Action ID="MoveToPose" .../>``, ``Condition``, ``Control``, ``Decorator``). The tree to run
is checked, its subtrees expanded and built as a YAML tree is (:mod:`skills.trees.build`), so
both formats fail alike and build alike.

py_trees' own BT.CPP parser (``py_trees.parsers.behaviour_tree_xml``) is not used: it knows
neither BT.CPP's reactive controls nor a timeout in robot time, and it takes missing ports,
output literals and bad arguments with a warning, where a tree file here fails with its line.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from xml.parsers import expat

import py_trees

from skills.config import MAX_DEPTH, MAX_NODES, read_input
from skills.errors import ConfigError
from skills.nodes import NODE_TYPES
from skills.trees.build import behaviours, check_tree
from skills.trees.check import Element, File, choices
from skills.trees.controls import BUILTINS
from skills.trees.subtrees import Definition, Library, Source

ROOT_ELEMENTS = ["BehaviorTree", "TreeNodesModel", "include"]
MODEL_TAGS = ("Action", "Condition", "Control", "Decorator")  # BT.CPP's explicit forms
METADATA = ("_uid", "_fullpath")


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
        if key not in ("ID", "_fullpath"):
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
    return Source(f, lambda e: _explicit(e, f), "ID")


def model_tag(kind: str) -> str:
    """Return the TreeNodesModel tag of a node type: Action, Condition, Control or Decorator."""
    return NODE_TYPES[kind].MODEL if kind in NODE_TYPES else BUILTINS[kind].model


def _explicit(e: Element, f: File) -> Element:
    """Read ``<Action ID="MoveToPose" .../>`` as ``<MoveToPose .../>`` (any model tag)."""
    e = _without_metadata(e)
    if e.tag not in MODEL_TAGS:
        return e
    if "ID" not in e.attrs:
        raise f.error(e.line, f'<{e.tag}> needs an ID (the node type, as <{e.tag} ID="...">)')
    kind, at = e.attrs["ID"]
    if kind in BUILTINS or kind in NODE_TYPES:
        tag = model_tag(kind)
        if tag != e.tag:
            raise f.error(
                at,
                f'<{e.tag} ID="{kind}">: {kind} is a{"n" * (tag[0] in "AE")} '
                f'{tag}; write <{tag} ID="{kind}"> or <{kind}>',
            )
    attrs = {k: v for k, v in e.attrs.items() if k != "ID"}
    return Element(kind, attrs, e.line, e.children)


def _without_metadata(e: Element) -> Element:
    """Drop what BT.CPP writes of a running tree (``WriteTreeToXML``): a node's ``_uid`` and an
    instance's ``_fullpath``, so a tree sent to Groot2 or kept in a replay log loads again (one
    without subtrees: their instances' private keys, ``{place-2/steps}``, cannot be written)."""
    if not any(k in METADATA for k in e.attrs):
        return e
    return e._replace(attrs={k: v for k, v in e.attrs.items() if k not in METADATA})


def load_xml_tree(path: str | Path, uses: list | None = None) -> py_trees.behaviour.Behaviour:
    """Build the tree of a BehaviorTree.CPP XML file, checked and built as a YAML tree is.

    Args:
        path: the XML file; its ``main_tree_to_execute`` (or its only tree) is built.
        uses: a list to append the tree's blackboard keys to (:class:`.build.KeyUse`).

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
        flat = check_tree(top.root, top.source, library, main, uses)
    except RecursionError:
        raise f.error(1, "the tree is nested too deeply") from None
    return behaviours(flat)
