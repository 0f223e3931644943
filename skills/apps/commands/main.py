"""The ``skills`` command: ``skills run | teach | train | evaluate | bench ...``, each the tool
of the same name in ``tools/`` (``skills COMMAND --help`` for its options).

Trees and cells may be given by path or by the name of one shipped with the package:
``skills run insert --cell ram`` runs ``trees/insert.yaml`` on ``cells/ram.yaml`` from any
folder (``skills.resources``).
"""

from __future__ import annotations

import importlib
import sys

from skills.apps.cli import guarded

COMMANDS = {
    "run": "run a skill tree on the simulated cell or a Franka",
    "calibrate": "calibrate the wrist camera's mount from views of a ChArUco target",
    "teach": "teach a part: both views, g_x_d, a picture of the features",
    "train": "train the residual Q-table in simulation",
    "evaluate": "the paper's studies (ablation, comparison)",
    "bench": "benchmarks: the 1 kHz loop, vision, the Franka backend, a soak, a study trial",
    "model": "the nodes' BehaviorTree.CPP model (TreeNodesModel) for Groot2, into XML trees",
}


def usage() -> str:
    """Return the command's help: one line per subcommand."""
    width = max(map(len, COMMANDS))
    lines = [f"  {name:<{width}}  {what}" for name, what in COMMANDS.items()]
    return "usage: skills COMMAND [options]   (skills COMMAND --help)\n\ncommands:\n" + "\n".join(
        lines
    )


def main(argv: list[str] | None = None) -> int:
    """Run ``skills COMMAND ...``; return its exit code (2 for an unknown command)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"skills: unknown command '{name}'; commands: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    command = importlib.import_module(f"skills.apps.commands.{name}")  # only the one asked for
    return guarded(lambda: command.main(rest, prog=f"skills {name}"))


if __name__ == "__main__":
    raise SystemExit(main())
