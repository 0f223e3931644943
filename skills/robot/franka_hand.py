"""The Franka Hand on pylibfranka's ``Gripper``, in a process of its own.

Why a process, and not a thread: measured with pylibfranka 0.21.3 against franky-sim 1.0.4,
``Gripper.grasp``, ``move`` and ``homing`` hold the Python interpreter (the GIL) for the whole
command, 0.3-0.7 s: a thread of 1 ms sleeps ran twice in a 0.39 s grasp. A worker thread
would stop the tree's ticks and :meth:`FrankaRobot.advance` for as long. ``read_once`` holds
it too while it waits for the hand's next state (about 1 ms; libfranka's 1 s timeout when the
hand is gone). So while a command runs, no other thread of the process that owns the
connection can read the state or call ``stop()``, and franky-sim serves one client on its
port at a time (a second ``Gripper`` hangs in its connect), so a second connection is no way
around it either.

The hand process owns the one connection. Between commands it reads the state every
``STATE_PERIOD`` into memory both processes share; a command runs to its end (the width
shown meanwhile is the one from before it), then the state is read again and the result
answered on a pipe. Hence:

- a command while one runs is refused with :class:`RobotError`: ``stop()`` cannot reach the
  hand while the process that owns the connection is inside the running command, and a
  command queued behind it would start at a moment nobody chose;
- a command has a bound: its stroke at its speed plus ``SETTLE``. libfranka waits for the
  answer for ever (against a franky-sim killed mid-grasp, over 10 s), so past the bound the
  hand process is killed and the hand is lost;
- :meth:`FrankaHand.close` lets a running command end (at most its bound), then disconnects.
  It never opens the fingers: a held part stays held;
- the hand is never homed by itself (homing opens the fingers fully, dropping what they hold):
  :meth:`FrankaHand.home` does it when asked.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import signal
import time
from typing import NamedTuple

from skills.errors import RobotError
from skills.robot.interface import GripperState, MotionStatus

HAND_PORT = 1338  # libfranka's gripper port on the robot
STROKE = 0.08  # [m] the Franka Hand's widest opening
MAX_SPEED = 0.1  # [m/s] the Franka Hand's fastest change of width
MAX_FORCE = 140.0  # [N] the Franka Hand's peak grasping force (70 N continuous)
STATE_PERIOD = 0.01  # [s] between state reads while no command runs (the tree ticks at 50 Hz)
CONNECT_TIMEOUT = 10.0  # [s] to start the hand process, connect and read the first state
SETTLE = 2.0  # [s] a command's answer after its stroke at its speed (franky-sim: 0.1 s)
HOMING_BOUND = 10.0  # [s] homing: open fully, then back to the width before (franky-sim: 1.1 s)
QUIT_WAIT = 2.0  # [s] for the hand process to disconnect and end once no command runs
LOCK_WAIT = 0.1  # [s] for the shared state's lock (the hand process holds it to copy 3 floats)
LOST = -1  # the number of the hand process's last message when it loses the hand

WIDTH, MAX_WIDTH, GRASPED = range(3)  # the shared state's slots
DONE = {"grasp": "grasped", "release": "opened", "home": "homed"}


class Running(NamedTuple):
    """The command the hand process is running."""

    number: int
    kind: str  # "grasp", "release" or "home"
    started: float  # [s] perf_counter
    bound: float  # [s] it answers within this


def _check(name: str, value: float, low: float, high: float, unit: str, why: str, open_low=False):
    inside = (low < value if open_low else low <= value) and value <= high
    if not inside:  # written so that NaN is outside
        low_text = f"> {low:g}" if open_low else f">= {low:g}"
        raise RobotError(f"{name} must be {low_text} and <= {high:g} {unit} ({why}), got {value!r}")


def check_grasp(width: float, speed: float, force: float, epsilon: float) -> None:
    """Refuse a grasp the Franka Hand cannot do (franky-sim would accept it).

    Raises:
        RobotError: naming the value and its allowed range.
    """
    _check("grasp width", width, 0.0, STROKE, "m", "the Franka Hand's stroke")
    _check("grasp speed", speed, 0.0, MAX_SPEED, "m/s", "the Franka Hand's fastest", True)
    _check("grasp force", force, 0.0, MAX_FORCE, "N", "the Franka Hand's peak force", True)
    if not (0.0 < epsilon < math.inf):
        raise RobotError(f"grasp epsilon must be > 0 m (libfranka refuses 0), got {epsilon!r}")


def check_release(width: float, speed: float) -> None:
    """Refuse a release the Franka Hand cannot do.

    Raises:
        RobotError: naming the value and its allowed range.
    """
    _check("release width", width, 0.0, STROKE, "m", "the Franka Hand's stroke")
    _check("release speed", speed, 0.0, MAX_SPEED, "m/s", "the Franka Hand's fastest", True)


def no_hand(host: str, problem: object) -> str:
    """The message for a hand that cannot be reached, with what to check."""
    return (
        f"cannot connect to the Franka Hand at {host}:{HAND_PORT} ({problem}): check that the "
        "hand is mounted and powered and set as end effector in Desk, and that no other "
        "program holds the gripper's connection (it serves one client)"
    )


def run_command(gripper, kind: str, args: tuple) -> tuple[bool, str]:
    """Run one command on a pylibfranka ``Gripper`` to its end; return (succeeded, reason).

    An exception from libfranka is the reason; a grasp that stopped outside its tolerance
    (``grasp`` returning False) names where the fingers stopped.
    """
    try:
        if kind == "grasp":
            width, speed, force, epsilon = args
            done = gripper.grasp(width, speed, force, epsilon, epsilon)
        elif kind == "release":
            width, speed = args
            done = gripper.move(width, speed)
        else:
            done = gripper.homing()
    except Exception as exc:  # libfranka raises its own types: each is this command's failure
        return False, f"{type(exc).__name__}: {exc}"
    if done:
        return True, DONE[kind]
    if kind == "home":
        return False, "homing did not finish"
    stopped = gripper.read_once().width * 1000
    if kind == "grasp":
        return False, (
            f"nothing grasped: the fingers stopped at {stopped:.1f} mm, "
            f"not {width * 1000:.1f} +- {epsilon * 1000:.1f} mm"
        )
    return False, f"the fingers stopped at {stopped:.1f} mm, not at {width * 1000:.1f} mm"


def _publish(shared, state) -> None:
    with shared.get_lock():
        shared[WIDTH], shared[MAX_WIDTH] = state.width, state.max_width
        shared[GRASPED] = float(state.is_grasped)


def serve(host: str, conn, shared) -> None:
    """The hand process: connect, then read the state and run the commands from ``conn``.

    Answers ``(number, succeeded, reason)``: number 0 once connected (or not), a command's
    number once it has ended and the state after it is in ``shared``, ``LOST`` when the hand
    is lost (the process then ends). A ``quit`` ends it, after the command that runs.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the tree's: its close ends this
    try:
        import pylibfranka
    except ImportError:
        conn.send((0, False, "the Franka Hand needs pylibfranka: pip install -e '.[franka]'"))
        return
    try:
        gripper = pylibfranka.Gripper(host)
        _publish(shared, gripper.read_once())
    except Exception as exc:  # libfranka's own types
        conn.send((0, False, no_hand(host, f"{type(exc).__name__}: {exc}")))
        return
    conn.send((0, True, "connected"))
    try:
        while True:
            if not conn.poll(STATE_PERIOD):
                _publish(shared, gripper.read_once())
                continue
            number, kind, args = conn.recv()
            if kind == "quit":
                return
            succeeded, reason = run_command(gripper, kind, args)
            try:
                _publish(shared, gripper.read_once())
            finally:  # the answer goes out even if the hand is lost now
                conn.send((number, succeeded, reason))
    except (EOFError, OSError):  # the tree's process is gone
        return
    except Exception as exc:  # the hand is lost: libfranka's NetworkException
        with contextlib.suppress(OSError):
            conn.send((LOST, False, f"{type(exc).__name__}: {exc}"))


