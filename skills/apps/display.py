"""The tree as text, for a terminal: one line per node, its status and what it is doing."""

from __future__ import annotations

import py_trees

from skills.trees.export import element

SYMBOLS = {"SUCCESS": "✓", "FAILURE": "✕", "RUNNING": "*", "INVALID": "-"}


def tree_text(root: py_trees.behaviour.Behaviour) -> str:
    """Return the tree with short names (not py_trees' dotted full names) and statuses."""
    lines: list[str] = []

    def walk(node, depth: int) -> None:
        kind = element(node)[0]  # BT.CPP's name, as Groot2 shows it
        name = node.name.rpartition(".")[2]
        line = f"{'    ' * depth}[{SYMBOLS.get(node.status.value, '?')}] {name} ({kind})"
        if node.feedback_message and node.status.value != "INVALID":
            line += f" -- {node.feedback_message}"
        lines.append(line)
        children = (
            [node.decorated] if isinstance(node, py_trees.decorators.Decorator) else node.children
        )
        for child in children:
            walk(child, depth + 1)

    walk(root, 0)
    return "\n".join(lines)
