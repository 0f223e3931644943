"""An assembly's slots in a tree: which slot the tree is filling, and picking and letting go.

A run of an assembly gives ``tree.setup(slots=Slots(...))``. :class:`UseSlot` chooses the slot
(its ``slot`` port), and from then on every node's ``cell``, ``teach`` and ``policy`` are that
slot's (:class:`skills.nodes.base.SkillNode`), so the insertion subtree made for one part fills
any slot. :class:`Pick` takes the slot's part from its tray pocket, :class:`Release` lets go of
it once seated, and :class:`PocketWasEmpty` lets a tree skip a slot whose pocket was empty.
Between a pick and its release every node checks that the hand still holds the part.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from skills.assembly import Assembly
from skills.errors import SkillsError
from skills.nodes.base import SkillNode, number, running
from skills.robot.interface import MotionStatus
from skills.transforms import pose_matrix

DESCENT_SPEED = 0.02  # [m/s] the last stretch into the pocket and out of it: the part may touch
LIFT_SPEED = 0.05  # [m/s]
DROP_BACK_OFF = 0.03  # [m] the hand backs off this far along its tool axis when the part is gone
# The impedance controller stops short of a goal by what joint friction holds against its
# stiffness (up to ~0.5 mm at 3000 N/m). Before grasping, the set-point is moved on by what is
# left, until the tool point is within PICK_ATOL of the taught pick (the FR3 repeats to 0.1 mm).
PICK_ATOL = 0.0001  # [m]
PICK_CORRECTIONS = 3


@dataclass
class SlotRecord:
    """What happened to one slot in a run (robot time [s])."""

    start: float | None = None  # the pick began
    end: float | None = None  # the release ended
    seated: bool = False  # released after the robot's seated verdict
    skipped: str = ""  # why the slot was skipped (its pocket was empty)
    held: bool = False  # picked and not yet released


@dataclass
class Slots:
    """The slots of an assembly as a run sees them: each slot's cell, teach data and policy,
    the pick poses taught for the tray, and what happened so far.

    Args:
        assembly: the assembly.
        teach: slot -> its teach data.
        policy: slot -> its policy.
        picks: slot -> the taught 4x4 EE pose grasping its part in its pocket.
    """

    assembly: Assembly
    teach: dict
    policy: dict
    picks: dict
    active: str = ""
    records: dict = field(default_factory=dict)
    on_change: object = None  # called with the slot when UseSlot chooses one

    def use(self, slot: str, now: float) -> None:
        """Make ``slot`` the one the tree fills."""
        self.active = slot
        self.records[slot] = SlotRecord(start=now)
        if self.on_change is not None:
            self.on_change(slot)

    def current(self, what: str):
        """The active slot's ``cell``, ``teach`` or ``policy`` (before any UseSlot: the first
        slot's cell, and no teach data or policy)."""
        slot = self.active or ""
        if what == "cell":
            return self.assembly.cells[slot or self.assembly.slots[0]]
        if not slot:
            return None
        return getattr(self, what)[slot]

    def record(self) -> SlotRecord:
        return self.records.setdefault(self.active, SlotRecord())

    def part_gone(self, robot) -> bool:
        """Whether the active slot's part was picked and the fingers no longer hold it."""
        record = self.records.get(self.active)
        return record is not None and record.held and not robot.gripper().holding

    def dropped(self, robot) -> str:
        """Return why the part is gone from the hand ('' if it is not, or none is held), and
        start backing the hand off along the tool axis; the message says where."""
        if not self.part_gone(robot):
            return ""
        state = robot.gripper()
        self.records[self.active].held = False
        where = robot.state().pose_ee_in_base[:3, 3]
        robot.move_relative(np.array([0, 0, -DROP_BACK_OFF, 0, 0, 0]), LIFT_SPEED)
        return (
            f"the part of slot {self.active} is gone from the hand: the fingers closed to "
            f"{state.width * 1000:.2f} mm at ({where[0]:.3f}, {where[1]:.3f}, {where[2]:.3f}) m; "
            f"backed off {DROP_BACK_OFF * 1000:.0f} mm"
        )


CLEARANCE = 0.01  # [m] the fingertips pass this far over the tallest part in the tray


def approach(assembly: Assembly, slot: str) -> float:
    """How far above its pick pose the hand comes to and leaves ``slot``'s pocket, along the
    tool axis [m]: the gripper's ``approach``, or more if the fingertips would not clear the
    tallest part standing in the tray by :data:`CLEARANCE` (the tray is level: its parts
    stand straight up, and the tool axis points down at a pick)."""
    grip = assembly.spec.gripper
    tallest = max(assembly.cells[s].part.height for s in assembly.slots)
    fingertips = assembly.cells[slot].part.tcp_to_edge - grip.fingertip[1] / 2  # above the floor
    return max(grip.approach, tallest + CLEARANCE - fingertips)


