"""What can be done with a built tree: keep its motion phases, compare two trees."""

from __future__ import annotations

import enum

import py_trees

from skills.errors import ConfigError
from skills.nodes import IsInserted
from skills.trees.check import UUID

NO_VERDICT = "the tree has no IsInserted node, so the robot gives no verdict on the part"


def has_verdict(root: py_trees.behaviour.Behaviour) -> bool:
    """Return whether the tree judges the part (holds an IsInserted node)."""
    return any(isinstance(node, IsInserted) for node in root.iterate())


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
        Nested tuples: ``(type, name, memory (a Parallel's policy), children)`` for a
        composite, ``(type, name, its count, time or policy as text, (child,))`` for a
        decorator, ``(type, name, wiring)`` for a node, with ``(port, "=", repr(literal))`` or
        ``(port, "->", key)`` per given port (a built-in leaf: its duration, if it has one).
    """
    base = UUID.sub("", root.name).rpartition(".")[2]
    if isinstance(root, py_trees.composites.Composite):
        kind = "Selector" if isinstance(root, py_trees.composites.Selector) else type(root).__name__
        memory = getattr(root, "memory", None)
        if isinstance(root, py_trees.composites.Parallel):  # its policy in place of memory
            memory = type(root.policy).__name__
        return (kind, base, memory, tuple(structure(c) for c in root.children))
    if isinstance(root, py_trees.decorators.Decorator):
        counts = ("num_failures", "num_success", "duration", "delay", "policy")
        extra = next((getattr(root, k) for k in counts if hasattr(root, k)), None)
        extra = extra.name if isinstance(extra, enum.Enum) else extra  # RunOnce's policy
        return (type(root).__name__, base, extra, (structure(root.decorated),))
    client = getattr(root, "blackboard_client", None)
    if client is None:  # a built-in leaf (AlwaysSuccess, Sleep): no ports, maybe a duration
        return (type(root).__name__, base, (("duration", "=", getattr(root, "duration", None)),))
    wiring = []
    for port in sorted({*root.input_ports(), *root.output_ports()}):
        target = client.remappings.get(client.absolute_name(port), "")
        if target.endswith(f"/{port}__const"):  # a literal, stored when the tree was built
            value = py_trees.blackboard.Blackboard.storage.get(target, "<cleared>")
            wiring.append((port, "=", repr(value)))
        elif str(root.id) not in target:  # an explicit key, not the node's own storage
            wiring.append((port, "->", target))
    return (type(root).__name__, base, tuple(wiring))
