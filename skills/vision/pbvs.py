"""Position-based visual servoing: where the camera is relative to a taught view, and the law.

Frames. ``c`` is the optical frame of the current camera (z forward, x right, y down), ``c*``
that of the camera when the taught frame was taken, ``ee`` the end effector. ``T_cstar_c`` is
the pose of ``c`` in ``c*``: a point ``p_c`` seen now is at ``T_cstar_c @ p_c`` in the taught
camera frame; it is the identity when the camera is back at the taught pose.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from skills.errors import VisionError
from skills.transforms import inverse, rotvec
from skills.vision.features import Features, detect, gray, match
from skills.vision.frames import RGBDFrame
from skills.vision.geometry import RigidFit, back_project, ransac_rigid

# Matches that must agree on one rigid motion. 20 pairs of ~1 mm noise already fix the
# translation to ~0.3 mm; successful locates on rendered frames have 130-530.
MIN_INLIERS = 20
MIN_INLIER_RATIO = 0.2  # of the matches with depth must be inliers (measured: 0.42-0.99)
MIN_SPREAD = 0.005  # [m] RMS extent of the inliers across their second principal axis
MIN_DEPTH_FRACTION = 0.10  # of the pixels must have depth
BLANK_STD = 3.0  # [grey levels] below this standard deviation a frame is blank
SATURATED_FRACTION = 0.5  # of the pixels at 255 make a frame saturated
CHECK_STRIDE = 4  # [px] the frame checks look at every 4th pixel of every 4th row
# The inlier threshold follows the noise of a matched pair at its depth z: the D435i's
# stereo depth error sigma_z = z^2 subpixel / (f baseline), and ORB's keypoint placement,
# about 1 px (measured: median 0.6-0.8 px on the four finest of its eight octaves, 1.2-2.6 px
# on the coarsest), i.e. z / f across each image axis. Both frames add theirs.
DEPTH_SUBPIXEL = 0.08  # [px] D435i stereo matching error
DEPTH_BASELINE = 0.050  # [m] D435i stereo baseline
KEYPOINT_SIGMA = 1.0  # [px]
INLIER_SIGMAS = 2.5  # threshold = this many RMS pair residuals
MIN_THRESHOLD = 0.0005  # [m] floor: a focal error bends a fit by a few tenths of a mm


class Keyframe(NamedTuple):
    """The features of one RGB-D frame and their 3D points in its camera frame."""

    features: Features
    points: np.ndarray  # (N, 3) [m], NaN rows where the pixel has no depth
    has_depth: np.ndarray  # (N,) bool


class Located(NamedTuple):
    """Where the current camera is relative to the taught one."""

    T_cstar_c: np.ndarray  # 4x4 pose of the current camera frame in the taught camera frame
    inliers: int  # matched features that agree with the fit
    matches: int  # matched features with depth in both frames
    rms: float  # [m] RMS 3D residual of the inliers
    pixels_current: np.ndarray  # (inliers, 2) inlier pixels (u, v) in the current frame
    pixels_taught: np.ndarray  # (inliers, 2) the same features in the taught frame


def inlier_threshold(z: np.ndarray, fx: float) -> np.ndarray:
    """Return the inlier threshold [m] of matched points at depth ``z`` [m], focal ``fx`` [px].

    ``INLIER_SIGMAS`` times the RMS length of the residual of a true pair, whose two points each
    carry a depth error sigma_z and a lateral error z KEYPOINT_SIGMA / f on two axes: 1.0 mm at
    0.12 m (the middle of the detailed view), 4.1 mm at 0.45 m, 5.3 mm at 0.55 m (the middle of
    the global view).
    """
    z = np.asarray(z, dtype=np.float64)
    sigma_z = z * z * DEPTH_SUBPIXEL / (fx * DEPTH_BASELINE)
    sigma_xy = z * KEYPOINT_SIGMA / fx
    return np.maximum(MIN_THRESHOLD, INLIER_SIGMAS * np.sqrt(2.0 * (sigma_z**2 + 2 * sigma_xy**2)))


def check_frame(frame: RGBDFrame, name: str) -> None:
    """Raise VisionError when a frame cannot give a pose: blank, saturated, too little depth.

    Args:
        frame: the frame.
        name: what to call it in the message ("current", "taught").
    """
    # Every 4th pixel each way: the statistics are the same and cost 1/16.
    g = gray(frame.rgb[::CHECK_STRIDE, ::CHECK_STRIDE])
    saturated = float(np.mean(g == 255))
    if saturated > SATURATED_FRACTION:
        raise VisionError(
            f"{name} frame is saturated ({saturated:.0%} of pixels at 255): over-exposed or "
            "facing a light; reduce the exposure or shade the camera"
        )
    std = float(g.std())
    if std < BLANK_STD:
        raise VisionError(
            f"{name} frame is blank (grey-level spread {std:.1f} < {BLANK_STD}): lens covered, "
            "lights off, or the camera is not streaming"
        )
    depth = frame.depth[::CHECK_STRIDE, ::CHECK_STRIDE]
    valid = float(np.mean(np.isfinite(depth) & (depth > 0)))
    if valid < MIN_DEPTH_FRACTION:
        raise VisionError(
            f"{name} frame has depth on {valid:.0%} of its pixels (need "
            f"{MIN_DEPTH_FRACTION:.0%}): the scene is nearer than the depth camera's minimum "
            "range or beyond its maximum, or the depth stream is off"
        )


def keyframe(frame: RGBDFrame, name: str = "taught") -> Keyframe:
    """Check a frame, detect its features and back-project them (do it once for a taught view).

    Raises:
        VisionError: the frame is blank, saturated or has too little depth.
    """
    check_frame(frame, name)
    features = detect(frame.rgb)
    points, has_depth = back_project(features.points, frame.depth, frame.K)
    return Keyframe(features, points, has_depth)


def locate(
    current: RGBDFrame,
    taught: RGBDFrame | Keyframe,
    rng: np.random.Generator,
    min_inliers: int = MIN_INLIERS,
) -> Located:
    """Return the pose of the current camera frame in the taught camera frame.

    ORB features of the current frame are matched to the taught ones, matched pixels with
    depth in both frames become 3D points, and a RANSAC rigid fit (Kabsch) over them gives
    ``T_cstar_c``, refitted on all inliers. Pass the taught view as a :class:`Keyframe` (see
    :func:`keyframe`) to skip detecting its features again on every call.

    Args:
        current: the frame just taken.
        taught: the taught frame, or its keyframe.
        rng: the source of the RANSAC samples.
        min_inliers: the fewest matches that must agree on the motion.

    Raises:
        VisionError: with the reason and the inlier count, when either frame is blank,
            saturated or lacks depth, when too few features match (the board out of view,
            occluded or moved too far), or when the inliers are too few or nearly collinear.
    """
    ref = taught if isinstance(taught, Keyframe) else keyframe(taught)
    now = keyframe(current, "current")
    pairs = _matches_with_depth(now, ref, min_inliers)
    P, Q = now.points[pairs[:, 0]], ref.points[pairs[:, 1]]
    threshold = inlier_threshold(0.5 * (P[:, 2] + Q[:, 2]), float(current.K[0, 0]))
    fit = ransac_rigid(P, Q, rng, threshold)
    _check_fit(fit, P, min_inliers)
    return Located(
        fit.T,
        int(fit.inliers.sum()),
        len(pairs),
        fit.rms,
        now.features.points[pairs[fit.inliers, 0]],
        ref.features.points[pairs[fit.inliers, 1]],
    )


def _matches_with_depth(now: Keyframe, ref: Keyframe, min_inliers: int) -> np.ndarray:
    """Return the (current, taught) index pairs of matches with depth in both frames."""
    if len(now.features.points) < min_inliers:
        raise VisionError(
            f"current frame has {len(now.features.points)} features (need {min_inliers}): "
            "the view is textureless or out of focus; is the board in view?"
        )
    pairs = match(now.features, ref.features)
    pairs = pairs[now.has_depth[pairs[:, 0]] & ref.has_depth[pairs[:, 1]]]
    if len(pairs) < min_inliers:
        raise VisionError(
            f"{len(pairs)} features with depth match the taught frame (need {min_inliers}): "
            "the board is out of view, occluded, or far from the taught view"
        )
    return pairs


def _check_fit(fit: RigidFit | None, P: np.ndarray, min_inliers: int) -> None:
    """Raise VisionError unless enough matches, spread in 2D, agree on the fitted motion."""
    inliers = 0 if fit is None else int(fit.inliers.sum())
    if fit is None or inliers < min_inliers:
        raise VisionError(
            f"{inliers} of {len(P)} matches agree on one motion (need {min_inliers}): "
            "the board is mostly out of view or occluded, or the scene differs from the taught one",
            inliers,
        )
    if inliers < MIN_INLIER_RATIO * len(P):
        raise VisionError(
            f"only {inliers} of {len(P)} matches ({inliers / len(P):.0%}) agree on one motion "
            f"(need {MIN_INLIER_RATIO:.0%}): the scene differs from the taught one "
            "(parts moved, a second board in view?)",
            inliers,
        )
    inner = P[fit.inliers]
    across = np.linalg.svd(inner - inner.mean(axis=0), compute_uv=False)[1] / np.sqrt(inliers)
    if across < MIN_SPREAD:
        raise VisionError(
            f"the {inliers} inliers lie along a line ({across * 1e3:.1f} mm across, need "
            f"{MIN_SPREAD * 1e3:.0f}): the rotation about it is unknown; bring more of the "
            "board into view",
            inliers,
        )


def visual_error(T_cstar_c: np.ndarray) -> np.ndarray:
    """Return s_v = (t [m], theta u [rad]) of ``T_cstar_c``: zero at the taught pose."""
    return np.concatenate([T_cstar_c[:3, 3], rotvec(T_cstar_c[:3, :3])])


def pbvs_velocity(T_cstar_c: np.ndarray, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the camera twist of the PBVS law, ``v_c = -gain R^T t``, ``w_c = -gain theta u``.

    With it the error decreases exponentially, ``d/dt s_v = -gain s_v``, and the camera centre
    moves along a straight line in the taught camera frame.

    Args:
        T_cstar_c: pose of the current camera frame in the taught camera frame.
        gain: lambda [1/s].

    Returns:
        v_c [m/s] and w_c [rad/s], in the current camera frame.
    """
    R, t = T_cstar_c[:3, :3], T_cstar_c[:3, 3]
    return -gain * R.T @ t, -gain * rotvec(R)


