"""Teach a part: capture the global and detailed RGB-D views at the taught poses, compute
g_x_d, and save the teach data next to the cell (with a picture of the features).

On the simulated cell by default; ``--robot franka --host ADDRESS`` teaches on a Franka with
its wrist camera (``--camera realsense``, or ``scene`` on franky-sim). ``--guide`` teaches by
guiding: the part guided into its slot by hand, the seat recorded by the robot."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a clone, uninstalled

from skills.apps.cli import guarded  # noqa: E402
from skills.apps.commands.teach import main  # noqa: E402

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(guarded(main))
