"""Camera frames: the RGB-D frame record, the eye-in-hand camera protocol, and whether a frame
can be used at all, before any matching."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

BLANK_STD = 2.0  # grey levels: a frame flatter than this shows nothing
MIN_DEPTH = 0.2  # share of pixels with depth below which a frame cannot be located


@dataclass(frozen=True)
class RGBDFrame:
    """One camera frame: colour, depth in metres (0 = no depth), intrinsics and mount."""

    rgb: np.ndarray  # HxWx3 uint8
    depth: np.ndarray  # HxW float32 [m]
    K: np.ndarray  # 3x3 intrinsics the camera was calibrated with
    T_cam_ee: np.ndarray  # 4x4 calibrated camera optical frame in the EE frame
    pose_ee_in_base: np.ndarray  # 4x4 EE pose when the frame was taken
    time: float  # [s]


@runtime_checkable
class Camera(Protocol):
    """An eye-in-hand RGB-D camera: the simulated one (:class:`skills.sim.camera.SimCamera`) or
    a RealSense (:class:`skills.robot.realsense.RealSenseCamera`)."""

    def capture(self, pose_ee_in_base: np.ndarray, time: float) -> RGBDFrame:
        """Return a frame, stamped with the EE pose and robot time it was taken at."""
        ...

    def close(self) -> None:
        """Release the device."""
        ...


def _std(image: np.ndarray) -> float:
    """The standard deviation of all an image's values, as ``image.std()`` (to 1e-12), from
    OpenCV's per-channel figures: eight times faster on a 640x480 colour frame."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] > 4 or not image.size:
        return float(image.std())
    mean, std = (v.ravel() for v in cv2.meanStdDev(np.ascontiguousarray(image)))
    return float(np.sqrt(max(0.0, np.mean(std * std + mean * mean) - np.mean(mean) ** 2)))


def frame_problem(frame: RGBDFrame) -> str:
    """Say what makes ``frame`` unusable (black, saturated, blank, without depth), or ''."""
    rgb = np.asarray(frame.rgb)
    if _std(rgb) < BLANK_STD:
        level = float(rgb.mean())
        kind = "black" if level < 40 else "white (saturated)" if level > 215 else "blank"
        return f"the frame is {kind} (mean level {level:.0f}): check the camera and the light"
    depth = np.asarray(frame.depth)
    valid = np.count_nonzero(depth > 0) / max(depth.size, 1)
    if valid < MIN_DEPTH:
        return f"only {valid:.0%} of the frame has depth: check the camera's range and what it sees"
    return ""
