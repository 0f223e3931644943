"""Teaching by guiding: the arm compliant, the part guided into its slot by hand, the seat
recorded from the robot's own state, the views derived from it, shown and confirmed.

    guide the part in, Enter -> record the seat -> press on it (a seated part stops at once)
    -> derive the views (skills.teach_views) -> capture them (detailed, then global)
    -> show features.png, ask: teach them / stop / guide to a better global view

On a Franka the integrator's hand guides (:class:`PersonHand`); in simulation a scripted hand
does (:class:`ScriptedHand`, :mod:`skills.sim.guide`), and only the scoring reads the
simulator. Nothing is written until the views are accepted. On any error, a timeout or Ctrl-C
the arm is left holding where it is, stiff (``Robot.hold`` ends guiding).
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import py_trees

from skills.apps.hardware import franka_with_camera
from skills.apps.prompts import Prompts
from skills.apps.runner import run_tree
from skills.apps.teach import check_cell_clearance, features_picture, save_taught, teach_tree
from skills.cell import Cell
from skills.errors import RobotError, SkillsError
from skills.nodes.poses import TaughtPoses, taught_pose
from skills.robot.interface import MotionStatus
from skills.teach_data import TeachData, now
from skills.teach_views import board_corners, derive_views, inside_image, project
from skills.transforms import inverse

WATCH = 0.02  # [s] of robot time between two looks at the arm while a person answers
SEAT_DEPTH_TOLERANCE = 1.0  # slot depths: a seat farther than this from the nominal one
# (along the insertion axis) is not in this board's slot
ACCEPT = ("", "y", "yes")
DECLINE = ("n", "no")


@dataclass(frozen=True)
class Guided:
    """What a guided teach recorded and captured (base frame)."""

    frames: dict  # "global", "detailed": RGBDFrame
    T_seat: np.ndarray  # the seat as the robot recorded it
    press_travel: float  # [m] how far the part moved under the check's press


@dataclass(frozen=True)
class GuidedResult:
    """A guided teach, saved."""

    folder: Path
    summary: str
    T_seat: np.ndarray
    T_global: np.ndarray
    T_detailed: np.ndarray
    press_travel: float  # [m]
    seat_error_mm: float | None  # the seat against the simulator's seated part (simulation)


class PersonHand:
    """The integrator's own hand, on a real arm: the arm waits, compliant, for Enter."""

    can_guide_views = True

    def guide_part(self, robot, prompts: Prompts, idle: Callable[[], None]) -> None:
        prompts.ask(
            "Guide the part into its slot by hand, hold it there and press Enter to record "
            "the seat (Ctrl-C stops, the arm holding)",
            idle,
        )

    def guide_view(self, robot, prompts: Prompts, idle: Callable[[], None]) -> None:
        prompts.ask(
            "Guide the arm to the global view you want (the whole board in the camera's view) "
            "and press Enter",
            idle,
        )

    def let_go(self) -> None:
        """Nothing to do: the person lets go."""


class ScriptedHand:
    """The simulated cell's stand-in for the integrator's hand (:mod:`skills.sim.guide`).

    Args:
        robot: the simulated robot.
        say: where its progress lines go.
        goal_height: passed to :class:`skills.sim.guide.ScriptedGuide` (a hand that stops
            elsewhere than on the slot's floor).
    """

    can_guide_views = False  # it knows the slot, not what makes a good view

    def __init__(self, robot, say: Callable[[str], None], goal_height: float | None = None):
        from skills.sim.guide import ScriptedGuide  # MuJoCo: only in simulation

        self.guide = ScriptedGuide(robot, say, goal_height)

    def guide_part(self, robot, prompts: Prompts, idle: Callable[[], None]) -> None:
        self.guide.run()
        prompts.ask("The simulated hand holds the part there: press Enter to record the seat")

    def let_go(self) -> None:
        self.guide.release()


def watcher(robot) -> Callable[[], None]:
    """Return what keeps the robot watched while a person answers: its time runs, and a
    fault or a stop (guided too fast) ends the wait."""
    seen = len(robot.stops())

    def idle() -> None:
        robot.advance(WATCH)
        stops = robot.stops()
        if len(stops) > seen:
            raise RobotError(stops[-1])

    return idle


def record_seat(robot, hand, prompts: Prompts, say: Callable[[str], None]) -> np.ndarray:
    """Make the arm compliant, let ``hand`` guide the part in, and return the seat the robot
    measures when Enter is pressed (4x4, base frame); the arm then holds there, stiff."""
    say(
        "the arm is compliant (no stiffness, damping only, gravity compensated): it follows "
        "the hand"
    )
    robot.set_guiding(True)
    try:
        hand.guide_part(robot, prompts, watcher(robot))
        return robot.state().pose_ee_in_base.copy()
    finally:
        robot.hold()  # stiff where the part is: the set-point is the measured pose
        hand.let_go()


