"""The Franka backend against franky-sim, started as its own process on a free loopback address.

franky-sim simulates an FR3 with nothing around it and no force sensing (its wrench estimate is
always zero), so these tests cover motion, timing and faults; the force limit and the press on
contact are covered on the MuJoCo backend, which runs the same compiled loop.
"""

from __future__ import annotations

import time

import numpy as np
import py_trees
import pytest

from skills.control import fr3
from skills.robot.interface import MotionStatus, Robot
from skills.transforms import pose_matrix

pytest.importorskip("pylibfranka")
pytestmark = pytest.mark.franky

HOLD_ATOL = 5e-4  # [m] drift over 1 s of holding
MOVE_ATOL = 2e-3  # [m] a 2 cm move's end (franky-sim's joint friction leaves < 1 mm)
BACKENDS_ATOL = 5e-3  # [m] the two backends' tool points after the same motion phases


@pytest.fixture
def franky():
    """franky-sim on a free loopback address, always stopped (by its PID) afterwards."""
    from skills.robot.franky_sim import FrankySim

    with FrankySim() as server:
        yield server


def _wait(robot, limit: float = 15.0):
    t = robot.state().time
    while robot.motion().status is MotionStatus.RUNNING and robot.state().time - t < limit:
        robot.advance(0.02)
    return robot.motion()


def test_holds_moves_and_presses_on_travel(franky, ram_cell):
    from skills.robot.franka import FrankaRobot

    with FrankaRobot(ram_cell, franky.host) as robot:
        assert isinstance(robot, Robot)
        p0 = robot.state().pose_ee_in_base[:3, 3].copy()
        robot.advance(1.0)
        assert np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - p0) < HOLD_ATOL
        robot.move_relative(np.array([0.02, 0, 0, 0, 0, 0]))
        assert _wait(robot).reason == "reached"
        robot.advance(0.5)
        moved = robot.state().pose_ee_in_base[:3, 3] - p0
        assert moved[0] == pytest.approx(0.02, abs=MOVE_ATOL)
        assert np.linalg.norm(moved[1:]) < MOVE_ATOL
        robot.press(10.0, 0.006, 3.0)  # free space: nothing to push on
        plain = _wait(robot)
        assert plain.reason == "travel"
        assert plain.travel >= 0.006
        # the first 4 mm known to be free (the caller says so) at up to a step's speed
        robot.press(10.0, 0.006, 3.0, free_travel=0.004)
        free = _wait(robot)
        assert free.reason == "travel"
        assert free.travel >= 0.006
        assert free.duration < 0.7 * plain.duration  # measured: 1.17 s against 2.15 s
        # a slow move that touches nothing keeps the cell's accelerations (a free step)
        took = {}
        for brisk in (False, True):
            goal = robot.state().pose_ee_in_base @ pose_matrix((0.0, 0.0, -0.0023))  # back up
            robot.move_to(goal, 0.02, brisk=brisk)
            result = _wait(robot)
            assert result.reason == "reached"
            took[brisk] = result.duration
        assert took[True] < 0.6 * took[False]  # planned: 0.23 s against 0.45 s
        assert not robot.fault
        timing = robot.timing()
        assert timing["window"] == timing["ticks"] > 1500  # every tick of the session timed
        assert timing["late"] < 0.05 * timing["ticks"]  # the loop keeps up with the server
        assert timing["client_us_median"] < 1000  # a tick's work fits in its millisecond


