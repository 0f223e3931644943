"""Joint-space moves through free space: every joint on its own jerk-limited profile, all
arriving together, the tool point following the path the joints make.

A straight line that turns the hand far asks one joint for much more than the others (the
SSD's 75 deg turn from the global view to its tilted socket: the elbow, joint 4, then sets
the pace of the whole line at 2.4 s). In joint space each joint runs at its own limits: the
same move takes 1.5 s (the hand's turn then held to the cell's free-space rotation speed).
The path is no longer a line, so a joint-space move is planned
only where nothing is near (``free_space``) and taken only when its path stays inside the
cell's workspace and what the hand carries never comes lower than on the line; otherwise the
move is the line.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from ruckig import InputParameter, Result, Ruckig, Trajectory

from skills.control import fr3
from skills.control.model import ArmModel
from skills.control.trajectory import sample
from skills.outline import edge_in_ee, pieces
from skills.transforms import rotvec, rotvec_matrix

# Each joint's profile stays within this share of the FR3's joint limits (speed 2.62-5.26
# rad/s, acceleration 10 rad/s^2; docs/specs.md S25a). The impedance follows a joint-space
# reference closely (the feed-forward gives it the set-point's acceleration, the null-space
# torque holds the redundant joints to it): the joints run within 1.15 times the reference's
# rates (a line's minimum-norm rates, skills.control.joint_speed, are exceeded 1.42 times).
SPEED_SHARE = 0.7
ACCELERATION = 10.0  # [rad/s^2] the FR3's joint acceleration limit (S25a)
# [rad/s^3] far under the FR3's 5000: the tool point's jerk stays near the free-space limit
# a cell gives its lines (100 m/s^3 at the 0.5-0.8 m the hand is from the shoulder)
JERK = 150.0
SAMPLE_PERIOD = 0.01  # [s] the path is checked at this step
FOLLOW_STEP = 0.005  # [m, rad] the line is followed to its end in steps of about this
# [m] the path may come this much lower than the line's lowest point: an eighth of the 40 mm
# over the slot that the approach pose keeps clear (docs/skill.md); at the start a joint path
# turning the hand dips 2-3 mm before it rises
CLEARANCE = 0.005
# Where the tool point would pass its free-space speeds, the joints' speed limits are lowered
# (their accelerations kept: only the cruise is too quick) at most this many times; then the
# first plan is slowed in time as a whole, which keeps within the speeds for sure. On the
# SSD's turn, which at the joints' limits swings the hand at 2.9 rad/s: 1.49 s, against 1.82 s
# slowed in time.
RETIMES = 3
# A line under the plain impedance arrives lagging its set-point and rings before the hand is
# still; on the joints' path, fed forward, the arm rests sooner: on the SSD's turn 0.17 s
# after the set-point's arrival against the line's 0.31 s (tests/test_cycle.py), after a
# rough locate's 50 mm step the line's 0.46 s. So the joints' path is taken where it arrives
# no more than this later than the line: the hand is still sooner all the same.
REST_ADVANTAGE = 0.2  # [s]
IK_TOL = 1e-7  # [m, rad]


class JointTrajectory(NamedTuple):
    """A planned joint-space move."""

    q_start: np.ndarray  # (7,) [rad]
    q_goal: np.ndarray  # (7,) [rad]
    duration: float  # [s]
    profiles: np.ndarray  # (7, 8, 5) jerk profiles, as skills.control.trajectory.sample reads


def _jacobian(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    return pin.computeFrameJacobian(arm.model, arm.data, q, arm.frame, pin.LOCAL_WORLD_ALIGNED)


def _error(T_goal: np.ndarray, T: np.ndarray) -> np.ndarray:
    return np.concatenate([T_goal[:3, 3] - T[:3, 3], rotvec(T_goal[:3, :3] @ T[:3, :3].T)])


def _settle_on(arm: ArmModel, T_goal: np.ndarray, q: np.ndarray, iterations: int = 20):
    """Newton steps of minimum-norm joint changes from ``q`` onto ``T_goal``."""
    q = np.array(q, float)
    for _ in range(iterations):
        e = _error(T_goal, arm.pose(q))
        if np.linalg.norm(e) < IK_TOL:
            break
        q = q + np.linalg.pinv(_jacobian(arm, q)) @ e
    return q


def _consistent_inverse(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """The dynamically consistent inverse of the Jacobian, M^-1 J^T (J M^-1 J^T)^-1: the joint
    rates of least kinetic energy for a twist, as a torque-controlled arm's redundancy follows
    its own inertia under a Cartesian impedance."""
    J = _jacobian(arm, q)
    M = pin.crba(arm.model, arm.data, q)
    M = np.triu(M) + np.triu(M, 1).T
    X = np.linalg.solve(M, J.T)
    return X @ np.linalg.inv(J @ X)


def line_end(arm: ArmModel, T_start: np.ndarray, T_goal: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Return the joint angles the arm would reach at ``T_goal`` by the straight line from
    ``T_start`` (joint angles ``q`` there): followed with the rates of least kinetic energy,
    the arm's own choice of its redundancy under the impedance, continuous with where it is
    (never a jump to another branch). The minimum-norm rates drift elsewhere: on the SSD's turn
    down to its socket they ended with joint 1 a radian round, the Jacobian twice as badly
    conditioned, and the wrench estimate at the press a third off."""
    shift = np.linalg.norm(T_goal[:3, 3] - T_start[:3, 3])
    w = rotvec(T_start[:3, :3].T @ T_goal[:3, :3])
    n = max(2, int(np.ceil(max(shift, np.linalg.norm(w) * 0.2) / FOLLOW_STEP)))
    q = _settle_on(arm, T_start, q)
    for k in range(1, n + 1):
        s = k / n
        T = np.eye(4)
        T[:3, 3] = T_start[:3, 3] + s * (T_goal[:3, 3] - T_start[:3, 3])
        T[:3, :3] = T_start[:3, :3] @ rotvec_matrix(w * s)
        q = q + _consistent_inverse(arm, q) @ _error(T, arm.pose(q))
    return _settle_on(arm, T_goal, q)


