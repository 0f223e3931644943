"""The Franka's 1 kHz torque session, in a process of its own, and the memory it shares.

The session runs apart from the process that runs the tree: ``readOnce`` holds the Python
interpreter while it waits for the robot, and a tree, a camera or a plot in the same
interpreter would make the loop late. The two processes share one block of memory that holds
the servo law's :class:`~skills.control.servo.State` (set-point, command, stiffness,
the measurement and the events) and a status block (robot time, tick counts, the fault, the
compute time of every tick). The tree's side writes commands into the state under a lock
shared by both; a tick that finds the lock taken sends the torque of the tick before rather
than wait (it is counted, ``busy``).

The control process owns the libfranka connection. It answers three requests on a pipe:
``session`` (start a torque session, answer once it runs), ``recover`` (libfranka's automatic
error recovery) and ``quit``. A session ends when the tree's side sets ``STOP``, on a libfranka
error, or when the watchdog finds a tick later than ``stall_after``; the reason is written to
the status block and the session ends with ``motion_finished`` (the robot then holds itself).
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import struct
import time
from typing import NamedTuple

import numpy as np

from skills.control import fr3, servo
from skills.control.chain import new_terms
from skills.control.wrench import new_observer
from skills.transforms import rotvec

# status block
TIME, TICKS, BUSY, STOP, RUNNING, STALL, FAULT_LEN = range(7)
STATUS_SIZE = 16
FAULT_BYTES = 512
REALTIME_PRIORITY = 80  # libfranka's own default
TICK_RING = 1 << 17  # compute times kept [us], about two minutes at 1 kHz


class Settings(NamedTuple):
    """What the control process needs besides the law's Params."""

    collision: tuple  # (contact torque, collision torque, contact force, collision force)
    load: tuple  # (mass [kg], centre of mass in the flange frame [m], inertia (9,) [kg m^2])
    stall_after: float  # [s] a gap this long ends the session


class Shared(NamedTuple):
    """Views of the shared block (the same layout in both processes)."""

    state: servo.State
    status: np.ndarray  # (STATUS_SIZE,) float64
    fault: np.ndarray  # (FAULT_BYTES,) uint8, utf-8
    tick_us: np.ndarray  # (TICK_RING,) compute time of each tick [us], at tick % TICK_RING
    tick_at: np.ndarray  # (TICK_RING,) when each tick's state arrived (perf_counter) [s]


def _template() -> Shared:
    return Shared(
        servo.new_state(new_terms(), new_observer()),
        np.zeros(STATUS_SIZE),
        np.zeros(FAULT_BYTES, np.uint8),
        np.zeros(TICK_RING),
        np.zeros(TICK_RING),
    )


def _arrays(tree) -> list[np.ndarray]:
    if isinstance(tree, np.ndarray):
        return [tree]
    return [a for item in tree for a in _arrays(item)]


def _rebuild(tree, views):
    if isinstance(tree, np.ndarray):
        return next(views)
    return type(tree)(*(_rebuild(item, views) for item in tree))


