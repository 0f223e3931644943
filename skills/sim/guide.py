"""A scripted hand for teaching by guiding in simulation: it stands in for the integrator who
pushes the compliant arm until the part sits in its slot.

It sees what a person sees, the simulator's true slot and part (a person's eyes), and pushes
as a person's hand does: a wrench on the hand body (MuJoCo's ``xfrc_applied``), written
between short chunks of the robot's own loop, low-passed to a few hertz and never more than
a firm push. What teaching records comes only from the robot's own state, never from here.

Phases (:class:`Phase`): ``OVER`` (the part's edge pulled to a point above the opening, on the
slot's axis, turned to it) -> ``IN`` (lowered along the axis) -> ``PRESS`` (pushed onto the
floor) -> ``CENTRE`` (the push eased, the part lined up with the slot's axis) -> ``SETTLED``
(still; the push held until :meth:`ScriptedGuide.release`).
"""

from __future__ import annotations

import enum
from collections.abc import Callable

import numpy as np

from skills.cell import keying_notch
from skills.errors import SkillsError
from skills.robot.commands import GUIDE_LEVER, GUIDE_PUSH
from skills.transforms import rotvec

CHUNK = 0.01  # [s] of robot time between two updates of the push
BANDWIDTH = 3.0  # [Hz] a person's arm follows what they see no faster (first-order low pass)
# [N] a firm push with the fingers, the push the guiding damping is sized for
MAX_FORCE = GUIDE_PUSH
# [Nm] the same 20 N turning the part at the hand's ~0.1 m span
MAX_MOMENT = GUIDE_PUSH * GUIDE_LEVER
POSITION_GAIN = 1000.0  # [N/m] 20 N at 2 cm off: with the arm's 200 N s/m, a 0.2 s response
# A person keeps correcting what is left (an integral) once the push is below its limit: the
# arm's joint friction and its gravity model's error hold a small push back.
# [N/(m s)] across the slot's axis (along it too if the eased part lifts off the floor): 0.1 mm
# off adds 0.2 N each second
POSITION_INTEGRAL = 2000.0
INTEGRAL_LIMIT = 10.0  # [N] what the integral may add, either way
ROTATION_GAIN = 20.0  # [Nm/rad] with the arm's 2 Nm s/rad, a 0.1 s response
ROTATION_INTEGRAL = 20.0  # [Nm/(rad s)]
MOMENT_INTEGRAL_LIMIT = 2.0  # [Nm]
OVER_HEIGHT = 0.02  # [m] the edge is first brought this far above the opening
# The part is lowered in once it is lined up with the slot within half of what the slot's
# geometry forgives (:func:`tolerances`), and the aim moves down only while it stays within
# LINED_UP times that, until the edge is in the opening (then the walls hold it): a person
# stops and lines it up again before going in.
MARGIN = 0.5
LINED_UP = 1.5
LOWERING_SPEED = 0.005  # [m/s] the aim moves down the axis this fast, as a careful hand does
PUSH_BELOW = 0.005  # [m] the aim this far below the floor: the part pushed onto it with 5 N
FLOOR_ATOL = 0.00005  # [m] the edge this near the floor is on it
# [m] then the aim this far below it: pressed with 1 N, the part slides on the floor and
# between the walls in small steps (under 5 N its friction held it, and then it slipped
# across the whole play at once)
EASE_BELOW = 0.001
# [m] settled, the part's edge is this near the slot's axis, and the part turned to it closely
# enough that the tool point is this near its seat (a card can rock in its slot by clearance
# over depth, and slide along it by its end play): a person sees it sits off and nudges it
SEAT_ATOL = 0.0001
STILL = 0.001  # [m/s] the edge this slow ...
STILL_FOR = 0.3  # [s] ... for this long, lined up (and on the floor), is settled
PROGRESS_EVERY = 5.0  # [s] of robot time between two lines saying how far the part is
TIMEOUT = 240.0  # [s] of robot time (the SSD settles in 60-120 s: the centring is slow)


