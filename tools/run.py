"""Run a skill tree on the simulated cell: ``tools/run.py trees/insert.yaml --cell cells/ram.yaml``.

``--robot franka --host ADDRESS`` runs it on a real Franka (or franky-sim) instead;
``--motion-only`` keeps only the tree's moves (no camera, no contact). ``--demo robot`` runs
the open-loop robot demo (above the slot, descend, press).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a clone, uninstalled

from skills.apps.cli import guarded  # noqa: E402
from skills.apps.commands.run import main  # noqa: E402

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(guarded(main))
