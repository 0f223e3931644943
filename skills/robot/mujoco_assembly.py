"""The simulated arm in an assembly: the same FR3, with the Franka Hand's fingers and parts that
are held by friction alone.

The gripper follows libfranka's ``Gripper``: :meth:`AssemblyRobot.grasp` closes the width's
set-point at the commanded speed until the fingers stop on something; the servo then saturates
at the commanded force (:data:`skills.sim.scene.WIDTH_BEYOND`), and the grasp succeeds if they
stopped within epsilon of the width asked for. ``holding`` stays true while the width does
(libfranka's ``is_grasped``). The truth (:meth:`truth`) is about the *active* slot, the one the
tree works on (:meth:`activate`); every part's peak force and slip are kept for the results.
"""

from __future__ import annotations

import mujoco
import numpy as np

from skills.assembly import Assembly
from skills.errors import RobotError
from skills.robot import mujoco_loop as loop
from skills.robot.interface import GRASP_EPSILON, GripperState, MotionStatus
from skills.robot.mujoco import MujocoRobot, Truth
from skills.sim import scene, uncertainty
from skills.sim.assembly_scene import build_assembly_model, part_name, rest_pose
from skills.transforms import inverse, make_transform

MAX_WIDTH = 2 * scene.FINGER_STROKE  # [m]
STILL_SPEED = 0.001  # [m/s] the width moving slower than this ...
STILL_TIME = 0.04  # [s] ... for this long: the fingers have stopped
OPENED_ATOL = 0.0005  # [m] a release within this of its width has arrived
COMMAND_SLACK = 1.0  # [s] a command may take its stroke's time at speed, and this


