"""A running node halted by its parent (a reactive control, a Timeout) leaves the arm holding
where it is, never pushing: each motion node halted mid-motion, on MuJoCo and on franky-sim.

The halt comes as BT.CPP users meet it: a ReactiveSequence whose condition, ticked again
before the running node at every tick, fails; py_trees then stops the node (``terminate`` with
INVALID), and the node holds the arm (:meth:`SkillNode.terminate`): the set-point is put at the
measured pose and every feed-forward force (a press's push, a brake) is dropped.
"""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from skills.apps.runner import TREE_PERIOD
from skills.nodes import (
    DirectInsert,
    InvestigativePress,
    MoveToPose,
    MoveViaRecordedTransform,
    PBVSRoughLocate,
    ResidualRLFineInsert,
    Retreat,
    SpiralSearch,
)
from skills.rl.qtable import hand_made_table
from skills.robot.interface import MotionStatus
from skills.teach_data import load_teach
from skills.transforms import pose_matrix
from skills.trees.controls import BUILTINS
from tests.test_nodes import make, moved_board, robot_for

# [N] the controller's own push after a halt: none at the halt (the set-point is the measured
# pose, the feed-forward dropped), then the spring's pull back to where it was stopped. An arm
# halted at speed overshoots and comes back; joint friction stalls it short (measured: 0.75 mm
# at 1 s, 2.3 N at 3000 N/m). A press pushes 25 N.
PUSH_HELD = 3.0  # [N] at most 1 mm of lag at 3000 N/m
# [N] the same at once on the Franka backend, whose loop runs on in real time between the hold
# and the read: a few ms at up to 0.7 m/s (0.7 m/s x 4 ms x 3000 N/m = 8.4 N)
REAL_TIME_LAG = 10.0
# Settled, the push is the spring's pull back to where the arm stopped, K times its offset: up
# to 10 % over it (on the real-time loop the two are read a tick apart) and 0.5 N besides.
SPRING_SLACK = 1.1
SPRING_FLOOR = 0.5  # [N]
SETTLE = 1.0  # [s] robot time after the halt before the arm is checked again
CONTACT_AFTER = 5.0  # [N] true contact force after the halt (a 25 N press's fifth; measured 0.9)
STILL = 0.005  # [m/s] the tool point's speed after SETTLE
BACK_TO_HALT = 0.003  # [m] where it stands after SETTLE, from where it was stopped


class Gate(py_trees.behaviour.Behaviour):
    """A condition that holds until ``when()`` first comes true, then fails for good."""

    def __init__(self, when):
        super().__init__("gate")
        self.when, self.shut = when, False

    def update(self) -> Status:
        self.shut = self.shut or self.when()
        return Status.FAILURE if self.shut else Status.SUCCESS


def halt_when(node, robot, setup: dict, when, limit: float = 30.0) -> np.ndarray:
    """Run ``node`` under a ReactiveSequence halting it once ``when()``; return the tool point
    where it was halted."""
    root = BUILTINS["ReactiveSequence"].build("halting", [Gate(when), node])
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(robot=robot, **setup)
    start = robot.state().time
    while robot.state().time - start < limit:
        was = node.status
        tree.tick()
        if root.status is Status.FAILURE:
            assert was is Status.RUNNING, "the node had ended before the halt"
            assert node.status is Status.INVALID  # halted by its parent
            return robot.state().pose_ee_in_base[:3, 3].copy()
        assert root.status is Status.RUNNING, node.feedback_message
        robot.advance(TREE_PERIOD)
    raise AssertionError(f"never halted: {node.feedback_message}")


def check_held(robot, at: np.ndarray, truth: bool = True, at_once: float = PUSH_HELD) -> None:
    """The arm is not pushing right after the halt, and holds where it was stopped."""
    assert robot.motion().status is not MotionStatus.RUNNING
    assert robot.commanded_push() < at_once
    robot.advance(SETTLE)
    state = robot.state()
    assert np.linalg.norm(state.twist_ee_in_base[:3]) < STILL
    off = float(np.linalg.norm(state.pose_ee_in_base[:3, 3] - at))
    assert off < BACK_TO_HALT
    # nothing but the spring's pull back to where it stopped: no push of its own
    stiffness = robot.cell.controller.translational_stiffness
    assert robot.commanded_push() <= stiffness * off * SPRING_SLACK + SPRING_FLOOR
    if truth:
        assert np.linalg.norm(robot.truth().contact_wrench_ee[:3]) < CONTACT_AFTER


def _force(robot) -> float:
    return float(np.linalg.norm(robot.state().wrench_ee[:3]))


def _after(robot, seconds: float):
    t0 = robot.state().time
    return lambda: robot.state().time - t0 > seconds


def _moving(robot, speed: float = 0.01):
    return lambda: float(np.linalg.norm(robot.state().twist_ee_in_base[:3])) > speed


@pytest.fixture(scope="module")
def teach(ram_cell):
    return load_teach(ram_cell)


@pytest.mark.sim
def test_a_halted_move_to_pose_holds_where_it_was(ram_cell, ram_model, teach):
    with robot_for(ram_cell, teach, 1, model=ram_model) as robot:
        node = make(MoveToPose, pose="global_view")
        at = halt_when(node, robot, {"cell": ram_cell, "teach": teach}, _after(robot, 0.3))
        check_held(robot, at)


