"""MoveToPose: go to a named taught pose along a jerk-limited line."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from skills.errors import ConfigError
from skills.nodes.base import SkillNode, number, running
from skills.nodes.poses import POSE_NAMES, PoseName, taught_pose
from skills.transforms import rotvec

REACH_ATOL = 0.005  # [m] the measured pose within this of the goal counts as arrived
REACH_ANGLE = 2.0  # [deg]
SETTLE_TIME = 1.0  # [s] allowed after the set-point arrived, to reach the goal and rest there


class MoveToPose(SkillNode):
    """Move the tool point to a taught pose (``global_view``, ``detailed_view``, ``seated``)."""

    MOTION = True
    ACTIVITY = "move"
    NEEDS = ("robot", "cell")
    LIMITS = {"speed": (1e-4, 1.0), "timeout": (0.01, 600.0)}
    INPUT_PORTS = {
        "pose": PortInformation(PoseName, required=True, description=f"one of {POSE_NAMES}"),
        "speed": number(
            "translational speed limit [m/s] (default: the cell's; to the global view, its "
            "free-space one)"
        ),
        "timeout": number("robot-time limit [s]", 30.0),
    }
    OUTPUT_PORTS = {}

    def initialise(self) -> None:
        """Command the move."""
        self._error = None
        try:
            goal = taught_pose(self.param("pose"), self.cell, getattr(self, "teach", None))
        except (ValueError, ConfigError) as exc:  # an unknown name; a view nobody taught
            self._error = str(exc)
            return
        self._goal = goal
        self._settle_until = None
        self.activity = "move"
        # the global view is high over the board: free space; the others are near it
        free = self.param("pose") == "global_view"
        self.robot.move_to(goal, self.param("speed"), free_space=free)
        if free:  # what comes next is the global view's frame, of a board 0.4 m away
            self.still_for_far_view(getattr(self.teach, "global_frame", None))
        self.start_deadline(self.param("timeout"))

    def update(self) -> Status:
        """SUCCESS once the set-point has arrived."""
        if self._error:
            return self.fail(self._error)
        done, error = self.motion_done()
        if error:
            return self.fail(f"could not reach {self.param('pose')}: {error}")
        if done:
            return self._arrived()
        if self.past_deadline():
            self.robot.hold()
            return self.fail(f"{self.param('pose')} not reached within {self.param('timeout')} s")
        return running(self, f"moving to {self.param('pose')}")

    def _arrived(self) -> Status:
        """SUCCESS once the measured pose is at the goal and the hand at rest there (or, at
        the goal, once the settling time is over); the set-point may be out of reach."""
        T = self.robot.state().pose_ee_in_base
        shift = float(np.linalg.norm(T[:3, 3] - self._goal[:3, 3]))
        angle = float(np.degrees(np.linalg.norm(rotvec(T[:3, :3] @ self._goal[:3, :3].T))))
        if self._settle_until is None:
            self._settle_until = self.now() + SETTLE_TIME
        at_goal = shift <= REACH_ATOL and angle <= REACH_ANGLE
        if at_goal and (self.hand_still() or self.now() >= self._settle_until):
            self.feedback_message = f"at {self.param('pose')}"
            return Status.SUCCESS
        if self.now() < self._settle_until:
            return running(self, f"settling at {self.param('pose')}", "settle")
        return self.fail(
            f"stopped {shift * 1000:.0f} mm, {angle:.1f} deg short of {self.param('pose')}: "
            "out of the arm's reach, or blocked"
        )

    def setup(self, **kwargs) -> None:
        """Take robot, cell and (if given) teach data."""
        super().setup(**kwargs)
        self.teach = kwargs.get("teach")
