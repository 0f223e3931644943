"""ResidualRLFineInsert: the paper's fine insert in contact, one discrete step at a time.

Each step: the detailed image gives s_v (the insertion edge's pose error to its seated pose,
through the taught detailed view); the contact state s_t gives u_RL from the Q-table; the EE
moves by u_t = (1 - alpha) u_H + alpha u_RL, u_H = -k_p s_v; if the state is then unclear (no moment
over its threshold about the part's edge, or one with nothing pushing back along the axis:
:func:`skills.rl.encoding.belief`), the investigative press makes it readable. So a part at the
seated depth is always pushed before it is called seated, whatever moment it reads. The part is
seated when a press stopped on force, or a step ended pushed back along the insertion axis, with
the tool point at the seated pose. A greedy table pushes on in the free state
(:meth:`skills.rl.qtable.Greedy.act`), and where its answer leaves a pushed contact state
unchanged for STALL_STEPS steps, the next step takes its best action not yet tried there. A press
from above the opening travels at a step's speed until FREE_MARGIN short of it (the camera's seat
estimate).

The node's phases (:class:`Phase`); CHECK takes no tick of its own::

    TARE --> SENSE --> MOVE --(a moment over its threshold)--------> CHECK --> SUCCESS (seated)
               ^         |                                           |  |
               |         +--(unclear)--> PRESS --(stopped)---------->+  +--> FAILURE (out of steps)
               +------------------------(not seated yet)-------------+
"""

from __future__ import annotations

import enum

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from skills import outline
from skills.errors import VisionError
from skills.nodes.base import SkillNode, integer, number, running
from skills.nodes.poses import correction_port, estimated_seat, inserted_depth, seated_pose
from skills.rl.actions import N_ACTIONS, NAMES, action_vector
from skills.rl.encoding import at_edge, belief, encode
from skills.rl.qtable import as_policy
from skills.rl.residual import combine, reward, visual_action
from skills.transforms import inverse, make_transform, rotvec, rotvec_matrix
from skills.vision.pbvs import ee_error_from_camera, locate, masked_keyframe

STEP_SPEED = 0.02  # [m/s] moves in contact
MAX_STEP = 0.004  # [m] no single step moves further (a bad fit never becomes a wild motion)
MAX_LEAD = 0.003  # [m] the set-point never leads the measured pose by more (~9 N at 3000 N/m)
# A step's push (up to the lead's) is stored while the part rests on the board or a wall top;
# when it slips into the opening or off the wall, the arm is braked past this speed, a press's
# own (unbraked, the part struck the key, a chamfer or the slot's floor at 11-17 mm/s: 60-90 N
# for a millisecond).
CONTACT_SPEED = 0.005  # [m/s]
# A press from above the opening runs at a step's speed until this short of it, by the
# camera's estimate of the seat (its depth error is a tenth of this), then at its own 5 mm/s:
# what it lands on, it meets no faster than before.
FREE_MARGIN = 0.001  # [m]
TARE_TICKS = 5  # ticks of the free-space wrench averaged into its bias (0.1 s at 50 Hz)
TARE_MAX_FORCE = 15.0  # [N] a free-space bias beyond this is a fault, not model error
# A part blocked this many times at one depth inside the slot is stopped by something there
# (the wrong part's key, a jam), which no lateral step can cure: the failure says so.
STUCK_BLOCKS = 3
STUCK_SPREAD = 0.0002  # [m] the blocked depths lie within this of each other
STUCK_MIN_DEPTH = 0.0005  # [m] past the opening: in the slot, not on its edge
# A greedy table answers a contact state with one action, however the part sits: a card on
# the housing's end and a card on its key (the key is off centre, on the same side) read
# the same signs. When the state, pushed back, stays the same this many steps, the table's
# answer does not work for the part as it sits now: the next step takes its best action not
# yet tried there. One unchanged step is not enough (joint friction can stall a step).
STALL_STEPS = 2


