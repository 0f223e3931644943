"""The start of one trial on the simulated cell, drawn the same way by every tool.

A run (``tools/run.py``), a study trial and a training episode start alike: the board where
the trial puts it, the arm where the trial starts, the robot's sensor noise and the part's
pick, all from the trial's own generator in one order (:func:`start_trial`). So a seed draws
the same whichever tool runs it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from skills.cell import Cell, require_simulation
from skills.robot.mujoco import MujocoRobot
from skills.transforms import pose_matrix

NOT_MOVED = (0.0, 0.0, 0.0)


class TrialStart(NamedTuple):
    """Where a trial started (drawn, hidden from the skill)."""

    board_offset: tuple[float, float, float]  # dx [m], dy [m], yaw [deg] off the taught pose
    start_offset: tuple[float, float]  # [m] the arm off its start view, EE x and y (0 at home)


def draw_board_pose(cell: Cell, rng: np.random.Generator) -> tuple[np.ndarray, tuple]:
    """Return a board pose within the cell's randomisation, and its (dx, dy, yaw_deg).

    Raises:
        ConfigError: the cell gives no ``board.pose`` (:func:`require_simulation`).
    """
    require_simulation(cell)
    r = cell.board.randomisation
    dx, dy = rng.uniform(-r.xy, r.xy, 2)
    yaw = rng.uniform(-r.yaw_deg, r.yaw_deg)
    nominal = cell.board.pose.matrix()
    T = pose_matrix((dx, dy, 0.0)) @ nominal @ pose_matrix((0, 0, 0), (0, 0, yaw))
    return T, (float(dx), float(dy), float(yaw))


def initial_offset(cell: Cell, rng: np.random.Generator) -> np.ndarray:
    """Return an (x, y) EE error with |e| in the cell's range on each axis, random signs [m]."""
    lo, hi = cell.rl.initial_error
    return rng.uniform(lo, hi, 2) * rng.choice([-1.0, 1.0], 2)


def start_trial(
    robot: MujocoRobot,
    cell: Cell,
    rng: np.random.Generator,
    moved: bool,
    view: np.ndarray | None = None,
) -> TrialStart:
    """Reset ``robot`` for a new trial, drawing from ``rng`` in this order: the board pose
    (if ``moved``), the arm's offset from ``view`` (if given), then the robot's sensor noise
    from here on and the part's pick.

    Args:
        robot: the simulated robot (its hidden errors stay: the same robot, a new trial).
        cell: the cell (its board randomisation, initial error range and home pose).
        rng: the trial's generator.
        moved: draw the board pose within the cell's randomisation; else the taught pose.
        view: start at rest at this EE pose moved by an initial error (the paper's training
            and ablation start: the detailed view); None starts at the cell's home pose.

    Raises:
        ConfigError: the cell lacks what the simulator needs (:func:`require_simulation`).
    """
    require_simulation(cell)
    board, board_offset = (
        draw_board_pose(cell, rng) if moved else (cell.board.pose.matrix(), NOT_MOVED)
    )
    offset = initial_offset(cell, rng) if view is not None else np.zeros(2)
    robot.set_board_pose(board)
    robot.reseed(rng)
    robot.new_pick(rng)
    if view is None:
        robot.reset(np.array(cell.home_q))
    else:
        robot.reset_to_pose(view @ pose_matrix((offset[0], offset[1], 0.0)))
    return TrialStart(board_offset, (float(offset[0]), float(offset[1])))
