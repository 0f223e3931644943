"""Subtrees: a tree written once and used many times, each use with its own blackboard scope.

As BehaviorTree.CPP v4's ``SubTree``: a use (an instance) of a subtree sees the keys its nodes
name (``{key}``) privately, unless the ``SubTree`` node remaps a key, to a literal (which the
subtree's nodes then read as that constant) or to a ``{key}`` of the scope the ``SubTree`` sits
in (which they then read and write). ``_autoremap`` shares every key it does not remap with
that scope, except private keys (starting with ``_``), as BT.CPP does.

Subtrees are expanded when the tree is built: an instance is a copy of its subtree's nodes,
named after the instance (``fill a/pick``), whose keys are resolved here. A private key lives
under a blackboard namespace of its own instance: ``/<id>-<n>/<key>`` for the n-th instance of
``<id>`` in the tree (``/place-2/steps``), inside the namespace of the instance it sits in, if
any (``/half-1/place-2/steps``). A ``-`` cannot be written in a key, so no key of a tree file
can meet these.
"""

from __future__ import annotations

import re
import typing

from skills.trees.check import SUBTREE, Element, File, choices, close_match, parse_key

AUTOREMAP = "_autoremap"


class Source(typing.NamedTuple):
    """One tree file's nodes: its ``file``, its reader (a raw node to an :class:`Element`) and
    the attribute its ``SubTree`` nodes name their subtree with (``id`` in YAML, ``ID`` in
    XML)."""

    file: File
    read: typing.Callable[[typing.Any], Element]
    id_key: str


class Definition(typing.NamedTuple):
    """A subtree: its root node (raw, for ``source.read``) and where it is defined
    (``file:line``), for messages."""

    root: typing.Any
    source: Source
    at: str


class Literal(typing.NamedTuple):
    """A literal a ``SubTree`` (``label``) puts in place of a ``key``, written at ``file:line``."""

    text: str
    line: int
    file: File
    label: str
    key: str


class Scope:
    """The keys of the tree (no ``parent``) or of one subtree instance.

    Args:
        parent: the scope the instance's ``SubTree`` node sits in; None for the tree itself.
        namespace: the instance's blackboard namespace (without the leading ``/``).
        path: the instance's name, prefixed to its nodes' names ("" for the tree itself).
        remaps: key -> the parent's key (text) or a :class:`Literal`.
        autoremap: share every key not remapped with the parent.
    """

    def __init__(self, parent=None, namespace="", path="", remaps=None, autoremap=False):
        self.parent, self.namespace, self.path = parent, namespace, path
        self.remaps: dict[str, str | Literal] = remaps or {}
        self.autoremap = autoremap
        self.used: dict[str, None] = {}  # the keys looked up, in order

    def resolve(self, key: str) -> str | Literal:
        """Return the blackboard key (without the leading ``/``) or the literal ``key`` is."""
        self.used.setdefault(key)
        if key in self.remaps:
            return self.remaps[key]
        if self.parent is None:
            return key
        if self.autoremap and not key.startswith("_"):
            return self.parent.resolve(key)
        return f"{self.namespace}/{key}"

    def name(self, own: str) -> str:
        """Return a node's name as built: prefixed with the instance's name."""
        return f"{self.path}/{own}" if self.path else own


class Library(dict):
    """Every subtree a tree can use, by id (a ``subtrees:`` name or a ``BehaviorTree`` ID)."""

    def add(self, tree_id: str, definition: Definition, f: File, line: int) -> None:
        if tree_id in self:
            raise f.error(
                line,
                f"subtree '{tree_id}' is defined twice, here and at {self[tree_id].at}; rename one",
            )
        self[tree_id] = definition


def subtree_id(values: dict, src: Source, line: int, label: str, library: Library) -> str:
    """Take the id out of a ``SubTree`` node's values and return it, a subtree of ``library``."""
    known = list(library)
    offered = f"; valid: {', '.join(known)}" if known else " (this tree defines no subtrees)"
    f = src.file
    if src.id_key not in values:
        raise f.error(line, f"{label}: needs '{src.id_key}' (the subtree to use){offered}")
    text, at = values.pop(src.id_key)
    if text not in library:
        hint = choices(text, known) if known else offered
        raise f.error(at, f"{label}: unknown subtree '{text}'{hint}")
    return text


def check_recursion(tree_id: str, stack: list[str], f: File, line: int, label: str) -> None:
    if tree_id in stack:
        chain = " -> ".join([*stack[stack.index(tree_id) :], tree_id])
        raise f.error(
            line,
            f"{label}: subtree '{tree_id}' uses itself ({chain}); a subtree cannot hold itself",
        )


def autoremap(values: dict, f: File, label: str) -> bool:
    """Take ``_autoremap`` out of a ``SubTree`` node's values: true or false (default)."""
    if AUTOREMAP not in values:
        return False
    text, at = values.pop(AUTOREMAP)
    if text.strip().lower() not in ("true", "false"):
        raise f.error(at, f"{label}: {AUTOREMAP} must be true or false, got '{text}'")
    return text.strip().lower() == "true"


def remaps(values: dict, f: File, label: str, scope: Scope) -> dict[str, str | Literal]:
    """Return a ``SubTree`` node's remaps, each resolved in the scope the node sits in."""
    out = {}
    for key, (text, at) in values.items():
        parent_key = parse_key(text, at, f, f"{label}: {key}")
        bound = scope.resolve(parent_key) if parent_key is not None else None
        out[key] = bound if bound is not None else Literal(text, at, f, label, key)
    return out


def check_used(values: dict, inner: Scope, f: File, label: str, tree_id: str) -> None:
    """Refuse a remap of a key the instance never looks up (a typo), naming the ones it does."""
    usable = [k for k in inner.used if not k.startswith("_")]
    for key, (_, at) in values.items():
        if key not in usable:
            private = " (a key starting with _ stays private)" if key.startswith("_") else ""
            uses = f"it uses {', '.join(usable)}" if usable else "it uses no keys"
            raise f.error(
                at,
                f"{label}: '{key}' is not a key subtree '{tree_id}' uses{private}; {uses}"
                f"{close_match(key, usable)}",
            )


def namespace(counts: dict[str, int], parent: Scope, tree_id: str) -> str:
    """Return the next instance's namespace: ``<id>-<n>`` (the id's other characters as _)."""
    part = re.sub(r"[^A-Za-z0-9_]", "_", tree_id)
    counts[part] = counts.get(part, 0) + 1
    own = f"{part}-{counts[part]}"
    return f"{parent.namespace}/{own}" if parent.namespace else own


def label(name: str | None) -> str:
    return f"{SUBTREE} '{name}'" if name is not None else SUBTREE
