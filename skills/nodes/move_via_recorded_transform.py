"""MoveViaRecordedTransform: from the global view, apply the taught g_x_d to reach the slot."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from skills.nodes.base import SkillNode, number, running
from skills.nodes.poses import correction_port
from skills.transforms import pose_matrix

# [m/s] the last stretch, along the insertion axis, in free space: it ends taught.approach_height
# (5 mm) above the opening. Even undamped, the arm's impedance would carry it at most
# v sqrt(m / K) past its set-point (a 4 kg arm at 3000 N/m: 3.7 mm); measured, it stops about
# 2 mm short of the set-point, lagging, and settles onto it.
APPROACH_SPEED = 0.1


class MoveViaRecordedTransform(SkillNode):
    """Move to T_now g_x_d, the detailed-image pose above the slot, wherever the board is now,
    and come to rest there (the hand still: what follows touches the board, or looks at it).

    With ``correction`` (from PBVSRoughLocate) the goal is ``correction T_detailed``: the same
    pose, but from where the global view matched exactly rather than where the arm stopped (a
    0.5 deg residual tilt at the global view is 3.5 mm at the slot, 0.4 m away).

    The move ends along the insertion axis: first to a pose ``approach`` back from the goal
    along EE -z, then slowly in. A straight line from the global view would sweep a long part
    (an M.2 module held at its end, tilted with its socket) through the board.
    """

    MOTION = True
    ACTIVITY = "move"
    NEEDS = ("robot", "cell", "teach")
    LIMITS = {"speed": (1e-4, 1.0), "approach": (0.0, 0.2), "timeout": (0.01, 600.0)}
    INPUT_PORTS = {
        "correction": correction_port(),
        "speed": number(
            "translational speed limit to the approach pose [m/s] (default: the cell's "
            "free-space one)"
        ),
        "approach": number("last stretch, along the insertion axis [m]", 0.04),
        "timeout": number("robot-time limit [s]", 30.0),
    }
    OUTPUT_PORTS = {}

    def initialise(self) -> None:
        """Command the move to the approach pose, from the current measured pose."""
        correction = self.param("correction", None)
        if correction is None:
            self._goal = self.robot.state().pose_ee_in_base @ self.teach.g_x_d
        else:
            self._goal = correction @ self.teach.T_detailed
        via = self._goal @ pose_matrix((0.0, 0.0, -self.param("approach")))
        self.robot.move_to(via, self.param("speed"), free_space=True)
        self.activity = "move"
        self._leg = "approach pose"
        self.start_deadline(self.param("timeout"))

    def update(self) -> Status:
        """SUCCESS on arrival at the detailed view."""
        done, error = self.motion_done()
        if error:
            return self.fail(f"could not reach the {self._leg}: {error}")
        if done and self._leg == "approach pose":
            self.robot.move_to(self._goal, APPROACH_SPEED, free_space=True)
            self._leg = "detailed view"
            return running(
                self, "approaching the detailed view along the insertion axis", "approach"
            )
        if done and not self.hand_still():  # what comes next touches, or looks: still first
            if self.past_deadline():
                self.robot.hold()
                return self.fail(f"the hand did not come to rest within {self.param('timeout')} s")
            return running(self, "settling at the detailed view")
        if done:
            offset = np.linalg.norm(self.robot.state().pose_ee_in_base[:3, 3] - self._goal[:3, 3])
            self.feedback_message = f"at the detailed view ({offset * 1000:.1f} mm from it)"
            return Status.SUCCESS
        if self.past_deadline():
            self.robot.hold()
            return self.fail(f"detailed view not reached within {self.param('timeout')} s")
        return running(self, f"moving to the {self._leg}")
