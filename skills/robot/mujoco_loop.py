"""The 1 kHz loop of the simulated arm, compiled: controller, wrench estimate and mj_step.

:func:`run` does ``n`` ticks without returning to Python. Each tick reads what a Franka reads
(joint angles and speeds, link-side joint torques from MuJoCo's joint torque sensors, plus
noise and offset), computes the controller's model terms (:mod:`skills.control.chain`), the
momentum observer, the set-point of the current command and the impedance torque, writes the
motor torques and calls MuJoCo's own ``mj_step`` (through ctypes, on the very model and data of
the Python bindings). A command that ends (a move reached, a press stopped) is recorded as an
event and the loop holds from then on; the Python side turns the event into a MotionResult.
"""

from __future__ import annotations

import ctypes
import os
from typing import NamedTuple

import mujoco
import numpy as np
from numba import njit

from skills.control.chain import Chain, Terms, chain_terms
from skills.control.impedance import impedance_torque, limit_torque, rotation_error
from skills.control.trajectory import sample
from skills.control.wrench import ObserverState, observer_update, wrench_from_torques
from skills.robot.limits import breached

HOLD, MOVE, PRESS = 0, 1, 2  # modes
PRESS_SPEED = 0.005  # [m/s] free-space speed of a press: damping along the axis = force / speed
# Past its speed cap a braked motion meets this damping (a 25 N press's, at its 5 mm/s).
LIMITER_DAMPING = 5000.0  # [N s/m]
SPIRAL_SLIP = 1.5  # a spiral's part slides at most this times its path speed (or a press's)
PRESS_KI = 10.0  # [1/s] integral gain of the press's force loop
PRESS_CONTACT = 0.5  # the force loop acts once the estimate is past this share of the force
PRESS_I_MAX = 0.4  # its correction is at most this share of the force
NO_EVENT, REACHED, FORCE, TRAVEL, TIMEOUT, LIMIT = 0, 1, 2, 3, 4, 5  # events
EVENT_REASONS = {
    REACHED: "reached",
    FORCE: "force",
    TRAVEL: "travel",
    TIMEOUT: "timeout",
    LIMIT: "limit",
}
SPIKE_TIME = 0.005  # [s] an injected wrench spike's length (one each second)


def mj_step_function():
    """Return MuJoCo's C ``mj_step`` from the library the Python bindings loaded."""
    path = os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")
    step = ctypes.CDLL(path).mj_step
    step.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    step.restype = None
    return step


def is_compiled(real_arm: bool = False) -> bool:
    """Return whether numba's cache holds the loop (if not, the first tick compiles it, ~15 s):
    the simulated arm's whole loop, or (``real_arm``) the command half a real arm runs."""
    try:
        return os.path.exists((command if real_arm else run)._cache._cache_file._index_path)
    except AttributeError:  # another numba layout: say nothing rather than guess
        return True


class Params(NamedTuple):
    """Constants of one simulated arm."""

    chain: Chain  # the controller's model
    dt: float  # [s]
    tau_limits: np.ndarray  # (7,) [Nm]
    torque_rate: float  # torque-rate limit [Nm/s]
    observer_gain: float  # [1/s]
    filter_gain: float  # low-pass update gain
    torque_offset: np.ndarray  # (7,) sensor offset [Nm]
    torque_adr: np.ndarray  # (7,) sensordata index of each joint torque (site z)
    contact_adr: int  # sensordata index of the part-board contact sensor
    press_speed: float  # [m/s] free-space speed of a press
    force_limit: float  # [N] estimated contact force that stops a motion
    workspace: np.ndarray  # (2, 3) [m] lowest and highest tool point, base frame
    wrench_fault: np.ndarray  # (3,) injected: spike [N] along EE z, 5 ms each second; drift [N/s]
    max_speed: float  # [m/s] measured tool-point speed that stops a motion
    joint_range: np.ndarray  # (2, 7) [rad] lowest and highest angle of each joint (the FR3's)
    joint_margin: float  # [rad] a joint this near either end stops a motion