def tolerances(cell) -> tuple[np.ndarray, np.ndarray]:
    """How far the part's edge may be off the slot's axis (slot x, y [m]) and turned off it
    (about slot x, y, z [rad]) and still go in, from the slot's geometry.

    Along the slot the notch's play on the key; across it the lead-in and half the clearance.
    Turned about the slot's length (rocking across), the card's faces move by the slot's depth
    times the angle, against half the clearance; tilted in its own plane, one end reaches the
    floor first and the push levels it, as forgiving; turned about the insertion axis, the
    ends of the edge move across by half its width times the angle, against the lead-in and
    half the clearance.
    """
    part, slot = cell.part, cell.slot
    across = slot.lead_in + slot.clearance / 2
    along = min(keying_notch(part, slot).width - slot.key_width, slot.end_clearance) / 2
    rocking = slot.clearance / 2 / slot.depth
    angles = (rocking, rocking, across / (part.width / 2))
    return MARGIN * np.array([along, across]), MARGIN * np.array(angles)


class Phase(enum.Enum):
    """Where the scripted hand is."""

    OVER = "bringing the part over its slot"
    IN = "lowering the part into its slot"
    PRESS = "pressing the part onto the slot's floor"
    CENTRE = "easing off and lining the part up in its slot"
    SETTLED = "the part has settled; holding it there"


