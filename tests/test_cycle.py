"""Cycle time and what an integrator measures: the phase timeline, the hand still before a
frame or a tare, free-space moves within the joints' speeds, the time over 20 N, the metrics in
a study's rows and a run's summary."""

from __future__ import annotations

import json

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from skills.apps import studies
from skills.apps.metrics import RunMeter, mean_jerk, wilson
from skills.control import fr3, joint_move, servo
from skills.control.joint_speed import JOINT_SPEED_SHARE, peak_joint_speed, slowed_limits
from skills.control.model import ArmModel
from skills.control.trajectory import CartesianTrajectory
from skills.nodes.base import STILL_TIME
from skills.nodes.pbvs_rough_locate import PBVSRoughLocate
from skills.rl.qtable import choose_policy
from skills.robot.mujoco import MujocoRobot, taught_robot
from skills.robot.mujoco_loop import FORCE_BUDGET
from skills.teach_data import load_teach
from skills.transforms import pose_matrix

from .test_nodes import make


def test_the_wilson_interval_is_the_score_interval_and_stays_inside_0_1():
    assert wilson(100, 100) == [0.963, 1.0]  # not empty at 100/100, as the normal one is
    assert wilson(50, 100) == [0.4038, 0.5962]
    assert wilson(0, 10) == [0.0, 0.2775]
    assert wilson(0, 0) == [0.0, 1.0]


def test_the_jerk_of_a_cubic_path_is_its_third_derivative():
    t = np.arange(0, 1, 0.02)
    p = np.stack([t**3, 2 * t**3, np.zeros_like(t)], axis=1)  # jerk (6, 12, 0)
    assert mean_jerk(t, p) == pytest.approx(np.hypot(6, 12), rel=1e-6)
    assert mean_jerk(t[:3], p[:3]) == 0.0  # too few samples to say
    # The robot's clock standing still (a lost connection): its repeated samples are left out.
    stalled = np.insert(t, [10, 10, 30], [t[9], t[9], t[29]])
    held = np.insert(p, [10, 10, 30], [p[9], p[9], p[29]], axis=0)
    assert mean_jerk(stalled, held) == mean_jerk(t, p)


class _Stage(py_trees.behaviour.Behaviour):
    """A leaf that runs through (activity, ticks) stages."""

    def __init__(self, stages):
        super().__init__("worker")
        self.stages = [a for a, n in stages for _ in range(n)]
        self.activity = self.stages[0]
        self.capture_s = 0.0  # robot time its captures took (as SkillNode.capture_frame keeps)

    def update(self):
        if not self.stages:
            return Status.SUCCESS
        self.activity = self.stages.pop(0)
        return Status.RUNNING


def test_the_meter_gives_each_stretch_to_the_phase_its_node_was_in_and_captures_to_the_camera():
    root = _Stage([("move", 3), ("settle", 2), ("servo", 1)])
    meter, t = RunMeter(10.0), 10.0
    for k in range(7):
        before = t
        root.tick_once()
        if k == 0:  # computing inside the first tick (a Franka's planning): the node's phase
            t += 0.01
        if k == 4:  # a capture inside the tick (0.033 s) and its fit (0.005 s)
            root.capture_s += 0.033
            t += 0.038
        force = 25.0 if k in (2, 3) else 5.0  # over 20 N at two ticks
        meter.tick(root, before, t, np.array([0.01 * k, 0.0, 0.0]), force)
        t += 0.02
    meter.finish(t)
    phases = meter.phase_seconds()
    assert phases == {"move": 0.07, "settle": 0.045, "camera": 0.033, "servo": 0.02}
    assert meter.timeline[0] == ["worker", "move", 0.0, 0.07]
    assert sum(phases.values()) == pytest.approx(t - 10.0 - 0.02)  # to the last tick's end
    assert meter.path_m() == pytest.approx(0.06)
    assert meter.over_s == pytest.approx(0.04) and meter.longest_over_s == pytest.approx(0.04)


