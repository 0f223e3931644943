"""The servo law both arms run at 1 kHz: modes and events, the set-points, the brakes, the
spiral, the safety checks and the impedance torque.

:func:`command` is the whole law of one tick: advance the set-point of the running command
(a move along a ruckig trajectory, a press with its force loop and spiral), stop it at a
limit (:mod:`skills.control.limits`), brake it in contact, and compute the impedance torque.
It reads only what every arm measures: pose, Jacobian and twist (``state.terms``,
``state.twist``) and the estimated external wrench (``state.wrench``). The simulated arm
(:mod:`skills.robot.mujoco_loop`) and the real one (:mod:`skills.robot.franka_loop`) fill
those from their own sensing and call it; neither the law nor its :class:`Params` knows which.

A command is written into :class:`State` by :class:`skills.robot.commands.ImpedanceCommands`:
the mode (``ints[Int.MODE]``), the slots of ``state.command`` (:class:`Slot`) and the
vectors. A command that ends (a move reached, a press stopped) is recorded as an event and the
law holds from then on; the caller turns the event into a MotionResult.
"""

from __future__ import annotations

import enum
import sys
from typing import NamedTuple

import numpy as np
from numba import njit

from skills.control import compiled, fr3
from skills.control.chain import (
    Chain,
    Terms,
    chain_from_pinocchio,
    chain_pose,
    chain_terms,
    new_terms,
)
from skills.control.impedance import impedance_torque, limit_torque, rotation_error
from skills.control.limits import breached
from skills.control.model import ArmModel
from skills.control.trajectory import sample
from skills.control.wrench import ObserverState, cholesky, cholesky_solve

HOLD, MOVE, PRESS = 0, 1, 2  # modes
NO_EVENT, REACHED, FORCE, TRAVEL, TIMEOUT, LIMIT = 0, 1, 2, 3, 4, 5  # events
EVENT_REASONS = {
    REACHED: "reached",
    FORCE: "force",
    TRAVEL: "travel",
    TIMEOUT: "timeout",
    LIMIT: "limit",
}
PRESS_SPEED = 0.005  # [m/s] free-space speed of a press: damping along the axis = force / speed
# [m/s] a press's speed over the travel the caller knows is free (Slot.FREE_TRAVEL): the fine
# insert's step speed (its STEP_SPEED), at which a part is brought near a surface anyway
FREE_PRESS_SPEED = 0.02
# [m/s^2] it slows to its own speed by the free travel's end at this: braked at once, from
# 20 to 5 mm/s, the PCIe card's arm kicked sideways at 17 mm/s and met the housing at 58 N
FREE_PRESS_DECELERATION = 0.2
# Past its speed cap a braked motion meets this damping (a 25 N press's, at its 5 mm/s).
LIMITER_DAMPING = 5000.0  # [N s/m]
SPIRAL_SLIP = 1.5  # a spiral's part slides at most this times its path speed (or a press's)
PRESS_KI = 10.0  # [1/s] integral gain of the press's force loop
PRESS_CONTACT = 0.5  # the force loop acts once the estimate is past this share of the force
PRESS_I_MAX = 0.4  # its correction is at most this share of the force
# The hand counts as still below both speeds (the law keeps since when: Slot.STILL_SINCE). A
# camera's frame blurs by speed x exposure: at 2 mm/s over a 33 ms exposure (a 30 fps camera's
# longest) 0.07 mm, 0.4 px at 0.1 m with 615 px focal length; at 0.02 rad/s 0.4 px anywhere.
STILL_SPEED = 0.002  # [m/s] the tool point
STILL_RATE = 0.02  # [rad/s]


