"""Print the skill nodes' BehaviorTree.CPP model, or write it into XML tree files (Groot2):
``tools/model.py trees/insert.xml``; ``--check`` only compares."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a clone, uninstalled

from skills.apps.cli import guarded  # noqa: E402
from skills.apps.commands.model import main  # noqa: E402

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(guarded(main))