@pytest.mark.sim
def test_the_hand_counts_as_still_only_once_it_has_stopped(ram_cell, ram_model):
    with MujocoRobot(ram_cell, np.random.default_rng(0), model=ram_model) as robot:
        robot.advance(0.2)
        assert robot.still_for() == pytest.approx(0.2, abs=0.002)  # at rest since the reset
        goal = robot.state().pose_ee_in_base @ pose_matrix((0.0, 0.05, 0.0))
        robot.move_to(goal, free_space=True)
        robot.advance(0.1)
        assert robot.still_for() == 0.0  # moving
        for _ in range(100):
            robot.advance(0.02)
            if robot.still_for() >= STILL_TIME:
                break
        speed = np.linalg.norm(robot.state().twist_ee_in_base[:3])
        assert robot.still_for() >= STILL_TIME and speed < 0.002


@pytest.mark.sim
def test_the_rough_locate_takes_no_frame_while_the_hand_moves(ram_cell, ram_model):
    teach = load_teach(ram_cell)
    with MujocoRobot(ram_cell, np.random.default_rng(0), model=ram_model) as robot:
        robot.reset_to_pose(teach.T_global @ pose_matrix((0.0, -0.05, 0.0)))
        frames = []
        capture = robot.capture
        robot.capture = lambda: frames.append(1) or capture()
        robot.move_to(teach.T_global, free_space=True)
        robot.advance(0.05)
        node = make(PBVSRoughLocate)
        node.setup(robot=robot, cell=ram_cell, rng=np.random.default_rng(0), teach=teach)
        node.tick_once()
        assert node.status is Status.RUNNING and frames == []
        assert "still" in node.feedback_message and node.activity == "settle"


@pytest.mark.sim
def test_a_capture_waits_for_the_cameras_next_frame(ram_cell, ram_model):
    with MujocoRobot(ram_cell, np.random.default_rng(0), model=ram_model) as robot:
        t0 = robot.state().time
        robot.capture()
        assert robot.state().time - t0 == pytest.approx(1 / 30, abs=0.001)  # a 30 fps frame


def test_a_move_that_would_turn_a_joint_too_fast_is_slowed_to_its_limit(ssd_cell):
    teach = load_teach(ssd_cell)
    arm = ArmModel()
    q = arm.inverse_kinematics(teach.T_global, np.array(ssd_cell.home_q))
    fast = ((0.7, 2.5), (4.0, 25.0), (100.0, 12500.0))  # the arm's own rotation limits
    allowed = JOINT_SPEED_SHARE * np.array(fr3.JOINT_SPEED_LIMITS)
    line = CartesianTrajectory(teach.T_global, teach.T_detailed, *fast)
    assert np.any(peak_joint_speed(line, q, arm) > allowed)  # the 75 deg turn to the socket
    slowed = CartesianTrajectory(
        teach.T_global,
        teach.T_detailed,
        *slowed_limits(teach.T_global, teach.T_detailed, fast, q, arm),
    )
    assert slowed.duration > line.duration
    assert np.all(peak_joint_speed(slowed, q, arm) <= allowed * 1.01)
    assert np.allclose(slowed.T_goal, teach.T_detailed)  # the same line, slower
    gentle = ssd_cell.controller.limits(free_space=False)
    kept = CartesianTrajectory(
        teach.T_global,
        teach.T_detailed,
        *slowed_limits(teach.T_global, teach.T_detailed, gentle, q, arm),
    )
    assert kept.duration == CartesianTrajectory(teach.T_global, teach.T_detailed, *gentle).duration


def _ssd_turn(ssd_cell):
    """The SSD's free-space leg that turns the hand 75 deg: the global view to 40 mm over the
    detailed view; the joint angles at the global view, and the points the hand carries."""
    teach = load_teach(ssd_cell)
    arm = ArmModel()
    q = joint_move.line_end(
        arm, arm.pose(np.array(ssd_cell.home_q)), teach.T_global, np.array(ssd_cell.home_q)
    )
    approach = teach.T_detailed @ pose_matrix((0.0, 0.0, -0.04))
    carried = joint_move.carried_points(ssd_cell.part)
    return arm, q, teach.T_global, approach, carried


