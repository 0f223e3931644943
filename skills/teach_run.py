"""Teaching: run the teach tree on the MuJoCo cell or on a Franka, and save what it captured."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import py_trees

from skills.cell import Cell
from skills.errors import SkillsError
from skills.nodes.poses import taught_pose
from skills.robot.mujoco import MujocoRobot
from skills.runner import run_tree
from skills.sim import uncertainty
from skills.teach import TeachData, features_picture, now, save_teach, teach_tree


def teach_in_simulation(cell: Cell, seed: int, folder: Path, force: bool) -> tuple[Path, str]:
    """Teach ``cell`` on simulated robot number ``seed`` (board at its nominal pose).

    Returns (folder, summary).

    The seated pose is the cell's nominal one: in simulation nobody guides the arm into the
    slot, while on a real robot the integrator does and the robot records it.

    Raises:
        SkillsError: a view could not be captured (the reason says why).
    """
    hidden = uncertainty.robot(cell, seed)
    with MujocoRobot(cell, np.random.default_rng(seed), hidden=hidden) as robot:
        frames, sim_s = _capture_views(robot, cell)
    return _save(cell, frames, "mujoco", seed, folder, force, f"{sim_s:.1f} s simulated")


def teach_on_franka(
    cell: Cell, host: str, camera: str, folder: Path, force: bool
) -> tuple[Path, str]:
    """Teach ``cell`` on the Franka at ``host`` with its wrist ``camera`` (``realsense``, or
    ``scene`` for franky-sim: :func:`skills.hardware.open_camera`).

    The board must be at the cell's ``board.pose``; the seated pose is the cell's nominal one
    (the slot's pose on the board, from the cell file).

    Raises:
        SkillsError: no robot or camera, or a view could not be captured.
    """
    from skills.hardware import franka_with_camera

    if camera == "none":
        raise SkillsError("teaching needs a camera: --camera realsense (or scene on franky-sim)")
    with franka_with_camera(cell, host, camera) as robot:
        frames, robot_s = _capture_views(robot, cell)
    made_on = f"franka {host}, camera {camera}"
    return _save(cell, frames, made_on, 0, folder, force, f"{robot_s:.1f} s on the arm")


def _capture_views(robot, cell: Cell) -> tuple[dict, float]:
    py_trees.blackboard.Blackboard.clear()
    result = run_tree(teach_tree(), robot, {"cell": cell})
    if result.status != "SUCCESS":
        raise SkillsError(f"teaching failed: {result.message}")
    frames = {v: py_trees.blackboard.Blackboard.get(f"/teach/{v}") for v in ("global", "detailed")}
    return frames, result.sim_s


def _save(cell, frames, made_on, seed, folder, force, took) -> tuple[Path, str]:
    data = TeachData(
        cell.name,
        frames["global"],
        frames["detailed"],
        taught_pose("seated", cell, None),
        made_on,
        now(),
        seed,
    )
    saved = save_teach(data, folder, features_picture(data), force)
    t = data.g_x_d[:3, 3] * 1000
    summary = (
        f"taught {cell.name}: global view at {np.round(data.T_global[:3, 3], 4)} m, detailed "
        f"view at {np.round(data.T_detailed[:3, 3], 4)} m; g_x_d moves "
        f"({t[0]:.1f}, {t[1]:.1f}, {t[2]:.1f}) mm; {took}"
    )
    return saved, summary
