"""Eye-in-hand calibration from views of a fixed target: OpenCV's AX = XB solvers, the residual
each leaves, and a refinement of the best on the corners' reprojection error.

X is the camera's optical frame in the EE frame (``T_cam_ee``, the cell's ``camera.mount``).
For view i the arm reports ``T_ee_in_base[i]`` and the camera sees the target at
``T_target_in_cam[i]``; the target does not move, so ``T_ee_in_base[i] @ X @ T_target_in_cam[i]``
is one pose for every i. How far apart those poses are, and how far the corners land from
where that one pose puts them, says how much to trust X.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from skills.transforms import inverse, make_transform, rotvec, rotvec_matrix
from skills.vision.charuco import Detection, project, target_pose

METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


class Residual(NamedTuple):
    """How well a mount explains the views."""

    reprojection_px: float  # RMS of every corner against the target's one pose
    spread_mm: float  # RMS of the per-view target positions about their mean
    spread_deg: float  # RMS of the per-view target rotations about their mean


class Solution(NamedTuple):
    """A mount from one method, and its residual."""

    method: str
    T_cam_ee: np.ndarray
    T_target_in_base: np.ndarray  # the target's pose the views agree on
    residual: Residual


def mean_pose(poses: list[np.ndarray]) -> np.ndarray:
    """Return the mean of poses: translations averaged, rotations by the chordal mean."""
    R = sum(T[:3, :3] for T in poses)
    U, _, Vt = np.linalg.svd(R)
    R_mean = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return make_transform(R_mean, np.mean([T[:3, 3] for T in poses], axis=0))


def residual(
    T_cam_ee: np.ndarray,
    T_ee_in_base: list[np.ndarray],
    T_target_in_cam: list[np.ndarray],
    detections: list[Detection],
    K: np.ndarray,
    T_target_in_base: np.ndarray | None = None,
) -> tuple[Residual, np.ndarray]:
    """Return the residual of a mount and the target's pose in the base frame it implies
    (the mean over views unless given)."""
    in_base = [Te @ T_cam_ee @ Tt for Te, Tt in zip(T_ee_in_base, T_target_in_cam, strict=True)]
    target = mean_pose(in_base) if T_target_in_base is None else T_target_in_base
    offsets = [inverse(target) @ T for T in in_base]
    spread_mm = float(np.sqrt(np.mean([np.sum(T[:3, 3] ** 2) for T in offsets]))) * 1000
    spread_deg = float(
        np.degrees(np.sqrt(np.mean([np.sum(rotvec(T[:3, :3]) ** 2) for T in offsets])))
    )
    errors = []
    for Te, det in zip(T_ee_in_base, detections, strict=True):
        predicted = inverse(Te @ T_cam_ee) @ target
        errors.append(project(K, predicted, det.object_points) - det.image_points)
    px = float(np.sqrt(np.mean(np.sum(np.concatenate(errors) ** 2, axis=1))))
    return Residual(px, spread_mm, spread_deg), target


def solve_all(
    T_ee_in_base: list[np.ndarray],
    T_target_in_cam: list[np.ndarray],
    detections: list[Detection],
    K: np.ndarray,
) -> list[Solution]:
    """Solve AX = XB with each of OpenCV's methods; return the solutions, best (lowest
    reprojection error) first. A method that fails or returns no rotation is left out."""
    R_g = [T[:3, :3] for T in T_ee_in_base]
    t_g = [T[:3, 3].reshape(3, 1) for T in T_ee_in_base]
    R_t = [T[:3, :3] for T in T_target_in_cam]
    t_t = [T[:3, 3].reshape(3, 1) for T in T_target_in_cam]
    solutions = []
    for name, flag in METHODS.items():
        try:
            R, t = cv2.calibrateHandEye(R_g, t_g, R_t, t_t, method=flag)
        except cv2.error:
            continue
        if R is None or not np.all(np.isfinite(R)) or abs(np.linalg.det(R) - 1) > 1e-3:
            continue
        X = make_transform(R, np.asarray(t, float).reshape(3))
        res, target = residual(X, T_ee_in_base, T_target_in_cam, detections, K)
        solutions.append(Solution(name, X, target, res))
    return sorted(solutions, key=lambda s: s.residual.reprojection_px)


def _perturb(T: np.ndarray, delta: np.ndarray) -> np.ndarray:
    return T @ make_transform(rotvec_matrix(delta[3:]), delta[:3])


def refine(
    start: Solution,
    T_ee_in_base: list[np.ndarray],
    T_target_in_cam: list[np.ndarray],
    detections: list[Detection],
    K: np.ndarray,
    principal_point: bool = False,
    iterations: int = 40,
) -> tuple[Solution, np.ndarray]:
    """Refine a mount, the target's pose and the focal lengths together on the corners'
    reprojection error (Levenberg-Marquardt; ``principal_point``: the principal point too).

    The linear solvers weigh each view's pose error alike, and a focal length a percent off
    puts every target a percent too far: through the arm's poses the views fix both.
    Returns the solution and the intrinsics it found.
    """
    size = 16 if principal_point else 14

    def camera(params: np.ndarray) -> np.ndarray:
        K_new = K.copy()
        K_new[0, 0] *= 1 + params[12]
        K_new[1, 1] *= 1 + params[13]
        if principal_point:
            K_new[0, 2] += params[14]
            K_new[1, 2] += params[15]
        return K_new

    def errors(params: np.ndarray) -> np.ndarray:
        X = _perturb(start.T_cam_ee, params[:6])
        target = _perturb(start.T_target_in_base, params[6:12])
        K_new = camera(params)
        out = []
        for Te, det in zip(T_ee_in_base, detections, strict=True):
            predicted = inverse(Te @ X) @ target
            out.append(project(K_new, predicted, det.object_points) - det.image_points)
        return np.concatenate(out).ravel()

    params = np.zeros(size)
    e = errors(params)
    cost = float(e @ e)
    damping = 1e-3
    step = np.zeros(size)
    for _ in range(iterations):
        J = np.empty((e.size, size))
        for k in range(size):
            d = np.zeros(size)
            d[k] = 1e-6
            J[:, k] = (errors(params + d) - e) / 1e-6
        H, g = J.T @ J, J.T @ e
        improved = False
        while damping <= 1e6:
            step = -np.linalg.solve(H + damping * np.diag(np.diag(H) + 1e-12), g)
            trial = errors(params + step)
            if np.all(np.isfinite(trial)) and float(trial @ trial) < cost:
                params, e, cost = params + step, trial, float(trial @ trial)
                damping = max(damping / 3, 1e-9)
                improved = True
                break
            damping *= 4
        if not improved or np.linalg.norm(step) < 1e-10:
            break
    X = _perturb(start.T_cam_ee, params[:6])
    target = _perturb(start.T_target_in_base, params[6:12])
    K_new = camera(params)
    # each view's own target pose, seen through the refined intrinsics
    seen = [target_pose(det, K_new).T_target_in_cam for det in detections]
    res, _ = residual(X, T_ee_in_base, seen, detections, K_new, target)
    return Solution(f"{start.method}, refined", X, target, res), K_new


def rotation_spread(T_ee_in_base: list[np.ndarray]) -> tuple[float, float]:
    """How well the views' rotations constrain AX = XB: the singular values [deg] of the
    stacked rotation vectors of every view relative to the first. Two large values and a
    third near zero mean every rotation is about one axis (the mount's translation along it
    is then unknown); all three large is a well-spread set. Returns (largest, smallest)."""
    R0 = T_ee_in_base[0][:3, :3]
    vectors = np.array([rotvec(R0.T @ T[:3, :3]) for T in T_ee_in_base[1:]])
    if len(vectors) < 3:
        return 0.0, 0.0
    s = np.linalg.svd(vectors, compute_uv=False) / np.sqrt(len(vectors))
    return float(np.degrees(s[0])), float(np.degrees(s[-1]))
