"""A real Franka FR3 behind the Robot protocol, on pylibfranka (extra ``franka``; it wraps
libfranka 0.21, which speaks to the FR3 only: a Panda needs libfranka 0.9).

The robot's own 1 kHz torque session runs in a control process of its own
(:mod:`skills.robot.franka_loop`): each tick reads the state (``readOnce``), computes the
servo law both arms run (:func:`skills.control.servo.command`) from the
robot's pose, its model's Jacobian and its external wrench estimate, and writes the torques
(``writeOnce``). The robot compensates gravity itself, so the command carries none. This side
writes the commands (the same :class:`ImpedanceCommands` as the simulated arm) into the memory
both processes share, and :meth:`advance` sleeps while the loop runs.

Collision behaviour comes from the cell's ``franka`` section, the load from its part; the
cell's ``safety`` limits (force, workspace) are checked by the loop at every tick, as in
simulation, and the torque rate is limited there.

Timing: franky-sim never enforces it, a real robot stops with a communication error. The loop
watches itself: a tick more than ``late_after`` after the one before is counted late, and a tick
that takes ``stall_after`` to send its command ends the session as a fault (a robot that is
late itself is libfranka's to report: it raises). This side watches the loop in turn: robot
time that stops for ``stall_after`` + 1 s, or a control process that ends, is a fault too. After a
fault the running command fails with the reason, and every later command fails at once until
:meth:`recover`.

The Franka Hand (:mod:`skills.robot.franka_hand`) has a process and a connection of its own,
made by the first gripper call: an arm without a hand works until the gripper is used.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import time

import numpy as np

from skills import outline
from skills.cell import Cell
from skills.control import fr3, servo
from skills.errors import RobotError
from skills.robot import franka_loop as fl
from skills.robot.commands import ImpedanceCommands
from skills.robot.franka_hand import FrankaHand
from skills.robot.interface import (
    GRASP_EPSILON,
    GripperState,
    MotionResult,
    MotionStatus,
    RobotState,
)
from skills.transforms import pose_matrix
from skills.vision.frames import Camera, RGBDFrame

LATE_AFTER = 0.002  # [s] a tick later than this after the last one is late
STALL_AFTER = 0.05  # [s] a tick this long ends the session (a real robot aborts at ~20 ms)
CONNECT_TIMEOUT = 30.0  # [s] to start the control process, connect and compile
POLL = 0.0005  # [s] how often advance() looks at the robot's time
GUARD_WAIT = 0.2  # [s] between looks at the control process while waiting for the lock


def part_load(cell: Cell) -> tuple[float, tuple, tuple]:
    """The part as libfranka's load: mass, centre of mass in the flange frame, inertia.

    The part's centre and inertia come from its outline (:mod:`skills.outline`), in the EE
    frame; the EE frame is the flange's turned -45 deg about z (the hand's mounting) and moved
    0.1034 m along it (the hand's tool point).
    """
    part = cell.part
    R = pose_matrix((0, 0, 0), (0, 0, -45))[:3, :3]
    com = R @ outline.centre_of_mass_ee(part) + (0.0, 0.0, fr3.TCP_OFFSET)
    inertia = R @ outline.inertia_ee(part) @ R.T
    return (
        part.mass,
        tuple(float(v) for v in com),
        tuple(float(v) for v in inertia.T.ravel()),  # column-major, as libfranka takes it
    )


CONTROL_PERIOD = 0.001  # [s] libfranka's 1 kHz


def loop_params(cell: Cell) -> servo.Params:
    """The servo law's constants for a real arm (it senses and models itself)."""
    return servo.law_params(cell.controller, cell.safety, CONTROL_PERIOD)


class FrankaRobot(ImpedanceCommands):
    """A Franka arm at ``host`` (FCI), torque-controlled from a control process.

    Args:
        cell: the cell (controller limits, press settings, safety limits, reflexes, the part).
        host: the robot's (or franky-sim's) address.
        stall_after: watchdog limit [s] on one tick's work (state in to command out).
        late_after: a tick later than this [s] after the one before counts as late.
        camera: the eye-in-hand camera (:class:`~skills.vision.frames.Camera`), if any.
    """

    def __init__(
        self,
        cell: Cell,
        host: str,
        stall_after: float = STALL_AFTER,
        late_after: float = LATE_AFTER,
        camera: Camera | None = None,
    ):
        self.cell = cell
        self.camera = camera
        self.host = host
        self._hand = FrankaHand(host)  # connects on its first use
        self.stall_after = stall_after
        self.late_after = late_after
        f = cell.franka
        settings = fl.Settings(
            (f.contact_torque, f.collision_torque, f.contact_force, f.collision_force),
            part_load(cell),
            stall_after,
        )
        ctx = multiprocessing.get_context("spawn")  # no fork of a process with threads
        self._buffer = ctx.RawArray(ctypes.c_uint8, fl.block_size())
        self._shared = fl.attach(self._buffer, initialise=True)
        self._loop = self._shared.state
        self._status = self._shared.status
        self._lock = ctx.RLock()
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(
            target=fl.serve,
            args=(host, loop_params(cell), settings, self._buffer, self._lock, child),
            name="franka-control",
            daemon=True,
        )
        self._process.start()
        self._closed = False
        child.close()
        self._fault = ""
        self._request_id = 0
        try:
            self.priority = self._request(None, "ready", CONNECT_TIMEOUT)
            self._reset_result()
            self.set_stiffness(
                cell.controller.translational_stiffness, cell.controller.rotational_stiffness
            )
            self._start_session()
        except BaseException:  # leave no control process, session or camera behind
            self.close()
            raise

    # --- the control process ---------------------------------------------------------------

    def _request(self, request: str | None, expect: str, timeout: float) -> str:
        """Send ``request`` (None: only listen for the first answer), wait for the answer
        ``expect`` to it, return its message. Requests are numbered: a late answer to an
        earlier request that timed out is dropped."""
        if request is not None:
            self._request_id += 1
        number = self._request_id
        deadline = time.perf_counter() + timeout
        try:
            if request is not None:
                self._conn.send((number, request))
            while True:
                left = deadline - time.perf_counter()
                if left <= 0 or not self._conn.poll(left):
                    raise RobotError(
                        f"the control process did not answer {request or 'start'!r} "
                        f"within {timeout:.0f} s"
                    )
                answer, kind, message = self._conn.recv()
                if answer == number:
                    break
        except (EOFError, OSError):
            raise RobotError(f"the control process ended ({self._exit_reason()})") from None
        if kind != expect:
            raise RobotError(message or f"the control process answered {kind!r} to {request!r}")
        return message

    def _exit_reason(self) -> str:
        self._process.join(1.0)  # it may still be on its way out
        code = self._process.exitcode
        return "still running" if code is None else f"exit code {code}"

    def _start_session(self) -> None:
        self._fault = ""
        self._request("session", "started", 10.0)
        self._wall_seen = time.perf_counter()
        self._time_seen = self._status[fl.TIME]

    def _now(self) -> float:
        return float(self._status[fl.TIME])

    @contextlib.contextmanager
    def _guard(self):
        """The lock both processes take around the loop's state. A control process that died
        holding it cannot release it: then the state is written unguarded (nobody else reads
        it any more) and the session is a fault."""
        while not self._lock.acquire(timeout=GUARD_WAIT):
            if not self._process.is_alive():
                if not self._fault:  # one reason, kept with the other stops
                    self._failed(f"the control process ended ({self._exit_reason()})")
                yield
                return
        try:
            yield
        finally:
            self._lock.release()

    def _poll(self) -> None:
        """Take the loop's event and notice a fault (the session ended, or time stopped)."""
        if (
            self._loop.ints[servo.Int.EVENT] != servo.NO_EVENT
        ):  # only the loop sets it: look before locking
            with self._guard():
                if self._result.status is MotionStatus.RUNNING:
                    self._take_event()
                else:  # the command it ended was stopped already
                    self._loop.ints[servo.Int.EVENT] = servo.NO_EVENT
        self._watch_guiding()
        if self._fault:
            if self._result.status is MotionStatus.RUNNING:
                self._failed(self._fault)
            return
        # The loop writes the reason before it clears RUNNING, and a process dies after both:
        # so look at RUNNING and life first, then at the reason.
        alive = self._process.is_alive()
        running = self._status[fl.RUNNING] > 0
        if not (alive and running):
            reason = fl.read_fault(self._shared)
            if not reason:
                reason = (
                    "the torque session has ended"
                    if alive
                    else f"the control process ended ({self._exit_reason()})"
                )
            self._failed(reason)
        else:
            t = self._status[fl.TIME]
            wall = time.perf_counter()
            if t != self._time_seen:
                self._time_seen, self._wall_seen = t, wall
            elif wall - self._wall_seen > self.stall_after + 1.0:
                self._failed(f"no robot time passed for {wall - self._wall_seen:.1f} s")

    def _failed(self, reason: str) -> None:
        self._fault = reason
        self._stops.append(reason)
        if self._result.status is MotionStatus.RUNNING:
            self._result = MotionResult(
                self._kind, MotionStatus.FAILED, reason, self._now() - self._command_t0
            )

    @property
    def fault(self) -> str:
        """Why the torque session ended ('' while it runs)."""
        self._poll()
        return self._fault

    def inject_stall(self, seconds: float) -> None:
        """Hold the control loop up for ``seconds`` once (tests of the watchdog)."""
        self._status[fl.STALL] = seconds

    def timing(self, since: int = 1) -> dict:
        """The loop's timing over this session's ticks from ``since`` on (at most the last
        ~two minutes): ticks, late ticks (more than ``late_after`` after the one before), the
        longest gap, busy ticks, and the compute time per tick [us] (its state in, its
        command out)."""
        ticks = int(self._status[fl.TICKS])
        first = max(since, 1, ticks - fl.TICK_RING + 2)
        index = np.arange(first, ticks + 1) % fl.TICK_RING
        us = self._shared.tick_us[index]
        gaps = np.diff(self._shared.tick_at[index]) if index.size > 1 else np.zeros(1)
        return {
            "ticks": ticks,
            "window": int(index.size),
            "late": int(np.count_nonzero(gaps > self.late_after)),
            "max_gap_ms": float(gaps.max() * 1000) if gaps.size else 0.0,
            "busy": int(self._status[fl.BUSY]),
            "client_us_median": float(np.median(us)) if us.size else 0.0,
            "client_us_p99": float(np.percentile(us, 99)) if us.size else 0.0,
        }

    def recover(self) -> None:
        """Run libfranka's automatic error recovery and start a new torque session."""
        self._end_session()
        self._request("recover", "ok", 10.0)
        with self._guard():
            self._reset_result()
        self._start_session()

    # --- the protocol ----------------------------------------------------------------------

    def _start(self, kind: str) -> None:
        self._poll()  # an event of the command before belongs to it
        super()._start(kind)
        if self._fault:
            self._result = MotionResult(kind, MotionStatus.FAILED, self._fault)

    def advance(self, period: float) -> None:
        """Let ``period`` seconds of robot time pass while the torque loop runs (returns early
        on a fault)."""
        until = self._now() + period
        while True:
            self._poll()
            left = until - self._now()
            if self._fault or left <= 0:
                return
            time.sleep(min(max(left / 2, POLL), 0.005))

    def motion(self) -> MotionResult:
        self._poll()
        return self._result

    def wrench_ee(self) -> np.ndarray:
        """Return the robot's estimated external wrench at the EE, EE frame [N, Nm]."""
        with self._guard():
            return self._loop.wrench.copy()

    def state(self) -> RobotState:
        """Return the robot's state as the loop last read it."""
        with self._guard():
            return RobotState(
                self._now(),
                self._loop.q.copy(),
                self._loop.dq.copy(),
                self._loop.terms.T.copy(),
                self._loop.twist.copy(),
                self._loop.wrench.copy(),
            )

    def capture(self) -> RGBDFrame:
        """Return a frame of the camera, stamped with the pose and time it was taken at."""
        if self.camera is None:
            raise RobotError(
                "no camera: give FrankaRobot a camera (tools/run.py --camera realsense)"
            )
        state = self.state()
        return self.camera.capture(state.pose_ee_in_base, state.time)

    def grasp(
        self, width: float, speed: float, force: float, epsilon: float = GRASP_EPSILON
    ) -> None:
        """Start a grasp (:meth:`skills.robot.interface.Robot.grasp`); return at once.

        Raises:
            RobotError: a value out of the Franka Hand's range (nothing is sent), a grasp,
                release or homing still running (it is refused, not stopped), or a hand that
                cannot be reached (the first gripper call connects).
        """
        self._hand.grasp(width, speed, force, epsilon)

    def release(self, width: float, speed: float) -> None:
        """Start opening the fingers to ``width`` [m] at ``speed`` [m/s]; return at once.

        Raises:
            RobotError: as :meth:`grasp`.
        """
        self._hand.release(width, speed)

    def home_gripper(self) -> None:
        """Start homing the hand (never done by itself: it opens the fingers fully, dropping
        what they hold); return at once. :meth:`gripper` then gives the measured
        ``max_width``, and the reason ``homed``.

        Raises:
            RobotError: a command still running, or a hand that cannot be reached.
        """
        self._hand.home()

    def gripper(self) -> GripperState:
        """Return the fingers as the hand last reported them, and the last command's status.

        The width is read every 10 ms between commands; while one runs it is the width from
        before it (libfranka's command holds the hand's process). Never waits, but the first
        gripper call connects (0.4 s on franky-sim).

        Raises:
            RobotError: the hand cannot be reached.
        """
        return self._hand.state()

    def _end_session(self) -> None:
        if self._process.is_alive() and self._status[fl.RUNNING] > 0:
            self._status[fl.STOP] = 1.0
            deadline = time.perf_counter() + 3.0
            while self._status[fl.RUNNING] > 0 and time.perf_counter() < deadline:
                time.sleep(0.001)

    def close(self) -> None:
        """Finish the torque session (the robot then holds itself) and end the control process."""
        if getattr(self, "_closed", True):
            return
        self._closed = True
        self._hand.close()  # first: the arm holds still while a running grasp ends
        if self._guiding:  # never end a session compliant: stiff at the guided pose first
            self.hold()
        self._end_session()
        if self._process.is_alive():
            with contextlib.suppress(OSError):  # the process is already gone
                self._conn.send((0, "quit"))
            self._process.join(3.0)
        if self._process.is_alive():  # stuck in libfranka: do not leave it behind
            self._process.kill()
            self._process.join(2.0)
        self._conn.close()
        if self.camera is not None:
            self.camera.close()
            self.camera = None

    def __enter__(self) -> FrankaRobot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
