"""Run the paper's studies on the simulated cell: ``--study ablation`` (Table I) or
``--study comparison`` (Table II); a markdown table beside the paper's figures, a CSV of every
trial, a bar chart, and with ``--json`` one JSON object as the last line."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a clone, uninstalled

from skills.apps.cli import guarded  # noqa: E402
from skills.apps.commands.evaluate import main  # noqa: E402

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(guarded(main))
