"""The simulated arm: MuJoCo physics under the same 1 kHz impedance controller as the real one.

Each tick the controller reads only what a Franka reads (joint angles, velocities and
link-side joint torques), computes pose, Jacobian and gravity from its own imperfect model,
and writes joint torques. The external wrench is estimated from the joint torques. What the
simulator knows beyond that (contact forces, inserted depth) is in :meth:`MujocoRobot.truth`,
for scoring only. The ticks themselves run compiled, in :mod:`skills.robot.mujoco_loop`, on
the servo law both arms share (:mod:`skills.control.servo`); this class holds the commands and
the results.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from skills.cell import Cell, require_simulation
from skills.control import servo
from skills.control.chain import chain_from_pinocchio, new_terms
from skills.control.model import ArmModel, Payload
from skills.control.wrench import lowpass_gain, new_observer, reset_observer
from skills.errors import RobotError
from skills.robot import mujoco_loop as loop
from skills.robot.commands import ImpedanceCommands
from skills.robot.interface import GRASP_EPSILON, GripperState, MotionStatus, RobotState
from skills.sim import uncertainty
from skills.sim.camera import SimCamera
from skills.sim.scene import build_model, hand_payload
from skills.transforms import make_transform
from skills.vision.frames import RGBDFrame

NOISE_BLOCK = 1000  # ticks of sensor noise drawn at once
FRAME_PERIOD = 1 / 30  # [s] the camera's (the D435's colour stream at 30 fps)
_MJ_STEP = loop.mj_step_function()


@dataclass(frozen=True)
class Truth:
    """Simulator ground truth, for scoring and logs only; never an input of a policy."""

    contact_wrench_ee: np.ndarray  # wrench of the board on the part at the tool point, EE frame
    inserted_depth: float  # [m] part edge below the slot opening, along the slot axis
    lateral_error: np.ndarray  # [m] part edge centre from the slot axis, slot x and y
    max_contact_force: float  # [N] peak net contact force of the board on the part since reset
    time_over_budget: float  # [s] with that force over mujoco_loop.FORCE_BUDGET, since reset
    longest_over_budget: float  # [s] the longest stretch of it
    in_slot: bool  # the edge is between the slot's walls and ends (not beside the slot)
    grasp_offset: np.ndarray  # [m] the part in the hand, off its taught grasp, EE frame

    def seated(self, cell: Cell) -> bool:
        """Return whether the part is in its slot at the cell's success depth."""
        return self.in_slot and self.inserted_depth >= cell.slot.success_depth