class State(NamedTuple):
    """Everything the loop changes, as arrays (updated in place)."""

    terms: Terms  # the model's terms at the last tick
    observer: ObserverState
    tau: np.ndarray  # (7,) last torque command [Nm]
    M_prev: np.ndarray  # (7, 7) mass matrix of the previous tick
    twist: np.ndarray  # (6,) EE twist, base frame
    wrench: np.ndarray  # (6,) estimated external wrench, EE frame
    T_sp: np.ndarray  # (4, 4) set-point
    v_sp: np.ndarray  # (6,) set-point twist
    ff: np.ndarray  # (6,) feed-forward wrench, base frame
    K: np.ndarray  # (6,) stiffness
    D: np.ndarray  # (6,) damping
    ints: np.ndarray  # (4,) int64: mode, event, has M_prev, noise index
    # (16,) [0] t0, [1] duration; press: [2] force, [3] max travel, [4] ramp time, [5] reached
    # ratio, [6] hold time, [7] when reached, [8] force integral, [9] spiral pitch, [10] spiral
    # speed, [11] spiral radius; every command: [12] estimated force, [13] set-point outside
    # the workspace [m] and [14] tool-point speed [m/s] when it started; [15] a move's speed cap
    # in contact [m/s], kept through the hold that follows it (0: none)
    command: np.ndarray
    vectors: np.ndarray  # (5, 3): trajectory axis | press axis, press start, EE x, EE y
    profiles: np.ndarray  # (4, 8, 5) trajectory jerk profiles
    T_start: np.ndarray  # (4, 4) trajectory start
    event: np.ndarray  # (8,) time, travel, wrench (6) at the event
    peak_force: np.ndarray  # (1,) [N] true contact force, peak since reset
    breach: np.ndarray  # (4,) kind, value, limit, axis of the limit that stopped a motion
    q: np.ndarray  # (7,) joint angles of this tick [rad]
    dq: np.ndarray  # (7,) joint speeds of this tick [rad/s]
    joint_start: np.ndarray  # (7,) each joint's excess past the joint margin when the command
    # started [rad] (:mod:`skills.robot.limits`)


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
        np.zeros(4, np.int64),
        np.zeros(16),
        np.zeros((5, 3)),
        np.zeros((4, 8, 5)),
        np.eye(4),
        np.zeros(8),
        np.zeros(1),
        np.zeros(4),
        np.zeros(7),
        np.zeros(7),
        np.zeros(7),
    )


@njit(cache=True)
def update_model(params, state, q, dq):
    """Compute the model terms, momentum and twist at (q, dq); return (p, C^T dq - g)."""
    terms = state.terms
    chain_terms(params.chain, q, dq, terms)
    n = q.shape[0]
    momentum = np.zeros(n)
    ct_minus_g = np.zeros(n)
    has_prev = state.ints[2] == 1
    for i in range(n):
        mdot_dq = 0.0
        for j in range(n):
            momentum[i] += terms.M[i, j] * dq[j]
            if has_prev:
                mdot_dq += (terms.M[i, j] - state.M_prev[i, j]) * dq[j]
        ct_minus_g[i] = mdot_dq / params.dt - terms.nle[i]
    state.M_prev[:, :] = terms.M
    state.ints[2] = 1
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
    state.ints[0] = HOLD
    state.ints[1] = code
    state.event[0] = t
    state.event[1] = travel
    state.event[2:] = state.wrench
    state.v_sp[:] = 0.0
    state.ff[:] = 0.0


@njit(cache=True)
def _move_setpoint(state, t):
    pos = np.zeros(4)
    vel = np.zeros(4)
    elapsed = t - state.command[0]
    sample(state.profiles, elapsed, pos, vel)
    axis = state.vectors[0]
    state.T_sp[:3, 3] = pos[:3]
    _rodrigues(axis, pos[3], state.T_start, state.T_sp)
    R0 = state.T_start
    for r in range(3):
        state.v_sp[r] = vel[r]
        state.v_sp[3 + r] = (R0[r, 0] * axis[0] + R0[r, 1] * axis[1] + R0[r, 2] * axis[2]) * vel[3]
    if elapsed >= state.command[1]:
        _event(state, REACHED, t, 0.0)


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
    ``command[15]`` [m/s]. A push stored against the board, released when the part slips into
    the opening or off a wall top, then does not drive it into the key, a chamfer or the
    slot's floor."""
    v = state.twist
    state.ff[:3] = 0.0
    _brake(state.ff, v[0], v[1], v[2], state.command[15])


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
    elapsed = t - cmd[0]
    force, max_travel, duration, ramp_time, ratio = cmd[2], cmd[3], cmd[1], cmd[4], cmd[5]
    axis, p0 = state.vectors[1], state.vectors[2]
    T = state.terms.T
    travel = 0.0
    speed = 0.0
    for r in range(3):
        travel += axis[r] * (T[r, 3] - p0[r])
        speed += axis[r] * state.twist[r]
    # Zero stiffness along the axis: the set-point follows the tool point there.
    for r in range(3):
        state.T_sp[r, 3] = p0[r] + axis[r] * travel
    spiral = cmd[9] > 0
    radius = 0.0
    if spiral:
        # An Archimedean spiral r = b theta in the EE's x-y plane, at constant path speed:
        # arc length s ~ b theta^2 / 2 once past the first turn.
        b = cmd[9] / (2.0 * np.pi)
        theta = np.sqrt(2.0 * cmd[10] * elapsed / b)
        radius = b * theta
        ex, ey = state.vectors[3], state.vectors[4]
        for r in range(3):
            state.T_sp[r, 3] += radius * (np.cos(theta) * ex[r] + np.sin(theta) * ey[r])
    ramp = 1.0 if ramp_time <= 0 else min(1.0, elapsed / ramp_time)
    # Extra damping along the axis caps the speed of a press that starts in free space,
    # so reaching the surface is not an impact.
    extra = max(0.0, force / params.press_speed - state.D[0])
    # Joint friction holds back part of a feed-forward push once the arm stops; an integral on
    # the estimated force (only in contact, clamped) delivers the rest, as a force loop does.
    pushing = -state.wrench[2]
    if pushing > PRESS_CONTACT * force:
        cmd[8] = min(
            PRESS_I_MAX * force, max(0.0, cmd[8] + PRESS_KI * (force - pushing) * params.dt)
        )
    push = force * ramp + cmd[8] - extra * speed
    for r in range(3):
        state.ff[r] = axis[r] * push
        state.ff[3 + r] = 0.0
    if spiral:
        _lateral_brake(state, axis, max(params.press_speed, SPIRAL_SLIP * cmd[10]))
    if -state.wrench[2] >= ratio * force:
        if cmd[7] < 0:
            cmd[7] = t
    else:
        cmd[7] = -1.0
    if cmd[7] >= 0 and t - cmd[7] >= cmd[6] and not spiral:
        code = FORCE  # a spiral search keeps pressing: only the drop (travel) ends it
    elif travel >= max_travel:
        code = TRAVEL
    elif elapsed >= duration or (spiral and radius > cmd[11]):
        code = TIMEOUT
    else:
        return
    _event(state, code, t, travel)
    state.T_sp[:, :] = T


