"""The two views teaching derives from a recorded seat and the cell's geometry.

A seat guided by hand and recorded by the robot gives the slot's pose, and with the slot's
place on the board (the board's drawing, ``board.slot_pose``) the board's. From them:

- the **detailed view**: the seat backed off along the insertion axis (EE -z) by the slot's
  depth and ``taught.approach_height``, the part's edge that far over the opening; the slot
  must be in the camera's image from there;
- the **global view**: the camera's optical axis on the board's centre, EE z down the board's
  normal, the whole board in the image with a margin, within the arm's reach (inverse
  kinematics within the joints' margins), the hand turned about the normal by whole steps
  from the seat's turn to where the view keeps the most room inside ``safety.workspace``
  wherever the board may have moved (``board.randomisation``): the visual servo takes the
  camera back to this view of the board, wherever the board is.

Pure functions of the cell and poses (base frame), on the robot's own camera model
(``camera:`` intrinsics and ``camera.mount``), never the simulator's.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from skills.cell import Cell
from skills.control import fr3
from skills.control.model import ArmModel
from skills.errors import SkillsError
from skills.transforms import inverse, make_transform, pose_matrix

VIEW_MARGIN = 0.1  # the board's corners this share of the image's size inside its edges
NEAREST_VIEW = 0.2  # [m] the camera no nearer the board's centre than this, along its axis
FARTHEST_VIEW = 1.5  # [m] nor farther
VIEW_STEP = 0.005  # [m] the distances tried in between
YAW_STEP = 15.0  # [deg] the global view's turns about the board's normal tried
YAW_RANGE = 45.0  # [deg] at most this far from the seat's turn (the wrist's turn between views)
# [rad] each joint this much further inside its range than safety.joint_margin at the global
# view: room for the visual servo to follow a board that has moved
VIEW_JOINT_ROOM = 0.2
ROOM_ATOL = 0.001  # [m] a turn with no more room than this over a smaller one does not win
FLIP = np.diag([1.0, -1.0, -1.0])  # EE z down a frame's -z: 180 deg about its x


class DerivedViews(NamedTuple):
    """The views derived from a seat (EE poses and the board, base frame)."""

    board: np.ndarray  # 4x4 board pose
    detailed: np.ndarray  # 4x4 EE pose of the detailed view
    global_: np.ndarray  # 4x4 EE pose of the global view


def board_from_seat(cell: Cell, T_seat: np.ndarray) -> np.ndarray:
    """Return the board pose [base frame] that puts the cell's seat at ``T_seat``."""
    return T_seat @ inverse(cell.seated_in_board())


def detailed_view(cell: Cell, T_seat: np.ndarray) -> np.ndarray:
    """Return the detailed view: the seat backed off along EE -z by the slot's depth and the
    approach height (the edge ``taught.approach_height`` over the opening)."""
    back = cell.slot.depth + cell.taught.approach_height
    return T_seat @ pose_matrix((0.0, 0.0, -back))


def project(cell: Cell, T_ee: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the pixels (n, 2) [px] and depths (n,) [m] of base-frame ``points`` (n, 3) in the
    camera's image with the EE at ``T_ee``."""
    T_cam = T_ee @ cell.camera.mount.matrix()
    local = (inverse(T_cam) @ np.c_[points, np.ones(len(points))].T)[:3]
    uv = (cell.camera.matrix() @ local)[:2] / local[2]
    return uv.T, local[2]


def inside_image(cell: Cell, uv: np.ndarray, depth: np.ndarray, margin: float = 0.0) -> bool:
    """Return whether every pixel is in front of the camera and inside the image, ``margin``
    (a share of the image's size) from its edges."""
    w, h = cell.camera.width, cell.camera.height
    u, v = uv[:, 0], uv[:, 1]
    inside = (
        (u >= margin * w) & (u <= (1 - margin) * w) & (v >= margin * h) & (v <= (1 - margin) * h)
    )
    return bool(np.all(depth > 0) and np.all(inside))


def slot_corners(cell: Cell, T_board: np.ndarray) -> np.ndarray:
    """Return the slot opening's centre and its four corners (5, 3), base frame."""
    half_length = (cell.part.width + cell.slot.end_clearance) / 2
    half_width = (cell.part.thickness + cell.slot.clearance) / 2
    slot = T_board @ cell.slot_in_board()
    local = [
        (0, 0),
        *((x, y) for x in (-half_length, half_length) for y in (-half_width, half_width)),
    ]
    return np.array([(slot @ (x, y, 0.0, 1.0))[:3] for x, y in local])


def board_corners(cell: Cell, T_board: np.ndarray) -> np.ndarray:
    """Return the board's four top corners (4, 3), base frame."""
    sx, sy, _ = cell.board.size
    return np.array(
        [(T_board @ (x, y, 0.0, 1.0))[:3] for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2)]
    )


