"""The command layer both backends share: moves, presses, stiffness and hold, written into the
servo law's state (:mod:`skills.control.servo`), and the results of its events.

A backend keeps ``self._loop`` (a :class:`skills.control.servo.State`) and ``self.cell``,
gives its robot time through ``_now()``, and guards the loop's state with ``_guard()`` (a lock
when the loop runs in another thread, nothing when it runs in the caller's).

Guiding (:meth:`ImpedanceCommands.set_guiding`) is the law's hold with no stiffness: the
torque is then ``J^T (-D v) + g``, a damper a person pushes the arm through by hand, gravity
compensated (by the robot itself on a Franka, by the controller's model in simulation).
"""

from __future__ import annotations

import contextlib
import functools

import numpy as np

from skills.control import fr3, limits
from skills.control.impedance import damping_from_stiffness
from skills.control.joint_move import REST_ADVANTAGE, carried_points, plan_joint_move
from skills.control.joint_speed import slowed_limits
from skills.control.model import ArmModel
from skills.control.servo import (
    EVENT_REASONS,
    HOLD,
    LIMIT,
    MOVE,
    NO_EVENT,
    PRESS,
    STILL_SPEED,
    Int,
    Slot,
    Vector,
)
from skills.control.trajectory import CartesianTrajectory
from skills.errors import RobotError
from skills.robot.interface import MotionResult, MotionStatus
from skills.transforms import make_transform, rotvec_matrix

# Guiding by hand. ISO 10218-1:2011 (5.10.3, 5.6) asks for hand guiding at a safety-rated
# reduced speed, at most 250 mm/s. A person's push of 20 N (a firm push with the fingers)
# should move the part at most 0.1 m/s, well under it: D_t = 20 N / 0.1 m/s. Turning the part
# by the same 20 N at the hand's ~0.1 m span (2 Nm) should move the tool point no faster:
# 1 rad/s, D_r = 2 Nm / 1 rad/s = D_t x (0.1 m)^2.
GUIDE_PUSH = 20.0  # [N] the firm push the guiding damping is sized for
GUIDE_LEVER = 0.1  # [m] the hand's span: the same push turns the part by 2 Nm
GUIDE_SPEED = 0.1  # [m/s] the tool point's speed under that push (ISO 10218-1: <= 0.25 m/s)
GUIDE_TRANSLATIONAL_DAMPING = GUIDE_PUSH / GUIDE_SPEED  # [N s/m] 200
GUIDE_ROTATIONAL_DAMPING = GUIDE_TRANSLATIONAL_DAMPING * GUIDE_LEVER**2  # [Nm s/rad] 2
# [m/s] ISO 10218-1's reduced speed: an arm guided faster (a 50 N shove) goes stiff and holds
GUIDE_SPEED_LIMIT = 0.25