class SlotNode(SkillNode):
    """Base of the nodes that need an assembly (abstract: no ports, not registered)."""

    ACTIVITY = "handling"  # picking from the tray, releasing in the slot
    NEEDS = ("robot", "cell")

    def setup(self, **kwargs) -> None:
        """Take the robot and the assembly's slots (refused without an assembly)."""
        super().setup(**kwargs)
        if self.slots is None:
            raise SkillsError(
                f"{self._label()}: needs an assembly (tools/run.py ... --cell "
                "cells/assembly.yaml), not a single-part cell"
            )

    def stopped(self) -> Status | None:
        """FAILURE if the node could not start (``_error``) or ran past its deadline (the
        arm then holds); None to go on."""
        if self._error:
            return self.fail(self._error)
        if self.past_deadline():
            self.robot.hold()
            return self.fail(f"{self._leg}: not done within {self.param('timeout')} s")
        return None


class UseSlot(SlotNode):
    """Choose the slot the nodes after it fill: its cell, teach data and policy."""

    MOVES_ARM = False
    INPUT_PORTS = {
        "slot": PortInformation(str, required=True, description="the assembly's slot name"),
    }
    OUTPUT_PORTS = {}

    def update(self) -> Status:
        """SUCCESS once the slot is chosen; FAILURE for a name the assembly has not."""
        slot = self.param("slot")
        names = self.slots.assembly.slots
        if slot not in names:
            return self.fail(
                f"no slot '{slot}' in {self.slots.assembly.name}; slots: {', '.join(names)}"
            )
        self.slots.use(slot, self.now())
        self.feedback_message = f"filling {slot}"
        return Status.SUCCESS


class Pick(SlotNode):
    """Take the slot's part from its pocket: open, go above the pocket, descend, grasp, check
    that the width says a part is held, lift. A grasp that closes on nothing (an empty pocket,
    or a part not where it was taught) fails and marks the pocket empty."""

    MOTION = False
    LIMITS = {"speed": (1e-4, 1.0), "timeout": (0.01, 600.0)}
    INPUT_PORTS = {
        "speed": number("speed to above the pocket [m/s] (default: the cell's)"),
        "timeout": number("robot-time limit [s]", 30.0),
    }
    OUTPUT_PORTS = {}

    def initialise(self) -> None:
        """Open the fingers and go above the pocket."""
        slots = self.slots
        self._slot = slots.active
        self._error = "" if self._slot else "no slot chosen: put a UseSlot before the Pick"
        if self._error:
            return
        grip = slots.assembly.spec.gripper
        self._pick = slots.picks[self._slot]
        self._above = self._pick @ pose_matrix((0.0, 0.0, -approach(slots.assembly, self._slot)))
        self.robot.release(grip.open_width, grip.speed)
        now = self.robot.state().pose_ee_in_base
        self._speed = self.param("speed", self.cell.controller.max_velocity[0])
        if now[2, 3] < self._above[2, 3] - 0.001:
            # first straight up to the height that clears the tray's parts: a line from
            # below it (from the board) could sweep the fingers through a tall part standing
            # in its pocket
            up = now.copy()
            up[2, 3] = self._above[2, 3]
            self.robot.move_to(up, self._speed)
            self._leg = "up"
        else:
            self.robot.move_to(self._above, self._speed)
            self._leg = "above the pocket"
        self.start_deadline(self.param("timeout"))

    def update(self) -> Status:
        """Step through the legs; SUCCESS once lifted holding the part."""
        stopped = self.stopped()
        if stopped:
            return stopped
        grip = self.slots.assembly.spec.gripper
        pocket = self.slots.assembly.pockets[self._slot].name
        if self._leg == "up":
            done, error = self.motion_done()
            if error:
                return self.fail(f"up to the transfer height: {error}")
            if not done:
                return running(self, "up to the transfer height")
            self.robot.move_to(self._above, self._speed)
            self._leg = "above the pocket"
            return running(self, f"above the pocket (pocket {pocket})")
        if self._leg in ("above the pocket", "descend", "lift"):
            done, error = self.motion_done()
            if error:
                return self.fail(f"{self._leg} (pocket {pocket}): {error}")
            fingers = self.robot.gripper()
            if self._leg == "above the pocket" and fingers.status is MotionStatus.FAILED:
                return self.fail(f"the fingers did not open: {fingers.reason}")
            opening = self._leg == "above the pocket" and fingers.status is MotionStatus.RUNNING
            if not done or opening:
                return running(self, f"{self._leg} (pocket {pocket})")
            if self._leg == "above the pocket":
                self.robot.move_to(self._pick, DESCENT_SPEED)
                self._leg, self._goal, self._corrections = "descend", self._pick.copy(), 0
                return running(self, f"descending into pocket {pocket}")
            if self._leg == "descend":
                left = self._pick[:3, 3] - self.robot.state().pose_ee_in_base[:3, 3]
                if np.linalg.norm(left) > PICK_ATOL and self._corrections < PICK_CORRECTIONS:
                    self._goal[:3, 3] += left  # the set-point on by what friction held back
                    self._corrections += 1
                    self.robot.move_to(self._goal, DESCENT_SPEED)
                    return running(self, f"settling on the pick ({left * 1000} mm left)")
                thickness = self.cell.part.thickness
                # a width nearer closed than the part's thickness is nothing
                self.robot.grasp(thickness, grip.speed, grip.force, thickness / 2)
                self._leg = "grasp"
                return running(self, f"grasping in pocket {pocket}")
            fingers = self.robot.gripper()
            if not fingers.holding:
                self.robot.hold()
                return self.fail(
                    f"the part slipped out in the lift from pocket {pocket}: the fingers "
                    f"closed to {fingers.width * 1000:.2f} mm"
                )
            self.slots.record().held = True
            self.feedback_message = (
                f"picked from pocket {pocket} (width {fingers.width * 1000:.2f} mm)"
            )
            return Status.SUCCESS
        fingers = self.robot.gripper()
        if fingers.status is MotionStatus.RUNNING:
            return running(self, f"grasping in pocket {pocket}")
        if fingers.status is not MotionStatus.SUCCEEDED or not fingers.holding:
            self.robot.hold()
            self.slots.record().skipped = f"pocket {pocket} is empty"
            return self.fail(
                f"nothing to pick in pocket {pocket}: {fingers.reason} (the pocket is empty, "
                "or its part is not where it was taught)"
            )
        self.robot.move_to(self._above, LIFT_SPEED)
        self._leg = "lift"
        return running(self, f"lifting out of pocket {pocket}")