class Slot(enum.IntEnum):
    """The slots of ``State.command``: what the running command is, and where it started."""

    T0 = 0  # [s] when the command started
    DURATION = 1  # [s] a move's trajectory length, a press's time limit
    FORCE = 2  # [N] press: the push along EE z
    MAX_TRAVEL = 3  # [m] press: stop past this travel along EE z
    RAMP_TIME = 4  # [s] press: the force ramps up over this
    REACHED_RATIO = 5  # press: the force counts as reached at this share of it
    HOLD_TIME = 6  # [s] press: held this long once reached, then it stops on force
    REACHED_AT = 7  # [s] press: when the force was first reached (-1: not yet)
    FORCE_INTEGRAL = 8  # [N] press: the force loop's integral
    SPIRAL_PITCH = 9  # [m per turn] press: a spiral's pitch (0: no spiral)
    SPIRAL_SPEED = 10  # [m/s] press: a spiral's path speed
    SPIRAL_RADIUS = 11  # [m] press: a spiral's largest radius
    START_FORCE = 12  # [N] every command: the estimated force when it started
    START_OUTSIDE = 13  # [m] every command: the set-point outside the workspace at its start
    START_SPEED = 14  # [m/s] every command: the tool point's speed when it started
    # [m/s] a move's speed cap in contact, kept through the hold that follows it (0: none)
    CONTACT_SPEED = 15
    STILL_SINCE = 16  # [s] since when the hand has been still (STILL_SPEED; -1: moving)
    # move: 1 if its profiles are the seven joints' (a joint-space move: the set-point is the
    # tool point of the reference joint angles, fed forward, :func:`_feed_forward`), 0 if they
    # are the straight line's
    JOINT_SPACE = 17
    # [m/s] the tool-point speed under which the hand counts as still (0: STILL_SPEED), set
    # for a frame of something far (ImpedanceCommands.set_still_speed); reset by a command
    STILL_LIMIT = 18
    # [m] press: the travel it may cover at FREE_PRESS_SPEED before its own speed caps it
    # (0: none): how far the part is from anything the camera expects it to touch
    FREE_TRAVEL = 19


class Int(enum.IntEnum):
    """The slots of ``State.ints``."""

    MODE = 0  # HOLD, MOVE or PRESS
    EVENT = 1  # the event that ended the last command (NO_EVENT: none since it was taken)
    HAS_PREVIOUS_M = 2  # 1 once ``M_prev`` holds the mass matrix of the tick before
    NOISE_ROW = 3  # the simulated arm: the next row of its torque-sensor noise


class Vector(enum.IntEnum):
    """The rows of ``State.vectors``."""

    AXIS = 0  # move: the trajectory's rotation axis
    PRESS_AXIS = 1  # press: EE z when it started
    PRESS_START = 2  # press: the tool point when it started
    EE_X = 3  # press: EE x and y when it started (a spiral's plane)
    EE_Y = 4


class Params(NamedTuple):
    """Constants of the law on one arm (no sensing: that is the backend's)."""

    dt: float  # [s] the control period
    tau_limits: np.ndarray  # (7,) [Nm]
    torque_rate: float  # torque-rate limit [Nm/s]
    press_speed: float  # [m/s] free-space speed of a press
    force_limit: float  # [N] estimated contact force that stops a motion
    workspace: np.ndarray  # (2, 3) [m] lowest and highest tool point, base frame
    max_speed: float  # [m/s] measured tool-point speed that stops a motion
    joint_range: np.ndarray  # (2, 7) [rad] lowest and highest angle of each joint (the FR3's)
    joint_margin: float  # [rad] a joint this near either end stops a motion
    kinematics: Chain  # the arm's published kinematics (a joint-space move's set-points)


def law_params(controller, safety, dt: float) -> Params:
    """Return the law's constants on an FR3 from a cell's ``controller`` and ``safety``.

    Args:
        controller: the cell's ``controller:`` (its ``torque_rate_limit`` [Nm/s]).
        safety: the cell's ``safety:`` (force, workspace, speed, joint margin).
        dt: the control period [s].
    """
    box = safety.workspace
    arm = ArmModel()
    return Params(
        float(dt),
        np.array(fr3.TORQUE_LIMITS, float),
        float(controller.torque_rate_limit),
        PRESS_SPEED,
        float(safety.max_force),
        np.array([box.low, box.high], float),
        float(safety.max_speed),
        fr3.JOINT_RANGES.copy(),
        float(safety.joint_margin),
        chain_from_pinocchio(arm.model, arm.frame),
    )


