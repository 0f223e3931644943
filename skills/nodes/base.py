"""What every skill node shares: runtime objects from ``setup``, robot-clock deadlines, and
parameters that fall back to the cell's values when the tree does not set them."""

from __future__ import annotations

import enum
import functools
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status
from py_trees.ports import BehaviourWithPorts, NoDataAvailable, PortInformation

from skills.control.servo import STILL_SPEED
from skills.errors import PortError, RobotError, SkillsError
from skills.robot.interface import MotionStatus
from skills.vision.frames import RGBDFrame, frame_problem

Number = float | int  # ports a YAML or XML author may fill with 25 or 25.0
CAMERA_RETRIES = 3  # unusable frames in a row a vision node waits through before it fails
# A frame shows the hand where it is only once the hand has been still for the frame's exposure
# and its latency: two frame periods of a 30 fps camera (the D435's colour stream, docs/specs.md).
# A vision node captures, and the fine insert tares, only then (Robot.still_for).
STILL_TIME = 2 / 30  # [s]
# A frame blurs by the image's motion over its exposure: the hand's speed times the focal
# length over the distance. The still speed (skills.control.servo.STILL_SPEED, 2 mm/s) moves
# the detailed view's image (0.1 m away) by 0.4 px in the longest exposure at 30 fps; a view of
# the whole board from 0.37 m blurs as little at 7 mm/s (still_speed_for).
EXPOSURE = 1 / 30  # [s]
IMAGE_BLUR = 0.4  # [px] a frame's blur at the still speed, in the near views
NEAREST = 5  # percentile of a view's depths taken as its nearest (its board, not its hand)
SLOT_OBJECTS = ("cell", "teach", "policy")  # in an assembly, each slot's own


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
    MODEL: str = "Action"  # its tag in BT.CPP's TreeNodesModel: Action or Condition
    MOVES_ARM: bool = True  # it commands the arm (at most one child of a Parallel may)
    MOTION: bool = False  # the node only moves the arm through free space (no camera, no contact)
    # What the node is doing while it runs, one of skills.apps.metrics.PHASES: the run's
    # timeline (where the seconds go). A node whose work has stages sets self.activity.
    ACTIVITY: str = "other"
    LIMITS: dict[str, tuple[float, float]] = {}  # port: (lowest, highest) the node accepts

    def __init__(self, name: str, behaviour_class_name: str | None = None, **kwargs: Any):
        super().__init__(name=name, behaviour_class_name=behaviour_class_name, **kwargs)
        self.slots = None  # an assembly's slots (skills.nodes.slots.Slots), if the run has one
        self.robot = self.cell = self.rng = self.teach = self.policy = None
        self._deadline = np.inf
        self._port_error = ""
        self._dropped = ""  # why the part is gone from the hand, while the hand backs off
        self.activity = self.ACTIVITY
        self.capture_s = 0.0  # robot time this node's captures took, all told [s]

    # In an assembly the cell, the teach data and the policy are those of the slot the tree
    # is filling (UseSlot chose it), so the nodes made for one part work slot by slot.
    cell = property(
        lambda self: self.slots.current("cell") if self.slots else self._cell,
        lambda self, value: setattr(self, "_cell", value),
    )
    teach = property(
        lambda self: self.slots.current("teach") if self.slots else self._teach,
        lambda self, value: setattr(self, "_teach", value),
    )
    policy = property(
        lambda self: self.slots.current("policy") if self.slots else self._policy,
        lambda self, value: setattr(self, "_policy", value),
    )

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Make a bad port value a clean failure of the node: the arm held, the reason given
        (a value read from the blackboard is only known when the node reads it)."""
        super().__init_subclass__(**kwargs)
        for name in ("initialise", "update"):
            if name in vars(cls):
                setattr(cls, name, _failing_on_bad_ports(vars(cls)[name], name))

    def setup(self, **kwargs: Any) -> None:
        """Take the runtime objects this node needs from ``tree.setup(**kwargs)``."""
        self.slots = kwargs.get("slots")
        for name in self.NEEDS:
            if self.slots is not None and name in SLOT_OBJECTS:
                continue  # the slot's, once a UseSlot has chosen it
            if kwargs.get(name) is None:
                raise SkillsError(f"{self.name}: tree.setup() was not given '{name}'")
            setattr(self, name, kwargs[name])
        for (
            port
        ) in self.LIMITS:  # a literal is known now: refuse it now (a key is checked when read)
            self.param(port, None)

    def param(self, port: str, fallback: Any = None) -> Any:
        """Return the port's value from the tree, else ``fallback`` (typically the cell's).

        Raises:
            PortError: the value (a literal, or what another node wrote to the blackboard)
                is not of the port's type, or outside the node's range for it.
        """
        try:
            value = self.get_input(port, default=fallback)
        except NoDataAvailable:  # not set by the tree, no default, no fallback: "none"
            return None
        except TypeError as exc:  # py_trees' own check of the port's type
            raise PortError(f"{self._label()}: port '{port}': {exc}") from None
        if isinstance(value, enum.Enum):
            return value.value
        info = self.input_ports()[port]
        if isinstance(value, int) and not isinstance(value, bool) and info.data_type is not int:
            value = float(value)
        if port in self.LIMITS and isinstance(value, (int, float)):
            lo, hi = self.LIMITS[port]
            if not lo <= value <= hi:
                raise PortError(
                    f"{self._label()}: {port} must be in [{lo:g}, {hi:g}], got {value:g}"
                )
        return value

    def unwritten(self, port: str) -> str | None:
        """Return the key ``port`` is wired to if no node has written it yet, "" if the tree
        wires it to no key (left out, or a literal), None if it has a value."""
        client = self.blackboard_client
        target = client.remappings.get(client.absolute_name(port), "")
        if not target or target.endswith("__const") or str(self.id) in target:
            return None if target.endswith("__const") else ""
        return None if py_trees.blackboard.Blackboard.exists(target) else target.lstrip("/")

    def _label(self) -> str:
        return f"{self.name.rpartition('.')[2]} ({type(self).__name__})"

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

    def still_for_far_view(self, frame: RGBDFrame | None) -> None:
        """Count the hand as still as fast as a frame like ``frame`` (the taught one of the
        view, None: the near views' limit) allows: see :func:`still_speed_for`."""
        if frame is not None:
            mask = getattr(self.teach, "tool_mask", None)
            self.robot.set_still_speed(still_speed_for(frame, self.cell.camera.fx, mask))

    def hand_still(self, dwell: float = STILL_TIME) -> bool:
        """Return whether the hand is still and has been for ``dwell`` [s] (a sharp frame);
        if not, the node's activity is settling."""
        still = self.robot.still_for()
        if still > 0.0 and still >= dwell:
            return True
        self.activity = "settle"
        return False

    def capture_frame(self):
        """Return (frame, '') or (None, what is wrong): no frame, or one that shows nothing."""
        start = self.now()
        try:
            frame = self.robot.capture()
        except RobotError as exc:
            return None, str(exc)
        finally:
            self.capture_s += self.now() - start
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


def _failing_on_bad_ports(method, name: str):
    """Wrap a node's ``initialise`` or ``update``: a PortError fails the node cleanly."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        if name == "initialise":
            self.activity = self.ACTIVITY  # not what it was doing when it last ran
        if name == "update" and self.slots is not None and self.robot is not None:
            if self._dropped:  # the part is gone: back off, then fail saying where
                done, error = self.motion_done()
                if not done:
                    return running(self, "the part is gone from the hand: backing off")
                message, self._dropped = self._dropped, ""
                if error:  # the back-off itself stopped (a limit): say so, not "backed off"
                    message = message.replace("backed off", "could not back off", 1)
                    message += f" ({error})"
                self.robot.hold()
                return self.fail(message)
            self._dropped = self.slots.dropped(self.robot)
            if self._dropped:
                return running(self, "the part is gone from the hand: backing off")
        if name == "update" and self._port_error:
            message, self._port_error = self._port_error, ""
            if self.robot is not None:
                self.robot.hold()
            return self.fail(message)
        try:
            return method(self, *args, **kwargs)
        except PortError as exc:
            if name == "initialise":  # py_trees calls update next: it fails there
                self._port_error = str(exc)
                return None
            if self.robot is not None:
                self.robot.hold()
            return self.fail(str(exc))

    return wrapper


def running(node: py_trees.behaviour.Behaviour, message: str, activity: str = "") -> Status:
    """Return RUNNING with a progress message (and, if given, the node's activity now)."""
    node.feedback_message = message
    if activity:
        node.activity = activity
    return Status.RUNNING


def still_speed_for(frame: RGBDFrame, fx: float, mask: np.ndarray | None = None) -> float:
    """Return the tool-point speed [m/s] at which a frame like ``frame`` blurs by IMAGE_BLUR
    over an EXPOSURE: IMAGE_BLUR x Z / (fx x EXPOSURE), Z its scene's nearest depths (the
    NEAREST percentile, leaving out ``mask``, the hand's own pixels, which move with it); never
    under the near views' STILL_SPEED. The turn stays under STILL_RATE (0.4 px at any depth)."""
    depth = frame.depth if mask is None else frame.depth[~mask]
    depth = depth[depth > 0]
    if depth.size == 0:
        return STILL_SPEED
    z = float(np.percentile(depth, NEAREST))
    return max(STILL_SPEED, IMAGE_BLUR * z / (fx * EXPOSURE))