def _profiles(q0, q1, velocity, acceleration, jerk) -> tuple[float, np.ndarray]:
    inp = InputParameter(7)
    inp.current_position, inp.target_position = list(q0), list(q1)
    inp.current_velocity = inp.current_acceleration = [0.0] * 7
    inp.target_velocity = inp.target_acceleration = [0.0] * 7
    inp.max_velocity, inp.max_acceleration = list(velocity), list(acceleration)
    inp.max_jerk = list(jerk)
    trajectory = Trajectory(7)
    result = Ruckig(7).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise ValueError(f"ruckig could not plan the joint-space move: {result}")
    table = np.zeros((7, 8, 5))
    for dof, profile in enumerate(trajectory.profiles[0]):
        table[dof, :7, 0] = profile.t
        table[dof, :7, 1] = profile.j
        table[dof, :, 2] = profile.a
        table[dof, :, 3] = profile.v
        table[dof, :, 4] = profile.p
    return float(trajectory.duration), table


def carried_points(part) -> np.ndarray:
    """The tool point and the corners of ``part``'s outline boxes (None: the tool point
    alone), EE frame [m]: what must come no lower on a joint-space path than on the line."""
    points = [np.zeros(3)]
    if part is not None:
        X = edge_in_ee(part)
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)
        for piece in pieces(part):
            for sign in corners:
                points.append(X[:3, :3] @ (np.array(piece.centre) + sign * piece.half) + X[:3, 3])
    return np.array(points)


def _carried(points_ee: np.ndarray, T: np.ndarray) -> np.ndarray:
    return points_ee @ T[:3, :3].T + T[:3, 3]