class Release(SlotNode):
    """Let go of the seated part: open the fingers, then back off along the tool axis."""

    LIMITS = {"back_off": (1e-3, 0.3), "timeout": (0.01, 600.0)}
    INPUT_PORTS = {
        "inserted": PortInformation(
            bool, required=False, default_value=False, description="the seated verdict"
        ),
        "back_off": number("distance to back off after opening [m] (default: the assembly's)"),
        "timeout": number("robot-time limit [s]", 10.0),
    }
    OUTPUT_PORTS = {}

    def initialise(self) -> None:
        """Open, unless the part is not seated (then the hand keeps it, holding)."""
        self._error = ""
        if self.slots.part_gone(self.robot):
            return  # gone before the release began: the update's check backs off, says where
        if not self.param("inserted"):
            self._error = "the part is not seated: the hand keeps it (wire 'inserted')"
            self.robot.hold()
            return
        grip = self.slots.assembly.spec.gripper
        self.slots.record().held = False  # from here the fingers open on purpose
        self.robot.release(grip.open_width, grip.speed)
        self._leg = "open"
        self.start_deadline(self.param("timeout"))

    def update(self) -> Status:
        """SUCCESS once open and backed off."""
        stopped = self.stopped()
        if stopped:
            return stopped
        if self._leg == "open":
            fingers = self.robot.gripper()
            if fingers.status is MotionStatus.RUNNING:
                return running(self, "opening the fingers")
            if fingers.status is MotionStatus.FAILED:
                self.robot.hold()
                return self.fail(f"the fingers did not open: {fingers.reason}")
            grip = self.slots.assembly.spec.gripper
            back = self.param("back_off", grip.release_back_off)
            self.robot.move_relative(np.array([0, 0, -back, 0, 0, 0]), DESCENT_SPEED)
            self._leg = "back off"
            return running(self, "backing off")
        done, error = self.motion_done()
        if error:
            return self.fail(f"could not back off: {error}")
        if not done:
            return running(self, "backing off")
        record = self.slots.record()
        record.seated, record.end = True, self.now()
        self.feedback_message = f"released {self.slots.active}"
        return Status.SUCCESS


class PocketWasEmpty(SlotNode):
    """SUCCESS when this slot's Pick found its pocket empty and ``skip`` is true (the tree goes
    on to the next slot); else FAILURE (an empty pocket stops the assembly cleanly)."""

    MODEL = "Condition"
    MOVES_ARM = False
    INPUT_PORTS = {
        "skip": PortInformation(
            bool,
            required=False,
            default_value=True,
            description="skip a slot whose pocket is empty",
        ),
    }
    OUTPUT_PORTS = {}

    def update(self) -> Status:
        """See the class."""
        record = self.slots.records.get(self.slots.active)
        if record is None or not record.skipped:
            self.feedback_message = ""  # the reason is the failing node's, not this one's
            return Status.FAILURE
        if not self.param("skip"):
            return self.fail(f"{record.skipped}: stopping (skip is false)")
        self.feedback_message = f"{record.skipped}: slot {self.slots.active} skipped"
        return Status.SUCCESS