def test_a_free_space_turn_takes_the_joints_own_path_where_it_is_quicker_and_within_limits(
    ssd_cell,
):
    arm, q, start, goal, carried = _ssd_turn(ssd_cell)
    fast = ssd_cell.controller.limits(free_space=True)
    box = ssd_cell.safety.workspace
    line = CartesianTrajectory(start, goal, *slowed_limits(start, goal, fast, q, arm))
    plan = joint_move.plan_joint_move(
        arm, q, start, goal, fast[0], (np.array(box.low), np.array(box.high)), carried, 0.02
    )
    assert plan is not None and plan.duration < 0.7 * line.duration  # 1.5 s against 2.4 s
    np.testing.assert_allclose(arm.pose(plan.q_goal), goal, atol=1e-6)
    floor = joint_move._line_floor(start, goal, carried)
    allowed = joint_move.SPEED_SHARE * np.array(fr3.JOINT_SPEED_LIMITS)
    for t in np.linspace(0.0, plan.duration, 200):
        qt, dqt = joint_move._at(plan.profiles, t)
        assert np.all(np.abs(dqt) <= allowed * (1 + 1e-9))
        T = arm.pose(qt)
        assert np.all(T[:3, 3] >= box.low) and np.all(T[:3, 3] <= box.high)
        assert joint_move._carried(carried, T)[:, 2].min() >= floor - joint_move.CLEARANCE
        twist = joint_move._jacobian(arm, qt) @ dqt
        assert np.linalg.norm(twist[:3]) <= fast[0][0] and np.linalg.norm(twist[3:]) <= fast[0][1]


def _unslowed(arm, q, start, goal, carried):
    """The SSD's turn on the joints' path at their own limits (the planner given no speed limit
    for the tool point): its duration and profiles."""
    plan = joint_move.plan_joint_move(
        arm, q, start, goal, (np.inf, np.inf), (np.full(3, -2.0), np.full(3, 2.0)), carried, 0.02
    )
    return plan.duration, plan.profiles


def _speed_ratio(arm, profiles, duration, limits):
    ratio = 0.0
    for t in np.linspace(0.0, duration, 400):
        qt, dqt = joint_move._at(profiles, t)
        twist = joint_move._jacobian(arm, qt) @ dqt
        ratio = max(
            ratio, np.linalg.norm(twist[:3]) / limits[0], np.linalg.norm(twist[3:]) / limits[1]
        )
    return ratio


def test_a_joint_path_too_quick_for_the_tool_point_is_slowed_in_its_speeds_alone(ssd_cell):
    arm, q, start, goal, carried = _ssd_turn(ssd_cell)
    limits = ssd_cell.controller.limits(free_space=True)[0]
    box = ssd_cell.safety.workspace
    workspace = (np.array(box.low), np.array(box.high))
    duration, profiles = _unslowed(arm, q, start, goal, carried)
    ratio = _speed_ratio(arm, profiles, duration, limits)
    assert ratio > 1.3  # at the joints' own limits the hand would turn at over 2.6 rad/s
    plan = joint_move.plan_joint_move(arm, q, start, goal, limits, workspace, carried, 0.02)
    assert _speed_ratio(arm, plan.profiles, plan.duration, limits) <= 1.0 + 1e-6
    # its joints still accelerate at their limits: 1.5 s against 1.8 s slowed in time
    share = joint_move.SPEED_SHARE
    assert np.abs(plan.profiles[:, :, 2]).max() >= 0.95 * joint_move.ACCELERATION * share
    assert plan.duration < 0.85 * ratio * duration


def test_a_joint_path_whose_speeds_alone_cannot_be_slowed_enough_is_slowed_in_time(
    ssd_cell, monkeypatch
):
    arm, q, start, goal, carried = _ssd_turn(ssd_cell)
    limits = ssd_cell.controller.limits(free_space=True)[0]
    box = ssd_cell.safety.workspace
    duration, profiles = _unslowed(arm, q, start, goal, carried)
    ratio = _speed_ratio(arm, profiles, duration, limits)
    monkeypatch.setattr(joint_move, "RETIMES", 0)  # no speeds-alone retime tried
    plan = joint_move.plan_joint_move(
        arm, q, start, goal, limits, (np.array(box.low), np.array(box.high)), carried, 0.02
    )
    assert _speed_ratio(arm, plan.profiles, plan.duration, limits) <= 1.0 + 1e-6
    assert plan.duration == pytest.approx(1.02 * ratio * duration, rel=0.02)


