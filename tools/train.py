"""Train the residual Q-learning policy of a cell on the simulated cell; write the policy file
next to the cell and a PNG of the learning curve. An interrupted run resumes from its
checkpoint (run the same command again)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a clone, uninstalled

from skills.apps.cli import guarded  # noqa: E402
from skills.apps.commands.train import main  # noqa: E402

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(guarded(main))
