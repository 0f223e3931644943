"""The Robot protocol every backend satisfies, and the small records it returns.

Frames: ``base`` is the robot base; ``ee`` is the tool point, z along the insertion direction.
A wrench is the one the environment exerts *on* the end effector, (F [N], M [Nm]) at the tool
point in the EE frame: pressing the part down along +z reads F_z < 0.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from skills.vision.frames import RGBDFrame


class MotionStatus(enum.Enum):
    """Where the last command stands."""

    IDLE = "idle"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


@dataclass(frozen=True)
class RobotState:
    """What the robot knows of itself at one instant (never the simulator's truth)."""

    time: float  # [s] robot clock
    q: np.ndarray  # [rad]
    dq: np.ndarray  # [rad/s]
    pose_ee_in_base: np.ndarray  # 4x4
    twist_ee_in_base: np.ndarray  # (v [m/s], w [rad/s]) in the base frame
    wrench_ee: np.ndarray  # estimated external wrench, EE frame [N, Nm]


@dataclass(frozen=True)
class MotionResult:
    """The outcome of a move or press.

    ``reason`` is one of: ``reached`` (move done), ``force`` / ``travel`` / ``timeout`` (press
    stop conditions), ``stopped`` (hold requested), or a fault description.
    """

    kind: str  # "move", "press" or "hold"
    status: MotionStatus
    reason: str = ""
    duration: float = 0.0  # [s]
    travel: float = 0.0  # [m] along the press axis (press only)
    wrench_ee: np.ndarray = field(default_factory=lambda: np.zeros(6))  # at the end


# A grasp succeeds when the fingers stop within this of the width asked for, either way (the
# default of libfranka's Gripper::grasp epsilon_inner and epsilon_outer).
GRASP_EPSILON = 0.005  # [m]


@dataclass(frozen=True)
class GripperState:
    """The hand's two fingers, as the gripper reports them (libfranka's ``GripperState``).

    ``holding`` is libfranka's ``is_grasped``: the last grasp stopped within its tolerance of
    the width asked for, and the width is still inside it (a part that slips out lets the
    fingers close further, and ``holding`` turns false).
    """

    width: float  # [m] between the fingers
    max_width: float  # [m] fully open
    holding: bool
    status: MotionStatus  # of the last grasp or release
    reason: str = ""  # ``grasped``, ``opened``, or why the command failed


@runtime_checkable
class Robot(Protocol):
    """A torque-controlled arm with a 1 kHz Cartesian impedance controller underneath.

    Commands return at once; :meth:`advance` lets the controller run for a period, and
    :meth:`motion` tells how the last command is doing. A new command replaces the last one.
    """

    def state(self) -> RobotState:
        """Return the current state."""
        ...

    def move_to(
        self,
        pose_ee_in_base: np.ndarray,
        speed: float | None = None,
        contact_speed: float = 0.0,
        free_space: bool = False,
        brisk: bool = False,
    ) -> None:
        """Move the set-point to a pose along a jerk-limited line, at most ``speed`` [m/s];
        with ``contact_speed`` [m/s] the tool point is braked past that speed (a move in
        contact), until the next command; ``free_space`` plans it with the cell's free-space
        limits (nothing near, the camera not capturing); ``brisk`` lowers only the speed to
        ``speed``, not the accelerations (a short move the caller knows touches nothing)."""
        ...

    def move_relative(self, delta_ee: np.ndarray, speed: float | None = None) -> None:
        """Move by (dx, dy, dz [m], rotation vector [rad]) in the EE frame: x_des = x_t + u."""
        ...

    def press(
        self,
        force: float,
        max_travel: float,
        duration: float,
        spiral: tuple[float, float, float] | None = None,
        free_travel: float = 0.0,
    ) -> None:
        """Push along EE z with ``force`` [N]; stop at it, at ``max_travel`` [m] or ``duration``.

        With ``spiral`` = (pitch [m], path speed [m/s], largest radius [m]) the tool point also
        follows an Archimedean spiral in the EE's x-y plane, and only the travel (the part
        dropping in), the radius or the duration end the press. The first ``free_travel`` [m]
        may run at a step's speed (the caller knows nothing is that near), the rest at 5 mm/s.
        """
        ...

    def set_stiffness(self, translational: float, rotational: float) -> None:
        """Set the Cartesian stiffness [N/m, Nm/rad]; damping follows."""
        ...

    def hold(self) -> None:
        """Stop the current command and hold the current pose, stiff (guiding ends)."""
        ...

    def set_guiding(self, on: bool) -> None:
        """Make the arm compliant for a person to guide it by hand, or stiff again.

        On: no stiffness, only damping (``skills.robot.commands.GUIDE_TRANSLATIONAL_DAMPING``
        and ``GUIDE_ROTATIONAL_DAMPING``), gravity compensated, no command running; a move or
        press asked for meanwhile fails at once. Off: the stiffness is back and the arm holds
        the pose it was guided to (the set-point is the measured pose: nothing jumps).
        Leaving the backend's ``with`` block, as after Ctrl-C, always ends guiding.
        """
        ...

    def motion(self) -> MotionResult:
        """Return the status of the last command."""
        ...

    def still_for(self) -> float:
        """Return how long the hand has been still [s], 0 while it moves (a camera's frame
        is sharp only once it has been still for an exposure and a frame's latency)."""
        ...

    def set_still_speed(self, speed: float) -> None:
        """Count the hand as still under ``speed`` [m/s] of the tool point until the next
        command (never under the near views' own limit): for a frame of something far."""
        ...

    def grasp(
        self, width: float, speed: float, force: float, epsilon: float = GRASP_EPSILON
    ) -> None:
        """Close the fingers at ``speed`` [m/s] until they stop on something, then squeeze it
        with ``force`` [N]; the grasp succeeds if they stopped within ``epsilon`` [m] of
        ``width`` [m]. Returns at once; :meth:`gripper` tells how it goes. The arm's command
        carries on meanwhile."""
        ...

    def release(self, width: float, speed: float) -> None:
        """Open the fingers to ``width`` [m] at ``speed`` [m/s] (letting go of what they hold).
        Returns at once, like :meth:`grasp`."""
        ...

    def gripper(self) -> GripperState:
        """Return the state of the fingers and of the last grasp or release."""
        ...

    def advance(self, period: float) -> None:
        """Let ``period`` seconds of robot time pass (simulate it, or wait for it)."""
        ...

    def capture(self) -> RGBDFrame:
        """Return a frame of the eye-in-hand RGB-D camera."""
        ...

    def __enter__(self) -> Robot: ...

    def __exit__(self, *exc) -> None: ...
