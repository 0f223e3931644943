"""Print BehaviorTree.CPP's node model (``<TreeNodesModel>``) of the skill's nodes, made from the
node classes (every port with its type, default and description), or write it into tree files
so Groot2 shows and checks the nodes: ``skills model trees/insert.xml trees/assemble.xml``.
``--check`` writes nothing and exits 1 if a file's model is not the nodes' own."""

from __future__ import annotations

import sys
from pathlib import Path

from skills.apps.cli import ToolParser, tool


@tool
def main(argv=None, prog: str | None = None) -> int:
    parser = ToolParser(prog=prog, description=__doc__)
    parser.add_argument(
        "files",
        nargs="*",
        type=Path,
        help="XML tree files whose <TreeNodesModel> to write (none: print the model)",
    )
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if a file's model differs"
    )
    args = parser.parse_args(argv)
    from skills.errors import ConfigError
    from skills.trees.model import tree_nodes_model, with_model

    if not args.files:
        if args.check:
            parser.error("--check needs the files to check")
        print(tree_nodes_model(indent=""))
        return 0
    stale = []
    for path in args.files:
        try:
            text = path.read_text(encoding="utf-8")
            new = with_model(text, path)
        except (OSError, UnicodeDecodeError, ConfigError) as exc:
            print(f"error: {path}: {exc}", file=sys.stderr)
            return 2
        if new == text:
            continue
        stale.append(path)
        if not args.check:
            path.write_text(new, encoding="utf-8")
            print(f"wrote the node model into {path}", file=sys.stderr)
    if args.check and stale:
        names = ", ".join(map(str, stale))
        print(f"the node model differs in {names}; run: skills model {names}", file=sys.stderr)
        return 1
    return 0
