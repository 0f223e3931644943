"""The robot demo: above the slot, an aligned descent, a push to seat the part; prints the depth.

It exercises the whole stack below the skill tree (cell, scene, controller, wrench estimate,
press) on the MuJoCo cell. The pre-insert pose comes from the cell's taught detailed view, so
the part lands with the arm's real (mm-level) error; the press then pushes it home or shows
that it jammed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import mujoco
import numpy as np

from skills.apps.runner import TREE_PERIOD
from skills.cell import Cell, nominal_board, require_simulation, taught_view
from skills.robot.interface import MotionStatus, Robot
from skills.transforms import rotvec

APPROACH_SPEED = 0.02  # [m/s] near contact (faster swings the part sideways)
SEAT_TOLERANCE = 0.0005  # [m] robot-side check: travel within this of the seated pose


@dataclass(frozen=True)
class DemoResult:
    """What the demo measured: the robot's view and the simulator's truth side by side."""

    seated_by_robot: bool
    inserted_depth_mm: float  # truth
    seated_truth: bool
    press_reason: str
    max_contact_force_n: float
    sim_s: float
    wall_s: float


def _run(robot: Robot, limit: float = 30.0) -> None:
    start = robot.state().time
    while robot.motion().status is MotionStatus.RUNNING:
        if robot.state().time - start > limit:
            robot.hold()
            raise TimeoutError("motion did not finish")
        robot.advance(TREE_PERIOD)


def _servo_to(
    robot: Robot, goal: np.ndarray, tolerance: float = 0.00005, rounds: int = 6
) -> tuple[float, np.ndarray]:
    """Move until the *measured* tool point is at ``goal`` (an outer loop on the arm's own pose).

    The impedance controller leaves a steady error (joint friction, gravity-model error); the
    measured pose is accurate, so shifting the command by the residual removes it. Returns the
    residual [m] and the command that holds the tool point at ``goal``.
    """
    command = goal.copy()
    residual = np.inf
    for _ in range(rounds):
        robot.move_to(command, speed=APPROACH_SPEED)
        _run(robot)
        robot.advance(0.2)
        measured = robot.state().pose_ee_in_base
        error = goal[:3, 3] - measured[:3, 3]
        turn = goal[:3, :3] @ measured[:3, :3].T
        # Residual at the part's far edge: position plus the tilt over the part's length.
        residual = float(
            np.linalg.norm(error) + np.linalg.norm(rotvec(turn)) * robot.cell.part.height
        )
        if residual < tolerance:
            break
        command[:3, 3] += error
        command[:3, :3] = turn @ command[:3, :3]
    return residual, command


def check_demo_cell(cell: Cell) -> None:
    """Check that ``cell`` gives what the demo uses: a simulated board and the taught detailed
    view (the demo has no teach data).

    Raises:
        ConfigError: naming the missing key (:func:`require_simulation`, :func:`taught_view`).
    """
    require_simulation(cell)
    taught_view(cell, "detailed_view")


def run_robot_demo(cell: Cell, robot, log=print) -> DemoResult:
    """Move above the slot, descend aligned, press the part in; return what happened.

    Args:
        cell: the cell.
        robot: a :class:`skills.robot.mujoco.MujocoRobot` of that cell (its truth is read only
            for the report).
        log: where progress lines go.

    Raises:
        ConfigError: the cell lacks what the demo uses (:func:`check_demo_cell`).
    """
    wall = time.perf_counter()
    check_demo_cell(cell)
    B = nominal_board(cell)
    above = B @ cell.slot_in_board() @ cell.ee_in_slot(0.03)
    pre = B @ taught_view(cell, "detailed_view").matrix()
    seated = B @ cell.seated_in_board()
    log(f"moving above the slot ({cell.slot_in_board()[:3, 3]} m on the board)")
    robot.move_to(above)
    _run(robot)
    log(f"descending to {cell.taught.approach_height * 1000:.1f} mm above the opening")
    robot.move_to(pre)
    _run(robot)
    close = B @ cell.slot_in_board() @ cell.ee_in_slot(0.0005)
    residual, command = _servo_to(robot, close)
    log(f"0.5 mm above the opening, measured pose within {residual * 1e6:.0f} um of the target")
    depth_to_seat = float(seated[:3, 2] @ (seated[:3, 3] - robot.state().pose_ee_in_base[:3, 3]))
    log(f"descending aligned at {APPROACH_SPEED * 1000:.0f} mm/s")
    # Absolute goal from the corrected command: an increment from the measured pose would
    # bring the controller's steady error back.
    down = command.copy()
    down[:3, 3] += command[:3, 2] * (depth_to_seat + 0.001)
    robot.move_to(down, speed=APPROACH_SPEED)
    _run(robot)
    press = cell.press
    log(
        f"pressing with {press.force:.0f} N (stops at force, {press.max_travel * 1000:.0f} mm or "
        f"{press.duration:.1f} s)"
    )
    robot.press(press.force, press.max_travel, press.duration)
    _run(robot)
    result = robot.motion()
    robot.advance(0.2)
    pose = robot.state().pose_ee_in_base
    remaining = float(seated[:3, 2] @ (seated[:3, 3] - pose[:3, 3]))
    truth = robot.truth()
    return DemoResult(
        seated_by_robot=abs(remaining) < SEAT_TOLERANCE + cell.slot.depth - cell.slot.success_depth,
        inserted_depth_mm=truth.inserted_depth * 1000,
        seated_truth=truth.seated(cell),
        press_reason=result.reason,
        max_contact_force_n=truth.max_contact_force,
        sim_s=robot.state().time,
        wall_s=time.perf_counter() - wall,
    )


def save_picture(robot, path: Path) -> Path:
    """Render the cell from outside to a PNG (for docs and run folders)."""
    renderer = mujoco.Renderer(robot.model, 720, 960)
    cam = mujoco.MjvCamera()
    board = nominal_board(robot.cell)
    cam.lookat = board[:3, 3] + np.array([-0.1, 0.0, 0.12])
    cam.distance, cam.azimuth, cam.elevation = 1.1, 215.0, -28.0
    renderer.update_scene(robot.data, cam)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR))
    renderer.close()
    return path
