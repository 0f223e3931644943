"""Retreat: back the part out along the insertion axis (EE -z)."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from skills.nodes.base import SkillNode, number, running

RETREAT_SPEED = 0.02  # [m/s] gentle: the part may still be in the slot


class Retreat(SkillNode):
    """Move back by ``distance`` along the EE's -z (out of the slot)."""

    MOTION = True
    ACTIVITY = "move"
    LIMITS = {"distance": (1e-4, 0.1), "speed": (1e-4, 0.25), "timeout": (0.01, 600.0)}
    INPUT_PORTS = {
        "distance": number("how far to back off [m]", 0.01),
        "speed": number("speed [m/s]", RETREAT_SPEED),
        "timeout": number("robot-time limit [s]", 10.0),
    }
    OUTPUT_PORTS = {}

    def initialise(self) -> None:
        """Command the relative move."""
        delta = np.zeros(6)
        delta[2] = -self.param("distance")
        self.robot.move_relative(delta, self.param("speed"))
        self.start_deadline(self.param("timeout"))

    def update(self) -> Status:
        """SUCCESS once backed off."""
        done, error = self.motion_done()
        if error:
            return self.fail(f"could not back off: {error}")
        if done:
            self.feedback_message = f"backed off {self.param('distance') * 1000:.1f} mm"
            return Status.SUCCESS
        if self.past_deadline():
            self.robot.hold()
            return self.fail(f"backing off took longer than {self.param('timeout')} s")
        return running(self, "backing off")
