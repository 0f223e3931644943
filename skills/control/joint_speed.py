"""How fast a Cartesian move turns the arm's joints, and the slower move that keeps them within
their limits.

A straight line at the arm's Cartesian limits can ask a joint for more than the FR3 allows
(a 75 deg turn of the hand about a tool point 0.2 m out turns the elbow, joint 4, at 3.3 rad/s
at 1 rad/s: its limit is 2.62). The move's joint speeds are found by following it with the
minimum-norm joint rates (``pinv(J) v``, the arm's kinematics from published data), and the
move is slowed in time, the same line, until the fastest joint stays within a share of its limit.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from skills.control import fr3
from skills.control.model import ArmModel
from skills.control.trajectory import CartesianTrajectory, sample
from skills.transforms import rotvec, rotvec_matrix

# The fastest joint's minimum-norm rate stays within this share of its limit. Measured on the
# simulated arm: under impedance control the joints run up to 1.42 times those rates (the arm
# lags its set-point, then catches up; its null space drifts): 0.5 x 1.42 leaves 29 % spare.
JOINT_SPEED_SHARE = 0.5
SAMPLE_PERIOD = 0.01  # [s] the move is followed at this step
RETIMES = 4  # slower plans tried at most
# A plan is slowed at most this much in all: near a singularity (a goal out of reach) the
# rates grow without bound, and the move then stops on the joints' limits, as it would anyway.
MAX_SLOWDOWN = 4.0


def peak_joint_speed(trajectory: CartesianTrajectory, q0: np.ndarray, arm: ArmModel) -> np.ndarray:
    """Return each joint's peak speed [rad/s] along ``trajectory`` from joint angles ``q0``."""
    q = np.array(q0, float)
    peak = np.zeros(7)
    pos, vel = np.zeros(4), np.zeros(4)
    R0 = trajectory.T_start[:3, :3]
    axis = R0 @ trajectory.axis  # the rotation axis in the base frame
    steps = max(2, int(np.ceil(trajectory.duration / SAMPLE_PERIOD)) + 1)
    dt = trajectory.duration / (steps - 1)
    for k in range(steps):
        sample(trajectory.profiles, k * dt, pos, vel)
        twist = np.concatenate([vel[:3], axis * vel[3]])
        T = arm.pose(q)
        goal = R0 @ rotvec_matrix(trajectory.axis * pos[3])
        error = np.concatenate([pos[:3] - T[:3, 3], _rotation_error(goal, T[:3, :3])])
        J = pin.computeFrameJacobian(arm.model, arm.data, q, arm.frame, pin.LOCAL_WORLD_ALIGNED)
        J_pinv = np.linalg.pinv(J)
        dq = J_pinv @ twist
        peak = np.maximum(peak, np.abs(dq))
        q = q + dq * dt + J_pinv @ error  # along the line, its drift corrected
    return peak


def slowed_limits(
    T_start: np.ndarray,
    T_goal: np.ndarray,
    limits: tuple[tuple, tuple, tuple],
    q0: np.ndarray,
    arm: ArmModel,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the Cartesian ``limits`` (velocity, acceleration, jerk: each (translation,
    rotation)) of the straight-line move from ``T_start`` to ``T_goal``, from joint angles
    ``q0``, slowed in time until every joint stays within JOINT_SPEED_SHARE of the FR3's
    speed limit (at most MAX_SLOWDOWN times)."""
    velocity, acceleration, jerk = (np.array(v, float) for v in limits)
    allowed = JOINT_SPEED_SHARE * np.array(fr3.JOINT_SPEED_LIMITS)
    slowed = 1.0
    for _ in range(RETIMES):
        trajectory = CartesianTrajectory(T_start, T_goal, velocity, acceleration, jerk)
        ratio = float(np.max(peak_joint_speed(trajectory, q0, arm) / allowed))
        if not np.isfinite(ratio):  # the rates blew up (a singularity): as slow as allowed
            ratio = np.inf
        if ratio <= 1.0 or slowed >= MAX_SLOWDOWN:
            break
        # Time scaled by r: speeds / r, accelerations / r^2, jerks / r^3 (a margin of 2 %).
        r = min(ratio * 1.02, MAX_SLOWDOWN / slowed)
        slowed *= r
        velocity, acceleration, jerk = velocity / r, acceleration / r**2, jerk / r**3
    return velocity, acceleration, jerk


def _rotation_error(R_goal: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The rotation vector from ``R`` to ``R_goal``, base frame."""
    return rotvec(R_goal @ R.T)
