"""PBVSRoughLocate: servo the camera to the taught global view of the board (free space)."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from skills.errors import VisionError
from skills.nodes.base import CAMERA_RETRIES, SkillNode, integer, number, running
from skills.transforms import inverse, make_transform, rotvec, rotvec_matrix
from skills.vision.pbvs import ee_error_from_camera, locate, masked_keyframe


def servo_step(E: np.ndarray, gain: float) -> np.ndarray:
    """Return the EE-frame increment of the PBVS law for the current EE in the target frame E.

    The paper's v_c = -lambda R^T t, w_c = -lambda theta u, applied in the EE frame for one
    step: a share ``gain`` of the motion that takes the EE back to the target.
    """
    back = inverse(E)
    return gain * np.concatenate([back[:3, 3], rotvec(back[:3, :3])])


# [m] the servo stops once the view is this close to the taught one. The correction it gives
# is the view's own estimate of where the taught view lies (the measured pose less the residual
# error), and within 2 cm and 5 deg of the taught view the global view's estimate is as good
# as it gets (docs/vision.md: 0.46 mm median, 1.34 mm at most): a step to take the residual
# under that would move the hand without making the correction better. 3 mm: over twice the
# largest error, so a frame the servo stops on is never one the estimate could not tell apart;
# and no more, for from further out (a moved board's first view is up to 7 cm off) the estimate
# errs by more (the SSD's view 46 mm and 2.7 deg off was left 1.8 mm off by its step).
TOLERANCE = 0.003


class PBVSRoughLocate(SkillNode):
    """Match the global image to the taught one and move until the view is the taught view.

    On success it outputs the board's correction: the transform C (base frame) such that the
    board now sits at C times where it was taught (C = T_ee_now inv(T_ee_taught)).
    """

    ACTIVITY = "servo"
    NEEDS = ("robot", "cell", "rng", "teach")
    LIMITS = {
        "gain": (0.01, 1.5),
        "tolerance": (1e-5, 0.05),
        "angle_tolerance": (0.01, 10.0),
        "max_steps": (1, 200),
        "timeout": (0.01, 600.0),
    }
    INPUT_PORTS = {
        "gain": number("lambda: share of the error corrected per step", 1.0),
        "tolerance": number("translation error to stop at [m]", TOLERANCE),
        "angle_tolerance": number("rotation error to stop at [deg]", 0.5),
        "max_steps": integer("steps before giving up", 15),
        "timeout": number("robot-time limit [s]", 60.0),
    }
    OUTPUT_PORTS = {
        "correction": PortInformation(np.ndarray, description="4x4 board correction, base"),
        "inliers": PortInformation(int, description="inliers of the last fit"),
    }

    def initialise(self) -> None:
        """Start a fresh servo."""
        self._steps = 0
        self._moving = False
        self._goal = None
        self.start_deadline(self.param("timeout"))
        self._taught = masked_keyframe(self.teach.global_frame, self.teach.tool_mask)
        self.still_for_far_view(self.teach.global_frame)
        self._bad_frames = 0
        r = self.cell.board.randomisation
        # What the board's randomisation allows, with a margin; beyond it a fit is not trusted.
        self._max_shift = r.xy * np.sqrt(2) + 0.03
        self._max_angle = np.radians(r.yaw_deg + 10.0)

    def update(self) -> Status:
        """One PBVS step each time the previous move has finished."""
        if self._moving:
            done, error = self.motion_done()
            if error:
                return self.fail(f"servo move failed: {error}")
            if not done:
                return running(self, f"servo step {self._steps}")
            self._moving = False
        if self.past_deadline():
            self.robot.hold()
            return self.fail(f"no convergence within {self.param('timeout')} s of robot time")
        if not self.hand_still():
            return running(self, "waiting for the hand to be still for the frame")
        frame, problem = self.capture_frame()
        if frame is None:
            self._bad_frames += 1
            if self._bad_frames >= CAMERA_RETRIES:
                self.robot.hold()
                return self.fail(f"camera: {problem} ({self._bad_frames} frames in a row)")
            return running(self, f"waiting for a usable frame: {problem}")
        self._bad_frames = 0
        try:
            found = locate(frame, self._taught, self.rng)
        except VisionError as exc:
            return self.fail(f"global view not matched: {exc.reason} ({exc.inliers} inliers)")
        E = ee_error_from_camera(found.T_cstar_c, frame.T_cam_ee)
        shift = float(np.linalg.norm(E[:3, 3]))
        angle = float(np.linalg.norm(rotvec(E[:3, :3])))
        if shift > self._max_shift or angle > self._max_angle:
            return self.fail(
                f"implausible fit: {shift * 1000:.0f} mm, {np.degrees(angle):.1f} deg from the "
                f"taught view, more than the board can move ({found.inliers} inliers)"
            )
        if shift <= self.param("tolerance") and np.degrees(angle) <= self.param("angle_tolerance"):
            # Where the view would match exactly (the measured pose less the residual error).
            matched = frame.pose_ee_in_base @ inverse(E)
            correction = matched @ inverse(self.teach.T_global)
            self._set_output("correction", correction)
            self._set_output("inliers", int(found.inliers))
            self.feedback_message = (
                f"at the taught view: {shift * 1000:.2f} mm, {np.degrees(angle):.2f} deg "
                f"after {self._steps} steps ({found.inliers} inliers)"
            )
            return Status.SUCCESS
        if self._steps >= self.param("max_steps"):
            return self.fail(
                f"still {shift * 1000:.1f} mm, {np.degrees(angle):.2f} deg off after "
                f"{self._steps} steps; check lighting and that the board is in view"
            )
        # The velocity law integrates into the set-point (as v dt does), not onto the measured
        # pose: so a set-point offset that joint friction leaves is corrected too.
        delta = servo_step(E, self.param("gain"))
        base = self._goal if self._goal is not None else frame.pose_ee_in_base
        self._goal = base @ make_transform(rotvec_matrix(delta[3:]), delta[:3])
        # A step through free space, the camera not capturing until the hand is still again.
        self.robot.move_to(self._goal, free_space=True)
        self.still_for_far_view(self.teach.global_frame)
        self._moving = True
        self._steps += 1
        return running(
            self,
            f"step {self._steps}: {shift * 1000:.1f} mm, {np.degrees(angle):.2f} deg off",
            "servo",
        )
