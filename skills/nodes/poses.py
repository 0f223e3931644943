"""Named taught poses in the base frame: measured at teach time if teach data is given, else the
cell's nominal poses on the board's nominal pose."""

from __future__ import annotations

import enum
from typing import NamedTuple

import numpy as np
from py_trees.ports import PortInformation

from skills.cell import Cell, nominal_board, taught_view
from skills.teach_data import TeachData

POSE_NAMES = ("global_view", "detailed_view", "seated")
PoseName = enum.Enum("PoseName", {name: name for name in POSE_NAMES})
PoseName.__doc__ = "A taught pose a tree may name."


class TaughtPoses(NamedTuple):
    """The three poses before there is teach data (teaching by guiding derives them from the
    recorded seat), in the base frame; a tree given them as its ``teach`` goes there."""

    T_global: np.ndarray
    T_detailed: np.ndarray
    T_seated: np.ndarray


def taught_pose(name: str, cell: Cell, teach: TeachData | TaughtPoses | None) -> np.ndarray:
    """Return the 4x4 EE pose called ``name`` (one of :data:`POSE_NAMES`) in the base frame.

    Raises:
        ValueError: an unknown name (the message lists the valid ones).
        ConfigError: no teach data, and the cell does not give the view or the board's pose
            (the message says how to teach them).
    """
    if name not in POSE_NAMES:
        raise ValueError(f"unknown pose '{name}'; valid: {', '.join(POSE_NAMES)}")
    if teach is not None:
        return {
            "global_view": teach.T_global,
            "detailed_view": teach.T_detailed,
            "seated": teach.T_seated,
        }[name].copy()
    local = cell.seated_in_board() if name == "seated" else taught_view(cell, name).matrix()
    return nominal_board(cell) @ local


def inserted_depth(cell: Cell, T_seated: np.ndarray, pose_ee_in_base: np.ndarray) -> float:
    """Return the inserted depth the robot believes [m]: the slot's depth less the way left
    along the insertion axis (EE z) to the seated pose it estimates."""
    remaining = -(np.linalg.inv(T_seated) @ pose_ee_in_base)[2, 3]
    return float(cell.slot.depth - remaining)


# [m] the robot's estimate of inserted depth is this close to the true depth: the pick height
# repeats to +-0.1 mm, and over 110 study trials of both cells the estimate was within 0.11 mm.
DEPTH_ERROR = 0.00015
# [m] a depth this far past the slot's floor is a part beside the slot, not in it
FLOOR_MARGIN = 0.001


# [m] a seated part's tool point lies this close to the seated pose the robot estimates, across
# the insertion axis: the grasp error, the vision error and the slot's play add up to about 1 mm.
LATERAL_TOLERANCE = 0.0015


def seated_depth(cell: Cell, depth: float) -> bool:
    """Return whether an estimated depth [m] is a seated part: past the success depth by more
    than the estimate's error (a part stopped short is never called seated; a seated one sits
    at the floor, 0.4-1 mm deeper), and not past the slot's floor (further down means the part
    went beside the slot, onto the board)."""
    slot = cell.slot
    return slot.success_depth + DEPTH_ERROR <= depth <= slot.depth + FLOOR_MARGIN


def seated_pose(
    cell: Cell, T_seated: np.ndarray, pose_ee_in_base: np.ndarray, lateral: float | None = None
) -> bool:
    """Return whether the tool point is where a seated part puts it: at the seated depth, and
    across the axis no further from the estimated seated pose than ``lateral`` (default
    LATERAL_TOLERANCE): a part stopped beside an inclined slot can reach the seated depth too."""
    off = (np.linalg.inv(T_seated) @ pose_ee_in_base)[:2, 3]
    depth = inserted_depth(cell, T_seated, pose_ee_in_base)
    limit = LATERAL_TOLERANCE if lateral is None else lateral
    return seated_depth(cell, depth) and bool(np.all(np.abs(off) <= limit))


def estimated_seat(node) -> np.ndarray:
    """Return the seated pose a node should aim at: the taught one, moved by the board
    correction of PBVSRoughLocate when the node's ``correction`` port is wired."""
    return node.get_input("correction", default=np.eye(4)) @ node.teach.T_seated


def descent_travel(cell: Cell) -> float:
    """Return how far a push from the detailed view may go [m]: to the opening, the slot's
    depth, and a 3 mm margin (a push that travels all of it went beside the slot)."""
    return cell.taught.approach_height + push_in_travel(cell)


def push_in_travel(cell: Cell) -> float:
    """Return how far a push from the opening may go [m]: the slot's depth and 3 mm."""
    return cell.slot.depth + 0.003


def correction_port() -> PortInformation:
    """The input port of a node that takes PBVSRoughLocate's board correction."""
    return PortInformation(
        np.ndarray, required=False, description="board correction from PBVSRoughLocate"
    )


def seated_outputs() -> dict[str, PortInformation]:
    """The output ports of a node that judges whether the part is seated."""
    return {
        "inserted": PortInformation(bool, description="the robot judges the part seated"),
        "depth": PortInformation(float, description="the robot's estimate of inserted depth [m]"),
    }


def judge_press(node, T_seated: np.ndarray, lateral: float | None = None) -> tuple[bool, float]:
    """After a push: seated if it stopped on force at the seated pose (``lateral``: as in
    :func:`seated_pose`); write the outputs and return (seated, depth)."""
    pose = node.robot.state().pose_ee_in_base
    depth = inserted_depth(node.cell, T_seated, pose)
    pushed = node.robot.motion().reason == "force"
    seated = pushed and seated_pose(node.cell, T_seated, pose, lateral)
    node._set_output("inserted", seated)
    node._set_output("depth", depth)
    return seated, depth