class AssemblyRobot(MujocoRobot):
    """A simulated FR3 with fingers in an assembly's cell (:class:`MujocoRobot`'s arguments,
    and the assembly in place of the cell).

    Args:
        assembly: the assembly.
        rng: the trial's generator.
        model: a compiled model of the assembly to share (copied, never changed).
        empty: slots whose pocket is empty (the model is built without their parts).
        **kwargs: the rest of :class:`MujocoRobot`'s (``board_pose``, ``hidden``, ``faults``).
    """

    def __init__(
        self,
        assembly: Assembly,
        rng: np.random.Generator,
        model: mujoco.MjModel | None = None,
        empty: tuple[str, ...] = (),
        **kwargs,
    ):
        self.assembly = assembly
        self.empty = tuple(empty)
        present = [s for s in assembly.slots if s not in self.empty]
        if not present:
            raise ValueError("an assembly robot needs at least one part in the tray")
        self.active = present[0]
        self.PART, self.SLOT = part_name(self.active), f"{self.active}_slot"
        if model is None:
            model = build_assembly_model(assembly, empty=self.empty)
        super().__init__(assembly.cells[self.active], rng, model=model, **kwargs)
        m = self.model
        self._width_act = m.actuator("width").id
        self._width_adr = m.actuator_actadr[self._width_act]
        self._finger_q = [m.joint(f"finger_{s}").qposadr[0] for s in ("left", "right")]
        self._free_adr = {
            s: m.joint(f"{part_name(s)}_free").qposadr[0] for s in present
        }
        self._rest = {s: rest_pose(assembly, s) for s in present}
        self._gripper_reset()

    # --- setup -----------------------------------------------------------------------------

    def activate(self, slot: str) -> None:
        """Make ``slot`` the one the truth and the contact peak are about."""
        if slot not in self.assembly.slots:
            raise ValueError(f"no slot {slot!r}; slots: {', '.join(self.assembly.slots)}")
        self.active = slot
        self.cell = self.assembly.cells[slot]
        if slot in self.empty:
            return
        self.PART, self.SLOT = part_name(slot), f"{slot}_slot"
        self._part_body = self.model.body(self.PART).id
        self._slot_site, self._edge_site = self.SLOT, f"{self.PART}_edge"
        adr = int(self.model.sensor(f"{self.PART}_board_contact").adr[0])
        self._params = self._params._replace(contact_adr=adr)
        self._run_args = (*self._run_args[:7], self._params, self._loop)
        self._loop.contact_truth[loop.PEAK] = 0.0  # the time over the budget is the trial's
        self._loop.contact_truth[loop.OVER_NOW] = 0.0

    def place_parts(self, rng: np.random.Generator | None) -> dict[str, tuple[float, float]]:
        """Stand every part in its pocket, drawn within the pocket's play (``rng`` None:
        centred); return {slot: (along, across) [m]}. Call after :meth:`reset`."""
        placed = {}
        for slot, adr in self._free_adr.items():
            pocket = self.assembly.pockets[slot]
            if rng is None:
                along = across = 0.0
            else:
                along = float(rng.uniform(-1, 1) * pocket.end_play / 2)
                across = float(rng.uniform(-1, 1) * pocket.clearance / 2)
            T = rest_pose(self.assembly, slot, along, across)
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).ravel())
            self.data.qpos[adr : adr + 3] = T[:3, 3]
            self.data.qpos[adr + 3 : adr + 7] = quat
            dof = self.model.jnt_dofadr[self.model.joint(f"{part_name(slot)}_free").id]
            self.data.qvel[dof : dof + 6] = 0.0
            placed[slot] = (along, across)
        mujoco.mj_forward(self.model, self.data)
        return placed

    def reset(self, q: np.ndarray) -> None:
        """:meth:`MujocoRobot.reset`, with the fingers open and still (the parts stand where
        the model puts them until :meth:`place_parts`)."""
        super().reset(q)
        if hasattr(self, "_width_act"):
            self._gripper_reset()

    def new_pick(self, rng: np.random.Generator) -> None:
        """Nothing to draw: the part's place in the hand comes from the pick itself."""

    def set_grasp(self, offset: np.ndarray) -> None:
        raise RobotError("an assembly's parts are picked, not placed in the hand")

    # --- the gripper -----------------------------------------------------------------------

    def _gripper_reset(self) -> None:
        d = self.data
        open_width = self.assembly.spec.gripper.open_width
        for adr in self._finger_q:
            d.qpos[adr] = open_width / 2
        d.act[self._width_adr] = open_width
        d.ctrl[self._width_act] = 0.0
        self.model.actuator_forcerange[self._width_act] = [
            -scene.GRASP_FORCE_MAX,
            scene.GRASP_FORCE_MAX,
        ]
        mujoco.mj_forward(self.model, d)
        self._grip = {"kind": "", "status": MotionStatus.IDLE, "reason": "", "holding": False}
        self._still_since = None
        self._last_width = self.width()

    def width(self) -> float:
        """The width between the fingers [m], as the hand measures it."""
        return float(sum(self.data.qpos[a] for a in self._finger_q))

    def _check_gripper_args(self, width: float, speed: float, force: float | None) -> None:
        if not 0.0 <= width <= MAX_WIDTH:
            raise RobotError(f"gripper width must be in [0, {MAX_WIDTH:g}] m, got {width:g}")
        if not 0.0 < speed <= 0.1:
            raise RobotError(f"gripper speed must be in (0, 0.1] m/s, got {speed:g}")
        if force is not None and not 0.0 < force <= scene.GRASP_FORCE_MAX:
            raise RobotError(
                f"grasp force must be in (0, {scene.GRASP_FORCE_MAX:g}] N, got {force:g}"
            )

    def grasp(self, width, speed, force, epsilon=GRASP_EPSILON) -> None:
        """Close at ``speed`` until the fingers stop, then squeeze with ``force``."""
        self._check_gripper_args(width, speed, force)
        if epsilon <= 0:
            raise RobotError(f"grasp epsilon must be > 0 m, got {epsilon:g}")
        m = self.model
        m.actuator_forcerange[self._width_act] = [-force, force]
        m.actuator_actrange[self._width_act] = [-scene.WIDTH_BEYOND, MAX_WIDTH]
        self.data.ctrl[self._width_act] = -speed
        self._start_gripper("grasp", width, speed, epsilon)

    def release(self, width, speed) -> None:
        """Open to ``width`` at ``speed``."""
        self._check_gripper_args(width, speed, None)
        m = self.model
        m.actuator_forcerange[self._width_act] = [-scene.GRASP_FORCE_MAX, scene.GRASP_FORCE_MAX]
        # the set-point starts from where the fingers are, and stops at the width asked for
        self.data.act[self._width_adr] = self.width()
        m.actuator_actrange[self._width_act] = [-scene.WIDTH_BEYOND, width]
        self.data.ctrl[self._width_act] = speed
        self._start_gripper("release", width, speed, None)

    def _start_gripper(self, kind: str, width: float, speed: float, epsilon) -> None:
        stroke = abs(self.width() - width) if kind == "release" else self.width()
        self._grip = {
            "kind": kind,
            "status": MotionStatus.RUNNING,
            "reason": "",
            "holding": False,
            "width": width,
            "epsilon": epsilon,
            "deadline": self.data.time + stroke / speed + COMMAND_SLACK,
        }
        self._still_since = None
        self._last_width = self.width()

    def _watch_gripper(self, period: float) -> None:
        g = self._grip
        width = self.width()
        if g.get("epsilon") is not None and g["status"] is MotionStatus.SUCCEEDED:
            # is_grasped: the width still within the grasp's tolerance
            g["holding"] = abs(width - g["width"]) <= g["epsilon"]
        if g["status"] is not MotionStatus.RUNNING:
            self._last_width = width
            return
        rate = abs(width - self._last_width) / max(period, 1e-9)
        self._last_width = width
        now = self.data.time
        if rate < STILL_SPEED:
            self._still_since = self._still_since if self._still_since is not None else now
        else:
            self._still_since = None
        still = self._still_since is not None and now - self._still_since >= STILL_TIME
        if g["kind"] == "release":
            if abs(width - g["width"]) <= OPENED_ATOL:
                self._end_gripper(MotionStatus.SUCCEEDED, "opened")
            elif still and self.data.act[self._width_adr] >= g["width"] - 1e-6:
                self._end_gripper(
                    MotionStatus.FAILED,
                    f"blocked at {width * 1000:.1f} mm, opening to {g['width'] * 1000:.1f} mm",
                )
            elif now > g["deadline"]:
                self._end_gripper(MotionStatus.FAILED, "timeout")
            return
        squeezing = self.data.act[self._width_adr] < width - 1e-4
        if still and squeezing:
            if abs(width - g["width"]) <= g["epsilon"]:
                self._end_gripper(MotionStatus.SUCCEEDED, "grasped", holding=True)
            else:
                self._end_gripper(
                    MotionStatus.FAILED,
                    f"nothing grasped: the fingers stopped at {width * 1000:.2f} mm, not "
                    f"{g['width'] * 1000:.2f} +- {g['epsilon'] * 1000:.2f} mm",
                )
        elif now > g["deadline"]:
            self._end_gripper(MotionStatus.FAILED, "timeout")

    def _end_gripper(self, status: MotionStatus, reason: str, holding: bool = False) -> None:
        self._grip.update(status=status, reason=reason, holding=holding)
        if self._grip["kind"] == "release":
            self.data.ctrl[self._width_act] = 0.0

    def gripper(self) -> GripperState:
        """The fingers' width, whether they hold what they grasped, the last command."""
        g = self._grip
        return GripperState(self.width(), MAX_WIDTH, bool(g["holding"]), g["status"], g["reason"])

    def advance(self, period: float) -> None:
        """:meth:`MujocoRobot.advance`, and the gripper's command watched."""
        super().advance(period)
        self._watch_gripper(period)

    # --- truth -----------------------------------------------------------------------------

    def part_in_tcp(self, slot: str | None = None) -> np.ndarray:
        """Return the 4x4 pose of ``slot``'s part (its tool-point frame) in the true tool-point
        frame (identity: held exactly as taught). Truth, for scoring only."""
        tcp = self.data.site("tcp")
        T_tcp = make_transform(tcp.xmat.reshape(3, 3), tcp.xpos)
        return inverse(T_tcp) @ self.part_pose(slot or self.active)

    def _grasp_offset(self) -> np.ndarray:
        return self.part_in_tcp()[:3, 3].copy()

    def truth(self) -> Truth:
        """:meth:`MujocoRobot.truth` of the active slot's part (nothing, if its pocket is
        empty: no part, no contact, no depth)."""
        if self.active in self.empty:
            zero = np.zeros(3)
            record = self._loop.contact_truth
            over, longest = float(record[loop.OVER_TIME]), float(record[loop.OVER_LONGEST])
            return Truth(np.zeros(6), 0.0, np.zeros(2), 0.0, over, longest, False, zero)
        return super().truth()

    def part_pose(self, slot: str) -> np.ndarray:
        """Return the true 4x4 pose of ``slot``'s part's tool-point frame, base frame."""
        part = self.data.body(part_name(slot))
        return make_transform(part.xmat.reshape(3, 3), part.xpos)

    def drop_part(self, slot: str) -> None:
        """Let ``slot``'s part slip out of the fingers: no friction left between the pads and
        it (the ``dropped_part`` fault: a part grasped by its very edge, a worn pad)."""
        prefix = f"{part_name(slot)}_"
        for i in range(self.model.npair):
            if self.model.geom(self.model.pair_geom2[i]).name.startswith(prefix):
                self.model.pair_friction[i] = 0.0

    def seat_part(self, slot: str) -> None:
        """Put ``slot``'s part seated in its slot, at rest (setting up a scene to teach the
        slots after it, as an integrator teaches them in the order they are filled)."""
        cell = self.assembly.cells[slot]
        site = self.data.site(f"{slot}_slot")
        T_slot = make_transform(site.xmat.reshape(3, 3), site.xpos)
        T = T_slot @ cell.ee_in_slot(-cell.slot.depth + 1e-5)
        adr = self._free_adr[slot]
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).ravel())
        self.data.qpos[adr : adr + 3] = T[:3, 3]
        self.data.qpos[adr + 3 : adr + 7] = quat
        mujoco.mj_forward(self.model, self.data)


def assembly_robot(
    assembly: Assembly, robot_seed: int, rng: np.random.Generator | None = None, **kwargs
) -> AssemblyRobot:
    """Return simulated robot number ``robot_seed`` in the assembly (its hidden calibration
    and model errors, :func:`skills.sim.uncertainty.robot`, from the first slot's cell)."""
    rng = rng if rng is not None else np.random.default_rng(robot_seed)
    hidden = uncertainty.robot(assembly.robot_cell, robot_seed)
    return AssemblyRobot(assembly, rng, hidden=hidden, **kwargs)