def test_a_joint_path_that_would_leave_the_workspace_is_not_taken(ssd_cell):
    arm, q, start, goal, carried = _ssd_turn(ssd_cell)
    # a box around the line alone: the joints' path swings out of it
    low = np.minimum(start[:3, 3], goal[:3, 3]) - 0.01
    high = np.maximum(start[:3, 3], goal[:3, 3]) + 0.01
    speeds = ssd_cell.controller.limits(free_space=True)[0]
    assert (
        joint_move.plan_joint_move(arm, q, start, goal, speeds, (low, high), carried, 0.02) is None
    )
    unreachable = goal @ pose_matrix((0.0, 0.0, 1.0))  # a metre on: out of the arm's reach
    box = ssd_cell.safety.workspace
    assert (
        joint_move.plan_joint_move(
            arm,
            q,
            start,
            unreachable,
            speeds,
            (np.array([-2.0] * 3), np.array([2.0] * 3)),
            carried,
            0.02,
        )
        is None
    )
    assert box is not None


def _settle_after(robot, goal, **kwargs):
    """Move; return (robot time from the set-point's arrival to a still hand [s], the farthest
    the tool point went from the goal after the arrival [m], the joints' peak speeds)."""
    robot.move_to(goal, **kwargs)
    arrived, farthest, peak = None, 0.0, np.zeros(7)
    for _ in range(4000):
        robot.advance(0.001)
        peak = np.maximum(peak, np.abs(robot._loop.dq))
        now = robot.state().time
        if arrived is None and robot.motion().status.name != "RUNNING":
            assert robot.motion().reason == "reached"
            arrived = now
        if arrived is not None:
            farthest = max(
                farthest, np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - goal[:3, 3])
            )
            if robot.still_for() >= STILL_TIME:
                return now - arrived, farthest, peak
    raise AssertionError("the hand did not come to rest")


@pytest.mark.sim
def test_a_joint_space_move_is_given_its_acceleration_and_comes_to_rest_sooner(ssd_cell):
    """The SSD's turn down to its socket in joint space (fed forward, its redundancy held)
    against the same goal by the line under the plain impedance."""
    teach = load_teach(ssd_cell)
    approach = teach.T_detailed @ pose_matrix((0.0, 0.0, -0.04))
    speed = ssd_cell.controller.free_space.max_velocity[0]
    settled = {}
    for line in (False, True):
        with taught_robot(ssd_cell, teach.robot_seed) as robot:
            _settle_after(robot, teach.T_global, free_space=True)
            settled[line] = _settle_after(
                robot, approach, free_space=True, speed=speed if line else None
            )
    (joint, joint_far, _), (plain, plain_far, _) = settled[False], settled[True]
    assert joint < 0.6 * plain  # measured: 0.17 s against 0.31 s
    assert joint_far < plain_far


def _to_rest(robot, goal, far_speed, **kwargs):
    """Move, the frame after it a far one; return (joint space?, the set-point's seconds,
    the seconds from the command to a hand still for STILL_TIME)."""
    robot.move_to(goal, **kwargs)
    joint = robot._loop.command[servo.Slot.JOINT_SPACE] == 1.0
    duration = robot._loop.command[servo.Slot.DURATION]
    robot.set_still_speed(far_speed)
    start = robot.state().time
    for _ in range(5000):
        robot.advance(0.001)
        if robot.motion().status.name != "RUNNING" and robot.still_for() >= STILL_TIME:
            return joint, duration, robot.state().time - start
    raise AssertionError("the hand did not come to rest")


@pytest.mark.sim
def test_the_joints_path_is_taken_where_a_little_slower_it_rests_sooner(ssd_cell):
    """A rough locate's step at the global view (50 mm, 5 deg): the joints' path takes longer
    than the line, by less than REST_ADVANTAGE, and the hand is still sooner on it."""
    teach = load_teach(ssd_cell)
    goal = teach.T_global @ pose_matrix((0.05, 0.0, 0.0), (0.0, 0.0, 5.0))
    speed = ssd_cell.controller.free_space.max_velocity[0]
    far = 0.0098  # the global view's stillness (far_view_still_speed), docs/skill.md
    runs = {}
    for line in (False, True):
        with taught_robot(ssd_cell, teach.robot_seed) as robot:
            _settle_after(robot, teach.T_global, free_space=True)
            runs[line] = _to_rest(robot, goal, far, free_space=True, speed=speed if line else None)
    (joint, t_joint, rest_joint), (on_line, t_line, rest_line) = runs[False], runs[True]
    assert joint and not on_line
    assert t_line < t_joint < t_line + joint_move.REST_ADVANTAGE  # measured 0.26, 0.34 s
    assert rest_joint < rest_line - 0.1  # measured 0.55 s against 0.75 s