def camera_twist_to_ee(v_c: np.ndarray, w_c: np.ndarray, T_cam_ee: np.ndarray) -> np.ndarray:
    """Return the EE twist (v_ee, w_ee), in the EE frame, that moves the camera by (v_c, w_c).

    The camera is rigid on the EE: ``T_cam_in_base = T_ee_in_base X`` with ``X = T_cam_ee =
    (R, p)`` constant. A body twist V is ``T^-1 dT/dt``, so ``V_c = X^-1 V_ee X`` (as 4x4
    matrices) and ``V_ee = X V_c X^-1 = Ad(X) V_c``:

        w_ee = R w_c
        v_ee = R v_c + p x (R w_c)

    the EE turns as the camera does, and its tool point moves as the camera centre does less
    the lever arm: the camera centre sits at ``p`` from the tool point, so its velocity is
    ``v_ee + w_ee x p``, which is ``R v_c``.

    Args:
        v_c: camera linear velocity in the camera frame [m/s].
        w_c: camera angular velocity in the camera frame [rad/s].
        T_cam_ee: 4x4 camera optical frame in the EE frame.

    Returns:
        (v_ee [m/s], w_ee [rad/s]) as one 6-vector, in the EE frame.
    """
    R, p = T_cam_ee[:3, :3], T_cam_ee[:3, 3]
    w_ee = R @ np.asarray(w_c, dtype=np.float64)
    v_ee = R @ np.asarray(v_c, dtype=np.float64) + np.cross(p, w_ee)
    return np.concatenate([v_ee, w_ee])


