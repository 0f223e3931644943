"""Rigid transforms: 4x4 matrices, rotation vectors (theta u) and roll-pitch-yaw. Pure numpy."""

from __future__ import annotations

import numpy as np


def rpy_matrix(rpy_deg) -> np.ndarray:
    """Return R = Rz(yaw) Ry(pitch) Rx(roll) for angles in degrees."""
    r, p, y = np.radians(rpy_deg)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def pose_matrix(xyz, rpy_deg=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Return the 4x4 transform of a translation [m] and roll-pitch-yaw [deg]."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy_deg)
    T[:3, 3] = xyz
    return T


def make_transform(R: np.ndarray, t) -> np.ndarray:
    """Return the 4x4 transform of rotation ``R`` and translation ``t``."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def inverse(T: np.ndarray) -> np.ndarray:
    """Return the inverse of a rigid 4x4 transform."""
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def rotvec(R: np.ndarray) -> np.ndarray:
    """Return theta u, the rotation vector of ``R`` [rad]."""
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-7:
        return axis / 2.0
    if np.pi - theta < 1e-4:
        # Near pi the skew part vanishes: the angle comes from atan2 (arccos is flat there),
        # the axis from the symmetric part, u u^T = (S - cos I) / (1 - cos), which gives it
        # only up to sign; the skew part, small but not yet zero, says which sign (short of
        # pi, -u would be the opposite rotation; at pi exactly both are right).
        theta = np.arctan2(np.linalg.norm(axis) / 2.0, (np.trace(R) - 1.0) / 2.0)
        uu = ((R + R.T) / 2.0 - np.cos(theta) * np.eye(3)) / (1.0 - np.cos(theta))
        k = int(np.argmax(np.diag(uu)))
        u = uu[:, k] / np.sqrt(uu[k, k])
        u = u / np.linalg.norm(u)
        if np.dot(u, axis) < 0.0:
            u = -u
        return theta * u
    return theta * axis / (2.0 * np.sin(theta))


def rotvec_matrix(w) -> np.ndarray:
    """Return the rotation matrix of a rotation vector ``w`` [rad] (Rodrigues)."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w)
    if theta < 1e-12:
        return np.eye(3)
    k = w / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def pose_error(T_current: np.ndarray, T_desired: np.ndarray) -> np.ndarray:
    """Return x~ = (p - p_d, theta u of R R_d^T), both in the base frame [m, rad]."""
    err = np.empty(6)
    err[:3] = T_current[:3, 3] - T_desired[:3, 3]
    err[3:] = rotvec(T_current[:3, :3] @ T_desired[:3, :3].T)
    return err


def adjoint_wrench(R: np.ndarray) -> np.ndarray:
    """Return the 6x6 matrix that rotates a wrench (F, M) by ``R`` (same reference point)."""
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    return A


def matrix_rpy(R: np.ndarray) -> np.ndarray:
    """Return (roll, pitch, yaw) [deg] of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    pitch = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.degrees([roll, pitch, yaw])


def pose_record(T: np.ndarray) -> dict:
    """Return a pose as the cell files and the tools' JSON write it: ``xyz`` [m] to 10 um,
    ``rpy_deg`` [deg] to a thousandth of a degree (no negative zeros)."""
    return {
        "xyz": [round(float(v), 5) + 0.0 for v in T[:3, 3]],
        "rpy_deg": [round(float(v), 3) + 0.0 for v in matrix_rpy(T[:3, :3])],
    }


def pose_distance(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Return how far pose ``T_a`` is from ``T_b``: translation [mm] and rotation [deg]."""
    d = inverse(T_b) @ T_a
    return float(np.linalg.norm(d[:3, 3]) * 1000), float(
        np.degrees(np.linalg.norm(rotvec(d[:3, :3])))
    )
