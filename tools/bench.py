"""Benchmarks (not tests). ``robot``: the simulated arm's 1 kHz loop and camera. ``vision``:
the time of a PBVS locate (ORB, matching, RANSAC) on rendered frames. ``franka``: the Franka
backend's torque loop against a robot or franky-sim at ``--host`` (rate, compute per tick,
late ticks, hold drift). ``soak``: many insertions in one process (memory growth, success, the
same seed first and last)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a clone, uninstalled

from skills.apps.cli import guarded  # noqa: E402
from skills.apps.commands.bench import main  # noqa: E402

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(guarded(main))