class State(NamedTuple):
    """Everything the law changes, as arrays (updated in place)."""

    terms: Terms  # the model's terms at the last tick
    observer: ObserverState
    tau: np.ndarray  # (7,) last torque command [Nm]
    M_prev: np.ndarray  # (7, 7) mass matrix of the previous tick
    twist: np.ndarray  # (6,) EE twist, base frame
    wrench: np.ndarray  # (6,) estimated external wrench, EE frame
    T_sp: np.ndarray  # (4, 4) set-point
    v_sp: np.ndarray  # (6,) set-point twist
    a_sp: np.ndarray  # (6,) set-point acceleration (a joint-space move's; zero otherwise)
    ff: np.ndarray  # (6,) feed-forward wrench, base frame
    K: np.ndarray  # (6,) stiffness
    D: np.ndarray  # (6,) damping
    ints: np.ndarray  # (len(Int),) int64 (:class:`Int`)
    command: np.ndarray  # (len(Slot),) the running command (:class:`Slot`)
    vectors: np.ndarray  # (len(Vector), 3) (:class:`Vector`)
    profiles: np.ndarray  # (7, 8, 5) jerk profiles: the line's 4 first, or the 7 joints'
    ref: Terms  # a joint-space move: the pose and Jacobian of its reference joint angles
    q_ref: np.ndarray  # (7,) a joint-space move: the reference joint angles [rad]
    dq_ref: np.ndarray  # (7,) and their speeds [rad/s]
    T_start: np.ndarray  # (4, 4) trajectory start
    event: np.ndarray  # (8,) time, travel, wrench (6) at the event
    # (4,) the true contact force, for scoring (simulation): its peak [N], the time over
    # FORCE_BUDGET [s], the stretch over it now and the longest [s] (skills.robot.mujoco_loop)
    contact_truth: np.ndarray
    breach: np.ndarray  # (4,) kind, value, limit, axis of the limit that stopped a motion
    q: np.ndarray  # (7,) joint angles of this tick [rad]
    dq: np.ndarray  # (7,) joint speeds of this tick [rad/s]
    joint_start: np.ndarray  # (7,) each joint's excess past the joint margin when the command
    # started [rad] (:mod:`skills.control.limits`)


def new_state(terms: Terms, observer: ObserverState) -> State:
    """Return a zeroed state around the given model buffers and observer."""
    return State(
        terms,
        observer,
        np.zeros(7),
        np.zeros((7, 7)),
        np.zeros(6),
        np.zeros(6),
        np.eye(4),
        np.zeros(6),
        np.zeros(6),
        np.zeros(6),
        np.zeros(6),
        np.zeros(6),
        np.zeros(len(Int), np.int64),
        np.zeros(len(Slot)),
        np.zeros((len(Vector), 3)),
        np.zeros((7, 8, 5)),
        new_terms(),
        np.zeros(7),
        np.zeros(7),
        np.eye(4),
        np.zeros(8),
        np.zeros(4),
        np.zeros(4),
        np.zeros(7),
        np.zeros(7),
        np.zeros(7),
    )


@njit(cache=True)
def update_model(chain: Chain, dt, state, q, dq):
    """Compute the model terms, momentum and twist at (q, dq) with the controller's own model
    ``chain``; return (p, C^T dq - g), what a momentum observer needs."""
    terms = state.terms
    chain_terms(chain, q, dq, terms)
    n = q.shape[0]
    momentum = np.zeros(n)
    ct_minus_g = np.zeros(n)
    has_prev = state.ints[Int.HAS_PREVIOUS_M] == 1
    for i in range(n):
        mdot_dq = 0.0
        for j in range(n):
            momentum[i] += terms.M[i, j] * dq[j]
            if has_prev:
                mdot_dq += (terms.M[i, j] - state.M_prev[i, j]) * dq[j]
        ct_minus_g[i] = mdot_dq / dt - terms.nle[i]
    state.M_prev[:, :] = terms.M
    state.ints[Int.HAS_PREVIOUS_M] = 1
    for r in range(6):
        s = 0.0
        for k in range(n):
            s += terms.J[r, k] * dq[k]
        state.twist[r] = s
    return momentum, ct_minus_g