def _wait(robot, limit: float):
    start = robot.state().time
    while robot.motion().status is MotionStatus.RUNNING and robot.state().time - start < limit:
        robot.advance(WATCH)
    if robot.motion().status is MotionStatus.RUNNING:
        robot.hold()
    return robot.motion()


def seat_depth_problem(cell: Cell, T_seat: np.ndarray) -> str:
    """Say why a recorded seat cannot be the slot on the cell's board ('' if it can): its depth
    along the insertion axis is farther from the nominal seat's (the board at ``board.pose``)
    than ``SEAT_DEPTH_TOLERANCE`` slot depths. A real cell's file gives no ``board.pose``
    (the seat is what places the board): then only the press judges the seat."""
    if cell.board.pose is None:
        return ""
    nominal = taught_pose("seated", cell, None)
    off = float(nominal[:3, 2] @ (T_seat[:3, 3] - nominal[:3, 3]))  # along EE z: deeper > 0
    limit = SEAT_DEPTH_TOLERANCE * cell.slot.depth
    if abs(off) <= limit:
        return ""
    where = "short of" if off < 0 else "past"
    return (
        f"the recorded seat is {abs(off) * 1000:.1f} mm {where} the slot's seat along the "
        f"insertion axis (the board at board.pose; at most {limit * 1000:.1f} mm, the slot's "
        "depth): the part is not in its slot; guide it fully in and record again"
    )


def check_seat(robot, cell: Cell, T_seat: np.ndarray, board_known: bool = True) -> float:
    """Press on the recorded seat along EE z with the cell's press force: a seated part stops
    on force within the slot's depth past its success depth (its edge is then on the floor).
    With ``board_known`` (the board lies at ``board.pose``: the simulated cell, franky-sim's
    rendered one) the seat's depth is checked against it too: on a real arm the file's
    ``board.pose``, if any, is the simulator's. Return the travel [m]; the arm is left holding.

    Raises:
        SkillsError: no resistance (the part is not in its slot), or the depth is not the
            slot's.
    """
    slot, force = cell.slot, cell.press.force
    limit = slot.depth - slot.success_depth
    robot.press(force, limit, cell.press.duration)
    result = _wait(robot, cell.press.duration + 1.0)
    robot.hold()
    if result.reason in ("travel", "timeout"):  # it gave way, or never pushed back firmly
        raise SkillsError(
            f"no resistance when pressed: the part moved {result.travel * 1000:.1f} mm under a "
            f"{force:.0f} N push along the insertion axis (a seated part stops within "
            f"{limit * 1000:.1f} mm): the part is not in its slot; guide it fully in and "
            "record again"
        )
    if result.reason != "force":
        raise SkillsError(f"the press on the recorded seat was stopped: {result.reason}")
    problem = seat_depth_problem(cell, T_seat) if board_known else ""
    if problem:
        raise SkillsError(problem)
    return result.travel


def capture(robot, cell: Cell, poses: TaughtPoses, views: tuple[str, ...]) -> dict:
    """Go to the views in order and capture them with the teach tree; return the frames.

    Raises:
        SkillsError: a view was not reached or captured (the reason says why).
    """
    py_trees.blackboard.Blackboard.clear()
    result = run_tree(teach_tree(views), robot, {"cell": cell, "teach": poses})
    if result.status != "SUCCESS":
        raise SkillsError(f"teaching failed: {result.message}")
    return {v: py_trees.blackboard.Blackboard.get(f"/teach/{v}") for v in views}


def board_in_view_note(cell: Cell, T_board: np.ndarray, T_global: np.ndarray) -> str:
    """A line for people if the whole board is not in the image at the global view."""
    if inside_image(cell, *project(cell, T_global, board_corners(cell, T_board))):
        return ""
    return "note: the whole board is not in the image from this global view"


def confirm_views(robot, cell, hand, prompts, say, frames, poses, board) -> dict:
    """Show what would be taught and ask; return the frames to teach (a view guided to by
    hand replaces the derived global view).

    Raises:
        SkillsError: the views were declined, or nobody answered.
    """
    preview = None if prompts.accept else Path(tempfile.mkdtemp(prefix="skills-teach-"))
    guide = ", g: guide the arm to a better global view" if hand.can_guide_views else ""
    try:
        while True:
            picture = ""
            if preview is not None:
                data = TeachData(
                    cell.name, frames["global"], frames["detailed"], poses.T_seated, "", now()
                )
                (preview / "features.png").write_bytes(features_picture(data))
                picture = f" (what they show: {preview / 'features.png'})"
            note = board_in_view_note(cell, board, frames["global"].pose_ee_in_base)
            if note:
                say(note)
            answer = prompts.ask(
                f"Teach these views{picture}? Enter or y: teach them, n: stop{guide}",
                watcher(robot),
            )
            if answer in ACCEPT:
                return frames
            if answer in DECLINE:
                raise SkillsError("nothing taught: the views were declined; the arm holds there")
            if answer == "g" and hand.can_guide_views:
                frames = {**frames, **_guided_global_view(robot, cell, hand, prompts, poses)}
                continue
            say(f"answer y or n{' or g' if guide else ''}, not {answer!r}")
    finally:
        if preview is not None:
            shutil.rmtree(preview, ignore_errors=True)