def plan_joint_move(
    arm: ArmModel,
    q: np.ndarray,
    T_start: np.ndarray,
    T_goal: np.ndarray,
    max_speed: tuple[float, float],
    workspace: tuple[np.ndarray, np.ndarray],
    carried_ee: np.ndarray,
    joint_margin: float,
) -> JointTrajectory | None:
    """Plan the joint-space move from ``T_start`` (joint angles near ``q``) to ``T_goal``.

    Args:
        arm: the arm's kinematics.
        q: the measured joint angles [rad].
        T_start, T_goal: the set-point now and the goal (4x4, base frame).
        max_speed: the tool point's free-space speed limits (translation [m/s], rotation
            [rad/s]): the move is slowed in time to keep within them. (The cell's free-space
            accelerations and jerks shape its straight lines; a joint-space move's are the
            joints' own, SPEED_SHARE of the FR3's.)
        workspace: (low, high) corners of the box the tool point stays in [m].
        carried_ee: (n, 3) points of what the hand carries, EE frame [m] (the tool point too).
        joint_margin: [rad] every joint stays this far inside its range.

    Returns None where the path would leave the workspace, come lower than the line, or
    bring a joint near the end of its range: the move is then the straight line.
    """
    q0 = _settle_on(arm, T_start, q)
    q1 = line_end(arm, T_start, T_goal, q0)
    if np.linalg.norm(_error(T_goal, arm.pose(q1))) > 1e-5:
        return None  # the line does not reach the goal: let the line's own checks say why
    low, high = fr3.JOINT_RANGES + np.array([[joint_margin], [-joint_margin]])
    velocity = np.array(fr3.JOINT_SPEED_LIMITS) * SPEED_SHARE
    acceleration = np.full(7, ACCELERATION * SPEED_SHARE)
    jerk = np.full(7, JERK)
    floor = _line_floor(T_start, T_goal, carried_ee) - CLEARANCE
    box_low, box_high = (np.asarray(v, float) for v in workspace)
    lin_v, ang_v = max_speed
    first = None
    for attempt in range(RETIMES + 2):
        duration, profiles = _profiles(q0, q1, velocity, acceleration, jerk)
        ratio = 1.0
        for t in np.linspace(0.0, duration, max(2, int(np.ceil(duration / SAMPLE_PERIOD)) + 1)):
            qt, dqt = _at(profiles, t)
            if np.any(qt < low) or np.any(qt > high):
                return None
            T = arm.pose(qt)
            if np.any(T[:3, 3] < box_low) or np.any(T[:3, 3] > box_high):
                return None
            if _carried(carried_ee, T)[:, 2].min() < floor:
                return None
            twist = _jacobian(arm, qt) @ dqt
            ratio = max(ratio, np.linalg.norm(twist[:3]) / lin_v, np.linalg.norm(twist[3:]) / ang_v)
        if ratio <= 1.0:
            return JointTrajectory(q0, q1, duration, profiles)
        if first is None:
            first = (ratio, velocity, acceleration, jerk)
        if attempt < RETIMES:  # the joints' speeds lowered, their accelerations kept
            velocity = velocity / (ratio * 1.02)
        elif attempt == RETIMES:  # the first plan slowed in time by its ratio: within for sure
            r, velocity, acceleration, jerk = first
            r *= 1.02  # time scaled by r: speeds / r, accelerations / r^2, jerks / r^3
            velocity, acceleration, jerk = velocity / r, acceleration / r**2, jerk / r**3
    return None


def _line_floor(T_start: np.ndarray, T_goal: np.ndarray, carried_ee: np.ndarray) -> float:
    """The lowest any carried point comes on the straight line (position and rotation
    interpolated alike, as the line's move does) [m]."""
    w = rotvec(T_start[:3, :3].T @ T_goal[:3, :3])
    lowest = np.inf
    for s in np.linspace(0.0, 1.0, 101):
        T = np.eye(4)
        T[:3, 3] = T_start[:3, 3] + s * (T_goal[:3, 3] - T_start[:3, 3])
        T[:3, :3] = T_start[:3, :3] @ rotvec_matrix(w * s)
        lowest = min(lowest, float(_carried(carried_ee, T)[:, 2].min()))
    return lowest


def _at(profiles: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    pos, vel = np.zeros(7), np.zeros(7)
    sample(profiles, t, pos, vel)
    return pos, vel
