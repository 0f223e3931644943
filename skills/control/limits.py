"""The cell's safety limits as the servo law checks them, on every backend.

Every tick of a move or press, :func:`breached` compares the estimated contact force, the
set-point against the workspace box, the measured tool-point speed and the measured joint
angles with the cell's ``safety:``. Past one, the loop holds where the arm is (stiffness kept)
and :func:`breach_reason` says which limit, the value and the time. A command that starts past
a limit may go on while it goes no further, so a back-off out of a breach always runs: the
baselines are recorded at its start
(:meth:`skills.robot.commands.ImpedanceCommands._set_limit_baseline`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from skills.control import fr3

FORCE_LIMIT, WORKSPACE_LIMIT, SPEED_LIMIT, JOINT_LIMIT = 1, 2, 3, 4  # state.breach[0]
FORCE_GROWTH = 2.0  # [N] a command that starts past the force limit may raise it this much
SPEED_GROWTH = 0.05  # [m/s] a command that starts past the speed limit may raise it this much
WORKSPACE_ATOL = 1e-6  # [m] a set-point this little further out is not going further
JOINT_ATOL = 1e-4  # [rad] a joint this little deeper is not going deeper (sensor noise)


def breach_reason(breach: np.ndarray, t: float) -> str:
    """Say which limit stopped a motion, with the value and the time."""
    kind, value, limit, axis = breach
    if kind == FORCE_LIMIT:
        return (
            f"force limit: the estimated contact force reached {value:.1f} N, over the cell's "
            f"safety.max_force of {limit:.0f} N, at t = {t:.3f} s; holding there"
        )
    if kind == SPEED_LIMIT:
        return (
            f"speed limit: the tool point moved at {value:.2f} m/s, over the cell's "
            f"safety.max_speed of {limit:.2f} m/s, at t = {t:.3f} s; holding there"
        )
    if kind == JOINT_LIMIT:
        joint = int(axis)
        low, high = fr3.JOINT_RANGES[:, joint]
        end, name = (low, "lower") if value < limit else (high, "upper")
        return (
            f"joint limit: joint {joint + 1} reached {value:.4f} rad, within the cell's "
            f"safety.joint_margin ({abs(end - limit):.3f} rad) of its {name} end "
            f"({end:.4f} rad), at t = {t:.3f} s; holding there"
        )
    side = "low" if value < limit else "high"
    return (
        f"workspace limit: the motion took the tool point's {'xyz'[int(axis)]} to "
        f"{value:.4f} m, past safety.workspace.{side} ({limit:.4f} m), at t = {t:.3f} s; "
        "holding there"
    )


@njit(cache=True)
def outside(workspace, p):
    """How far ``p`` is outside the workspace box [m] (0 inside), and the axis and bound of
    the largest excess (axis -1 inside)."""
    total, axis, bound, worst = 0.0, -1, 0.0, 0.0
    for r in range(3):
        excess = max(workspace[0, r] - p[r], p[r] - workspace[1, r], 0.0)
        total += excess
        if excess > worst:
            worst, axis = excess, r
            bound = workspace[0, r] if p[r] < workspace[0, r] else workspace[1, r]
    return total, axis, bound


@njit(cache=True, inline="always")
def _past_margin(joint_range, margin, q, i):
    """How far joint ``i`` is past ``margin`` inside its range [rad] (0 if not), and the
    bound it is past (or nearest)."""
    low, high = joint_range[0, i] + margin, joint_range[1, i] - margin
    return max(low - q[i], q[i] - high, 0.0), (low if q[i] < low else high)


def joint_excess(joint_range, margin, q, out) -> None:
    """Write into ``out`` how far each joint is past ``margin`` inside its range [rad] (0 if
    not): the loop's own check, uncompiled, for a command's baseline (a first compiled call
    would compile while the loop waits for the guard)."""
    for i in range(q.shape[0]):
        out[i] = _past_margin.py_func(joint_range, margin, q, i)[0]


@njit(cache=True, inline="always")
def _norm3(v):
    """Length of a vector's first three components (a wrench's force, a twist's velocity)."""
    return np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@njit(cache=True)
def _breach(state, kind, value, limit, axis):
    state.breach[0] = kind
    state.breach[1] = value
    state.breach[2] = limit
    state.breach[3] = axis


@njit(cache=True)
def breached(params, state, start):
    """Record and return whether the running command has gone past a limit.

    ``start`` holds the estimated force [N], the set-point's distance outside the workspace [m]
    and the tool point's speed [m/s] when the command started, ``state.joint_start`` each
    joint's excess past its margin: a command may go on past a limit while it goes no further,
    and no joint may go deeper than it started.
    """
    force = _norm3(state.wrench)
    allowed = max(params.force_limit, start[0] + FORCE_GROWTH)
    if force > allowed:
        _breach(state, FORCE_LIMIT, force, allowed, -1)
        return True
    p = state.T_sp[:3, 3]
    total, axis, bound = outside(params.workspace, p)
    if total > start[1] + WORKSPACE_ATOL:
        _breach(state, WORKSPACE_LIMIT, p[axis], bound, axis)
        return True
    speed = _norm3(state.twist)
    allowed = max(params.max_speed, start[2] + SPEED_GROWTH)
    if speed > allowed:
        _breach(state, SPEED_LIMIT, speed, allowed, -1)
        return True
    for i in range(state.q.shape[0]):
        excess, bound = _past_margin(params.joint_range, params.joint_margin, state.q, i)
        if excess > state.joint_start[i] + JOINT_ATOL:
            _breach(state, JOINT_LIMIT, state.q[i], bound, i)
            return True
    return False
