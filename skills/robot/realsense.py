"""An Intel RealSense D4xx as the eye-in-hand camera, on pyrealsense2 (extra ``realsense``).

Colour and depth stream at the cell's resolution; depth is aligned to the colour camera, so
one pixel is one point of both, and scaled to metres. The frame reports the cell's calibrated
intrinsics and hand-eye mount (``camera:`` in the cell file), as the simulated camera does;
the stream's own factory intrinsics are compared with them when the camera starts, and a
difference of more than 2 % (a different camera or resolution) is refused.
"""

from __future__ import annotations

import contextlib

import numpy as np

from skills.cell import Cell
from skills.errors import RobotError
from skills.vision.frames import RGBDFrame

FPS = 30
WAIT_MS = 2000  # a frame later than this is a camera fault
INTRINSICS_RTOL = 0.02


class RealSenseCamera:
    """The first RealSense found, or the one with ``serial``.

    Raises:
        RobotError: pyrealsense2 is missing, no camera answers, or its intrinsics are not the
            cell's.
    """

    def __init__(self, cell: Cell, serial: str | None = None):
        try:
            import pyrealsense2 as rs
        except ImportError as exc:
            raise RobotError(
                f"the RealSense camera needs pyrealsense2 ({exc}): pip install -e '.[realsense]'"
            ) from exc
        self._rs = rs
        self.cell = cell
        cam = cell.camera
        config = rs.config()
        if serial:
            config.enable_device(serial)
        config.enable_stream(rs.stream.color, cam.width, cam.height, rs.format.rgb8, FPS)
        config.enable_stream(rs.stream.depth, cam.width, cam.height, rs.format.z16, FPS)
        self._pipeline = rs.pipeline()
        try:
            profile = self._pipeline.start(config)
        except RuntimeError as exc:
            raise RobotError(
                f"no RealSense camera started ({cam.width}x{cam.height}): {exc}"
            ) from exc
        self._scale = profile.get_device().first_depth_sensor().get_depth_scale()
        self._align = rs.align(rs.stream.color)
        stream = profile.get_stream(rs.stream.color).as_video_stream_profile()
        factory = stream.get_intrinsics()
        self.K = cell.camera.matrix()
        measured = np.array([factory.fx, factory.fy, factory.ppx, factory.ppy])
        taught = np.array([cam.fx, cam.fy, cam.cx, cam.cy])
        if np.any(np.abs(measured - taught) > INTRINSICS_RTOL * taught):
            self.close()
            raise RobotError(
                f"the camera's intrinsics {measured.round(1).tolist()} (fx, fy, cx, cy) are not "
                f"the cell's {taught.tolist()} ({cell.path}, camera:): write the camera's own "
                "values into the cell's camera: fx, fy, cx, cy (then calibrate the mount: "
                "tools/calibrate.py)"
            )
        self.T_cam_ee = cam.mount.matrix()

    def capture(self, pose_ee_in_base: np.ndarray, time: float) -> RGBDFrame:
        """Wait for the next frame pair; depth outside the cell's range is 0 (no depth)."""
        try:
            frames = self._align.process(self._pipeline.wait_for_frames(WAIT_MS))
        except RuntimeError as exc:
            raise RobotError(f"no camera frame within {WAIT_MS} ms: {exc}") from exc
        color, depth_frame = frames.get_color_frame(), frames.get_depth_frame()
        if not color or not depth_frame:
            raise RobotError("the camera gave a frame without colour or depth")
        rgb = np.asanyarray(color.get_data()).copy()
        depth = np.asanyarray(depth_frame.get_data()).astype(np.float32) * self._scale
        cam = self.cell.camera
        depth[(depth < cam.depth_min) | (depth > cam.depth_max)] = 0.0
        return RGBDFrame(rgb, depth, self.K.copy(), self.T_cam_ee.copy(), pose_ee_in_base, time)

    def close(self) -> None:
        with contextlib.suppress(RuntimeError):  # never started, or already stopped
            self._pipeline.stop()
