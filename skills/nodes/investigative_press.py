"""InvestigativePress: push along the insertion axis to make the contact state readable."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from skills.nodes.base import SkillNode, number, running


class InvestigativePress(SkillNode):
    """Press with ``force`` along EE z for at most ``duration``, stopping at the force or at
    ``max_travel`` (the paper: 25 N, 1 s, 3 mm); outputs the wrench read when it stopped."""

    ACTIVITY = "press"
    LIMITS = {"force": (0.1, 60.0), "duration": (0.01, 5.0), "max_travel": (1e-4, 0.02)}
    INPUT_PORTS = {
        "force": number("press force [N] (default: the cell's)"),
        "duration": number("longest press [s] (default: the cell's)"),
        "max_travel": number("stop after this travel [m] (default: the cell's)"),
    }
    OUTPUT_PORTS = {
        "wrench": PortInformation(np.ndarray, description="EE-frame wrench when it stopped"),
        "reason": PortInformation(str, description="force, travel or timeout"),
        "travel": PortInformation(float, description="travel along the axis [m]"),
    }

    def initialise(self) -> None:
        """Start the press."""
        p = self.cell.press
        self.robot.press(
            self.param("force", p.force),
            self.param("max_travel", p.max_travel),
            self.param("duration", p.duration),
        )

    def update(self) -> Status:
        """SUCCESS when the press stops for any of its reasons (each is information)."""
        done, error = self.motion_done()
        if error:
            return self.fail(f"press did not finish: {error}")
        if not done:
            return running(self, "pressing")
        result = self.robot.motion()
        self._set_output("wrench", result.wrench_ee.copy())
        self._set_output("reason", result.reason)
        self._set_output("travel", float(result.travel))
        self.feedback_message = (
            f"stopped on {result.reason} after {result.travel * 1000:.1f} mm, "
            f"Fz {result.wrench_ee[2]:.1f} N"
        )
        return Status.SUCCESS