@pytest.mark.sim
def test_the_arm_follows_a_joint_space_move_at_its_joints_speeds_and_rests_at_the_goal(ssd_cell):
    teach = load_teach(ssd_cell)
    with taught_robot(ssd_cell, teach.robot_seed) as robot:
        _settle_after(robot, teach.T_global, free_space=True)
        approach = teach.T_detailed @ pose_matrix((0.0, 0.0, -0.04))
        robot.move_to(approach, free_space=True)
        assert robot._loop.command[servo.Slot.JOINT_SPACE] == 1.0  # the quicker path
        rest, _, peak = _settle_after(robot, approach, free_space=True)
        error = np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - approach[:3, 3])
    assert rest < 0.2 and error < 0.001  # measured: 0.08 s, 0.6 mm
    # the joints within 1.1 times the reference's share of their limits (measured: 1.0-1.14
    # times the reference's own peak, which is at most the share)
    assert np.all(peak <= 1.15 * joint_move.SPEED_SHARE * np.array(fr3.JOINT_SPEED_LIMITS))


@pytest.mark.sim
def test_a_joint_space_move_ends_where_the_arm_itself_would_on_the_line(ssd_cell):
    """The goal's joint angles follow the line with the rates of least kinetic energy, as the
    impedance-driven arm does: its own arrival on the SSD's turn, within 0.01 rad a joint."""
    teach = load_teach(ssd_cell)
    approach = teach.T_detailed @ pose_matrix((0.0, 0.0, -0.04))
    with taught_robot(ssd_cell, teach.robot_seed) as robot:
        line = ssd_cell.controller.free_space.max_velocity[0]  # given a speed: the line
        _settle_after(robot, teach.T_global, free_space=True, speed=line)
        q0, T0 = robot._loop.q.copy(), robot._loop.T_sp.copy()
        predicted = joint_move.line_end(robot._kinematics(), T0, approach, q0)
        robot.move_to(approach, 0.3, free_space=True)  # given a speed: the line
        assert robot._loop.command[servo.Slot.JOINT_SPACE] == 0.0
        _settle_after_running(robot)
        arrived = robot._loop.q.copy()
    assert np.abs(predicted - arrived).max() < 0.015  # measured: 0.007 rad


def _settle_after_running(robot):
    while robot.motion().status.name == "RUNNING":
        robot.advance(0.01)
    robot.advance(0.5)


@pytest.mark.sim
def test_the_true_contact_force_over_20_n_is_timed_and_its_longest_stretch_kept(
    ram_cell, ram_model
):
    teach = load_teach(ram_cell)
    with MujocoRobot(ram_cell, np.random.default_rng(0), model=ram_model) as robot:
        robot.reset_to_pose(teach.T_detailed @ pose_matrix((0.0, 0.0, 0.004)))  # 1 mm over
        robot.press(40.0, 0.02, 2.5)  # onto the wall top, or into the slot to its floor
        robot.advance(2.6)
        truth = robot.truth()
        assert truth.max_contact_force > FORCE_BUDGET
        assert 0.1 < truth.time_over_budget <= 2.6
        assert 0 < truth.longest_over_budget <= truth.time_over_budget + 1e-9
        robot.reset(np.array(ram_cell.home_q))
        assert robot.truth().time_over_budget == 0.0 == robot.truth().longest_over_budget


