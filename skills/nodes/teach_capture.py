"""TeachCapture: record the RGB-D frame and the measured pose of a taught view."""

from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from skills.nodes.base import SkillNode
from skills.vision.frames import RGBDFrame

SETTLE = 0.3  # [s] let the arm come to rest before the picture


class TeachCapture(SkillNode):
    """Wait for the arm to settle, then capture the frame (with the EE pose it was taken at)."""

    MOVES_ARM = False  # it only takes a frame
    INPUT_PORTS = {"view": PortInformation(str, required=True, description="a name for people")}
    OUTPUT_PORTS = {"frame": PortInformation(RGBDFrame, description="the captured frame")}

    def initialise(self) -> None:
        """Start settling."""
        self._until = self.now() + SETTLE

    def update(self) -> Status:
        """Capture once settled; FAILURE on a blank frame."""
        if self.now() < self._until:
            self.feedback_message = "settling"
            return Status.RUNNING
        frame, problem = self.capture_frame()
        if frame is None:
            return self.fail(f"{self.get_input('view')}: {problem}")
        valid = float((frame.depth > 0).mean())
        self._set_output("frame", frame)
        self.feedback_message = f"{self.get_input('view')} captured ({valid:.0%} with depth)"
        return Status.SUCCESS