def slot_view_problem(cell: Cell, T_detailed: np.ndarray, T_board: np.ndarray) -> str:
    """Say why the slot is not in the camera's image from the detailed view ('' if it is)."""
    uv, depth = project(cell, T_detailed, slot_corners(cell, T_board))
    if not inside_image(cell, uv, depth):
        return (
            "the slot would not be in the camera's image from the detailed view (its opening "
            f"projects to u {np.round(uv[:, 0]).astype(int).tolist()}, v "
            f"{np.round(uv[:, 1]).astype(int).tolist()} px in a {cell.camera.width}x"
            f"{cell.camera.height} image): check camera.mount"
        )
    if depth[0] < cell.camera.depth_min:
        return (
            f"the slot would be {depth[0] * 1000:.0f} mm from the camera at the detailed view, "
            f"nearer than its depth_min ({cell.camera.depth_min * 1000:.0f} mm): raise "
            "taught.approach_height"
        )
    return ""


def view_on_board(cell: Cell, T_board: np.ndarray, yaw_deg: float, distance: float) -> np.ndarray:
    """Return the EE pose whose camera axis meets the board's centre ``distance`` [m] away,
    EE z down the board's normal, the hand turned ``yaw_deg`` about it (board frame)."""
    R = T_board[:3, :3] @ pose_matrix((0, 0, 0), (0, 0, yaw_deg))[:3, :3] @ FLIP
    mount = cell.camera.mount.matrix()
    axis = R @ mount[:3, 2]
    return make_transform(R, T_board[:3, 3] - distance * axis - R @ mount[:3, 3])


def nearest_whole_board(cell: Cell, T_board: np.ndarray, yaw_deg: float) -> np.ndarray | None:
    """Return the nearest view at ``yaw_deg`` with the whole board in the image and
    ``VIEW_MARGIN`` to spare, or None if none up to ``FARTHEST_VIEW``."""
    corners = board_corners(cell, T_board)
    for distance in np.arange(NEAREST_VIEW, FARTHEST_VIEW, VIEW_STEP):
        T = view_on_board(cell, T_board, yaw_deg, distance)
        if inside_image(cell, *project(cell, T, corners), VIEW_MARGIN):
            return T
    return None


def seat_yaw(T_board: np.ndarray, T_seat: np.ndarray) -> float:
    """Return how the hand is turned at the seat about the board's normal [deg], board frame
    (0: EE x along the board's x)."""
    x = T_board[:3, :3].T @ T_seat[:3, 0]
    return float(np.degrees(np.arctan2(x[1], x[0])))


def room_on_moved_boards(cell: Cell, T_board: np.ndarray, T_view: np.ndarray) -> float:
    """Return how far inside ``safety.workspace`` [m] the view stays (negative: outside) with
    the board moved to each corner of ``board.randomisation`` (x, y and turn at their ends):
    where the visual servo takes the arm for a board that has moved."""
    r, box = cell.board.randomisation, cell.safety.workspace
    local = inverse(T_board) @ T_view
    room = np.inf
    for dx in (-r.xy, r.xy):
        for dy in (-r.xy, r.xy):
            for yaw in (-r.yaw_deg, r.yaw_deg):
                moved = pose_matrix((dx, dy, 0.0)) @ T_board @ pose_matrix((0, 0, 0), (0, 0, yaw))
                p = (moved @ local)[:3, 3]
                room = min(room, float(np.min(np.r_[p - box.low, np.asarray(box.high) - p])))
    return room