def test_a_free_space_turn_runs_in_joint_space_on_the_franka_too(franky, ssd_cell):
    """The SSD's 75 deg turn from its global view down to its tilted socket takes the quicker
    joints' path here too, its set-points and feed-forward from the arm's own model
    (libfranka's Jacobian and mass matrix): it arrives, at rest, where it was sent."""
    from skills.control import servo
    from skills.robot.franka import FrankaRobot
    from skills.teach_data import load_teach
    from skills.transforms import pose_matrix

    teach = load_teach(ssd_cell)
    approach = teach.T_detailed @ pose_matrix((0.0, 0.0, -0.04))
    with FrankaRobot(ssd_cell, franky.host) as robot:
        robot.move_to(teach.T_global, free_space=True)
        assert _wait(robot).reason == "reached"
        robot.move_to(approach, free_space=True)
        assert robot._loop.command[servo.Slot.JOINT_SPACE] == 1.0
        assert _wait(robot).reason == "reached"
        robot.advance(0.3)
        T = robot.state().pose_ee_in_base
        assert np.linalg.norm(T[:3, 3] - approach[:3, 3]) < MOVE_ATOL
        assert robot.still_for() > 0.0
        assert not robot.fault


def test_a_press_out_of_the_workspace_stops_and_holds(franky, ram_cell):
    import dataclasses

    from skills.robot.franka import FrankaRobot

    # franky-sim's arm starts with the tool point 0.52 m up, pointing down
    box = dataclasses.replace(ram_cell.safety.workspace, low=(0.25, -0.35, 0.515))
    cell = dataclasses.replace(ram_cell, safety=dataclasses.replace(ram_cell.safety, workspace=box))
    with FrankaRobot(cell, franky.host) as robot:
        robot.advance(0.2)
        assert robot.state().pose_ee_in_base[2, 3] > 0.515
        robot.press(10.0, 0.02, 5.0)
        result = _wait(robot)
        assert result.status is MotionStatus.FAILED
        assert result.reason.startswith("workspace limit: the motion took the tool point's z")
        robot.advance(0.5)
        assert robot.state().pose_ee_in_base[2, 3] == pytest.approx(0.515, abs=1e-3)
        assert not robot.fault  # a limit stops the motion, not the session
        goal = robot.state().pose_ee_in_base.copy()
        goal[2, 3] = 0.5
        robot.move_to(goal)  # a goal outside it is refused
        assert robot.motion().reason.startswith("goal outside the workspace")
        robot.move_relative(np.array([0, 0, -0.01, 0, 0, 0]))  # backing off up is not
        assert _wait(robot).reason == "reached"
        robot.advance(0.3)
        assert robot.state().pose_ee_in_base[2, 3] > 0.523


def test_a_joint_driven_to_its_margin_stops_and_holds(franky, ram_cell):
    from skills.robot.franka import FrankaRobot

    with FrankaRobot(ram_cell, franky.host) as robot:
        robot.advance(0.2)
        end = fr3.JOINT_RANGES[1, 6]
        turn = end - robot.state().q[6] + 0.1  # the tool about its own axis: joint 7 past it
        robot.move_relative(np.array([0, 0, 0, 0, 0, turn]), speed=0.1)
        result = _wait(robot)
        assert result.status is MotionStatus.FAILED
        assert result.reason.startswith("joint limit: joint 7 reached 2.99")
        assert robot.state().q[6] < end
        held = robot.state().q[6]
        robot.advance(0.5)
        assert abs(robot.state().q[6] - held) < 0.01
        assert not robot.fault


def test_a_stalled_loop_is_a_fault_with_its_reason_and_recover_restarts(franky, ram_cell):
    from skills.robot.franka import FrankaRobot

    with FrankaRobot(ram_cell, franky.host, stall_after=0.05) as robot:
        robot.advance(0.2)
        robot.move_relative(np.array([0.0, 0.0, 0.01, 0, 0, 0]))
        robot.inject_stall(0.2)
        robot.advance(0.5)
        assert robot.fault.startswith("control loop stalled: ")
        assert robot.motion().status is MotionStatus.FAILED
        assert "stalled" in robot.motion().reason
        robot.move_relative(np.array([0.01, 0, 0, 0, 0, 0]))  # later commands fail at once
        assert robot.motion().status is MotionStatus.FAILED
        robot.recover()
        assert not robot.fault
        p0 = robot.state().pose_ee_in_base[:3, 3].copy()
        robot.move_relative(np.array([0.01, 0, 0, 0, 0, 0]))
        assert _wait(robot).reason == "reached"
        robot.advance(0.3)
        assert robot.state().pose_ee_in_base[0, 3] - p0[0] == pytest.approx(0.01, abs=MOVE_ATOL)