class MujocoRobot(ImpedanceCommands):
    """A simulated FR3 in a cell, satisfying :class:`skills.robot.interface.Robot`.

    Args:
        cell: the cell.
        rng: the source of every random draw of this trial (uncertainty, noise).
        model: a compiled model of the cell to share between robots (copied, never changed).
        board_pose: 4x4 board pose in the base frame; default the cell's nominal pose.
        q0: joint angles to start from; default ``cell.home_q``.
        hidden: this robot's calibration and model errors; default drawn from ``rng``. Teach
            and run on one physical robot share them (:func:`skills.sim.uncertainty.robot`).
        faults: inject the cell's ``faults:`` (camera, wrench, the wrong part, a jam); only a
            run of a tree asks for them (:func:`skills.apps.insertion.run_insertion`). The wrong
            part and a jam are built into the model, so they need ``model`` left out.

    Raises:
        ConfigError: the cell lacks what the simulator needs (:func:`require_simulation`).
    """

    PART = "part"  # the body of the part the truth is about
    SLOT = "slot"  # the site of the slot it goes into

    def __init__(
        self,
        cell: Cell,
        rng: np.random.Generator,
        model: mujoco.MjModel | None = None,
        board_pose: np.ndarray | None = None,
        q0=None,
        hidden: uncertainty.Realisation | None = None,
        faults: bool = False,
    ):
        require_simulation(cell)
        self.cell = cell
        self.rng = rng
        if model is not None and faults and (cell.faults.wrong_part or cell.faults.jammed_part):
            raise ValueError("the wrong part and a jam are built into the model: pass no model")
        self.model = copy.copy(model if model is not None else build_model(cell, faults))
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep
        self.hidden = hidden if hidden is not None else uncertainty.draw(cell, rng)
        self.model.dof_frictionloss[:7] *= cell.uncertainty.model.joint_friction_scale
        mass, com = hand_payload(self.model)
        believed = Payload(
            mass + self.hidden.payload_mass_error,
            (com[0], com[1], com[2] + self.hidden.payload_com_error),
        )
        self.arm = ArmModel(believed, self.hidden.link_mass_scale)
        sensing = cell.uncertainty.wrench
        f = cell.faults
        self._params = loop.SimParams(
            servo.law_params(cell.controller, cell.safety, self.dt),
            chain_from_pinocchio(self.arm.model, self.arm.frame),
            float(sensing.observer_gain),
            float(lowpass_gain(sensing.filter_hz, self.dt)),
            np.asarray(self.hidden.torque_offset, float),
            np.array(
                [self.model.sensor(f"joint{i + 1}_torque").adr[0] + 2 for i in range(7)], np.int64
            ),
            int(self.model.sensor(f"{self.PART}_board_contact").adr[0]),
            np.array([f.wrench_spikes, f.wrench_drift, 0.0] if faults else [0.0, 0.0, 0.0]),
        )
        self._loop = servo.new_state(new_terms(), new_observer())
        d = self.data
        # Everything the compiled loop takes but the noise and the time, fetched once (the MjData
        # arrays are views that stay valid for the life of the data): a tick-sized advance is
        # then mostly the loop itself.
        self._run_args = (
            _MJ_STEP,
            self.model._address,
            d._address,
            d.qpos,
            d.qvel,
            d.ctrl,
            d.sensordata,
            self._params,
            self._loop,
        )
        self._noise = np.zeros((0, 7))
        self.set_stiffness(
            cell.controller.translational_stiffness, cell.controller.rotational_stiffness
        )
        self._part_body = self.model.body(self.PART).id
        self._part_pos0 = self.model.body_pos[self._part_body].copy()
        self._slot_site, self._edge_site = self.SLOT, f"{self.PART}_edge"
        self.camera = SimCamera(self.model, self.data, cell, rng, self.hidden, faults)
        self.set_board_pose(board_pose if board_pose is not None else cell.board.pose.matrix())
        self.reset(q0 if q0 is not None else np.array(cell.home_q))

    # --- setup -----------------------------------------------------------------------------

    def set_grasp(self, offset: np.ndarray) -> None:
        """Put the part in the hand ``offset`` [m, EE frame] off its taught grasp (hidden)."""
        self.model.body_pos[self._part_body] = self._part_pos0 + np.asarray(offset, float)
        mujoco.mj_forward(self.model, self.data)

    def new_pick(self, rng: np.random.Generator) -> None:
        """A new insertion's pick of the part: it sits in the hand off its taught grasp by a
        draw of the cell's grasp uncertainty (teach keeps the taught grasp, offset zero)."""
        self.set_grasp(uncertainty.grasp_offset(self.cell, rng))

    def set_board_pose(self, T_board_in_base: np.ndarray) -> None:
        """Place the board (and its slot) at a pose in the base frame."""
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T_board_in_base[:3, :3]).ravel())
        self.data.mocap_pos[0] = T_board_in_base[:3, 3]
        self.data.mocap_quat[0] = quat
        mujoco.mj_forward(self.model, self.data)

    def reset(self, q: np.ndarray) -> None:
        """Put the arm at rest at ``q`` and hold that pose (controller state cleared).

        All of MjData is reset (solver warm start included), so a trial's outcome depends only
        on its own seed, not on the trials this robot ran before. The part's grasp is the
        robot's, not the data's: it stays until :meth:`new_pick` (or :meth:`set_grasp`).
        """
        d = self.data
        board_pos, board_quat = d.mocap_pos.copy(), d.mocap_quat.copy()
        mujoco.mj_resetData(self.model, d)
        d.mocap_pos[:], d.mocap_quat[:] = board_pos, board_quat
        d.qpos[:7] = q
        mujoco.mj_forward(self.model, d)
        s = self._loop
        reset_observer(s.observer)
        s.ints[servo.Int.MODE] = servo.HOLD
        s.ints[servo.Int.EVENT] = servo.NO_EVENT
        s.ints[servo.Int.HAS_PREVIOUS_M] = 0
        s.contact_truth[:] = 0.0
        s.command[servo.Slot.STILL_SINCE] = d.time  # at rest
        s.wrench[:] = 0.0  # no estimate yet (never the last trial's)
        p = self._params
        servo.update_model(p.chain, p.law.dt, s, self.data.qpos[:7].copy(), np.zeros(7))
        s.q[:] = self.data.qpos[:7]
        s.dq[:] = 0.0
        s.tau[:] = s.terms.g
        self._clear_command()
        s.T_sp[:, :] = s.terms.T
        self._reset_result()

    def reseed(self, rng: np.random.Generator) -> None:
        """Draw this robot's sensor noise from ``rng`` from now on (a new trial, same robot)."""
        self.rng = rng
        self.camera.rng = rng
        self._noise = np.zeros((0, 7))
        self._loop.ints[servo.Int.NOISE_ROW] = 0

    def reset_to_pose(self, pose_ee_in_base: np.ndarray) -> None:
        """Put the arm at rest with its tool point at a pose (inverse kinematics)."""
        q = self.arm.inverse_kinematics(pose_ee_in_base, np.array(self.cell.home_q))
        self.reset(q)

    def _now(self) -> float:
        return self.data.time

    # --- the 1 kHz loop --------------------------------------------------------------------

    def advance(self, period: float) -> None:
        """Run the controller and physics for ``period`` seconds of simulated time."""
        n = max(1, int(round(period / self.dt)))
        self._ensure_noise(n)
        loop.run(*self._run_args, self._noise, n, self.data.time)
        if self._loop.ints[servo.Int.EVENT] != servo.NO_EVENT:
            self._take_event()
        self._watch_guiding()

    def _ensure_noise(self, n: int) -> None:
        # Blocks are drawn in the same order whatever the period, so a seed gives one stream.
        index = int(self._loop.ints[servo.Int.NOISE_ROW])
        if len(self._noise) - index >= n:
            return
        rest = self._noise[index:]
        sigma = self.cell.uncertainty.wrench.torque_noise
        blocks = [rest]
        while sum(len(b) for b in blocks) < n:
            blocks.append(self.rng.normal(0.0, sigma, (NOISE_BLOCK, 7)))
        if len(blocks) > 1:
            self._noise = np.ascontiguousarray(np.concatenate(blocks))
            self._loop.ints[servo.Int.NOISE_ROW] = 0

    # --- reading ---------------------------------------------------------------------------

    def wrench_ee(self) -> np.ndarray:
        """Return the estimated external wrench at the tool point, EE frame [N, Nm]."""
        return self._loop.wrench.copy()

    def state(self) -> RobotState:
        """Return the robot's own view of its state."""
        return RobotState(
            self.data.time,
            self.data.qpos[:7].copy(),
            self.data.qvel[:7].copy(),
            self._loop.terms.T.copy(),
            self._loop.twist.copy(),
            self.wrench_ee(),
        )

    def capture(self) -> RGBDFrame:
        """Wait for the camera's next frame (a frame period of robot time, as a real camera's
        ``wait_for_frames`` does), then render it (colour and noisy depth)."""
        self.advance(FRAME_PERIOD)
        return self.camera.capture(self._loop.terms.T.copy(), self.data.time)

    def truth(self) -> Truth:
        """Return the simulator's ground truth (for scoring; never give it to a policy)."""
        a = self._params.contact_adr
        sensor = self.data.sensordata[a : a + 10]
        R = self._loop.terms.T[:3, :3]
        if sensor[0] > 0:
            # The sensor gives the part's force on the board, and the torque about the centre
            # of pressure; the board's wrench on the part about the tool point follows.
            force = -sensor[1:4]
            tcp = self._loop.terms.T[:3, 3]
            torque = -sensor[4:7] + np.cross(sensor[7:10] - tcp, force)
        else:
            force = torque = np.zeros(3)
        slot = self.data.site(self._slot_site)
        edge = self.data.site(self._edge_site).xpos
        R_slot = slot.xmat.reshape(3, 3)
        local = R_slot.T @ (edge - slot.xpos)
        slot = self.cell.slot
        # Penetration of the stiff contacts is a few um; allow a tenth of a millimetre.
        inside = abs(local[0]) <= (slot.end_clearance / 2 + 1e-4) and abs(local[1]) <= (
            slot.clearance / 2 + 1e-4
        )
        return Truth(
            np.concatenate([R.T @ force, R.T @ torque]),
            float(-local[2]),
            local[:2].copy(),
            float(self._loop.contact_truth[loop.PEAK]),
            float(self._loop.contact_truth[loop.OVER_TIME]),
            float(self._loop.contact_truth[loop.OVER_LONGEST]),
            bool(inside),
            self._grasp_offset(),
        )

    def _grasp_offset(self) -> np.ndarray:
        return self.model.body_pos[self._part_body] - self._part_pos0

    # --- the gripper: the part of a single-part cell is fixed in the hand ---------------------

    def _no_fingers(self) -> RobotError:
        return RobotError(
            f"{self.cell.name}: this simulated hand holds its part fixed, with no fingers to "
            "grasp; an assembly cell (cells/assembly.yaml) picks its parts"
        )

    def grasp(self, width, speed, force, epsilon=GRASP_EPSILON) -> None:
        """Refused: the part of a single-part cell is fixed in the hand (an assembly's scene
        has the fingers: :class:`skills.robot.mujoco_assembly.AssemblyRobot`)."""
        raise self._no_fingers()

    def release(self, width, speed) -> None:
        """Refused, as :meth:`grasp`."""
        raise self._no_fingers()

    def gripper(self) -> GripperState:
        """The fingers on the part they hold fixed."""
        width = self.cell.part.thickness
        return GripperState(width, 0.08, True, MotionStatus.IDLE, "fixed in the hand")

    def slot_pose(self) -> np.ndarray:
        """Return the true slot frame in the base frame (for setting up scenes and scoring)."""
        slot = self.data.site(self._slot_site)
        return make_transform(slot.xmat.reshape(3, 3), slot.xpos)

    def close(self) -> None:
        """Release the renderer."""
        self.camera.close()

    def __enter__(self) -> MujocoRobot:
        return self

    def __exit__(self, *exc) -> None:
        self.hold()
        self.close()


def taught_robot(
    cell: Cell, robot_seed: int, rng: np.random.Generator | None = None, **kwargs
) -> MujocoRobot:
    """Return simulated robot number ``robot_seed``: the one teach data was made on
    (``TeachData.robot_seed``), with that robot's hidden calibration and model errors.

    Args:
        cell: the cell.
        robot_seed: which simulated robot (:func:`skills.sim.uncertainty.robot`).
        rng: its sensor noise until a trial reseeds it; default drawn from ``robot_seed``.
        **kwargs: the rest of :class:`MujocoRobot`'s arguments (``model``, ``board_pose``,
            ``faults``).
    """
    rng = rng if rng is not None else np.random.default_rng(robot_seed)
    return MujocoRobot(cell, rng, hidden=uncertainty.robot(cell, robot_seed), **kwargs)