def ee_error_from_camera(T_cstar_c: np.ndarray, T_cam_ee: np.ndarray) -> np.ndarray:
    """Return the pose of the current EE in the taught EE frame, ``X T_cstar_c X^-1``.

    ``X = T_cam_ee``: ``T_cam_in_base = T_ee_in_base X`` for both poses, so ``inverse(T_ee*)
    T_ee = X inverse(T_cam*) T_cam X^-1``. The relative EE move back to the taught pose is its
    inverse, ``x_des = x_t @ inverse(result)``: as a (translation, rotation vector) step in the
    EE frame it is ``(-R^T t, -theta u)``, the PBVS law of :func:`pbvs_velocity` at gain 1 in
    the EE frame. ``visual_error(result)`` is the EE-frame s_v.

    Args:
        T_cstar_c: pose of the current camera frame in the taught camera frame.
        T_cam_ee: 4x4 camera optical frame in the EE frame.

    Returns:
        4x4 pose of the current EE frame in the taught EE frame.
    """
    return T_cam_ee @ T_cstar_c @ inverse(T_cam_ee)


def masked_keyframe(frame: RGBDFrame, mask: np.ndarray, name: str = "taught"):
    """Return the vision keyframe of a taught frame without features on the tool mask."""
    kf = keyframe(frame, name)
    uv = np.rint(kf.features.points).astype(int)
    h, w = mask.shape
    inside = mask[np.clip(uv[:, 1], 0, h - 1), np.clip(uv[:, 0], 0, w - 1)]
    return Keyframe(kf.features, kf.points, kf.has_depth & ~inside)