@njit(cache=True)
def _rodrigues(axis, angle, R0, out):
    """out = R0 @ exp(angle [axis]x)."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = axis[0], axis[1], axis[2]
    C = 1.0 - c
    E = np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )
    for r in range(3):
        for k in range(3):
            out[r, k] = R0[r, 0] * E[0, k] + R0[r, 1] * E[1, k] + R0[r, 2] * E[2, k]


@njit(cache=True)
def _event(state, code, t, travel):
    state.ints[Int.MODE] = HOLD
    state.ints[Int.EVENT] = code
    state.event[0] = t
    state.event[1] = travel
    state.event[2:] = state.wrench
    state.v_sp[:] = 0.0
    state.a_sp[:] = 0.0
    state.ff[:] = 0.0


@njit(cache=True)
def _move_setpoint(params, state, t):
    elapsed = t - state.command[Slot.T0]
    if state.command[Slot.JOINT_SPACE] > 0.0:
        _joint_setpoint(params, state, elapsed)
    else:
        _line_setpoint(state, elapsed)
    if elapsed >= state.command[Slot.DURATION]:
        _event(state, REACHED, t, 0.0)


@njit(cache=True)
def _joint_setpoint(params, state, elapsed):
    """A joint-space move: the set-point is the tool point at the reference joint angles; its
    acceleration is the change of its twist over the tick (the joints' own and the arm's
    turning: J ddq + dJ dq)."""
    sample(state.profiles, elapsed, state.q_ref, state.dq_ref)
    ref = state.ref
    chain_pose(params.kinematics, state.q_ref, ref)
    state.T_sp[:, :] = ref.T
    for r in range(6):
        v = 0.0
        for k in range(7):
            v += ref.J[r, k] * state.dq_ref[k]
        state.a_sp[r] = (v - state.v_sp[r]) / params.dt
        state.v_sp[r] = v


@njit(cache=True)
def _line_setpoint(state, elapsed):
    pos = np.zeros(4)
    vel = np.zeros(4)
    sample(state.profiles, elapsed, pos, vel)
    axis = state.vectors[Vector.AXIS]
    state.T_sp[:3, 3] = pos[:3]
    _rodrigues(axis, pos[3], state.T_start, state.T_sp)
    R0 = state.T_start
    for r in range(3):
        state.v_sp[r] = vel[r]
        state.v_sp[3 + r] = (R0[r, 0] * axis[0] + R0[r, 1] * axis[1] + R0[r, 2] * axis[2]) * vel[3]


@njit(cache=True)
def _brake(ff, vx, vy, vz, cap):
    """Add to ``ff`` a stiff damper's force on the velocity (vx, vy, vz) [m/s] past ``cap``: a
    speed under the cap is left alone."""
    speed = np.sqrt(vx**2 + vy**2 + vz**2)
    if speed > cap:
        k = LIMITER_DAMPING * (speed - cap) / speed
        ff[0] -= k * vx
        ff[1] -= k * vy
        ff[2] -= k * vz


@njit(cache=True)
def _contact_brake(state):
    """A move in contact, and the hold after it: the tool point moves no faster than
    ``command[Slot.CONTACT_SPEED]`` [m/s]. A push stored against the board, released when the
    part slips into the opening or off a wall top, then does not drive it into the key, a
    chamfer or the slot's floor."""
    v = state.twist
    state.ff[:3] = 0.0
    _brake(state.ff, v[0], v[1], v[2], state.command[Slot.CONTACT_SPEED])


@njit(cache=True)
def _lateral_brake(state, axis, cap):
    """A spiral's part held back by friction lags its set-point and, once free, slides to it:
    across ``axis`` it moves no faster than ``cap`` [m/s], so it does not strike the slot's
    end."""
    v = state.twist
    along = axis[0] * v[0] + axis[1] * v[1] + axis[2] * v[2]
    _brake(state.ff, v[0] - along * axis[0], v[1] - along * axis[1], v[2] - along * axis[2], cap)


