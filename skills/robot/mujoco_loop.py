"""The simulated arm's 1 kHz loop, compiled: sensing, wrench estimate, the servo law, mj_step.

:func:`run` does ``n`` ticks without returning to Python. Each tick reads what a Franka reads
(joint angles and speeds, link-side joint torques from MuJoCo's joint torque sensors, plus
noise and offset), computes the controller's model terms (:mod:`skills.control.chain`) and the
momentum observer, calls the servo law both arms run (:func:`skills.control.servo.command`),
writes the motor torques and calls MuJoCo's own ``mj_step`` (through ctypes, on the very model
and data of the Python bindings). It also keeps the true contact force's peak and the time
it spends over FORCE_BUDGET, for scoring only.
"""

from __future__ import annotations

import ctypes
import os
import sys
from typing import NamedTuple

import mujoco
import numpy as np
from numba import njit

from skills.control import compiled, servo
from skills.control.chain import Chain
from skills.control.wrench import observer_update, wrench_from_torques

SPIKE_TIME = 0.005  # [s] an injected wrench spike's length (one each second)
# The true contact force's record (servo State.contact_truth): its peak, the time over
# FORCE_BUDGET, the stretch over it that is running and the longest stretch.
PEAK, OVER_TIME, OVER_NOW, OVER_LONGEST = 0, 1, 2, 3
FORCE_BUDGET = 20.0  # [N] a contact force held over this for long wears a connector


def mj_step_function():
    """Return MuJoCo's C ``mj_step`` from the library the Python bindings loaded."""
    path = os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")
    step = ctypes.CDLL(path).mj_step
    step.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    step.restype = None
    return step


def is_compiled() -> bool:
    """Return whether numba's cache holds the simulated arm's loop (if not, the first tick
    compiles it, ~15 s)."""
    return compiled.is_cached(run)


class SimParams(NamedTuple):
    """Constants of one simulated arm: the law's, and the simulated sensing's."""

    law: servo.Params
    chain: Chain  # the controller's (imperfect) model of the arm
    observer_gain: float  # [1/s]
    filter_gain: float  # low-pass update gain
    torque_offset: np.ndarray  # (7,) sensor offset [Nm]
    torque_adr: np.ndarray  # (7,) sensordata index of each joint torque (site z)
    contact_adr: int  # sensordata index of the part-board contact sensor
    wrench_fault: np.ndarray  # (3,) injected: spike [N] along EE z, 5 ms each second; drift [N/s]


@njit(cache=True)
def tick(params, state, q, dq, tau_joint, t):
    """One controller period at time ``t``: return the torque command [Nm].

    Args:
        params: :class:`SimParams`.
        state: :class:`skills.control.servo.State`.
        q, dq: measured joint angles [rad] and speeds [rad/s].
        tau_joint: measured link-side joint torques [Nm].
        t: time [s].
    """
    law = params.law
    momentum, ct_minus_g = servo.update_model(params.chain, law.dt, state, q, dq)
    state.q[:] = q
    state.dq[:] = dq
    T = state.terms.T
    tau_ext = observer_update(
        state.observer,
        params.observer_gain,
        params.filter_gain,
        law.dt,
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
    return servo.command(law, state, t)


@njit(cache=True)
def run(step, model_ptr, data_ptr, qpos, qvel, ctrl, sensordata, params, state, noise, n, t0):
    """Run ``n`` ticks of controller and physics from time ``t0`` [s].

    Args:
        step: MuJoCo's ``mj_step`` (:func:`mj_step_function`).
        model_ptr, data_ptr: addresses of the MjModel and MjData (``._address``).
        qpos, qvel, ctrl, sensordata: the MjData arrays (views, written by mj_step).
        params: :class:`SimParams`.
        state: :class:`skills.control.servo.State`.
        noise: (m, 7) torque-sensor noise; row ``state.ints[Int.NOISE_ROW]`` onwards is unused.
        n: ticks; ``noise`` must have ``n`` unused rows.
        t0: simulated time of the first tick [s].
    """
    tau_joint = np.zeros(7)
    dt = params.law.dt
    for k in range(n):
        row = state.ints[servo.Int.NOISE_ROW]
        for i in range(7):
            tau_joint[i] = sensordata[params.torque_adr[i]] + noise[row, i]
            tau_joint[i] += params.torque_offset[i]
        state.ints[servo.Int.NOISE_ROW] = row + 1
        tau = tick(params, state, qpos[:7], qvel[:7], tau_joint, t0 + k * dt)
        ctrl[:7] = tau
        step(model_ptr, data_ptr)
        a = params.contact_adr
        f = 0.0
        if sensordata[a] > 0:
            f = np.sqrt(sensordata[a + 1] ** 2 + sensordata[a + 2] ** 2 + sensordata[a + 3] ** 2)
        record = state.contact_truth
        record[PEAK] = max(record[PEAK], f)
        if f > FORCE_BUDGET:
            record[OVER_TIME] += dt
            record[OVER_NOW] += dt
            record[OVER_LONGEST] = max(record[OVER_LONGEST], record[OVER_NOW])
        else:
            record[OVER_NOW] = 0.0


compiled.refresh("mujoco_loop", [*servo.law_modules(), sys.modules[__name__]])