def test_the_server_killed_mid_motion_ends_in_a_failure(franky, ram_cell):
    from skills.robot.franka import FrankaRobot

    with FrankaRobot(ram_cell, franky.host) as robot:
        robot.advance(0.2)
        robot.move_relative(np.array([0.03, 0, 0, 0, 0, 0]), speed=0.02)
        robot.advance(0.2)
        franky.kill()
        start = time.perf_counter()
        robot.advance(5.0)  # returns once the loop has failed
        assert time.perf_counter() - start < 4.0
        assert robot.fault == "NetworkException: libfranka: UDP receive: Timeout"
        assert robot.motion().status is MotionStatus.FAILED
        assert robot.motion().reason == robot.fault
        robot.move_relative(np.array([0.01, 0, 0, 0, 0, 0]))
        assert robot.motion().status is MotionStatus.FAILED


def _motion_phases(robot, cell, teach):
    from skills.apps.runner import run_tree
    from skills.trees import load_tree, motion_phases

    py_trees.blackboard.Blackboard.clear()
    root = motion_phases(load_tree("trees/insert.yaml"))
    setup = {"cell": cell, "rng": np.random.default_rng(0), "teach": teach}
    result = run_tree(root, robot, setup)
    return result, robot.state().pose_ee_in_base.copy()


@pytest.mark.sim
def test_the_insertion_trees_motion_phases_run_the_same_on_both_backends(
    franky, ram_cell, ram_model
):
    from skills.robot.franka import FrankaRobot
    from skills.robot.mujoco import MujocoRobot
    from skills.teach_data import load_teach

    teach = load_teach(ram_cell)
    with MujocoRobot(ram_cell, np.random.default_rng(0), model=ram_model) as sim:
        in_sim, T_sim = _motion_phases(sim, ram_cell, teach)
    with FrankaRobot(ram_cell, franky.host) as arm:
        on_arm, T_arm = _motion_phases(arm, ram_cell, teach)
        assert not arm.fault
    assert in_sim.status == "SUCCESS", in_sim.message
    assert on_arm.status == "SUCCESS", on_arm.message
    # the detailed view (the taught transform from the global view), then backed off 8 mm
    expected = teach.T_detailed[:3, 3] - 0.008 * teach.T_detailed[:3, 2]
    for T in (T_sim, T_arm):
        assert np.linalg.norm(T[:3, 3] - expected) < BACKENDS_ATOL
    assert np.linalg.norm(T_sim[:3, 3] - T_arm[:3, 3]) < BACKENDS_ATOL


def test_no_robot_at_the_address_is_one_clear_error(ram_cell):
    from skills.errors import RobotError
    from skills.robot.franka import FrankaRobot
    from skills.robot.franky_sim import free_address

    start = time.perf_counter()
    with pytest.raises(RobotError, match=r"cannot connect to the Franka at 127\.0\.0\.\d+"):
        FrankaRobot(ram_cell, free_address())
    assert time.perf_counter() - start < 30.0


@pytest.mark.sim
def test_teach_and_pbvs_run_through_the_franka_backend_and_its_camera(franky, ram_cell, tmp_path):
    from skills.apps.runner import run_tree
    from skills.apps.teach import teach_on_franka
    from skills.robot.franka import FrankaRobot
    from skills.robot.scene_camera import SceneCamera
    from skills.teach_data import load_teach
    from skills.trees import load_tree

    teach_on_franka(ram_cell, franky.host, "scene", tmp_path / "teach", force=False)
    teach = load_teach(ram_cell, tmp_path / "teach")
    assert teach.robot == f"franka {franky.host}, camera scene"
    py_trees.blackboard.Blackboard.clear()
    tree = load_tree("trees/insert.yaml")
    root = py_trees.composites.Sequence("vision phases", memory=True)
    for child in list(tree.children[:3]):  # global view, rough locate, detailed view
        tree.remove_child(child)
        root.add_child(child)
    with FrankaRobot(ram_cell, franky.host, camera=SceneCamera(ram_cell)) as robot:
        setup = {"cell": ram_cell, "teach": teach, "rng": np.random.default_rng(0)}
        result = run_tree(root, robot, setup)
        final = robot.state().pose_ee_in_base[:3, 3]
    assert result.status == "SUCCESS", result.message
    assert root.children[1].feedback_message.startswith("at the taught view")
    assert np.linalg.norm(final - teach.T_detailed[:3, 3]) < BACKENDS_ATOL


