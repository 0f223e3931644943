"""A ChArUco calibration target: its printed image, its corners found in a frame, and its pose
in the camera (OpenCV's ``cv2.aruco``).

Target frame: origin at the target's centre, x along its squares' x, y along its y, z out of
its printed face (OpenCV's board frame has its origin at a corner and z into the face: the
corners are given here in the target frame).
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from skills.transforms import make_transform, pose_matrix

MIN_CORNERS = 8  # a pose from fewer corners is too sensitive to one of them


class Detection(NamedTuple):
    """The target's corners found in one image."""

    ids: np.ndarray  # (N,) int, which chessboard corners
    image_points: np.ndarray  # (N, 2) [px]
    object_points: np.ndarray  # (N, 3) [m] the same corners, target frame


class TargetPose(NamedTuple):
    """The target's pose in the camera from one image, and how well it explains the corners."""

    T_target_in_cam: np.ndarray  # 4x4
    reprojection_px: float  # RMS over the corners
    corners: int


def board(target) -> cv2.aruco.CharucoBoard:
    """Return OpenCV's board for a cell's ``calibration.target``."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, target.dictionary))
    return cv2.aruco.CharucoBoard(
        tuple(int(n) for n in target.squares), target.square, target.marker, dictionary
    )


def size(target) -> tuple[float, float]:
    """Return the target's printed extent along its x and y [m]."""
    return target.squares[0] * target.square, target.squares[1] * target.square


def image(target, px_per_m: float = 8000.0) -> np.ndarray:
    """Return the target as printed, an RGB image of its whole extent (``px_per_m`` [px/m])."""
    sx, sy = size(target)
    width, height = int(round(sx * px_per_m)), int(round(sy * px_per_m))
    gray = board(target).generateImage((width, height), marginSize=0, borderBits=1)
    return np.ascontiguousarray(np.repeat(gray[..., None], 3, axis=2))


def corners_in_target(target) -> np.ndarray:
    """Return every chessboard corner in the target frame (N, 3) [m], by corner id."""
    sx, sy = size(target)
    points = np.asarray(board(target).getChessboardCorners(), float).reshape(-1, 3)
    # OpenCV's board frame: origin at the top-left corner of the printed image, y down the image,
    # z into the face. The target frame: origin at the centre, y up the image, z out of the face.
    return np.column_stack([points[:, 0] - sx / 2, sy / 2 - points[:, 1], -points[:, 2]])


def detect(target, rgb: np.ndarray) -> Detection | None:
    """Find the target's chessboard corners in an RGB image (None: too few to trust a pose).

    The corners are refined to subpixel by the detector (its markers locate each square first).
    """
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    detector = cv2.aruco.CharucoDetector(board(target))
    corners, ids, _, _ = detector.detectBoard(gray)
    if ids is None or corners is None:
        return None
    ids = np.asarray(ids).reshape(-1).astype(int)  # OpenCV 4: (N, 1); 5: (N,)
    if ids.size < MIN_CORNERS:
        return None
    points = np.asarray(corners, float).reshape(-1, 2)
    return Detection(ids, points, corners_in_target(target)[ids])


def target_pose(detection: Detection, K: np.ndarray) -> TargetPose:
    """Return the target's pose in the camera from its corners (IPPE for a plane, then
    Levenberg-Marquardt on the reprojection error), with no lens distortion: the model the
    skill's vision uses (:class:`skills.vision.frames.RGBDFrame` carries K alone)."""
    obj = np.ascontiguousarray(detection.object_points, np.float64)
    img = np.ascontiguousarray(detection.image_points, np.float64)
    no_distortion = np.zeros(5)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, no_distortion, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise ValueError("solvePnP found no pose for the target's corners")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, no_distortion, rvec, tvec)
    projected, _ = cv2.projectPoints(obj, rvec, tvec, K, no_distortion)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - img) ** 2, axis=1))))
    R, _ = cv2.Rodrigues(rvec)
    return TargetPose(make_transform(R, tvec.reshape(3)), rms, len(obj))


def project(K: np.ndarray, T_target_in_cam: np.ndarray, points_target: np.ndarray) -> np.ndarray:
    """Project target-frame points into the image (N, 2) [px]; NaN behind the camera."""
    p = points_target @ T_target_in_cam[:3, :3].T + T_target_in_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (p[:, :2] / p[:, 2:3]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    uv[p[:, 2] <= 0] = np.nan
    return uv


def outline(target) -> np.ndarray:
    """Return the target's four outer corners in the target frame (4, 3) [m]."""
    sx, sy = size(target)
    return np.array(
        [[-sx / 2, -sy / 2, 0], [sx / 2, -sy / 2, 0], [sx / 2, sy / 2, 0], [-sx / 2, sy / 2, 0]]
    )


def target_matrix(calibration) -> np.ndarray:
    """Return the cell's nominal target pose in the base frame (4x4)."""
    return pose_matrix(calibration.pose.xyz, calibration.pose.rpy_deg)
