"""The simulated cell's wrist camera for an arm that has none: franky-sim.

franky-sim simulates the arm alone, without the board or a camera. This camera renders the
MuJoCo cell (board, slot, part in the hand) as the wrist camera would see it from the pose the
real backend reports, so teach and PBVS run end to end through the Franka backend and its
camera interface. The cell's camera errors (depth noise, dropout, mount and focal error of
simulated robot ``seed``) apply as in the simulated cell; the board stays where it was taught.
With ``calibration_target`` the cell's ChArUco target is drawn too (tools/calibrate.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from skills.cell import Cell
from skills.robot.mujoco import taught_robot
from skills.sim.scene import build_model
from skills.vision.frames import RGBDFrame


class SceneCamera:
    """Renders the cell from wherever the arm's tool point is (a :class:`Camera`)."""

    def __init__(self, cell: Cell, seed: int = 0, calibration_target: bool = False):
        model = build_model(cell, calibration_target=True) if calibration_target else None
        self._scene = taught_robot(cell, seed, model=model)

    def true_mount(self) -> np.ndarray:
        """The simulated camera's true mount (the cell's times its hidden error), for scoring."""
        return self._scene.cell.camera.mount.matrix() @ self._scene.hidden.T_mount_error

    def capture(self, pose_ee_in_base: np.ndarray, time: float) -> RGBDFrame:
        """Pose the simulated arm at ``pose_ee_in_base`` and render its wrist camera."""
        self._scene.reset_to_pose(pose_ee_in_base)
        # the franky-sim arm is the one that waits for its frames: render at once
        frame = self._scene.camera.capture(self._scene.state().pose_ee_in_base, time)
        return dataclasses.replace(frame, pose_ee_in_base=pose_ee_in_base.copy(), time=time)

    def close(self) -> None:
        if self._scene is not None:
            self._scene.close()
            self._scene = None