class ScriptedGuide:
    """Guide a simulated robot's part into its slot by pushing its hand.

    Args:
        robot: a :class:`skills.robot.mujoco.MujocoRobot`, compliant (``set_guiding(True)``).
        say: called with a line for people at each phase.
        goal_height: where the edge ends along the slot's axis [m] above the opening
            (default ``-slot.depth``: on the floor). Another value makes a hand that stops
            short or above it (tests of a bad seat).
    """

    def __init__(
        self,
        robot,
        say: Callable[[str], None] = lambda line: None,
        goal_height: float | None = None,
    ):
        self.robot = robot
        self.cell = robot.cell
        self.say = say
        floor = -self.cell.slot.depth
        self.goal_height = floor if goal_height is None else float(goal_height)
        self._onto_floor = self.goal_height <= floor
        # onto the floor the hand pushes past it; anywhere else it stops there
        self._lowest = self.goal_height - (PUSH_BELOW if self._onto_floor else 0.0)
        self._height = OVER_HEIGHT  # the aim: the edge's goal along the slot's axis
        self._hand = robot.model.body("hand").id
        self._wrench = np.zeros(6)  # the low-passed push, world frame, at the tool point
        self._integral = np.zeros(6)
        self.phase = Phase.OVER
        self._offset_ok, self._angle_ok = tolerances(self.cell)
        self._seated_angle = SEAT_ATOL / self.cell.part.tcp_to_edge

    # --- what a person sees ----------------------------------------------------------------

    def _seen(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The true slot frame (4x4), the part's edge, the tool point and the hand's
        orientation, world frame."""
        d = self.robot.data
        tcp = d.site("tcp")
        return (
            self.robot.slot_pose(),
            d.site("part_edge").xpos.copy(),
            tcp.xpos.copy(),
            tcp.xmat.reshape(3, 3).copy(),
        )

    # --- the push --------------------------------------------------------------------------

    def _push(self, aim, edge, tcp, R, slot, lifted: bool = False):
        """Update the push towards ``aim`` (the edge's goal point) and the slot's orientation,
        low-passed and limited; write it on the hand body. The integral corrects across the
        slot's axis, and along it too once the eased part has ``lifted`` off the floor."""
        axis = slot[:3, 2]
        error = aim - edge
        across = error if lifted else error - axis * (axis @ error)
        R_goal = slot[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # EE z down the slot's axis
        turn = rotvec(R_goal @ R.T)
        if np.linalg.norm(POSITION_GAIN * error) < MAX_FORCE:
            self._integral[:3] = np.clip(
                self._integral[:3] + POSITION_INTEGRAL * across * CHUNK,
                -INTEGRAL_LIMIT,
                INTEGRAL_LIMIT,
            )
        if np.linalg.norm(ROTATION_GAIN * turn) < MAX_MOMENT:
            self._integral[3:] = np.clip(
                self._integral[3:] + ROTATION_INTEGRAL * turn * CHUNK,
                -MOMENT_INTEGRAL_LIMIT,
                MOMENT_INTEGRAL_LIMIT,
            )
        wanted = np.concatenate([POSITION_GAIN * error, ROTATION_GAIN * turn]) + self._integral
        gain = 1.0 - np.exp(-2.0 * np.pi * BANDWIDTH * CHUNK)
        self._wrench += gain * (wanted - self._wrench)
        self._wrench[:3] = _limited(self._wrench[:3], MAX_FORCE)
        self._wrench[3:] = _limited(self._wrench[3:], MAX_MOMENT)
        d = self.robot.data
        force, moment = self._wrench[:3], self._wrench[3:]
        d.xfrc_applied[self._hand, :3] = force
        # applied at the tool point (the fingers): about the body's centre of mass, plus r x F
        d.xfrc_applied[self._hand, 3:] = moment + np.cross(tcp - d.xipos[self._hand], force)
        R_slot = slot[:3, :3]
        return np.abs(R_slot.T @ (edge - slot[:3, 3]))[:2], np.abs(R_slot.T @ turn)

    def run(self, timeout: float = TIMEOUT) -> None:
        """Push until the part has settled at its goal (the floor), then keep pushing.

        Raises:
            SkillsError: not settled within ``timeout`` seconds of robot time.
        """
        robot = self.robot
        start = robot.state().time
        still_since, previous, said = None, None, start
        self.say(f"guiding: {self.phase.value}")
        while robot.state().time - start < timeout:
            slot, edge, tcp, R = self._seen()
            depth = float(slot[:3, 2] @ (slot[:3, 3] - edge))  # the edge below the opening
            on_floor = depth >= self.cell.slot.depth - FLOOR_ATOL
            lifted = self.phase is Phase.CENTRE and self._onto_floor and not on_floor
            aim = slot[:3, 3] + slot[:3, 2] * self._height
            off, angle = self._push(aim, edge, tcp, R, slot, lifted)
            speed = np.inf if previous is None else float(np.linalg.norm(edge - previous)) / CHUNK
            previous = edge
            now = robot.state().time
            if now >= said + PROGRESS_EVERY:
                said = now
                self.say(f"guiding: {self.phase.value}, {_where(slot, edge)}")
            if self._step(off, angle, speed, depth):
                still_since = now if still_since is None else still_since
                if now - still_since >= STILL_FOR:
                    self._next(Phase.SETTLED)
                    return
            else:
                still_since = None
            robot.advance(CHUNK)
        raise SkillsError(
            f"the simulated hand did not settle the part within {timeout:.0f} s of robot time "
            f"({self.phase.value})"
        )

    def _step(self, off: np.ndarray, angle: np.ndarray, speed: float, depth: float) -> bool:
        """Move on the phase and the aim (``_height``); return whether the part is where the
        hand leaves it: still, on the slot's axis and turned to it (and on the floor)."""
        on_floor = depth >= self.cell.slot.depth - FLOOR_ATOL
        if self.phase is Phase.OVER:
            if self._lined_up(off, angle, 1.0) and speed < STILL:
                self._next(Phase.IN)
        elif self.phase is Phase.IN:
            if depth > 0 or self._lined_up(off, angle, LINED_UP):  # in the opening: walls hold it
                self._height = max(self._lowest, self._height - LOWERING_SPEED * CHUNK)
            if self._height <= self._lowest:
                self._next(Phase.PRESS if self._onto_floor else Phase.CENTRE)
        elif self.phase is Phase.PRESS:
            if on_floor:
                self._height = -self.cell.slot.depth - EASE_BELOW
                self._next(Phase.CENTRE)
        else:
            floor_ok = on_floor or not self._onto_floor
            return floor_ok and speed < STILL and self._centred(off, angle)
        return False

    def _centred(self, offset: np.ndarray, angle: np.ndarray) -> bool:
        """In its slot, the part's edge on the slot's axis and turned to it closely enough
        that the tool point is within ``SEAT_ATOL`` of its seat."""
        return bool(np.all(offset <= SEAT_ATOL) and np.all(angle <= self._seated_angle))

    def _lined_up(self, offset: np.ndarray, angle: np.ndarray, scale: float) -> bool:
        return bool(
            np.all(offset <= scale * self._offset_ok) and np.all(angle <= scale * self._angle_ok)
        )

    def _next(self, phase: Phase) -> None:
        self.phase = phase
        self.say(f"guiding: {phase.value}")

    def release(self) -> None:
        """Let go of the hand: no push any more."""
        self.robot.data.xfrc_applied[self._hand] = 0.0
        self._wrench[:] = 0.0
        self._integral[:] = 0.0


def _where(slot: np.ndarray, edge: np.ndarray) -> str:
    """Where the edge is, for people: off the slot's axis, and above its opening or in it."""
    local = slot[:3, :3].T @ (edge - slot[:3, 3])
    off = float(np.hypot(local[0], local[1])) * 1000
    level = (
        f"{local[2] * 1000:.1f} mm above the opening"
        if local[2] >= 0
        else (f"{-local[2] * 1000:.2f} mm into the slot")
    )
    return f"the edge {off:.2f} mm off the slot's axis and {level}"


def _limited(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)