@njit(cache=True)
def _press_setpoint(params, state, t):
    """The press: no stiffness along its axis, a ramped force, damping that caps its speed."""
    cmd = state.command
    elapsed = t - cmd[Slot.T0]
    force, max_travel = cmd[Slot.FORCE], cmd[Slot.MAX_TRAVEL]
    duration, ramp_time, ratio = cmd[Slot.DURATION], cmd[Slot.RAMP_TIME], cmd[Slot.REACHED_RATIO]
    axis, p0 = state.vectors[Vector.PRESS_AXIS], state.vectors[Vector.PRESS_START]
    T = state.terms.T
    travel = 0.0
    speed = 0.0
    for r in range(3):
        travel += axis[r] * (T[r, 3] - p0[r])
        speed += axis[r] * state.twist[r]
    # Zero stiffness along the axis: the set-point follows the tool point there.
    for r in range(3):
        state.T_sp[r, 3] = p0[r] + axis[r] * travel
    spiral = cmd[Slot.SPIRAL_PITCH] > 0
    radius = 0.0
    if spiral:
        # An Archimedean spiral r = b theta in the EE's x-y plane, at constant path speed:
        # arc length s ~ b theta^2 / 2 once past the first turn.
        b = cmd[Slot.SPIRAL_PITCH] / (2.0 * np.pi)
        theta = np.sqrt(2.0 * cmd[Slot.SPIRAL_SPEED] * elapsed / b)
        radius = b * theta
        ex, ey = state.vectors[Vector.EE_X], state.vectors[Vector.EE_Y]
        for r in range(3):
            state.T_sp[r, 3] += radius * (np.cos(theta) * ex[r] + np.sin(theta) * ey[r])
    ramp = 1.0 if ramp_time <= 0 else min(1.0, elapsed / ramp_time)
    # Extra damping along the axis caps the speed of a press that starts in free space,
    # so reaching the surface is not an impact.
    cap = params.press_speed
    left = cmd[Slot.FREE_TRAVEL] - travel  # free travel still ahead [m]
    if left > 0.0:
        cap = min(FREE_PRESS_SPEED, np.sqrt(cap**2 + 2.0 * FREE_PRESS_DECELERATION * left))
    extra = max(0.0, force / cap - state.D[0])
    # Joint friction holds back part of a feed-forward push once the arm stops; an integral on
    # the estimated force (only in contact, clamped) delivers the rest, as a force loop does.
    pushing = -state.wrench[2]
    if pushing > PRESS_CONTACT * force:
        cmd[Slot.FORCE_INTEGRAL] = min(
            PRESS_I_MAX * force,
            max(0.0, cmd[Slot.FORCE_INTEGRAL] + PRESS_KI * (force - pushing) * params.dt),
        )
    push = force * ramp + cmd[Slot.FORCE_INTEGRAL] - extra * speed
    for r in range(3):
        state.ff[r] = axis[r] * push
        state.ff[3 + r] = 0.0
    if spiral:
        _lateral_brake(state, axis, max(params.press_speed, SPIRAL_SLIP * cmd[Slot.SPIRAL_SPEED]))
    if -state.wrench[2] >= ratio * force:
        if cmd[Slot.REACHED_AT] < 0:
            cmd[Slot.REACHED_AT] = t
    else:
        cmd[Slot.REACHED_AT] = -1.0
    reached_at = cmd[Slot.REACHED_AT]
    if reached_at >= 0 and t - reached_at >= cmd[Slot.HOLD_TIME] and not spiral:
        code = FORCE  # a spiral search keeps pressing: only the drop (travel) ends it
    elif travel >= max_travel:
        code = TRAVEL
    elif elapsed >= duration or (spiral and radius > cmd[Slot.SPIRAL_RADIUS]):
        code = TIMEOUT
    else:
        return
    _event(state, code, t, travel)
    state.T_sp[:, :] = T


@njit(cache=True)
def command(params, state, t):
    """One tick of the law at time ``t`` [s]: advance the set-point, then the impedance
    torque [Nm].

    ``state.terms`` (T, J, g), ``state.twist`` and ``state.wrench`` must hold this tick's
    measurement. A backend whose robot compensates gravity leaves ``terms.g`` at zero.

    Args:
        params: :class:`Params`.
        state: :class:`State`.
        t: robot time [s].
    """
    T = state.terms.T
    mode = state.ints[Int.MODE]
    if mode == MOVE:
        _move_setpoint(params, state, t)
    elif mode == PRESS:
        _press_setpoint(params, state, t)
    if mode != HOLD:
        start = state.command[Slot.START_FORCE : Slot.START_SPEED + 1]  # the limits' baselines
        if breached(params, state, start):
            _event(state, LIMIT, t, 0.0)  # hold still where the arm is, stiffness kept
            state.T_sp[:, :] = T
    if state.command[Slot.CONTACT_SPEED] > 0.0:  # a move's cap (other commands start at 0)
        _contact_brake(state)
    error = np.zeros(6)
    velocity_error = np.zeros(6)
    error[:3] = T[:3, 3] - state.T_sp[:3, 3]
    error[3:] = rotation_error(T[:3, :3], state.T_sp[:3, :3])
    velocity_error[:] = state.twist - state.v_sp
    tau = impedance_torque(
        state.terms.J, error, velocity_error, state.K, state.D, state.terms.g, state.ff
    )
    if state.ints[Int.MODE] == MOVE and state.command[Slot.JOINT_SPACE] > 0.0:
        tau += _feed_forward(state)
    tau = limit_torque(tau, state.tau, params.torque_rate, params.dt, params.tau_limits)
    state.tau[:] = tau
    _track_stillness(state, t)
    return tau


