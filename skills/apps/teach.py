"""Teaching: run the teach tree on the MuJoCo cell or on a Franka, and save what it captured
(teaching by guiding, the seat recorded by the robot, is :mod:`skills.apps.guided_teach`)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import py_trees

from skills.apps.hardware import franka_with_camera
from skills.apps.runner import run_tree
from skills.cell import Cell, require_simulation
from skills.errors import SkillsError
from skills.nodes import MoveToPose, TeachCapture
from skills.nodes.poses import POSE_NAMES, taught_pose
from skills.robot.mujoco import taught_robot
from skills.teach_data import TeachData, now, save_teach
from skills.vision.features import detect


def teach_in_simulation(cell: Cell, seed: int, folder: Path, force: bool) -> tuple[Path, str]:
    """Teach ``cell`` on simulated robot number ``seed`` (board at its nominal pose).

    Returns (folder, summary).

    The seated pose is the cell's nominal one; teaching by guiding
    (:mod:`skills.apps.guided_teach`) records it from the robot's state instead.

    Raises:
        ConfigError: the cell lacks what this teach uses (:func:`check_teach_cell`).
        SkillsError: a view could not be captured (the reason says why).
    """
    check_teach_cell(cell, on_robot=False)
    check_cell_clearance(cell)
    with taught_robot(cell, seed) as robot:
        frames, sim_s = _capture_views(robot, cell)
    return save_taught(cell, frames, "mujoco", seed, folder, force, f"{sim_s:.1f} s simulated")


def teach_on_franka(
    cell: Cell, host: str, camera: str, folder: Path, force: bool
) -> tuple[Path, str]:
    """Teach ``cell`` on the Franka at ``host`` with its wrist ``camera`` (``realsense``, or
    ``scene`` for franky-sim: :func:`skills.apps.hardware.open_camera`).

    The board must be at the cell's ``board.pose``; the seated pose is the cell's nominal one
    (the slot's pose on the board, from the cell file).

    Raises:
        ConfigError: the cell lacks what this teach uses (:func:`check_teach_cell`).
        SkillsError: no robot or camera, or a view could not be captured.
    """
    if camera == "none":
        raise SkillsError("teaching needs a camera: --camera realsense (or scene on franky-sim)")
    check_teach_cell(cell, on_robot=True)
    check_cell_clearance(cell)
    with franka_with_camera(cell, host, camera) as robot:
        frames, robot_s = _capture_views(robot, cell)
    made_on = f"franka {host}, camera {camera}"
    return save_taught(cell, frames, made_on, 0, folder, force, f"{robot_s:.1f} s on the arm")


def check_teach_cell(cell: Cell, on_robot: bool) -> None:
    """Check, before a robot is opened, that ``cell`` gives what this teach uses: the poses
    the teach tree goes to and records (the cell's, as there is no teach data yet) and, in
    simulation (``on_robot`` False), the simulated board. The clearance check, which builds
    the scene, runs in the teach itself (:func:`check_cell_clearance`).

    Raises:
        ConfigError: naming the missing key and how to teach it.
    """
    if not on_robot:
        require_simulation(cell)
    for name in POSE_NAMES:
        taught_pose(name, cell, None)


def check_cell_clearance(cell: Cell, detailed_in_board: np.ndarray | None = None) -> None:
    """Where the cell's scene can be built (it gives the simulated board), check that the hand
    clears the board on the way to the seat from the detailed view (board frame; default the
    cell's) (:func:`skills.sim.clearance.check_clearance`).

    Raises:
        ConfigError: naming the body, what it meets, the pose and the distance.
    """
    if cell.board.pose is not None and cell.board.texture is not None:
        from skills.sim.clearance import check_clearance  # MuJoCo: built once, here

        check_clearance(cell, detailed_in_board)


def _capture_views(robot, cell: Cell) -> tuple[dict, float]:
    py_trees.blackboard.Blackboard.clear()
    result = run_tree(teach_tree(), robot, {"cell": cell})
    if result.status != "SUCCESS":
        raise SkillsError(f"teaching failed: {result.message}")
    frames = {v: py_trees.blackboard.Blackboard.get(f"/teach/{v}") for v in ("global", "detailed")}
    return frames, result.sim_s


def save_taught(
    cell: Cell,
    frames: dict,
    made_on: str,
    seed: int,
    folder: Path,
    force: bool,
    took: str,
    T_seated: np.ndarray | None = None,
) -> tuple[Path, str]:
    """Write the teach data of two captured frames (``frames``: global, detailed) and the
    seat (``T_seated``, base frame; default the cell's nominal one); return (folder, summary).

    Raises:
        ConfigError: the folder exists and ``force`` is false.
    """
    seat = T_seated if T_seated is not None else taught_pose("seated", cell, None)
    data = TeachData(cell.name, frames["global"], frames["detailed"], seat, made_on, now(), seed)
    saved = save_teach(data, folder, features_picture(data), force)
    t = data.g_x_d[:3, 3] * 1000
    summary = (
        f"taught {cell.name}: global view at {np.round(data.T_global[:3, 3], 4)} m, detailed "
        f"view at {np.round(data.T_detailed[:3, 3], 4)} m; g_x_d moves "
        f"({t[0]:.1f}, {t[1]:.1f}, {t[2]:.1f}) mm; {took}"
    )
    return saved, summary


def features_picture(data: TeachData) -> bytes:
    """Return a PNG of both taught images with the ORB features the skill will match."""
    panels = []
    for name, frame in (("global", data.global_frame), ("detailed", data.detailed_frame)):
        image = np.ascontiguousarray(frame.rgb.copy())
        mask = data.tool_mask
        image[mask] = (0.5 * image[mask] + [90, 0, 90]).astype(np.uint8)
        points = detect(frame.rgb).points
        for u, v in np.rint(points).astype(int):
            cv2.circle(image, (int(u), int(v)), 3, (255, 210, 0), 1, cv2.LINE_AA)
        text = f"{name}: {len(points)} features (purple, no depth: ignored)"
        cv2.putText(image, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        panels.append(image)
    ok, png = cv2.imencode(".png", np.concatenate(panels, axis=1)[..., ::-1])
    if not ok:
        raise RuntimeError("could not encode the features picture")
    return png.tobytes()


def teach_tree(views: tuple[str, ...] = ("global", "detailed")):
    """Return the tree that captures the views in order, ``global`` and ``detailed`` (at the
    poses of the ``teach`` it is set up with, or the cell's nominal ones), each on the robot's
    own measurement."""
    nodes = []
    for view in views:
        pose = f"{view}_view"
        move = MoveToPose(name=f"go to the {view} view")
        move.setup_ports({"pose": f"/__const_{pose}"})
        capture = TeachCapture(name=f"capture the {view} view")
        capture.setup_ports({"view": f"/__const_{view}", "frame": f"/teach/{view}"})
        nodes += [move, capture]
    root = py_trees.composites.Sequence(name="teach", memory=True)
    root.add_children(nodes)
    return root