def _guarded(method):
    """Run a command under the backend's guard (its loop may be reading the state)."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._guard():
            return method(self, *args, **kwargs)

    return wrapper


class ImpedanceCommands:
    """Commands of the Robot protocol on the shared 1 kHz loop state."""

    _guiding = False  # compliant, guided by hand (set_guiding)

    def _now(self) -> float:
        raise NotImplementedError

    def _guard(self):
        return contextlib.nullcontext()

    def _reset_result(self) -> None:
        if self._guiding:  # a reset ends guiding: the stiffness is back
            self._loop.K[:], self._loop.D[:] = self._gains_before
        self._guiding = False
        self._result = MotionResult("hold", MotionStatus.IDLE)
        self._kind = "hold"
        self._command_t0 = 0.0
        self._stops: list[str] = []

    def stops(self) -> list[str]:
        """Return why motions were stopped by a safety limit (or a fault) since the reset."""
        return list(self._stops)

    def _take_event(self) -> None:
        s = self._loop
        code = int(s.ints[Int.EVENT])
        s.ints[Int.EVENT] = NO_EVENT
        limit = code == LIMIT
        reason = limits.breach_reason(s.breach, float(s.event[0])) if limit else EVENT_REASONS[code]
        if limit:
            self._stops.append(reason)
        self._result = MotionResult(
            self._kind,
            MotionStatus.FAILED if limit else MotionStatus.SUCCEEDED,
            reason,
            float(s.event[0] - self._command_t0),
            float(s.event[1]),
            s.event[2:].copy(),
        )

    # --- commands --------------------------------------------------------------------------

    def _clear_command(self) -> None:
        s = self._loop
        s.ints[Int.MODE] = HOLD
        s.v_sp[:] = 0.0
        s.ff[:] = 0.0
        s.command[Slot.CONTACT_SPEED] = 0.0  # a move's speed cap ends with the next command
        s.command[Slot.STILL_LIMIT] = 0.0  # a far frame's stillness ends with the next command
        s.a_sp[:] = 0.0

    def _set_limit_baseline(self) -> None:
        """Record where the command starts from, for the law's limits (the ``START_`` slots,
        ``joint_start``): a command that starts past a limit may go on while it does not go
        further."""
        s = self._loop
        box = np.array([self.cell.safety.workspace.low, self.cell.safety.workspace.high])
        s.command[Slot.START_FORCE] = float(np.linalg.norm(s.wrench[:3]))
        # the loop's own function, uncompiled: a first call would compile it while the loop
        # waits for the guard
        s.command[Slot.START_OUTSIDE] = limits.outside.py_func(box, s.T_sp[:3, 3])[0]
        s.command[Slot.START_SPEED] = float(np.linalg.norm(s.twist[:3]))
        margin = self.cell.safety.joint_margin
        limits.joint_excess(fr3.JOINT_RANGES, margin, s.q, s.joint_start)

    def _start(self, kind: str) -> None:
        self._clear_command()
        self._kind = kind
        self._command_t0 = self._now()
        self._result = MotionResult(kind, MotionStatus.RUNNING)

    def move_to(
        self,
        pose_ee_in_base: np.ndarray,
        speed: float | None = None,
        start=None,
        contact_speed: float = 0.0,
        free_space: bool = False,
        brisk: bool = False,
    ) -> None:
        """Move the set-point to a pose along a jerk-limited straight line, or through free
        space in joint space.

        Args:
            pose_ee_in_base: goal pose, 4x4.
            speed: translational speed limit [m/s], at most the cell's; rotation speed,
                acceleration and jerk limits are scaled alike, so a slow move is also gentle.
            free_space: a move where nothing is near and the camera is not capturing, at the
                cell's ``controller.free_space`` limits. Given no ``speed`` (and the cell
                those limits), it takes the quicker of the line and the joints' own path
                (each joint on its own profile, :mod:`skills.control.joint_move`; only a
                path that stays in the workspace and no lower than the line; on it the arm is
                given the set-point's acceleration and its redundancy is held). Given a slower
                ``speed`` (the approach's last stretch, straight down to the slot) it is the
                line. A line is always under the plain impedance.
            start: where the line starts (default: the current set-point).
            contact_speed: the tool point moves no faster than this [m/s] (0: no cap) until
                the next command; past it a stiff damper brakes it. A move in contact uses it:
                a part pushed against a surface that slips past it then moves on gently, and
                does not strike what it meets next.
            brisk: with a slower ``speed``, keep the cell's accelerations and jerks (only the
                speed is lowered): a short move the caller knows touches nothing. Gentle (the
                default), a fine insert's 2.3 mm step at 20 mm/s takes 0.45 s; brisk, 0.23 s.

        The trajectory is planned outside the guard: a loop in another process keeps running
        meanwhile, and only the copy into its state is guarded.
        """
        if self._refused_while_guiding("move"):
            return
        box = self.cell.safety.workspace
        p = np.asarray(pose_ee_in_base, float)[:3, 3]
        if np.any(p < box.low) or np.any(p > box.high):
            with self._guard():
                self._start("move")
                self._result = MotionResult(
                    "move",
                    MotionStatus.FAILED,
                    f"goal outside the workspace: the tool point would be at "
                    f"{[round(float(v), 4) for v in p]} m, the cell's safety.workspace is "
                    f"low {list(box.low)}, high {list(box.high)}; not moved",
                )
            return
        (lin, ang), acc, jerk = self.cell.controller.limits(free_space)
        scale = 1.0 if speed is None else min(1.0, speed / lin)
        s = self._loop
        given = start
        if start is None:
            with self._guard():
                start = s.T_sp.copy()
        acc, jerk = np.array(acc, float), np.array(jerk, float)
        if not brisk:  # a slow move is gentle too
            acc, jerk = acc * scale, jerk * scale
        velocity = (lin * scale, ang * scale)
        # a move at the cell's free-space limits (no slower speed asked): the joints' own path
        # is planned too
        fast = free_space and speed is None and self.cell.controller.free_space is not None
        line_speeds = velocity
        if free_space:  # at the free-space limits a joint may be the one that limits the move
            with self._guard():
                q = self._loop.q.copy()
            velocity, acc, jerk = slowed_limits(
                start, pose_ee_in_base, (velocity, acc, jerk), q, self._kinematics()
            )
            if given is None:  # the check took a while: a loop in another process ran on
                with self._guard():
                    start = s.T_sp.copy()
        trajectory = CartesianTrajectory(start, pose_ee_in_base, velocity, acc, jerk)
        if fast:  # through free space: the line or the joints' own path, whichever is quicker
            plan = plan_joint_move(
                self._kinematics(),
                q,
                start,
                pose_ee_in_base,
                line_speeds,
                (np.array(box.low), np.array(box.high)),
                carried_points(getattr(self.cell, "part", None)),
                self.cell.safety.joint_margin,
            )
            if plan is not None and plan.duration < trajectory.duration + REST_ADVANTAGE:
                self._start_joint_move(plan)
                return
        with self._guard():
            self._start("move")
            s.T_sp[:] = start
            s.profiles[:4] = trajectory.profiles
            s.T_start[:] = trajectory.T_start
            s.vectors[Vector.AXIS] = trajectory.axis
            s.command[Slot.T0] = self._now()
            s.command[Slot.DURATION] = trajectory.duration
            s.command[Slot.CONTACT_SPEED] = contact_speed
            # a line keeps the plain impedance: fed forward, the redundancy the impedance leaves
            # free settled elsewhere and the straight pushes from the detailed view drifted;
            # the last stretch stopped 0.9 mm aside on the joints' friction (docs/skill.md)
            s.command[Slot.JOINT_SPACE] = 0.0
            self._set_limit_baseline()
            s.ints[Int.MODE] = MOVE

    def _start_joint_move(self, plan) -> None:
        """Write a planned joint-space move into the loop's state (it starts at the set-point,
        which holds still while the move is planned)."""
        s = self._loop
        with self._guard():
            self._start("move")
            s.profiles[:] = plan.profiles
            s.q_ref[:] = plan.q_start
            s.dq_ref[:] = 0.0
            s.command[Slot.T0] = self._now()
            s.command[Slot.DURATION] = plan.duration
            s.command[Slot.CONTACT_SPEED] = 0.0
            s.command[Slot.JOINT_SPACE] = 1.0
            self._set_limit_baseline()
            s.ints[Int.MODE] = MOVE

    def _kinematics(self) -> ArmModel:
        """The arm's kinematics from published data (a move's joint speeds), made once, and
        the check run once on a short move (its first run loads code: a quarter second)."""
        if getattr(self, "_arm_kinematics", None) is None:
            arm = ArmModel()
            q = np.array(self.cell.home_q, float)
            T = arm.pose(q)
            slowed_limits(
                T,
                T @ make_transform(np.eye(3), [0.0, 0.0, 0.001]),
                self.cell.controller.limits(),
                q,
                arm,
            )
            self._arm_kinematics = arm
        return self._arm_kinematics

    def move_relative(self, delta_ee: np.ndarray, speed: float | None = None) -> None:
        """Move by ``delta_ee`` = (translation [m], rotation vector [rad]) in the EE frame.

        The goal is taken from the current measured pose, x_des = x_t + u (never a far target).
        """
        delta = np.asarray(delta_ee, float)
        with self._guard():
            T = self._loop.terms.T.copy()
        goal = T @ make_transform(rotvec_matrix(delta[3:]), delta[:3])
        self.move_to(goal, speed, start=T)

    @_guarded
    def press(
        self,
        force: float,
        max_travel: float,
        duration: float,
        spiral: tuple[float, float, float] | None = None,
        free_travel: float = 0.0,
    ) -> None:
        """Push along EE z with ``force`` [N]; stop at it, at ``max_travel`` [m] or ``duration``.

        Args:
            force: the push [N].
            max_travel: stop once the tool point has moved this far along EE z [m].
            duration: stop after this long [s].
            spiral: (pitch [m per turn], path speed [m/s], largest radius [m]): move along an
                Archimedean spiral in the EE's x-y plane while pushing; the force no longer
                stops it (a search ends when the part drops by ``max_travel``, or at the
                radius or the duration).
            free_travel: the first this much of the travel [m] runs at up to
                ``servo.FREE_PRESS_SPEED`` (a step's speed), the rest at the press's own: the
                caller knows the part is that far from anything it could touch.
        """
        if self._refused_while_guiding("press"):
            return
        press = self.cell.press
        self._start("press")
        s = self._loop
        T = s.terms.T
        s.T_sp[:] = T
        s.vectors[Vector.PRESS_AXIS] = T[:3, 2]
        s.vectors[Vector.PRESS_START] = T[:3, 3]
        s.vectors[Vector.EE_X] = T[:3, 0]
        s.vectors[Vector.EE_Y] = T[:3, 1]
        pitch, speed, radius = spiral if spiral is not None else (0.0, 0.0, 0.0)
        slots = {
            Slot.T0: self._now(),
            Slot.DURATION: duration,
            Slot.FORCE: force,
            Slot.MAX_TRAVEL: max_travel,
            Slot.RAMP_TIME: press.ramp_time,
            Slot.REACHED_RATIO: press.reached_ratio,
            Slot.HOLD_TIME: press.hold_time,
            Slot.REACHED_AT: -1.0,  # not reached yet
            Slot.FORCE_INTEGRAL: 0.0,
            Slot.SPIRAL_PITCH: pitch,
            Slot.SPIRAL_SPEED: speed,
            Slot.SPIRAL_RADIUS: radius,
            Slot.FREE_TRAVEL: max(0.0, float(free_travel)),
        }
        for slot, value in slots.items():
            s.command[slot] = value
        self._set_limit_baseline()
        s.ints[Int.MODE] = PRESS

    @_guarded
    def set_stiffness(self, translational: float, rotational: float) -> None:
        """Set the Cartesian stiffness [N/m, Nm/rad] (within the Franka's 3000 / 300).

        Raises:
            ValueError: out of that range.
            RobotError: the arm is being guided (end it with ``set_guiding(False)`` first).
        """
        if self._guiding:
            raise RobotError(
                "the arm is being guided: end guiding (set_guiding(False)) before setting its "
                "stiffness"
            )
        if not (0 < translational <= 3000 and 0 < rotational <= 300):
            raise ValueError(
                f"stiffness must be in (0, 3000] N/m and (0, 300] Nm/rad, got "
                f"{translational}, {rotational}"
            )
        K = np.array([translational] * 3 + [rotational] * 3, float)
        self._loop.K[:] = K
        self._loop.D[:] = damping_from_stiffness(K, self.cell.controller.damping_ratio)

    @_guarded
    def set_guiding(self, on: bool) -> None:
        """Make the arm compliant for a person to guide it by hand (``on``), or stiff again.

        On: the running command stops, the stiffness is zero and the damping
        ``GUIDE_TRANSLATIONAL_DAMPING`` [N s/m] and ``GUIDE_ROTATIONAL_DAMPING`` [Nm s/rad];
        gravity stays compensated, so the arm floats and a push of ``GUIDE_PUSH`` moves it at
        ``GUIDE_SPEED``. The loop's limits (force, workspace, speed, joints) are checked only
        while a move or a press runs: a person guiding the arm pushes on it, takes it where
        the skill never goes, and the damping bounds its speed. What still applies: the
        backend watches the measured speed (:meth:`_watch_guiding`, each time it advances)
        and past ``GUIDE_SPEED_LIMIT`` ends guiding, the arm holding where it is; and a
        Franka's own reflexes and safety configuration stay armed. A move or press asked for
        meanwhile fails at once. Off: the stiffness from before guiding (the cell's) is back,
        and the arm holds where it is: the set-point is the measured pose, so nothing jumps.
        """
        if on == self._guiding:
            return
        s = self._loop
        if on:
            self._stop_command()
            self._gains_before = (s.K.copy(), s.D.copy())
            s.K[:] = 0.0
            s.D[:3] = GUIDE_TRANSLATIONAL_DAMPING
            s.D[3:] = GUIDE_ROTATIONAL_DAMPING
        else:
            s.T_sp[:] = s.terms.T  # before the stiffness: the first stiff tick pulls nowhere
            K, D = self._gains_before
            s.K[:], s.D[:] = K, D
        self._guiding = bool(on)

    def _watch_guiding(self) -> None:
        """End guiding, the arm stiff where it is, if it is guided faster than
        ``GUIDE_SPEED_LIMIT``; the reason goes to :meth:`stops`."""
        if not self._guiding:
            return
        with self._guard():
            speed = float(np.linalg.norm(self._loop.twist[:3]))
        if speed > GUIDE_SPEED_LIMIT:
            self.hold()
            self._stops.append(
                f"guiding stopped: the arm was guided at {speed:.2f} m/s, faster than "
                f"{GUIDE_SPEED_LIMIT} m/s (ISO 10218-1's reduced speed); it holds there, "
                "guide it more slowly"
            )

    @property
    def guiding(self) -> bool:
        """Whether the arm is compliant, being guided by hand (:meth:`set_guiding`)."""
        return self._guiding

    def _refused_while_guiding(self, kind: str) -> bool:
        """Fail a move or press asked for while the arm is being guided (it would not hold
        its path with no stiffness)."""
        if not self._guiding:
            return False
        with self._guard():
            self._result = MotionResult(
                kind,
                MotionStatus.FAILED,
                "the arm is being guided by hand: end guiding (set_guiding(False)) first",
            )
        return True

    def _stop_command(self) -> None:
        if self._result.status is MotionStatus.RUNNING:
            self._result = MotionResult(
                self._kind,
                MotionStatus.FAILED,
                "stopped",
                self._now() - self._command_t0,
                0.0,
                self.wrench_ee(),
            )
        self._clear_command()
        self._loop.T_sp[:] = self._loop.terms.T

    @_guarded
    def hold(self) -> None:
        """Stop the current command and hold the current pose, stiff (guiding ends)."""
        self._stop_command()
        if self._guiding:
            self.set_guiding(False)

    def motion(self) -> MotionResult:
        """Return the status of the last command."""
        return self._result

    @_guarded
    def commanded_push(self) -> float:
        """Return the force [N] the controller now commands at the tool point, damping aside:
        its spring's pull towards the set-point and any feed-forward (a press's force, a
        brake). Holding, only the arm's lag from where it was stopped."""
        s = self._loop
        R = s.terms.T[:3, :3]
        lag = R.T @ (s.T_sp[:3, 3] - s.terms.T[:3, 3])  # EE frame, as the stiffness is
        return float(np.linalg.norm(R @ (s.K[:3] * lag) + s.ff[:3]))

    @_guarded
    def set_still_speed(self, speed: float) -> None:
        """Count the hand as still under ``speed`` [m/s] of the tool point (not less than
        ``skills.control.servo.STILL_SPEED``) until the next command: for a frame of something
        far, which the same speed blurs less (:func:`skills.nodes.base.still_speed_for`)."""
        self._loop.command[Slot.STILL_LIMIT] = max(float(speed), STILL_SPEED)

    def still_for(self) -> float:
        """Return how long the hand has been still [s] (0 while it moves): its measured
        speed under ``skills.control.servo.STILL_SPEED`` and ``STILL_RATE`` at every tick of
        the 1 kHz loop."""
        with self._guard():
            since = float(self._loop.command[Slot.STILL_SINCE])
        return 0.0 if since < 0 else max(0.0, self._now() - since)
