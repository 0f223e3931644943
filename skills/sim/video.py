"""A film of a simulated run: the cell seen from a scene camera beside it, at the run's own
pace (a frame each 1/FPS of robot time, so it plays back in real time), as WebM (VP8).

The scene camera looks at the slot from the front and above, far enough to keep the arm's last
half metre in view; it is a picture for people, never an input of the skill.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import cv2
import mujoco
import numpy as np

from skills.errors import SkillsError

FPS = 25  # frames a second of robot time (and of playback)
SIZE = (480, 360)  # [px] width, height
DISTANCE = 0.75  # [m] from the slot
AZIMUTH, ELEVATION = 215.0, -25.0  # [deg] MuJoCo's free camera: from the front left, above
LOOK_UP = 0.12  # [m] the view's centre above the slot: the hand over it in view too


@contextlib.contextmanager
def _quiet_stderr():
    """Silence what native code writes to standard error (file descriptor 2) meanwhile."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class SceneVideo:
    """Film a simulated robot (a :class:`skills.robot.mujoco.MujocoRobot`) to ``path``.

    Raises:
        SkillsError: OpenCV cannot write WebM here (its FFmpeg has no VP8).
    """

    def __init__(self, robot, path: Path):
        self.robot, self.path = robot, Path(path)
        with _quiet_stderr():  # FFmpeg notes that WebM files VP8 under another tag: harmless
            self._writer = cv2.VideoWriter(
                str(self.path), cv2.VideoWriter_fourcc(*"VP80"), FPS, SIZE
            )
        if not self._writer.isOpened():
            raise SkillsError(f"{self.path}: OpenCV cannot write WebM (VP8) video here")
        try:
            self._renderer = mujoco.Renderer(robot.model, SIZE[1], SIZE[0])
        except BaseException:
            self._writer.release()
            raise
        self._camera = mujoco.MjvCamera()
        self._camera.lookat = robot.slot_pose()[:3, 3] + np.array([0.0, 0.0, LOOK_UP])
        self._camera.distance, self._camera.azimuth = DISTANCE, AZIMUTH
        self._camera.elevation = ELEVATION
        self._next = None
        self.frames = 0

    def tick(self, t: float) -> None:
        """Add the frames due by robot time ``t`` [s] (the cell as it is now)."""
        if self._next is None:
            self._next = t
        if t + 1e-9 < self._next:
            return
        self._renderer.update_scene(self.robot.data, self._camera)
        image = cv2.cvtColor(self._renderer.render(), cv2.COLOR_RGB2BGR)
        while self._next <= t + 1e-9:  # a tick longer than a frame repeats it
            self._writer.write(image)
            self.frames += 1
            self._next += 1.0 / FPS

    def close(self) -> None:
        """Finish the file and free the renderer."""
        if self._writer is not None:
            self._writer.release()
            self._renderer.close()
            self._writer = None