def test_a_lost_robot_fails_the_running_node_with_the_reason(franky, ram_cell):
    import threading

    from skills.apps.runner import run_tree
    from skills.robot.franka import FrankaRobot
    from skills.teach_data import load_teach
    from skills.trees import load_tree, motion_phases

    py_trees.blackboard.Blackboard.clear()
    root = motion_phases(load_tree("trees/insert.yaml"))
    setup = {"cell": ram_cell, "rng": np.random.default_rng(0), "teach": load_teach(ram_cell)}
    with FrankaRobot(ram_cell, franky.host) as robot:
        threading.Timer(1.0, franky.kill).start()  # during the move to the global view
        start = time.perf_counter()
        result = run_tree(root, robot, setup)
    assert time.perf_counter() - start < 10.0
    assert result.status == "FAILURE"
    assert "go to the global view" in result.message
    assert "UDP receive: Timeout" in result.message


def test_a_dead_control_process_is_a_fault_not_a_hang(franky, ram_cell):
    import os
    import signal

    from skills.robot.franka import FrankaRobot

    with FrankaRobot(ram_cell, franky.host) as robot:
        robot.advance(0.2)
        robot.move_relative(np.array([0.02, 0, 0, 0, 0, 0]), speed=0.02)
        os.kill(robot._process.pid, signal.SIGKILL)
        start = time.perf_counter()
        robot.advance(1.0)
        robot.state()  # the lock the dead process may have held does not block
        assert time.perf_counter() - start < 3.0
        assert robot.fault == "the control process ended (exit code -9)"
        assert robot.motion().status is MotionStatus.FAILED
        assert robot.motion().reason == robot.fault


def test_the_end_effector_must_be_the_franka_hands_tool_point():
    from skills.robot.franka_loop import end_effector_problem

    hand = np.eye(4)
    c = np.cos(-np.pi / 4)
    hand[:2, :2] = [[c, c], [-c, c]]  # -45 deg about z
    hand[2, 3] = 0.1034
    assert end_effector_problem(hand) == ""
    flange = np.eye(4)  # no end effector set in Desk
    assert end_effector_problem(flange).startswith("its end effector is 103.4 mm and 45.0 deg off")
    assert "set the Franka Hand as end effector in Desk" in end_effector_problem(flange)


def test_the_hand_counts_as_still_again_after_a_recover(franky, ram_cell):
    """A new torque session starts its clock at 0: stillness is judged afresh, not from when
    the hand was still in the session before."""
    from skills.nodes.base import STILL_TIME
    from skills.robot.franka import FrankaRobot

    with FrankaRobot(ram_cell, franky.host, stall_after=0.05) as robot:
        robot.advance(1.0)
        assert robot.still_for() >= STILL_TIME  # at rest, holding
        goal = robot.state().pose_ee_in_base.copy()
        goal[2, 3] += 0.02
        robot.move_to(goal, free_space=True)  # a free-space move, its joints checked
        robot.advance(0.1)
        assert robot.still_for() == 0.0  # moving
        assert _wait(robot).reason == "reached"
        robot.advance(0.5)
        robot.inject_stall(0.2)
        robot.advance(0.5)
        assert robot.fault.startswith("control loop stalled: ")
        robot.recover()
        robot.advance(0.3)
        assert robot.still_for() >= STILL_TIME
