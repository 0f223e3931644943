"""DirectInsert: push straight in along the insertion axis (the comparison's baseline)."""

from __future__ import annotations

from py_trees.common import Status

from skills.nodes.base import SkillNode, number, running
from skills.nodes.poses import (
    correction_port,
    descent_travel,
    estimated_seat,
    judge_press,
    seated_outputs,
)


class DirectInsert(SkillNode):
    """Press along EE z until the part stops, then judge the depth (no search, no learning).

    The seated pose is the taught one, moved by ``correction`` when a rough locate gave one.
    """

    ACTIVITY = "press"
    NEEDS = ("robot", "cell", "teach")
    LIMITS = {"force": (0.1, 60.0), "timeout": (0.01, 600.0)}
    INPUT_PORTS = {
        "correction": correction_port(),
        "force": number("press force [N] (default: the cell's)"),
        "timeout": number("robot-time limit of the push [s]", 10.0),
    }
    OUTPUT_PORTS = seated_outputs()

    def initialise(self) -> None:
        """Start the push: as far as the opening plus the slot's depth, and a margin."""
        self._T_seated = estimated_seat(self)
        force = self.param("force", self.cell.press.force)
        self.robot.press(force, descent_travel(self.cell), self.param("timeout"))

    def update(self) -> Status:
        """SUCCESS once the push stopped with the part at its seated depth."""
        done, error = self.motion_done()
        if error:
            return self.fail(f"push failed: {error}")
        if not done:
            return running(self, "pushing straight in")
        seated, depth = judge_press(self, self._T_seated)
        if seated:
            self.feedback_message = f"seated: depth {depth * 1000:.1f} mm"
            return Status.SUCCESS
        return self.fail(
            f"stopped at depth {depth * 1000:.1f} mm ({self.robot.motion().reason}): the part "
            "did not go in straight"
        )