@pytest.mark.sim
def test_a_halted_move_via_the_recorded_transform_holds(ram_cell, ram_model, teach):
    with robot_for(ram_cell, teach, 2, model=ram_model) as robot:
        robot.reset_to_pose(teach.T_global)
        node = make(MoveViaRecordedTransform)
        at = halt_when(node, robot, {"cell": ram_cell, "teach": teach}, _after(robot, 0.4))
        check_held(robot, at)


@pytest.mark.sim
def test_a_halted_rough_locate_holds_mid_step(ram_cell, ram_model, teach):
    board = moved_board(ram_cell, 0.02, -0.01, 5.0)
    with robot_for(ram_cell, teach, 3, board=board, model=ram_model) as robot:
        robot.reset_to_pose(teach.T_global)  # the board moved: the servo must step
        node = make(PBVSRoughLocate, correction="{board_correction}")
        setup = {"cell": ram_cell, "teach": teach, "rng": np.random.default_rng(3)}
        at = halt_when(node, robot, setup, _moving(robot, 0.02))
        check_held(robot, at)


@pytest.mark.sim
def test_a_halted_retreat_holds(ram_cell, ram_model, teach):
    with robot_for(ram_cell, teach, 4, model=ram_model) as robot:
        robot.reset_to_pose(teach.T_detailed)
        node = make(Retreat, distance=0.02)
        at = halt_when(node, robot, {"cell": ram_cell}, _after(robot, 0.2))
        check_held(robot, at)


@pytest.mark.sim
def test_a_halted_press_releases_its_push(ram_cell, ram_model, teach):
    with robot_for(ram_cell, teach, 5, model=ram_model) as robot:
        # beside the slot, 1 mm over the board: the press pushes on the board
        robot.reset_to_pose(robot.slot_pose() @ ram_cell.ee_in_slot(-0.007, dy=0.02))
        node = make(InvestigativePress, duration=5.0)
        at = halt_when(node, robot, {"cell": ram_cell}, lambda: _force(robot) > 15.0)
        assert np.linalg.norm(robot.truth().contact_wrench_ee[:3]) > 10.0  # it was pushing
        check_held(robot, at)


@pytest.mark.sim
def test_a_halted_fine_insert_releases_its_push(ram_cell, ram_model, teach):
    with robot_for(ram_cell, teach, 6, model=ram_model) as robot:
        robot.reset_to_pose(teach.T_detailed @ pose_matrix((0.002, -0.002, 0.0)))
        node = make(ResidualRLFineInsert, inserted="{inserted}", depth="{depth}")
        setup = {
            "cell": ram_cell,
            "teach": teach,
            "rng": np.random.default_rng(6),
            "policy": hand_made_table(ram_cell),
        }
        at = halt_when(node, robot, setup, lambda: _force(robot) > 15.0)
        check_held(robot, at)


@pytest.mark.sim
def test_a_halted_direct_insert_releases_its_push(ram_cell, ram_model, teach):
    with robot_for(ram_cell, teach, 7, model=ram_model) as robot:
        start = robot.slot_pose() @ ram_cell.ee_in_slot(0.002, dy=0.002)  # on the slot's wall
        robot.reset_to_pose(start)
        node = make(DirectInsert, inserted="{inserted}", depth="{depth}")
        at = halt_when(
            node, robot, {"cell": ram_cell, "teach": teach}, lambda: _force(robot) > 15.0
        )
        check_held(robot, at)


@pytest.mark.sim
def test_a_halted_spiral_search_releases_its_push(ram_cell, ram_model, teach):
    with robot_for(ram_cell, teach, 8, model=ram_model) as robot:
        robot.reset_to_pose(robot.slot_pose() @ ram_cell.ee_in_slot(0.002, dx=0.003, dy=0.003))
        node = make(SpiralSearch, inserted="{inserted}", depth="{depth}")
        pushed = {"t": None}

        def spiralling() -> bool:  # a second after the push began, sliding along the board
            if pushed["t"] is None and _force(robot) > 5.0:
                pushed["t"] = robot.state().time
            late = pushed["t"] is not None and robot.state().time - pushed["t"] > 1.0
            return late and _force(robot) > 5.0

        at = halt_when(node, robot, {"cell": ram_cell, "teach": teach}, spiralling)
        assert np.linalg.norm(robot.truth().contact_wrench_ee[:3]) > 5.0  # it was pushing
        check_held(robot, at)


@pytest.mark.franky
def test_halted_on_the_franka_backend_the_arm_holds_and_does_not_push(ram_cell, teach):
    pytest.importorskip("pylibfranka")
    from skills.robot.franka import FrankaRobot
    from skills.robot.franky_sim import FrankySim

    with FrankySim() as server, FrankaRobot(ram_cell, server.host) as robot:
        node = make(MoveToPose, pose="global_view")
        at = halt_when(node, robot, {"cell": ram_cell, "teach": teach}, _after(robot, 0.3))
        check_held(robot, at, truth=False, at_once=REAL_TIME_LAG)
        py_trees.blackboard.Blackboard.clear()
        node = make(InvestigativePress, duration=5.0, max_travel=0.02)  # free space: it travels
        at = halt_when(node, robot, {"cell": ram_cell}, _after(robot, 0.5))
        check_held(robot, at, truth=False)