def _guided_global_view(robot, cell, hand, prompts, poses: TaughtPoses) -> dict:
    """Let the person guide the arm to a global view of their own; capture it there."""
    robot.set_guiding(True)
    try:
        hand.guide_view(robot, prompts, watcher(robot))
    finally:
        robot.hold()
    here = poses._replace(T_global=robot.state().pose_ee_in_base.copy())
    return capture(robot, cell, here, ("global",))


def teach_by_guiding(
    robot,
    cell: Cell,
    hand,
    prompts: Prompts,
    say: Callable[[str], None],
    board_known: bool = True,
) -> Guided:
    """Record a seat guided by ``hand``, check it (:func:`check_seat`, ``board_known``),
    derive and capture both views, confirm them.

    Nothing is written; the arm is left holding wherever this ends, however it ends.

    Raises:
        SkillsError: a bad seat, no view, a timeout, declined views, a fault (the reason).
    """
    try:
        T_seat = record_seat(robot, hand, prompts, say)
        p = T_seat[:3, 3] * 1000
        say(f"seat recorded: tool point at ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) mm; pressing on it")
        travel = check_seat(robot, cell, T_seat, board_known)
        say(f"the part stops when pressed ({travel * 1000:.2f} mm): it is in its slot")
        views = derive_views(cell, T_seat)
        check_cell_clearance(cell, inverse(views.board) @ views.detailed)
        poses = TaughtPoses(views.global_, views.detailed, T_seat)
        say("backing off to the detailed view, then to the global view, to capture them")
        frames = capture(robot, cell, poses, ("detailed", "global"))
        frames = confirm_views(robot, cell, hand, prompts, say, frames, poses, views.board)
        return Guided(frames, T_seat, travel)
    finally:
        robot.hold()


def guide_in_simulation(
    cell: Cell,
    seed: int,
    folder: Path,
    force: bool,
    prompts: Prompts,
    say: Callable[[str], None],
    goal_height: float | None = None,
) -> GuidedResult:
    """Teach ``cell`` by guiding on simulated robot number ``seed`` (board at its nominal
    pose), the scripted hand guiding; score the seat against the simulator's.

    Raises:
        SkillsError: as :func:`teach_by_guiding`; or the folder exists and not ``force``.
    """
    from skills.robot.mujoco import taught_robot  # MuJoCo: only in simulation

    with taught_robot(cell, seed) as robot:
        hand = ScriptedHand(robot, say, goal_height)
        guided = teach_by_guiding(robot, cell, hand, prompts, say)
        true_seat = robot.slot_pose() @ cell.ee_in_slot(-cell.slot.depth)
        took = f"{robot.state().time:.1f} s simulated"
    error = float(np.linalg.norm(guided.T_seat[:3, 3] - true_seat[:3, 3])) * 1000
    made_on = "mujoco, guided by the scripted hand"
    return _saved(cell, guided, made_on, seed, folder, force, took, error)


def guide_on_franka(
    cell: Cell,
    host: str,
    camera: str,
    folder: Path,
    force: bool,
    prompts: Prompts,
    say: Callable[[str], None],
) -> GuidedResult:
    """Teach ``cell`` by guiding on the Franka at ``host`` with its wrist ``camera``.

    Raises:
        SkillsError: as :func:`teach_by_guiding`; no robot or camera at the address.
    """
    if camera == "none":
        raise SkillsError("teaching needs a camera: --camera realsense (or scene on franky-sim)")
    with franka_with_camera(cell, host, camera) as robot:
        start = robot.state().time
        # the rendered cell (franky-sim) has its board at board.pose; a real one, anywhere
        guided = teach_by_guiding(robot, cell, PersonHand(), prompts, say, camera == "scene")
        took = f"{robot.state().time - start:.1f} s on the arm"
    made_on = f"franka {host}, camera {camera}, guided by hand"
    return _saved(cell, guided, made_on, 0, folder, force, took, None)


def _saved(cell, guided: Guided, made_on, seed, folder, force, took, error) -> GuidedResult:
    saved, summary = save_taught(
        cell, guided.frames, made_on, seed, folder, force, took, guided.T_seat
    )
    return GuidedResult(
        saved,
        summary,
        guided.T_seat,
        guided.frames["global"].pose_ee_in_base,
        guided.frames["detailed"].pose_ee_in_base,
        guided.press_travel,
        error,
    )