class FrankaHand:
    """The Franka Hand at ``host``, driven from a process of its own (see the module).

    Nothing happens on construction: the first call connects (it waits for the hand process
    to start, connect and read the state, 0.4 s on franky-sim), so call :meth:`state` once
    before a tree ticks. A hand that cannot be reached raises :class:`RobotError` on that call
    and every later one.
    """

    def __init__(self, host: str):
        self.host = host
        self._process = None
        self._connected = False
        self._closed = False
        self._error = ""  # why the hand cannot be used (sticky)
        self._running: Running | None = None
        self._number = 0
        self._status = MotionStatus.IDLE
        self._reason = ""

    # --- the hand process ------------------------------------------------------------------

    def _connect(self) -> None:
        if self._closed:
            raise RobotError(f"the Franka Hand at {self.host} is closed (the robot was closed)")
        if self._connected:
            return
        if self._error:
            raise RobotError(self._error)
        ctx = multiprocessing.get_context("spawn")  # no fork of a process with threads
        self._shared = ctx.Array("d", 3)
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(
            target=serve, args=(self.host, child, self._shared), name="franka-hand", daemon=True
        )
        self._process.start()
        child.close()
        connected, message = False, f"no answer within {CONNECT_TIMEOUT:.0f} s"
        try:
            if self._conn.poll(CONNECT_TIMEOUT):
                _, connected, message = self._conn.recv()
        except (EOFError, OSError):
            message = f"the hand process ended ({self._process.exitcode})"
        if not connected and not message.startswith("cannot connect"):
            message = no_hand(self.host, message)
        if not connected:
            self._error = message
            self._end_process(QUIT_WAIT)
            raise RobotError(message)
        self._connected = True

    def _poll(self) -> None:
        """Take the hand process's answers; notice it ended."""
        try:
            while self._conn.poll():
                number, succeeded, reason = self._conn.recv()
                if number == LOST:
                    self._lost(reason)
                elif self._running is not None and number == self._running.number:
                    self._running = None
                    self._status = MotionStatus.SUCCEEDED if succeeded else MotionStatus.FAILED
                    self._reason = reason if succeeded else self._with_hint(reason)
        except (EOFError, OSError):
            pass
        if self._error:
            return
        running = self._running
        if not self._process.is_alive():
            self._lost(f"the hand process ended (exit code {self._process.exitcode})")
        elif running is not None and time.perf_counter() - running.started > running.bound:
            # libfranka waits for a command's answer for ever (a server killed mid-grasp
            # leaves it there): past the bound the hand is lost, and its process with it
            self._process.kill()
            self._lost(f"no answer to the {running.kind} within {running.bound:.1f} s")

    def _lost(self, reason: str) -> None:
        self._error = f"the Franka Hand at {self.host}:{HAND_PORT} is lost: {reason}"
        self._running = None
        self._status, self._reason = MotionStatus.FAILED, self._error

    def _with_hint(self, reason: str) -> str:
        if self._read()[MAX_WIDTH] > 0:
            return reason
        return f"{reason} (the hand reports no stroke: it needs homing, home_gripper())"

    def _read(self) -> tuple[float, float, float]:
        locked = self._shared.get_lock().acquire(timeout=LOCK_WAIT)  # never stuck on a dead one
        try:
            return tuple(self._shared[:])
        finally:
            if locked:
                self._shared.get_lock().release()

    def _send(self, kind: str, args: tuple, bound: float) -> None:
        self._connect()
        self._poll()
        if self._error:
            raise RobotError(self._error)
        if self._running is not None:
            raise RobotError(
                f"the gripper's {self._running.kind} is still running (for "
                f"{time.perf_counter() - self._running.started:.2f} s): a {kind} is refused "
                "until gripper().status is no longer RUNNING"
            )
        self._number += 1
        try:
            self._conn.send((self._number, kind, args))
        except OSError:
            self._lost("the hand process is gone")
            raise RobotError(self._error) from None
        self._running = Running(self._number, kind, time.perf_counter(), bound)
        self._status, self._reason = MotionStatus.RUNNING, ""

    def _end_process(self, wait: float) -> None:
        with contextlib.suppress(OSError):  # the process is already gone
            self._conn.send((0, "quit", ()))
        self._process.join(wait)
        if self._process.is_alive():  # stuck in libfranka: do not leave it behind
            self._process.kill()
            self._process.join(2.0)
        self._conn.close()

    # --- commands --------------------------------------------------------------------------

    def grasp(self, width: float, speed: float, force: float, epsilon: float) -> None:
        """Start a grasp (see :meth:`skills.robot.interface.Robot.grasp`); return at once.

        Raises:
            RobotError: a value out of the hand's range (nothing is sent), a command still
                running, or a hand that cannot be reached.
        """
        check_grasp(width, speed, force, epsilon)
        self._send("grasp", (width, speed, force, epsilon), STROKE / speed + SETTLE)

    def release(self, width: float, speed: float) -> None:
        """Start opening the fingers to ``width`` [m] at ``speed`` [m/s]; return at once.

        Raises:
            RobotError: as :meth:`grasp`.
        """
        check_release(width, speed)
        self._send("release", (width, speed), STROKE / speed + SETTLE)

    def home(self) -> None:
        """Start homing: the fingers open fully, the hand measures its stroke (``max_width``)
        and goes back to the width before. It drops what the fingers hold.

        Raises:
            RobotError: a command still running, or a hand that cannot be reached.
        """
        self._send("home", (), HOMING_BOUND)

    def state(self) -> GripperState:
        """Return the fingers as last read and the status of the last command (no waiting,
        but the first call connects).

        Raises:
            RobotError: the hand cannot be reached (a hand lost since is a FAILED status).
        """
        self._connect()
        self._poll()
        width, max_width, grasped = self._read()
        return GripperState(width, max_width, grasped > 0, self._status, self._reason)

    def close(self) -> None:
        """Let a running command end (within its bound), then disconnect and end the hand
        process. The fingers stay where they are: a held part stays held."""
        if self._closed:
            return
        self._closed = True
        if self._process is None:
            return
        left = 0.0
        if self._running is not None:
            left = self._running.started + self._running.bound - time.perf_counter()
        self._end_process(max(left, 0.0) + QUIT_WAIT)