def block_size() -> int:
    """Bytes of the shared block."""
    return sum(-(-a.nbytes // 8) * 8 for a in _arrays(_template()))


def attach(buffer, initialise: bool = False) -> Shared:
    """Return the views of the shared block over ``buffer`` (a writable buffer of
    :func:`block_size` bytes); ``initialise`` writes the zeroed state's values first."""
    raw = np.frombuffer(buffer, np.uint8)
    template = _template()
    views, offset = [], 0
    for a in _arrays(template):
        view = raw[offset : offset + a.nbytes].view(a.dtype).reshape(a.shape)
        if initialise:
            view[...] = a
        views.append(view)
        offset += -(-a.nbytes // 8) * 8
    return _rebuild(template, iter(views))


def write_fault(shared: Shared, reason: str) -> None:
    """Put the reason a session ended into the status block (the first one wins)."""
    if shared.status[FAULT_LEN] > 0:
        return
    data = reason.encode("utf-8")[:FAULT_BYTES]
    shared.fault[: len(data)] = np.frombuffer(data, np.uint8)
    shared.status[FAULT_LEN] = len(data)


def read_fault(shared: Shared) -> str:
    n = int(shared.status[FAULT_LEN])
    return bytes(shared.fault[:n]).decode("utf-8", "replace")


def serve(host: str, params: servo.Params, settings: Settings, buffer, lock, conn) -> None:
    """The control process: connect, configure, then answer requests until ``quit``.

    Requests come as (number, name); every answer is (number, kind, message), the first one
    (number 0) saying whether the robot is ready.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the tree's: it ends the session
    gc.disable()  # a collection inside a tick would make it late; the loop allocates little
    realtime = _realtime_priority()
    shared = attach(buffer)
    try:
        import pylibfranka as plf
    except ImportError:
        conn.send((0, "error", "the Franka backend needs pylibfranka: pip install -e '.[franka]'"))
        return
    try:
        robot = plf.Robot(host, plf.RealtimeConfig.kIgnore)
        model = robot.load_model()
    except Exception as exc:  # libfranka raises its own types, all of them end here
        conn.send((0, "error", f"cannot connect to the Franka at {host}: {exc}"))
        return
    try:
        problem = end_effector_problem(np.reshape(robot.read_once().F_T_EE, (4, 4), order="F"))
        if problem:
            conn.send((0, "error", f"the Franka at {host}: {problem}"))
            return
        robot.set_collision_behavior(*[list(map(float, v)) for v in settings.collision])
        mass, com, inertia = settings.load
        robot.set_load(float(mass), list(map(float, com)), list(map(float, inertia)))
        command = _compiled_command(params, shared.state)
    except Exception as exc:
        conn.send((0, "error", f"cannot set up the Franka at {host}: {exc}"))
        return
    conn.send((0, "ready", realtime))
    while True:
        try:
            number, request = conn.recv()
        except (EOFError, OSError):
            return  # the tree's process is gone
        if request == "session":
            _session(plf, robot, model, params, settings, shared, lock, conn, command, number)
        elif request == "recover":
            try:
                robot.automatic_error_recovery()
                conn.send((number, "ok", ""))
            except Exception as exc:
                conn.send((number, "error", f"error recovery failed: {exc}"))
        elif request == "quit":
            return


EE_ATOL = 0.001  # [m] the robot's end effector off the Franka Hand's tool point
EE_ANGLE = 1.0  # [deg]


def end_effector_problem(F_T_EE: np.ndarray) -> str:
    """Say what is wrong if the robot's end effector (flange to EE, set in Desk and by
    ``setEE``) is not the Franka Hand's tool point that the cells and teach data assume."""
    expected = np.eye(4)
    c, s = np.cos(-np.pi / 4), np.sin(-np.pi / 4)
    expected[:2, :2] = [[c, -s], [s, c]]
    expected[2, 3] = fr3.TCP_OFFSET
    shift = float(np.linalg.norm(F_T_EE[:3, 3] - expected[:3, 3]))
    angle = float(np.degrees(np.linalg.norm(rotvec(F_T_EE[:3, :3] @ expected[:3, :3].T))))
    if shift <= EE_ATOL and angle <= EE_ANGLE:
        return ""
    return (
        f"its end effector is {shift * 1000:.1f} mm and {angle:.1f} deg off the Franka Hand's "
        f"tool point ({fr3.TCP_OFFSET} m along the flange's z, -45 deg about it): set the "
        "Franka Hand as end effector in Desk"
    )


def _realtime_priority() -> str:
    """Run this process at a realtime priority and keep the CPUs out of deep idle states, if
    the system allows it (as libfranka does with ``RealtimeConfig::kEnforce``, and as a
    realtime setup does); say what it got.

    A CPU that idles between ticks wakes up slowly and with cold caches: on the machine these
    figures were measured on, every tick took twice as long without the idle limit.
    """
    got = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(REALTIME_PRIORITY))
        got.append(f"SCHED_FIFO {REALTIME_PRIORITY}")
    except (AttributeError, OSError):
        got.append("normal priority (no permission for a realtime one)")
    try:
        # PM QoS: the request holds while the file stays open, i.e. for this process's life
        global _LATENCY_REQUEST
        _LATENCY_REQUEST = open("/dev/cpu_dma_latency", "wb", buffering=0)  # noqa: SIM115
        _LATENCY_REQUEST.write(struct.pack("i", 0))
        got.append("CPU idle latency 0 us")
    except OSError:
        got.append(
            "CPU idle states as the system sets them (no permission for /dev/cpu_dma_latency)"
        )
    return ", ".join(got)


_LATENCY_REQUEST = None


def _compiled_command(params, state):
    """Return the compiled ``command`` for these argument types, called without numba's
    dispatch (which costs several microseconds a call on a busy machine)."""
    servo.command(params, state, 0.0)  # compile, or load from numba's cache
    signature = servo.command.signatures[0]
    return servo.command.overloads[signature].entry_point


def _measure(rs, shared: Shared) -> None:
    """Put what this tick's command needs into the loop state: pose, twist and wrench.

    The twist uses the Jacobian of the tick before (:func:`_model_terms`, 1 ms old), so the
    robot's model is evaluated after the command has gone out, not while the robot waits.
    """
    s = shared.state
    # libfranka's arrays are column-major: fill the transposed views in their own order
    s.terms.T.T.flat = rs.O_T_EE
    s.q[:] = rs.q
    s.dq[:] = rs.dq
    np.dot(s.terms.J, s.dq, out=s.twist)
    # K_F_ext_hat_K is the wrench the robot exerts on the environment (frankarobotics/libfranka
    # issue 26); the loop wants the one acting on the robot, as the simulated estimate gives.
    s.wrench[:] = rs.K_F_ext_hat_K
    np.negative(s.wrench, out=s.wrench)


def _model_terms(rs, model, shared: Shared) -> None:
    """The robot model's Jacobian and mass matrix at this state, for the next tick (the
    mass matrix for a free-space move's inertia feed-forward)."""
    shared.state.terms.J.T.flat = model.zero_jacobian(rs)
    shared.state.terms.M.T.flat = model.mass(rs)


BUSY_LIMIT = 20  # ticks in a row without the lock (the tree's process holding it) is a fault


def _session(plf, robot, model, params, settings, shared, lock, conn, command, number) -> None:
    status, state = shared.status, shared.state
    status[STOP] = 0.0
    status[FAULT_LEN] = 0.0
    status[TICKS] = status[BUSY] = 0.0
    try:
        ctrl = robot.start_torque_control()
        rs, dt = ctrl.readOnce()
        with lock:
            _model_terms(rs, model, shared)
            _measure(rs, shared)
            state.T_sp[:, :] = state.terms.T
            state.ints[servo.Int.MODE] = servo.HOLD
            state.v_sp[:] = 0.0
            state.ff[:] = 0.0
            state.tau[:] = 0.0
            status[TIME] = 0.0
            # robot time starts again: the law decides stillness afresh from the first tick
            state.command[servo.Slot.STILL_SINCE] = -1.0
    except Exception as exc:
        conn.send((number, "error", f"cannot start a torque session: {exc}"))
        return
    status[RUNNING] = 1.0
    conn.send((number, "started", ""))
    tau = np.zeros(7)
    zeros = [0.0] * 7
    ticks = busy = 0
    previous = sent = time.perf_counter()
    try:
        while True:
            start = time.perf_counter()
            ticks += 1
            took = sent - previous  # the tick before: its state in to its command out
            if ticks > 1 and took > settings.stall_after:
                raise _StallError(
                    f"control loop stalled: a tick took {took * 1000:.0f} ms to send its command"
                )
            previous = start
            t = status[TIME] + dt.to_sec()
            locked = lock.acquire(False)
            busy = 0 if locked else busy + 1
            if busy:
                status[BUSY] += 1
                if busy >= BUSY_LIMIT:  # before writing: a finished session's last command
                    raise _StallError(
                        f"the tree's process held the loop's state for {busy} ticks in a row"
                    )
            try:
                if locked:
                    _measure(rs, shared)
                    tau = command(params, state, t)
                stall = status[STALL]
                if stall > 0:  # a test's injected stall
                    status[STALL] = 0.0
                    time.sleep(stall)
                done = status[STOP] > 0
                out = plf.Torques(zeros if done else tau.tolist())
                out.motion_finished = done
                ctrl.writeOnce(out)
                # the command is out: the rest of the tick's work is done while the robot moves
                sent = time.perf_counter()
                shared.tick_us[ticks % TICK_RING] = (sent - start) * 1e6
                shared.tick_at[ticks % TICK_RING] = start
                if locked:
                    _model_terms(rs, model, shared)
            finally:
                if locked:
                    lock.release()
            status[TIME] = t
            status[TICKS] = ticks
            if done:
                return  # never readOnce after the last command: it would wait forever
            rs, dt = ctrl.readOnce()
    except _StallError as exc:
        write_fault(shared, str(exc))
        _finish(plf, ctrl)
    except Exception as exc:  # a libfranka error: the robot has stopped itself
        write_fault(shared, f"{type(exc).__name__}: {exc}")
    finally:
        status[RUNNING] = 0.0


class _StallError(Exception):
    pass


def _finish(plf, ctrl) -> None:
    """End a session this side stopped: one last command that finishes the motion."""
    out = plf.Torques([0.0] * 7)
    out.motion_finished = True
    with contextlib.suppress(Exception):  # the robot has already ended it: nothing to send
        ctrl.writeOnce(out)


def bare_loop(host: str, seconds: float, conn) -> None:
    """A torque session that computes nothing (zero torque: the robot's own gravity
    compensation holds the arm up) for ``seconds``, at the priority the control process takes:
    how late the robot's (or franky-sim's) own ticks come, with no client work at all. Sends
    ("ok", (ticks, late ticks, longest gap [s])) or ("error", reason) on ``conn``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    gc.disable()
    _realtime_priority()
    try:
        import pylibfranka as plf

        robot = plf.Robot(host, plf.RealtimeConfig.kIgnore)
        ctrl = robot.start_torque_control()
        ctrl.readOnce()
        zeros = [0.0] * 7
        n = max(2, int(seconds * 1000))
        at = np.zeros(n)
        for k in range(n):
            at[k] = time.perf_counter()
            out = plf.Torques(zeros)
            out.motion_finished = k == n - 1
            ctrl.writeOnce(out)
            if k < n - 1:
                ctrl.readOnce()
    except Exception as exc:
        conn.send(("error", f"the bare loop against {host} failed: {exc}"))
        return
    gaps = np.diff(at)
    conn.send(("ok", (n, int(np.count_nonzero(gaps > 0.002)), float(gaps.max()))))
