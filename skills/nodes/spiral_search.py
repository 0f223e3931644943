"""SpiralSearch: press lightly and move along an Archimedean spiral until the part drops in,
then push it home (the classic search the comparison baselines use)."""

from __future__ import annotations

from py_trees.common import Status

from skills.nodes.base import SkillNode, number, running
from skills.nodes.poses import (
    LATERAL_TOLERANCE,
    correction_port,
    descent_travel,
    estimated_seat,
    judge_press,
    push_in_travel,
    seated_outputs,
)

DROP = 0.001  # [m] travel past the first contact that means the edge found the opening


class SpiralSearch(SkillNode):
    """Touch down, spiral under a constant force until the part drops, then push to seat."""

    ACTIVITY = "search"
    NEEDS = ("robot", "cell", "teach")
    LIMITS = {
        "force": (0.1, 60.0),
        "pitch": (1e-5, 0.005),
        "speed": (1e-4, 0.05),
        "radius": (1e-4, 0.03),
        "timeout": (0.01, 600.0),
    }
    INPUT_PORTS = {
        "correction": correction_port(),
        "force": number("downward force while searching [N]", 10.0),
        "pitch": number("distance between the spiral's turns [m]", 0.0005),
        "speed": number("speed along the spiral [m/s]", 0.003),
        "radius": number("largest radius searched [m]", 0.005),
        "timeout": number("robot-time limit [s]", 90.0),
    }
    OUTPUT_PORTS = seated_outputs()

    def initialise(self) -> None:
        """Touch down first (a press that stops on the search force)."""
        self._T_seated = estimated_seat(self)
        self.robot.press(self.param("force"), descent_travel(self.cell), self.param("timeout"))
        self._phase = "touch"
        self._missed = False
        self.start_deadline(self.param("timeout"))

    def update(self) -> Status:
        """Touch, search, push, judge."""
        if self.past_deadline():
            self.robot.hold()
            return self.fail(f"no opening found within {self.param('timeout')} s")
        done, error = self.motion_done()
        if error:
            return self.fail(f"spiral search {self._phase} failed: {error}")
        if not done:
            return running(self, f"spiral search: {self._phase}")
        reason = self.robot.motion().reason
        c = self.cell
        if self._phase == "touch":
            if reason != "force":  # it went straight in: push it home
                self.robot.press(c.press.force, push_in_travel(c), 5.0)
                self._phase = "push"
                return running(self, "spiral search: in at once, pushing")
            spiral = (self.param("pitch"), self.param("speed"), self.param("radius"))
            self.robot.press(self.param("force"), DROP, self.param("timeout"), spiral=spiral)
            self._phase = "search"
            return running(self, "spiral search: searching")
        if self._phase == "search":
            # Pushed in either way: a part can slide in down a lead-in by less than the drop
            # the search stops on, and only the push and the depth tell.
            self._missed = reason != "travel"
            self.robot.press(c.press.force, push_in_travel(c), 5.0)
            self._phase = "push"
            found = "no drop seen" if self._missed else "found it"
            return running(self, f"spiral search: {found}, pushing in")
        return self._judge("pushed in")

    def _judge(self, how: str) -> Status:
        # the search may find the slot anywhere within its radius of the estimated seat
        lateral = self.param("radius") + LATERAL_TOLERANCE
        seated, depth = judge_press(self, self._T_seated, lateral)
        if seated:
            self.feedback_message = f"seated: depth {depth * 1000:.1f} mm ({how})"
            return Status.SUCCESS
        if self._missed:
            return self.fail(
                f"searched out to {self.param('radius') * 1000:.1f} mm without finding the "
                f"opening (pushed: depth {depth * 1000:.1f} mm)"
            )
        return self.fail(f"not seated: depth {depth * 1000:.1f} mm after the search ({how})")