class Phase(enum.Enum):
    """Where the fine insert is (its values are how feedback messages name them)."""

    TARE = "tare"  # averaging the free-space wrench into its bias
    SENSE = "sense"  # the detailed image and the Q-table give the next step
    MOVE = "moving"  # the step's move runs
    PRESS = "pressing"  # the investigative press runs (the state was unclear)
    CHECK = "check"  # seated, out of steps, or on to the next step (within the tick)


class Unclear(enum.Enum):
    """What the fine insert does when no moment is over its threshold."""

    press = "press"  # the investigative press (the paper's method)
    random = "random"  # a random state instead (the paper's "no investigative action")


class ResidualRLFineInsert(SkillNode):
    """Insert from the detailed view with the weighted visual-residual Q-learning policy."""

    ACTIVITY = "step"
    NEEDS = ("robot", "cell", "rng", "teach", "policy")
    LIMITS = {
        "alpha": (0.0, 1.0),
        "alpha_far": (0.0, 1.0),
        "alpha_range": (1e-4, 0.05),
        "max_steps": (1, 1000),
        "timeout": (0.01, 3600.0),
    }
    INPUT_PORTS = {
        "correction": correction_port(),
        "alpha": number("weight of u_RL (default: the cell's)"),
        "alpha_far": number(
            "dynamic schedule: the weight of u_RL far from the slot (default: the cell's)"
        ),
        "alpha_range": number(
            "dynamic schedule: s_xy at which alpha_far applies [m] (default: the cell's)"
        ),
        "max_steps": integer("steps before giving up (default: the cell's eval_max_steps)"),
        "unclear": PortInformation(
            Unclear,
            required=False,
            default_value=Unclear.press,
            description="press (investigate) or random (a random action) when unclear",
        ),
        "timeout": number("robot-time limit [s]", 120.0),
    }
    OUTPUT_PORTS = {
        "inserted": PortInformation(bool, description="the robot judges the part seated"),
        "depth": PortInformation(float, description="the robot's estimate of inserted depth [m]"),
        "steps": PortInformation(int, description="steps taken"),
        "presses": PortInformation(int, description="investigative presses made"),
        "episode_return": PortInformation(float, description="sum of the paper's rewards"),
    }

    def __init__(self, name: str, behaviour_class_name: str | None = None, **kwargs):
        super().__init__(name=name, behaviour_class_name=behaviour_class_name, **kwargs)
        self.step_records: list[dict] = []  # one a step since initialise (a new list each run)
        # with keep_views (a run's report asks for it), each step's frame and fitted features:
        # (RGB image, inlier pixels) or None where the frame gave no fit
        self.keep_views = False
        self.step_views: list = []
        self._view = None
        self.attempt = 0  # runs of the node so far (a retry or a repeat runs it again)

    def initialise(self) -> None:
        """Start at step 0 with the seated pose estimated from the board correction."""
        self._T_seated = estimated_seat(self)
        self._taught = masked_keyframe(self.teach.detailed_frame, self.teach.tool_mask)
        self._phase = Phase.TARE
        self._tare: list[np.ndarray] = []
        self._bias = np.zeros(6)
        self._steps = self._presses = self._vision_misses = 0
        self._camera_problem = ""
        self._state = (0, 0, 0, 0, 0, 0)
        self._blocked = False  # the last step or press ended pushed back along the insertion axis
        self._checks: list[float | None] = []  # each check's depth if blocked, else None
        self._goal = None
        self._pending = None  # (state, action) waiting for its reward
        self._stall: list[tuple] = []  # the states the last steps started from
        self._tried: set[int] = set()  # actions taken while the state has not changed
        self._return = 0.0
        # one record a step, for the run's log and report (skills.apps.runner reads them)
        self.step_records: list[dict] = []
        self.step_views: list = []
        self.attempt += 1
        self._learner = as_policy(self.policy)
        self._write(False)
        self.start_deadline(self.param("timeout"))

    def _encode(self, wrench: np.ndarray) -> tuple:
        """The contact state of a tared wrench, its moment about the part's edge centre."""
        c = self.cell.contact
        edge = at_edge(wrench - self._bias, outline.edge_in_ee(self.cell.part)[:3, 3])
        return encode(edge, c.force_threshold, c.moment_threshold)

    def _write(self, inserted: bool) -> None:
        self._set_output("inserted", inserted)
        self._set_output("depth", self._depth())
        self._set_output("steps", self._steps)
        self._set_output("presses", self._presses)
        self._set_output("episode_return", self._return)

    def _depth(self) -> float:
        """Inserted depth the robot believes [m]."""
        return inserted_depth(self.cell, self._T_seated, self.robot.state().pose_ee_in_base)

    def _visual_error(self) -> np.ndarray:
        """s_v: the insertion edge's pose in its seated pose's frame, from the detailed image.

        Taken at the edge, not at the tool point: a tool-point orientation error of 0.3 deg
        moves the edge of a part held 68 mm up by 0.36 mm, more than a slot's clearance, and
        the visual policy has no rotation gain (k_p of the paper). Correcting the edge's
        position lines the edge up with the opening whatever the small tilt.
        """
        frame, problem = self.capture_frame()
        self._view = None
        if frame is None:  # no usable frame: go on from the last seen seat, as for a miss
            self._vision_misses += 1
            self._camera_problem = problem
            E_seated = inverse(self._T_seated) @ self.robot.state().pose_ee_in_base
        else:
            self._camera_problem = ""  # a usable frame: the camera is fine again
            try:
                found = locate(frame, self._taught, self.rng)
            except VisionError:
                self._vision_misses += 1
                E_seated = inverse(self._T_seated) @ frame.pose_ee_in_base
            else:
                if self.keep_views:
                    self._view = (frame.rgb, found.pixels_current)
                E = ee_error_from_camera(found.T_cstar_c, frame.T_cam_ee)
                E_seated = inverse(self.teach.d_x_s) @ E
                self._T_seated = frame.pose_ee_in_base @ inverse(E_seated)
        X = outline.edge_in_ee(self.cell.part)
        E_edge = inverse(X) @ E_seated @ X
        return np.concatenate([E_edge[:3, 3], rotvec(E_edge[:3, :3])])

    def update(self) -> Status:
        """Advance the step's phase: sense and move, investigate, check."""
        if self.past_deadline():
            self.robot.hold()
            return self.fail(
                f"fine insert took longer than {self.param('timeout')} s" + self._stuck_note()
            )
        if self._phase is Phase.TARE:
            return self._tare_step()
        if self._phase in (Phase.MOVE, Phase.PRESS):
            done, error = self.motion_done()
            if error:
                return self.fail(f"fine insert {self._phase.value} failed: {error}")
            if not done:
                return running(self, f"step {self._steps}: {self._phase.value}")
            if self._phase is Phase.MOVE:
                return self._after_move()
            return self._after_press()
        if not self.hand_still(dwell=0.0):  # the part rests on something: still once it stops
            return running(self, f"step {self._steps}: waiting for the hand to be still")
        return self._sense_and_move()

    def _tare_step(self) -> Status:
        """Average the wrench estimate in free space: its bias (model error, sensor offsets).

        A Franka's estimate carries a bias of a few N and tenths of Nm that shifts slowly with
        the pose; over the few millimetres of a fine insert it is constant, so it is measured
        once here, above the slot, and taken off every reading (as one tares a force sensor).
        """
        self._tare.append(self.robot.state().wrench_ee)
        if len(self._tare) < TARE_TICKS:
            return running(self, "measuring the wrench bias in free space", "tare")
        self._bias = np.mean(self._tare, axis=0)
        bias = float(np.linalg.norm(self._bias[:3]))
        if bias > TARE_MAX_FORCE:
            self.robot.hold()
            return self.fail(
                f"the force estimate reads {bias:.1f} N with nothing touching (free space over "
                f"the slot), over {TARE_MAX_FORCE:.0f} N: contact cannot be judged; check the "
                "load in the hand (part.mass) and the robot's torque sensors"
            )
        self._phase = Phase.SENSE
        return self._sense_and_move()

    def _sense_and_move(self) -> Status:
        rl = self.cell.rl
        s_v = self._visual_error()
        if self._pending is not None:
            s_xy = float(np.linalg.norm(s_v[:2]))
            w = rl.reward_distance_weight
            kind = self._learner.reward_kind
            r = reward(False, False, s_xy, self._steps, self._limit(), w, kind)
            self._learn(r, done=False)
        u_h = visual_action(s_v, rl.k_p)
        action = self._learner.act(self._state, self.rng, self._stalled())
        self._stall.append(self._state)
        self._tried.add(action)
        self._pending = (self._state, action)
        alpha = self._alpha(s_v)
        u = combine(u_h, action_vector(action, rl.step), alpha)
        u[3:] = 0.0 if not any(rl.k_p[3:]) else u[3:]
        norm = np.linalg.norm(u[:3])
        if norm > MAX_STEP:
            u[:3] *= MAX_STEP / norm
        # A step that ends FREE_MARGIN short of the opening (by the camera's estimate of the
        # seat) touches nothing on its way: it is brisk, and needs no brake.
        free = self._depth() + max(float(u[2]), 0.0) <= -FREE_MARGIN
        goal = self._next_setpoint(u)
        if free:
            self.robot.move_to(goal, STEP_SPEED, brisk=True)
        else:
            self.robot.move_to(goal, STEP_SPEED, contact_speed=CONTACT_SPEED)
        self._phase = Phase.MOVE
        self._steps += 1
        self.step_records.append(
            {
                "attempt": self.attempt,
                "step": self._steps,
                "t": round(self.now(), 4),
                "state": list(self._state),
                "action": NAMES[action],
                "alpha": round(float(alpha), 3),
                "visual_error_mm": [round(float(v) * 1000, 3) for v in s_v[:3]],
                "move_mm": [round(float(v) * 1000, 3) for v in u[:3]],
                "depth_mm": round(self._depth() * 1000, 3),
            }
        )
        if self.keep_views:
            self.step_views.append(self._view)
        return running(
            self,
            f"step {self._steps}: state {self._state}, action {NAMES[action]}, "
            f"s_xy {np.linalg.norm(s_v[:2]) * 1000:.2f} mm",
            "step",
        )

    def _stalled(self) -> frozenset:
        """The actions to pass over: those taken since the state last changed, once it has
        stayed the same, pushed back along the insertion axis, for STALL_STEPS steps (all
        six tried: the table's order again); none otherwise."""
        state = self._state
        if self._stall[-1:] != [state] or len(self._tried) >= N_ACTIONS:
            self._tried = set()
        last = self._stall[-STALL_STEPS:]
        if state[2] < 0 and len(last) == STALL_STEPS and all(s == state for s in last):
            return frozenset(self._tried)
        return frozenset()

    def _next_setpoint(self, u: np.ndarray) -> np.ndarray:
        """x_des = x_t + u_t, with the lateral set-point carried over from the last step.

        Joint friction stalls a torque-controlled arm short of a sub-millimetre set-point
        change; starting each lateral step from the last lateral set-point (not from where
        the arm stalled) lets the corrections add up. Along the insertion axis the step starts
        from the measured pose (the press moved it), and no set-point leads the measured pose
        by more than MAX_LEAD.
        """
        T = self.robot.state().pose_ee_in_base
        base = T.copy()
        if self._goal is not None:
            carried = (inverse(T) @ self._goal)[:3, 3]
            carried[2] = 0.0
            base[:3, 3] = T[:3, :3] @ carried + T[:3, 3]
        goal = base @ make_transform(rotvec_matrix(u[3:]), u[:3])
        lead = goal[:3, 3] - T[:3, 3]
        norm = float(np.linalg.norm(lead))
        if norm > MAX_LEAD:
            goal[:3, 3] = T[:3, 3] + lead * (MAX_LEAD / norm)
        self._goal = goal
        return goal

    def _stuck_note(self) -> str:
        """Say so if the last pushes were all stopped at one depth inside the slot."""
        last = self._checks[-STUCK_BLOCKS:]
        if len(last) < STUCK_BLOCKS or any(d is None for d in last):
            return ""
        if min(last) < STUCK_MIN_DEPTH or max(last) - min(last) > STUCK_SPREAD:
            return ""
        if max(last) >= self.cell.slot.success_depth:  # "deeper" than the seat: beside the slot
            return ""
        return (
            f"; the part stops {np.mean(last) * 1000:.1f} mm in, short of the seat "
            f"({self.cell.slot.success_depth * 1000:.1f} mm), at each of the last "
            f"{STUCK_BLOCKS} pushes: something in the slot stops it. Check that it is the "
            "right part for this slot (its key), that nothing jams the slot, and that the "
            "part sits in the hand as taught (off along the slot, it lands on the key)"
        )

    def _alpha(self, s_v: np.ndarray) -> float:
        """The residual's weight: fixed, or (the paper's suggestion) scheduled on the visual
        error: ``alpha_far`` (more vision) far from the slot, ``alpha`` (more RL) at it."""
        rl = self.cell.rl
        near = self.param("alpha", rl.alpha)
        far = self.param("alpha_far", rl.alpha_far)
        if far is None:
            return near
        share = min(1.0, float(np.linalg.norm(s_v[:2])) / self.param("alpha_range", rl.alpha_range))
        return near + (far - near) * share

    def _limit(self) -> int:
        return int(self.param("max_steps", self.cell.rl.eval_max_steps))

    def _learn(self, r: float, done: bool) -> None:
        """Give the pending (state, action) its reward and the state it led to."""
        state, action = self._pending
        self._learner.observe(state, action, r, self._state, done)
        self._return += r
        self._pending = None

    def _after_move(self) -> Status:
        self._state = self._encode(self.robot.state().wrench_ee)
        self._blocked = self._state[2] < 0  # the board pushes back along the insertion axis
        if belief(self._state):
            return self._check()
        if self.param("unclear") == "random":  # no press: a random state for an unclear one
            self._state = tuple(int(s) for s in self.rng.integers(-1, 2, 6))
            return self._check()
        p = self.cell.press
        self.robot.press(p.force, p.max_travel, p.duration, free_travel=self._free_travel())
        self._phase = Phase.PRESS
        return running(self, f"step {self._steps}: investigative press", "press")

    def _free_travel(self) -> float:
        """How far the press may travel at a step's speed: to FREE_MARGIN short of the
        slot's opening, where the part's edge is by the camera's estimate of the seat."""
        return max(0.0, -self._depth() - FREE_MARGIN)

    def _after_press(self) -> Status:
        self._presses += 1
        result = self.robot.motion()
        self._blocked = result.reason == "force"
        self._state = self._encode(result.wrench_ee)
        return self._check()

    def _check(self) -> Status:
        self._phase = Phase.CHECK
        depth = self._depth()
        pose = self.robot.state().pose_ee_in_base
        seated = self._blocked and seated_pose(self.cell, self._T_seated, pose)
        self._checks.append(depth if self._blocked else None)
        self._blocked = False
        self._write(seated)
        if seated:
            self._learn(reward(True, False, 0.0, 0, 1, 0.0), done=True)
            self.feedback_message = (
                f"seated: depth {depth * 1000:.1f} mm after {self._steps} steps, "
                f"{self._presses} presses"
            )
            return Status.SUCCESS
        if self._steps >= self._limit():
            self._learn(reward(False, True, 0.0, 0, 1, 0.0), done=True)
            self.robot.hold()
            return self.fail(
                f"not seated after {self._steps} steps (depth {depth * 1000:.1f} mm, state "
                f"{self._state}, {self._vision_misses} frames without a fit"
                + (f"; camera: {self._camera_problem}" if self._camera_problem else "")
                + ")"
                + self._stuck_note()
            )
        self._phase = Phase.SENSE
        return running(self, f"step {self._steps}: depth {depth * 1000:.1f} mm")