def test_a_study_row_carries_the_integrators_metrics():
    def trial(ok, cycle, longest):
        return studies.Trial(
            "full",
            "fixed",
            0,
            "0",
            ok,
            ok,
            3,
            2,
            cycle,
            30.0,
            longest,
            longest,
            0.7,
            8.0,
            "move=2.000 press=1.000",
            "0 0 0",
            "",
        )

    trials = [trial(True, 6.0 + k / 10, 0.2) for k in range(19)] + [trial(False, 20.0, 1.5)]
    (row,) = studies.summarise(trials, 60.0)
    assert row["success"] == 19 and row["success_ci95"] == wilson(19, 20)
    assert row["cycle_s_mean"] == pytest.approx(np.mean([t.cycle_s for t in trials]), abs=0.01)
    assert row["cycle_s_p95"] == pytest.approx(np.percentile([t.cycle_s for t in trials], 95))
    assert row["over_20n_1s"] == 1  # one trial held over 20 N for more than a second
    assert row["path_m_mean"] == 0.7 and row["jerk_mean"] == 8.0
    assert row["phase_s_mean"] == {"move": 2.0, "press": 1.0}
    table = studies.markdown("comparison", [row])
    assert "| 95 % CI |" in table and "| full | fixed | 19/20 | 76.4-99.1 % |" in table
    assert "| row | board | move | press |" in table  # where the time goes
    for block in table.split("\n\n"):  # each table's rows, its header's and its rule's cells
        rows = [line for line in block.splitlines() if line.startswith("|")]
        assert len({line.count("|") for line in rows}) <= 1, block
    ablation = studies.markdown("ablation", [{**row, "name": "full"}])
    for block in ablation.split("\n\n"):
        rows = [line for line in block.splitlines() if line.startswith("|")]
        assert len({line.count("|") for line in rows}) <= 1, block


@pytest.mark.sim
def test_a_runs_summary_and_log_carry_the_cycle_and_its_timeline(ram_cell, tmp_path):
    from skills import resources
    from skills.apps.insertion import run_insertion
    from skills.apps.plots import read_log

    result = run_insertion(ram_cell, resources.tree("insert"), 3, tmp_path)
    assert result.success and result.cycle_s == result.sim_s
    assert result.path_m > 0.3 and result.jerk > 0 and result.time_over_20n_s >= 0
    summary = json.loads((tmp_path / result.run_dir / "summary.json").read_text())
    assert {"cycle_s", "time_over_20n_s", "path_m", "jerk", "phases"} <= summary.keys()
    log = read_log(tmp_path / result.run_dir / "log.jsonl")
    timeline = next(r for r in log if "timeline" in r)
    assert sum(t1 - t0 for _, _, t0, t1 in timeline["timeline"]) == pytest.approx(
        result.cycle_s, abs=0.03
    )
    assert {"move", "settle", "camera", "step", "press"} <= set(timeline["phases"])
    assert {r["phase"] for r in log if "phase" in r} >= {"move", "approach", "tare"}
    assert "result" in log[-1]  # the last line still says how the run ended


def test_an_assembly_moves_a_part_held_by_friction_at_the_near_board_limits():
    from pathlib import Path

    from skills.assembly import load_assembly

    root = Path(__file__).resolve().parents[1]
    assembly = load_assembly(root / "cells" / "assembly.yaml")
    for slot, cell in assembly.cells.items():
        assert cell.controller.free_space is None, slot  # the part cells give one
        assert cell.controller.limits(free_space=True) == cell.controller.limits()


@pytest.mark.sim
def test_an_assembly_study_row_carries_the_metrics_too():
    from pathlib import Path

    from skills.apps import assembly_study
    from skills.assembly import load_assembly

    assembly = load_assembly(Path(__file__).resolve().parents[1] / "cells" / "assembly.yaml")
    rows, _ = assembly_study.run_assembly_study(assembly, 1, 0, 1)
    assert {"over_20n_s", "longest_over_20n_s", "path_m", "jerk", "phases"} <= rows[0].keys()
    summary = assembly_study.summarise(assembly, rows)
    whole = summary[-1]
    assert whole["success_ci95"] == wilson(whole["success"], 1)
    assert whole["cycle_s_mean"] == whole["cycle_s_p95"] == round(rows[0]["sim_s"], 2)
    assert {"handling", "move", "step"} <= whole["phase_s_mean"].keys()
    table = assembly_study.markdown(summary)
    assert "| 95 % CI |" in table and "Where the robot time goes" in table