def global_view(
    cell: Cell, T_board: np.ndarray, T_seat: np.ndarray, arm: ArmModel | None = None
) -> np.ndarray:
    """Return the global view for a board at ``T_board`` and a seat at ``T_seat``.

    Of the views that show the whole board and that the arm reaches, the hand turned from its
    turn at the seat by whole ``YAW_STEP`` steps up to ``YAW_RANGE`` either way, the one with
    the most room on moved boards (:func:`room_on_moved_boards`); the smaller turn of two as
    good.

    Args:
        arm: the arm's model (:class:`skills.control.model.ArmModel`) for the inverse
            kinematics; default the FR3's.

    Raises:
        SkillsError: no view within reach shows the whole board (the message says why).
    """
    arm = arm if arm is not None else ArmModel()
    yaw0 = seat_yaw(T_board, T_seat)
    steps = int(YAW_RANGE // YAW_STEP)
    turns = [0.0] + [sign * k * YAW_STEP for k in range(1, steps + 1) for sign in (1, -1)]
    best, best_room, reasons = None, -np.inf, []
    for turn in turns:  # smallest turns first: a later one must have more room to win
        T = nearest_whole_board(cell, T_board, yaw0 + turn)
        problem = (
            "the board does not fit the image"
            if T is None
            else reach_problem(cell, T, arm, VIEW_JOINT_ROOM)
        )
        if problem:
            reasons.append(f"{yaw0 + turn:.0f} deg: {problem}")
            continue
        room = room_on_moved_boards(cell, T_board, T)
        if room > best_room + ROOM_ATOL:
            best, best_room = T, room
    if best is None:
        raise SkillsError(
            "no global view shows the whole board within the arm's reach ("
            + "; ".join(reasons[:3])
            + "): guide the arm to a view yourself"
        )
    return best


def reach_problem(cell: Cell, T: np.ndarray, arm: ArmModel, room: float = 0.0) -> str:
    """Say why the arm cannot hold the tool point at ``T`` ('' if it can): outside the
    workspace, or no joint angles ``room`` [rad] inside ``safety.joint_margin``."""
    box = cell.safety.workspace
    p = T[:3, 3]
    if np.any(p < box.low) or np.any(p > box.high):
        return f"the tool point at {np.round(p, 3).tolist()} m is outside safety.workspace"
    try:
        q = arm.inverse_kinematics(T, np.array(cell.home_q))
    except ValueError:
        return "out of the arm's reach"
    left = np.minimum(q - fr3.JOINT_RANGES[0], fr3.JOINT_RANGES[1] - q)
    worst = int(np.argmin(left))
    if left[worst] < cell.safety.joint_margin + room:
        return f"joint {worst + 1} within {left[worst]:.2f} rad of the end of its range"
    return ""


def derive_views(cell: Cell, T_seat: np.ndarray, arm: ArmModel | None = None) -> DerivedViews:
    """Return the board pose and both views derived from a recorded seat.

    Raises:
        SkillsError: the slot is not in view from the detailed view, the arm cannot reach it,
            or no global view is within reach.
    """
    arm = arm if arm is not None else ArmModel()
    board = board_from_seat(cell, T_seat)
    detailed = detailed_view(cell, T_seat)
    problem = slot_view_problem(cell, detailed, board)
    reach = reach_problem(cell, detailed, arm)
    if problem or reach:
        raise SkillsError(problem or f"the detailed view derived from the seat: {reach}")
    return DerivedViews(board, detailed, global_view(cell, board, T_seat, arm))
