"""A real Franka (FR3 / Panda) behind the Robot protocol, on pylibfranka (extra ``franka``).

The robot's own 1 kHz torque session runs in a thread: each tick reads the state
(``readOnce``), computes the shared impedance law and set-points of
:mod:`skills.robot.mujoco_loop` (``command``) from the robot's pose, Jacobian and external
wrench, and writes the torques (``writeOnce``). The robot compensates gravity itself, so the
command carries none. :meth:`advance` sleeps while that loop runs.

Timing: franky-sim never enforces it, a real robot stops with a communication error. The loop
watches itself: a tick that comes more than ``late_after`` after the last one is counted late,
and a gap of ``stall_after`` ends the session as a fault. Any fault (a libfranka exception, a
stall) stops the loop; the running command then fails with the reason, and every later command
fails at once until :meth:`recover`.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from skills.cell import Cell
from skills.control import fr3
from skills.control.chain import chain_from_pinocchio, new_terms
from skills.control.model import ArmModel
from skills.control.wrench import new_observer
from skills.errors import RobotError
from skills.robot import mujoco_loop as loop
from skills.robot.commands import ImpedanceCommands
from skills.robot.interface import MotionResult, MotionStatus, RGBDFrame, RobotState

LATE_AFTER = 0.002  # [s] a tick later than this after the last one is late
STALL_AFTER = 0.05  # [s] a gap this long ends the session (a real robot aborts at ~20 ms)


def _matrix(values, rows: int, cols: int) -> np.ndarray:
    return np.array(values, float).reshape(rows, cols, order="F")


class FrankaRobot(ImpedanceCommands):
    """A Franka arm at ``host`` (FCI), torque-controlled from this process.

    Args:
        cell: the cell (controller limits, press settings).
        host: the robot's (or franky-sim's) address.
        stall_after: watchdog limit [s] between two ticks.
    """

    def __init__(self, cell: Cell, host: str, stall_after: float = STALL_AFTER):
        try:
            import pylibfranka as plf
        except ImportError as exc:
            raise RobotError(
                "the Franka backend needs pylibfranka: pip install -e '.[franka]'"
            ) from exc
        self._plf = plf
        self.cell = cell
        self.host = host
        self.stall_after = stall_after
        try:
            self._robot = plf.Robot(host, plf.RealtimeConfig.kIgnore)
            self._model = self._robot.load_model()
        except (RuntimeError, plf.FrankaException) as exc:
            raise RobotError(f"cannot connect to the Franka at {host}: {exc}") from exc
        ctrl = cell.controller
        arm = ArmModel()  # unused by the command half of the loop; the robot has its own model
        self._params = loop.Params(
            chain_from_pinocchio(arm.model, arm.frame),
            0.001,
            np.array(fr3.TORQUE_LIMITS, float),
            ctrl.torque_rate_limit,
            1.0,
            1.0,
            np.zeros(7),
            np.zeros(7, np.int64),
            0,
            0.005,
        )
        self._loop = loop.new_state(new_terms(), new_observer())
        # compile (or load from numba's cache) before the session: a first tick must be quick
        loop.command(self._params, loop.new_state(new_terms(), new_observer()), 0.0)
        self._lock = threading.RLock()
        self._wake = threading.Event()  # set by the loop when robot time reaches _wake_at
        self._wake_at = 0.0
        self._time = 0.0
        self._fault = ""
        self._ticks = self._late = 0
        self._tick_us: list[float] = []
        self._q = np.zeros(7)
        self._dq = np.zeros(7)
        self._reset_result()
        self.set_stiffness(ctrl.translational_stiffness, ctrl.rotational_stiffness)
        self._start_loop()

    # --- the torque session ----------------------------------------------------------------

    def _now(self) -> float:
        return self._time

    def _guard(self):
        return self._lock

    def _measure(self, rs) -> None:
        """Put one robot state into the loop state (pose, Jacobian, twist, wrench)."""
        s = self._loop
        s.terms.T[:, :] = _matrix(rs.O_T_EE, 4, 4)
        s.terms.J[:, :] = _matrix(self._model.zero_jacobian(rs), 6, 7)
        self._q[:] = rs.q
        self._dq[:] = rs.dq
        s.twist[:] = s.terms.J @ self._dq
        # K_F_ext_hat_K is the wrench the environment exerts, in the stiffness frame (= EE)
        s.wrench[:] = np.asarray(rs.K_F_ext_hat_K, float)

    def _start_loop(self) -> None:
        rs = self._robot.read_once()
        with self._lock:
            self._measure(rs)
            self._loop.T_sp[:, :] = self._loop.terms.T
            self._loop.tau[:] = 0.0
        self._stop = threading.Event()
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._run, name="franka-1kHz", daemon=True)
        self._thread.start()
        self._started.wait(5.0)

    def _run(self) -> None:
        plf = self._plf
        try:
            ctrl = self._robot.start_torque_control()
            rs, dt = ctrl.readOnce()
            last = time.perf_counter()
            self._started.set()
            while True:
                now = time.perf_counter()
                gap = now - last
                last = now
                self._ticks += 1
                if self._ticks > 1 and gap > LATE_AFTER:
                    self._late += 1
                if self._ticks > 1 and gap > self.stall_after:
                    raise RobotError(f"control loop stalled for {gap * 1000:.0f} ms")
                with self._lock:
                    self._time += dt.to_sec()
                    self._measure(rs)
                    tau = loop.command(self._params, self._loop, self._time)
                    if self._loop.ints[1] != loop.NO_EVENT:
                        self._take_event()
                    if self._time >= self._wake_at:
                        self._wake.set()
                done = self._stop.is_set()
                out = plf.Torques([0.0] * 7 if done else tau.tolist())
                out.motion_finished = done
                ctrl.writeOnce(out)
                self._tick_us.append((time.perf_counter() - now) * 1e6)
                if done:
                    return  # never readOnce after the last command
                rs, dt = ctrl.readOnce()
        except (RuntimeError, plf.FrankaException, RobotError) as exc:
            self._failed(f"{type(exc).__name__}: {exc}")
        finally:
            self._started.set()

    def _failed(self, reason: str) -> None:
        with self._lock:
            self._fault = reason
            self._wake.set()
            if self._result.status is MotionStatus.RUNNING:
                self._result = MotionResult(
                    self._kind, MotionStatus.FAILED, reason, self._time - self._command_t0
                )

    @property
    def fault(self) -> str:
        """Why the torque session ended ('' while it runs)."""
        return self._fault

    def timing(self) -> dict:
        """Ticks so far, late ticks, and the loop's own compute time per tick [us]."""
        us = np.array(self._tick_us[1:] or [0.0])
        return {
            "ticks": self._ticks,
            "late": self._late,
            "client_us_median": float(np.median(us)),
            "client_us_p99": float(np.percentile(us, 99)),
        }

    def recover(self) -> None:
        """Run libfranka's automatic error recovery and start a new torque session."""
        self.close()
        try:
            self._robot.automatic_error_recovery()
        except (RuntimeError, self._plf.FrankaException) as exc:
            raise RobotError(f"error recovery failed: {exc}") from exc
        self._fault = ""
        self._ticks = self._late = 0
        self._reset_result()
        self._start_loop()

    # --- the protocol ----------------------------------------------------------------------

    def _start(self, kind: str) -> None:
        super()._start(kind)
        if self._fault:
            self._result = MotionResult(kind, MotionStatus.FAILED, self._fault)

    def advance(self, period: float) -> None:
        """Let ``period`` seconds of robot time pass while the torque loop runs (the loop wakes
        this thread when the time has come, so it does not compete for the interpreter)."""
        limit = 10 * period + 1.0
        with self._lock:
            self._wake.clear()
            self._wake_at = self._time + period
        if not self._wake.wait(limit) and not self._fault:
            self._failed(f"no robot time passed for {limit:.1f} s")

    def wrench_ee(self) -> np.ndarray:
        """Return the robot's estimated external wrench at the EE, EE frame [N, Nm]."""
        with self._lock:
            return self._loop.wrench.copy()

    def state(self) -> RobotState:
        """Return the robot's state as the loop last read it."""
        with self._lock:
            return RobotState(
                self._time,
                self._q.copy(),
                self._dq.copy(),
                self._loop.terms.T.copy(),
                self._loop.twist.copy(),
                self._loop.wrench.copy(),
            )

    def capture(self) -> RGBDFrame:
        raise RobotError("no camera is configured for the Franka backend yet")

    def close(self) -> None:
        """Finish the torque session (the robot holds with its own brakes and controller)."""
        if getattr(self, "_thread", None) is not None and self._thread.is_alive():
            self._stop.set()
            self._thread.join(2.0)

    def __enter__(self) -> FrankaRobot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