# A joint-space move holds the arm's redundancy to its reference joint angles through the
# null space of the task (Franka's own Cartesian impedance example holds it alike, at 10-20).
NULL_STIFFNESS = 20.0  # [Nm/rad]
NULL_DAMPING = 2.0 * np.sqrt(NULL_STIFFNESS)  # [Nm s/rad]


@njit(cache=True)
def _feed_forward(state):
    """Return a joint-space move's feed-forward torque [Nm]: J^T Lambda a_sp, the torque
    that gives the tool point the set-point's acceleration with the arm's Cartesian inertia
    Lambda = (J M^-1 J^T)^-1 (Khatib's operational-space feed-forward, from the controller's
    model), and the null-space torque N^T (K_n (q_ref - q) + D_n (dq_ref - dq)),
    N^T = I - J^T Lambda J M^-1, which keeps the redundant joints on their reference without
    moving the tool point.

    Without the feed-forward an impedance lags an accelerating set-point by (Lambda / K) a,
    and once the set-point stops the arm catches up and swings about it on its spring: 9 mm
    and 0.6 s after a move at 0.7 m/s and 4 m/s^2 (3000 N/m, the damping of a unit mass).
    Without the null-space torque the joints the impedance leaves free settle elsewhere
    after it (the straight pushes from the detailed view then drift; docs/skill.md).
    """
    J, M = state.terms.J, state.terms.M
    n = J.shape[1]
    L = cholesky(M)  # factored once for the six rows below
    X = np.empty((6, n))  # rows of (M^-1 J^T)^T
    for r in range(6):
        X[r] = cholesky_solve(L, J[r].copy())
    A = np.zeros((6, 6))  # J M^-1 J^T
    for r in range(6):
        for c in range(6):
            for k in range(n):
                A[r, c] += J[r, k] * X[c, k]
    tau = np.zeros(n)
    for k in range(n):
        tau[k] = NULL_STIFFNESS * (state.q_ref[k] - state.q[k])
        tau[k] += NULL_DAMPING * (state.dq_ref[k] - state.dq[k])
    LA = cholesky(A)  # factored once for both solves
    f = cholesky_solve(LA, state.a_sp.copy())  # Lambda a
    b = np.zeros(6)  # J M^-1 tau
    for r in range(6):
        for k in range(n):
            b[r] += X[r, k] * tau[k]
    # its task-space part taken off: N^T tau = tau - J^T Lambda J M^-1 tau
    f -= cholesky_solve(LA, b)
    for k in range(n):
        for r in range(6):
            tau[k] += J[r, k] * f[r]
    return tau


@njit(cache=True)
def _track_stillness(state, t):
    """Keep in ``command[Slot.STILL_SINCE]`` since when the measured twist has been under
    STILL_SPEED (or ``command[Slot.STILL_LIMIT]``) and STILL_RATE (-1 while it is not)."""
    v = state.twist
    limit = state.command[Slot.STILL_LIMIT]
    limit = STILL_SPEED if limit <= 0.0 else limit
    still = v[0] ** 2 + v[1] ** 2 + v[2] ** 2 <= limit**2 and (
        v[3] ** 2 + v[4] ** 2 + v[5] ** 2 <= STILL_RATE**2
    )
    if not still:
        state.command[Slot.STILL_SINCE] = -1.0
    elif state.command[Slot.STILL_SINCE] < 0.0:
        state.command[Slot.STILL_SINCE] = t


# the law and every file it calls into, compiled together (skills.control.compiled)
LAW_MODULES = ("chain", "impedance", "limits", "trajectory", "wrench", "servo")


def law_modules() -> list:
    """The modules the law is compiled from."""
    return [sys.modules[f"skills.control.{name}"] for name in LAW_MODULES]


compiled.refresh("servo", law_modules())
