"""A built tree as BehaviorTree.CPP writes a running one (``WriteTreeToXML`` with its metadata):
what Groot2 is sent to draw a tree it monitors or replays.

Every node gets BT.CPP's name for what it is (a py_trees ``Selector`` without memory is a
``ReactiveFallback``, a ``Retry`` a ``RetryUntilSuccessful``, ...), its ports as the tree wired
them (a literal, or ``{key}``) and a ``_uid``: 1, 2, ... in depth-first order, the order of
:func:`nodes`. Subtrees were expanded when the tree was built, so it is one ``<BehaviorTree>``.
The file ends with the skill nodes' ``<TreeNodesModel>`` (:mod:`.model`).
"""

from __future__ import annotations

import enum
from xml.sax.saxutils import quoteattr

import py_trees

from skills.trees import controls
from skills.trees.model import default_text, tree_nodes_model

CONST = "__const"  # py_trees' suffix of a literal's blackboard key


def nodes(root: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    """Return the tree's nodes depth-first, parents before children (``_uid`` order, from 1)."""
    out = [root]
    if isinstance(root, py_trees.decorators.Decorator):
        out += nodes(root.decorated)
    else:
        for child in root.children:
            out += nodes(child)
    return out


def _msec(seconds: float) -> str:
    return str(round(seconds * 1000))


def element(node: py_trees.behaviour.Behaviour) -> tuple[str, dict[str, str]]:
    """Return BT.CPP's tag for a built node and its arguments or ports, as text."""
    d, c = py_trees.decorators, py_trees.composites
    if isinstance(node, c.Sequence):
        return ("Sequence" if node.memory else "ReactiveSequence"), {}
    if isinstance(node, c.Selector):
        return ("Fallback" if node.memory else "ReactiveFallback"), {}
    if isinstance(node, c.Parallel):
        one = isinstance(node.policy, py_trees.common.ParallelPolicy.SuccessOnOne)
        return "Parallel", {"success_count": "1" if one else "-1", "failure_count": "1"}
    simple = {
        d.Inverter: "Inverter",
        d.FailureIsSuccess: "ForceSuccess",
        d.SuccessIsFailure: "ForceFailure",
        d.SuccessIsRunning: "KeepRunningUntilFailure",
        py_trees.behaviours.Success: "AlwaysSuccess",
        py_trees.behaviours.Failure: "AlwaysFailure",
    }
    for cls, tag in simple.items():
        if type(node) is cls:
            return tag, {}
    if isinstance(node, d.Retry):
        return "RetryUntilSuccessful", {"num_attempts": str(node.num_failures)}
    if isinstance(node, d.Repeat):
        return "Repeat", {"num_cycles": str(node.num_success)}
    if isinstance(node, controls.RobotTimeout):
        return "Timeout", {"msec": _msec(node.duration)}
    if isinstance(node, controls.RobotDelay):
        return "Delay", {"delay_msec": _msec(node.delay)}
    if isinstance(node, controls.RobotSleep):
        return "Sleep", {"msec": _msec(node.duration)}
    if isinstance(node, d.OneShot):
        return "RunOnce", {"then_skip": "false"}
    return type(node).__name__, ports(node)


def ports(node: py_trees.behaviour.Behaviour) -> dict[str, str]:
    """Return a port node's ports as the tree wired them: a literal's text, or ``{key}``."""
    client = getattr(node, "blackboard_client", None)
    if client is None:
        return {}
    out = {}
    for port in [*node.input_ports(), *node.output_ports()]:
        target = client.remappings.get(client.absolute_name(port), "")
        if target.endswith(f"/{port}{CONST}"):
            value = py_trees.blackboard.Blackboard.storage.get(target)
            out[port] = default_text(value) if isinstance(value, (bool, enum.Enum)) else str(value)
        elif target and str(node.id) not in target:  # a key, not the node's own storage
            out[port] = "{" + target.lstrip("/") + "}"
    return out


def tree_xml(root: py_trees.behaviour.Behaviour, tree_id: str = "MainTree") -> str:
    """Return the tree as BT.CPP's ``WriteTreeToXML(tree, true, true)`` writes one."""
    uids = {id(n): i for i, n in enumerate(nodes(root), start=1)}
    lines = ['<root BTCPP_format="4">', f'  <BehaviorTree ID={quoteattr(tree_id)} _fullpath="">']

    def add(node, depth: int) -> None:
        tag, attrs = element(node)
        name = node.name.rpartition(".")[2]
        text = f'name={quoteattr(name)} _uid="{uids[id(node)]}"'
        text += "".join(f" {k}={quoteattr(v)}" for k, v in attrs.items())
        kids = (
            [node.decorated] if isinstance(node, py_trees.decorators.Decorator) else node.children
        )
        pad = "  " * depth
        if not kids:
            lines.append(f"{pad}<{tag} {text}/>")
            return
        lines.append(f"{pad}<{tag} {text}>")
        for child in kids:
            add(child, depth + 1)
        lines.append(f"{pad}</{tag}>")

    add(root, 2)
    lines += ["  </BehaviorTree>", tree_nodes_model(), "</root>"]
    return "\n".join(lines) + "\n"