@njit(cache=True)
def tick(params, state, q, dq, tau_joint, t):
    """One controller period at time ``t``: return the torque command [Nm].

    Args:
        params: :class:`Params`.
        state: :class:`State`.
        q, dq: measured joint angles [rad] and speeds [rad/s].
        tau_joint: measured link-side joint torques [Nm].
        t: time [s].
    """
    momentum, ct_minus_g = update_model(params, state, q, dq)
    state.q[:] = q
    state.dq[:] = dq
    T = state.terms.T
    tau_ext = observer_update(
        state.observer,
        params.observer_gain,
        params.filter_gain,
        params.dt,
        momentum,
        tau_joint,
        ct_minus_g,
    )
    state.wrench[:] = wrench_from_torques(state.terms.J, tau_ext, T[:3, :3])
    spike, drift = params.wrench_fault[0], params.wrench_fault[1]
    if spike != 0.0 and t % 1.0 < SPIKE_TIME:
        state.wrench[2] -= spike  # as a push against the part
    if drift != 0.0:
        state.wrench[2] -= drift * t
    return command(params, state, t)


@njit(cache=True)
def command(params, state, t):
    """The command half of a tick: advance the set-point, then the impedance law [Nm].

    ``state.terms`` (T, J, g), ``state.twist`` and ``state.wrench`` must hold this tick's
    measurement. A backend whose robot compensates gravity leaves ``terms.g`` at zero.
    """
    T = state.terms.T
    mode = state.ints[0]
    if mode == MOVE:
        _move_setpoint(state, t)
    elif mode == PRESS:
        _press_setpoint(params, state, t)
    if mode != HOLD and breached(params, state):
        _event(state, LIMIT, t, 0.0)  # hold still where the arm is, stiffness kept
        state.T_sp[:, :] = T
    if state.command[15] > 0.0:  # a move's cap (every other command starts with it at 0)
        _contact_brake(state)
    error = np.zeros(6)
    velocity_error = np.zeros(6)
    error[:3] = T[:3, 3] - state.T_sp[:3, 3]
    error[3:] = rotation_error(T[:3, :3], state.T_sp[:3, :3])
    velocity_error[:] = state.twist - state.v_sp
    tau = impedance_torque(
        state.terms.J, error, velocity_error, state.K, state.D, state.terms.g, state.ff
    )
    tau = limit_torque(tau, state.tau, params.torque_rate, params.dt, params.tau_limits)
    state.tau[:] = tau
    return tau


@njit(cache=True)
def run(step, model_ptr, data_ptr, qpos, qvel, ctrl, sensordata, params, state, noise, n, t0):
    """Run ``n`` ticks of controller and physics from time ``t0`` [s].

    Args:
        step: MuJoCo's ``mj_step`` (:func:`mj_step_function`).
        model_ptr, data_ptr: addresses of the MjModel and MjData (``._address``).
        qpos, qvel, ctrl, sensordata: the MjData arrays (views, written by mj_step).
        params: :class:`Params`.
        state: :class:`State`.
        noise: (m, 7) torque-sensor noise; row ``state.ints[3]`` onwards is unused.
        n: ticks; ``noise`` must have ``n`` unused rows.
        t0: simulated time of the first tick [s].
    """
    tau_joint = np.zeros(7)
    for k in range(n):
        row = state.ints[3]
        for i in range(7):
            tau_joint[i] = sensordata[params.torque_adr[i]] + noise[row, i]
            tau_joint[i] += params.torque_offset[i]
        state.ints[3] = row + 1
        tau = tick(params, state, qpos[:7], qvel[:7], tau_joint, t0 + k * params.dt)
        ctrl[:7] = tau
        step(model_ptr, data_ptr)
        a = params.contact_adr
        if sensordata[a] > 0:
            f = np.sqrt(sensordata[a + 1] ** 2 + sensordata[a + 2] ** 2 + sensordata[a + 3] ** 2)
            state.peak_force[0] = max(state.peak_force[0], f)
