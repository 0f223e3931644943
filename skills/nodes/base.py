"""What every skill node shares: runtime objects from ``setup``, robot-clock deadlines, and
parameters that fall back to the cell's values when the tree does not set them."""

from __future__ import annotations

import enum
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status
from py_trees.ports import BehaviourWithPorts, NoDataAvailable, PortInformation

from skills.errors import RobotError, SkillsError
from skills.robot.interface import MotionStatus
from skills.vision.frames import frame_problem

Number = float | int  # ports a YAML or XML author may fill with 25 or 25.0
CAMERA_RETRIES = 3  # unusable frames in a row a vision node waits through before it fails


def number(description: str, default: float | None = None) -> PortInformation:
    """Return a numeric input port; without ``default`` it falls back to the cell's value."""
    if default is None:
        return PortInformation(Number, required=False, description=description)
    return PortInformation(Number, required=False, description=description, default_value=default)


def integer(description: str, default: int | None = None) -> PortInformation:
    """Return a whole-number input port (a count); without ``default`` it falls back to the cell."""
    if default is None:
        return PortInformation(int, required=False, description=description)
    return PortInformation(int, required=False, description=description, default_value=default)


class SkillNode(BehaviourWithPorts):
    """Base of the skill's behaviours (abstract: declares no ports, so it is not registered).

    Runtime objects arrive once through ``tree.setup(robot=..., cell=..., rng=..., teach=...,
    policy=...)``; a node takes the ones it needs (``NEEDS``).
    """

    NEEDS: tuple[str, ...] = ("robot", "cell")
    MOTION: bool = False  # the node only moves the arm through free space (no camera, no contact)
    LIMITS: dict[str, tuple[float, float]] = {}  # port: (lowest, highest) the node accepts

    def __init__(self, name: str, behaviour_class_name: str | None = None, **kwargs: Any):
        super().__init__(name=name, behaviour_class_name=behaviour_class_name, **kwargs)
        self.robot = self.cell = self.rng = self.teach = self.policy = None
        self._deadline = np.inf

    def setup(self, **kwargs: Any) -> None:
        """Take the runtime objects this node needs from ``tree.setup(**kwargs)``."""
        for name in self.NEEDS:
            if kwargs.get(name) is None:
                raise SkillsError(f"{self.name}: tree.setup() was not given '{name}'")
            setattr(self, name, kwargs[name])
        for port, (lo, hi) in self.LIMITS.items():
            value = self.param(port, None)
            if value is not None and not lo <= value <= hi:
                raise SkillsError(
                    f"{self.name.rpartition('.')[2]} ({type(self).__name__}): {port} must be "
                    f"in [{lo:g}, {hi:g}], got {value:g}"
                )

    def param(self, port: str, fallback: Any = None) -> Any:
        """Return the port's value from the tree, else ``fallback`` (typically the cell's)."""
        try:
            value = self.get_input(port, default=fallback)
        except NoDataAvailable:  # not set by the tree, no default, no fallback: "none"
            return None
        if isinstance(value, enum.Enum):
            return value.value
        info = self.input_ports()[port]
        if isinstance(value, int) and not isinstance(value, bool) and info.data_type is not int:
            return float(value)
        return value

    def now(self) -> float:
        """Return the robot's clock [s]."""
        return self.robot.state().time

    def start_deadline(self, timeout: float) -> None:
        """Fail the node if it is still running ``timeout`` seconds of robot time from now."""
        self._deadline = self.now() + timeout

    def past_deadline(self) -> bool:
        """Return whether the deadline has passed."""
        return self.now() > self._deadline

    def fail(self, message: str) -> Status:
        """Return FAILURE with a message a person can act on."""
        self.feedback_message = message
        self.logger.debug(f"{self.name}: {message}")
        return Status.FAILURE

    def capture_frame(self):
        """Return (frame, '') or (None, what is wrong): no frame, or one that shows nothing."""
        try:
            frame = self.robot.capture()
        except RobotError as exc:
            return None, str(exc)
        problem = frame_problem(frame)
        return (None, problem) if problem else (frame, "")

    def motion_done(self) -> tuple[bool, str | None]:
        """Return (finished, error) of the robot's last command; error is None on success."""
        result = self.robot.motion()
        if result.status is MotionStatus.RUNNING:
            return False, None
        if result.status is MotionStatus.SUCCEEDED:
            return True, None
        return True, f"{result.kind} {result.status.value}: {result.reason}"

    def terminate(self, new_status: Status) -> None:
        """Leave the robot holding still when interrupted while running (a node that already
        ended has nothing to stop, and a sibling may be commanding the robot by now)."""
        if new_status is Status.INVALID and self.status is Status.RUNNING and self.robot:
            self.robot.hold()


def running(node: py_trees.behaviour.Behaviour, message: str) -> Status:
    """Return RUNNING with a progress message."""
    node.feedback_message = message
    return Status.RUNNING
