"""The simulated arm under its impedance controller: physical outcomes with named tolerances."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from skills.apps.runner import TREE_PERIOD
from skills.control import fr3, servo
from skills.robot.interface import MotionStatus, Robot
from skills.robot.mujoco import MujocoRobot
from skills.sim.scene import build_model
from skills.transforms import pose_matrix
from tests.conftest import ideal

HOLD_ATOL = 1e-3  # [m] drift allowed while holding a pose for 2 s
STEP_FINAL_ATOL = 1e-3  # [m] error after a 1 cm step has settled
STEP_OVERSHOOT = 2e-3  # [m] excursion past the goal allowed during a 1 cm step
FORCE_ATOL = 0.5  # [N] estimated vs applied external force (change from the bias)
MOMENT_ATOL = 0.1  # [Nm]
PRESS_FORCE_ATOL = 3.0  # [N] true contact force when the press stops on force
TRAVEL_ATOL = 3e-4  # [m] travel past max_travel when the press stops on travel
CAP_RTOL = 0.3  # a braked motion's peak speed past its cap, as a share of the cap


def run(robot, limit=10.0):
    t0 = robot.state().time
    while robot.motion().status is MotionStatus.RUNNING and robot.state().time - t0 < limit:
        robot.advance(TREE_PERIOD)
    return robot.motion()


def above_slot(robot, cell, height):
    return robot.slot_pose() @ cell.ee_in_slot(height)


@pytest.mark.sim
def test_satisfies_robot_protocol(ram_robot):
    assert isinstance(ram_robot, Robot)


@pytest.mark.sim
def test_holds_pose_under_gravity(ram_robot):
    start = ram_robot.state().pose_ee_in_base[:3, 3].copy()
    ram_robot.advance(2.0)
    drift = np.linalg.norm(ram_robot.state().pose_ee_in_base[:3, 3] - start)
    assert drift < HOLD_ATOL


@pytest.mark.sim
def test_one_cm_step_settles_without_overshoot(ram_robot):
    start = ram_robot.state().pose_ee_in_base.copy()
    goal = start.copy()
    goal[:3, 3] += np.array([0.01, 0.0, 0.0])
    ram_robot.move_to(goal)
    peak = 0.0
    for _ in range(100):
        ram_robot.advance(TREE_PERIOD)
        peak = max(peak, ram_robot.state().pose_ee_in_base[0, 3] - goal[0, 3])
    final = np.linalg.norm(ram_robot.state().pose_ee_in_base[:3, 3] - goal[:3, 3])
    assert ram_robot.motion().reason == "reached"
    assert peak < STEP_OVERSHOOT
    assert final < STEP_FINAL_ATOL


@pytest.mark.sim
def test_a_brisk_slow_move_keeps_the_cells_accelerations_and_arrives_as_the_gentle_one(
    ram_robot,
):
    """A fine insert's free step, 2.3 mm down at 20 mm/s: brisk, its set-point arrives in
    half the time of the gentle move (its accelerations scaled with its speed), and the arm is
    as close to the goal 0.1 s after it."""
    ends = {}
    for brisk in (False, True):
        start = ram_robot.state().pose_ee_in_base.copy()
        goal = start @ pose_matrix((0.0, 0.0, 0.0023))
        ram_robot.move_to(goal, 0.02, brisk=brisk)
        took = ram_robot._loop.command[servo.Slot.DURATION]
        while ram_robot.motion().status.name == "RUNNING":
            ram_robot.advance(0.001)
        ram_robot.advance(0.1)
        ends[brisk] = (took, np.linalg.norm(ram_robot.state().pose_ee_in_base[:3, 3] - goal[:3, 3]))
    (gentle, gentle_off), (brisk, brisk_off) = ends[False], ends[True]
    assert brisk < 0.6 * gentle  # measured: 0.23 s against 0.45 s
    assert brisk_off < STEP_FINAL_ATOL and brisk_off < gentle_off + 0.0002


@pytest.mark.sim
def test_relative_move_is_in_the_ee_frame(ram_robot):
    start = ram_robot.state().pose_ee_in_base.copy()
    ram_robot.move_relative(np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0]))
    run(ram_robot)
    ram_robot.advance(0.5)
    moved = ram_robot.state().pose_ee_in_base[:3, 3] - start[:3, 3]
    assert moved @ start[:3, 2] == pytest.approx(0.01, abs=STEP_FINAL_ATOL)


def peak_speed(robot, seconds):
    """Advance ``seconds``; return the tool point's peak speed [m/s]."""
    peak = 0.0
    for _ in range(round(seconds / 0.002)):
        robot.advance(0.002)
        peak = max(peak, float(np.linalg.norm(robot.state().twist_ee_in_base[:3])))
    return peak


@pytest.mark.sim
@pytest.mark.parametrize("direction", [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.6, -0.8, 0.0)])
def test_a_move_in_contact_is_braked_past_its_speed_through_the_hold_after_it(ram_robot, direction):
    """A set-point 3 mm ahead, as a step's push stored against the board: braked, the tool
    point still gets there, never faster than the cap, also after the move's own time (the
    hold); the next command drops the brake."""
    cap = 0.005
    start = ram_robot.state().pose_ee_in_base.copy()
    goal = start @ pose_matrix(0.003 * np.array(direction))
    ram_robot.move_to(goal, contact_speed=cap)
    assert peak_speed(ram_robot, 1.5) < cap * (1 + CAP_RTOL)
    assert ram_robot.motion().reason == "reached"
    assert np.linalg.norm(ram_robot.state().pose_ee_in_base[:3, 3] - goal[:3, 3]) < STEP_FINAL_ATOL
    ram_robot.move_to(start)
    assert peak_speed(ram_robot, 1.0) > 2 * cap


@pytest.mark.sim
def test_a_spirals_slide_across_its_axis_is_braked_past_its_cap(ram_robot):
    """The brake of a spiral press: only the speed across the press axis past the cap."""
    s = ram_robot._loop
    axis = np.array([0.0, 0.0, 1.0])
    s.ff[:] = 0.0
    s.twist[:3] = (0.02, 0.0, 0.01)  # sliding at 20 mm/s, pressing in at 10
    servo._lateral_brake(s, axis, 0.005)
    assert s.ff[:3] == pytest.approx([-servo.LIMITER_DAMPING * 0.015, 0.0, 0.0])
    s.ff[:] = 0.0
    s.twist[:3] = (0.003, -0.003, 0.01)  # under the cap
    servo._lateral_brake(s, axis, 0.005)
    assert not s.ff.any()


@pytest.mark.sim
def test_estimates_a_known_external_wrench(ram_robot):
    robot = ram_robot
    robot.advance(0.5)
    bias = robot.state().wrench_ee
    part = robot.model.body("part").id
    force_base = np.array([3.0, -2.0, 5.0])
    torque_base = np.array([0.2, 0.1, -0.3])
    robot.data.xfrc_applied[part, :3] = force_base
    robot.data.xfrc_applied[part, 3:] = torque_base
    robot.advance(1.5)
    state = robot.state()
    R, tcp = state.pose_ee_in_base[:3, :3], state.pose_ee_in_base[:3, 3]
    com = robot.data.xipos[part]
    expected = np.concatenate(
        [R.T @ force_base, R.T @ (torque_base + np.cross(com - tcp, force_base))]
    )
    change = state.wrench_ee - bias
    np.testing.assert_allclose(change[:3], expected[:3], atol=FORCE_ATOL)
    np.testing.assert_allclose(change[3:], expected[3:], atol=MOMENT_ATOL)


@pytest.mark.sim
def test_press_stops_at_force_against_the_board(ram_cell, ram_model, rng):
    with MujocoRobot(ram_cell, rng, model=ram_model) as robot:
        # Over the board, away from the slot: the part lands on the board surface.
        pose = robot.slot_pose() @ ram_cell.ee_in_slot(0.002, dy=0.02)
        robot.reset_to_pose(pose)
        robot.advance(0.2)
        robot.press(ram_cell.press.force, 0.02, 3.0)
        pushed = []  # true contact force along the axis, each ms of the press
        while robot.motion().status is MotionStatus.RUNNING and robot.state().time < 5.0:
            robot.advance(0.001)
            pushed.append(-robot.truth().contact_wrench_ee[2])
        result = robot.motion()
    assert result.reason == "force"
    assert np.mean(pushed[-50:]) == pytest.approx(ram_cell.press.force, abs=PRESS_FORCE_ATOL)
    assert result.wrench_ee[2] == pytest.approx(-ram_cell.press.force, abs=PRESS_FORCE_ATOL)


@pytest.mark.sim
def test_press_stops_at_travel_in_free_space(ram_robot, ram_cell):
    press = ram_cell.press
    ram_robot.press(press.force, press.max_travel, press.duration)
    result = run(ram_robot)
    assert result.reason == "travel"
    assert press.max_travel <= result.travel < press.max_travel + TRAVEL_ATOL
    assert ram_robot.truth().max_contact_force == 0.0


@pytest.mark.sim
def test_press_stops_at_timeout(ram_robot):
    ram_robot.press(25.0, 0.5, 0.05)
    assert run(ram_robot).reason == "timeout"


def _landing(cell, model, rng, free_travel):
    """Press from 2 mm over the slot's opening, beside it, down on to the board; return the
    press's result, its seconds, the peak axial speed [m/s] up to 1 mm short of the free
    travel and from 0.5 mm past it, the peak speed across the axis [m/s] and the true peak
    contact force [N]."""
    with MujocoRobot(cell, rng, model=model) as robot:
        robot.reset_to_pose(robot.slot_pose() @ cell.ee_in_slot(0.002, dy=0.02))
        robot.advance(0.2)
        start = robot.state()
        axis, p0 = start.pose_ee_in_base[:3, 2], start.pose_ee_in_base[:3, 3]
        robot.press(cell.press.force, 0.03, 5.0, free_travel=free_travel)
        early = late = across = 0.0
        while robot.motion().status is MotionStatus.RUNNING and robot.state().time < 6.0:
            robot.advance(0.001)
            travel = float(axis @ (robot.state().pose_ee_in_base[:3, 3] - p0))
            v = robot.state().twist_ee_in_base[:3]
            speed = float(axis @ v)
            if robot.truth().max_contact_force == 0.0:
                across = max(across, float(np.linalg.norm(v - speed * axis)))
            if travel < free_travel - 0.001:
                early = max(early, speed)
            elif travel > free_travel + 0.0005:
                late = max(late, speed)
        result = robot.motion()
        seconds = robot.state().time - start.time
        return result, seconds, early, late, across, robot.truth().max_contact_force


@pytest.mark.sim
def test_a_press_runs_its_free_travel_at_a_steps_speed_and_lands_at_its_own(
    ram_cell, ram_model, rng
):
    plain, t_plain, _, late_plain, across_plain, peak_plain = _landing(
        ram_cell, ram_model, rng, 0.0
    )
    assert plain.reason == "force"
    free_travel = plain.travel - 0.002  # to 2 mm short of the board
    free, t_free, early, late, across, peak = _landing(ram_cell, ram_model, rng, free_travel)
    assert free.reason == "force"
    assert free.travel == pytest.approx(plain.travel, abs=TRAVEL_ATOL)  # on the same board
    cap = servo.PRESS_SPEED * (1 + CAP_RTOL)
    assert late_plain < cap
    assert early > 2.5 * servo.PRESS_SPEED  # quicker where nothing is near
    assert late < cap  # and at the press's own speed where it lands
    assert t_free < t_plain - 0.5 * free_travel / servo.PRESS_SPEED
    assert peak < peak_plain * 1.1 + 2.0  # it meets the board no harder
    # slowed down gently, it does not kick the arm sideways (measured: 2.3 mm/s, 1.2 plain;
    # braked at once at the free travel's end, 18 mm/s)
    assert across_plain < servo.PRESS_SPEED and across < servo.PRESS_SPEED


def descend(cell, model, rng, dx=0.0, dy=0.0, tilt_deg=0.0):
    """Ideal arm (no model error, no friction) placed 1 mm over the slot, then moved down slowly."""
    from skills.transforms import pose_matrix

    with MujocoRobot(ideal(cell), rng, model=model) as robot:
        tilt = pose_matrix((0, 0, 0), (tilt_deg, 0, 0))
        robot.reset_to_pose(robot.slot_pose() @ cell.ee_in_slot(0.001, dx, dy) @ tilt)
        robot.advance(0.2)
        robot.move_to(
            robot.slot_pose() @ cell.ee_in_slot(-cell.slot.depth - 0.004, dx, dy) @ tilt, speed=0.02
        )
        robot.advance(1.2)
        return robot.truth()


@pytest.mark.sim
def test_aligned_part_slides_in(ram_cell, ram_model, rng):
    truth = descend(ram_cell, ram_model, rng)
    assert truth.seated(ram_cell)


@pytest.mark.parametrize(
    "dx, dy, tilt_deg",
    [(0.0, 0.0008, 0.0), (0.0, -0.0008, 0.0), (0.0, 0.0, 2.0), (0.001, 0.0, 0.0)],
    ids=["0.8mm-across", "-0.8mm-across", "2deg-tilt", "1mm-along"],
)
@pytest.mark.sim
def test_misaligned_part_jams(ram_cell, ram_model, rng, dx, dy, tilt_deg):
    """Past the lead-in (0.15 mm of clearance, the 0.3 mm chamfer, the edge's rounded corners):
    on the wall top. The part hangs 0.17 mm toward -y of where the hand is sent, so -0.6 mm
    lands at the chamfer's very top, and the rounded corner slides in from there."""
    truth = descend(ram_cell, ram_model, rng, dx, dy, tilt_deg)
    assert truth.inserted_depth < 0.5 * ram_cell.slot.success_depth
    assert np.linalg.norm(truth.contact_wrench_ee[:3]) > 5.0


@pytest.mark.parametrize(
    "cell_name, dx, dy",
    [("ram", 0.0, -0.0003), ("ssd", 0.00023, 0.0), ("ssd", -0.00023, 0.0)],
    ids=["ram-0.3mm-across", "ssd-0.23mm-along", "ssd--0.23mm-along"],
)
@pytest.mark.sim
def test_the_lead_in_guides_a_part_a_little_off(request, rng, cell_name, dx, dy):
    """Past the clearance (RAM, across) or the key's play (SSD, along), within the chamfers.

    The SSD's key has 0.2 mm of play each way and its socket's ends 0.3 mm, without a lead-in:
    at 0.23 mm along, the key's ridge does the guiding, while a part 0.25 mm off can catch an
    end wall's corner with a 0.03 deg tilt of the hand (it does in one of the two poses the
    SSD cell has had). So the lead-in guides an SSD 0.03 mm past the key's play, not more;
    that is all this test claims for it."""
    cell = request.getfixturevalue(f"{cell_name}_cell")
    assert cell.slot.lead_in > 0
    past_play = abs(dy) > cell.slot.clearance / 2  # across: on the chamfer
    past_play |= abs(dx) > (cell.part.notch_width - cell.slot.key_width) / 2  # along: on the key
    assert past_play
    model = build_model(ideal(cell))
    truth = descend(cell, model, rng, dx, dy)
    assert truth.seated(cell)


@pytest.mark.sim
def test_without_the_lead_in_the_key_stops_the_same_part(ssd_cell, rng):
    import dataclasses

    square = dataclasses.replace(ssd_cell, slot=dataclasses.replace(ssd_cell.slot, lead_in=0.0))
    # the part of the test above that the lead-in guides, now held on the key's square top;
    # at +0.23 mm the square key's corner still lets it slip in, so only this sign shows it
    truth = descend(square, build_model(ideal(square)), rng, -0.00023, 0.0)
    assert not truth.seated(square)


@pytest.mark.sim
def test_a_reset_robot_runs_a_trial_as_a_fresh_one(ram_cell, ram_model):
    """No state leaks between trials: what ran before a reset does not change what follows."""

    def trial(robot, seed):
        robot.reseed(np.random.default_rng(seed))
        robot.new_pick(np.random.default_rng(seed))  # a new grasp: nothing of the last one stays
        robot.reset_to_pose(robot.slot_pose() @ ram_cell.ee_in_slot(0.001, dx=0.001))
        assert not robot.wrench_ee().any()  # nothing left of the last trial's estimate
        robot.press(25.0, 0.003, 1.0)
        run(robot)
        robot.advance(0.2)
        return robot.state().q.copy(), robot.wrench_ee()

    with MujocoRobot(ram_cell, np.random.default_rng(0), model=ram_model) as used:
        trial(used, 1)
        q_used, w_used = trial(used, 2)
    with MujocoRobot(ram_cell, np.random.default_rng(0), model=ram_model) as fresh:
        q_fresh, w_fresh = trial(fresh, 2)
    np.testing.assert_array_equal(q_used, q_fresh)
    np.testing.assert_array_equal(w_used, w_fresh)


@pytest.mark.sim
def test_a_new_pick_moves_the_part_in_the_hand_not_the_hand(ram_cell, ram_model):
    """The grasp error is hidden: the tool point and the camera stay put, the part's edge moves."""
    bound = np.asarray(ram_cell.uncertainty.grasp.translation)
    with MujocoRobot(ram_cell, np.random.default_rng(0), model=ram_model) as robot:
        assert not robot.truth().grasp_offset.any()  # a new robot holds the part as taught
        robot.reset_to_pose(robot.slot_pose() @ ram_cell.ee_in_slot(0.002))
        before = robot.truth().lateral_error.copy()
        pose = robot.state().pose_ee_in_base.copy()
        robot.new_pick(np.random.default_rng(3))
        offset = robot.truth().grasp_offset
        assert np.all(np.abs(offset) <= bound) and np.abs(offset[0]) > 0.1 * bound[0]
        np.testing.assert_array_equal(robot.state().pose_ee_in_base, pose)
        # the slot's x and y lie along the EE's x and y at the seated pose (the slot turned 90 deg)
        moved = robot.truth().lateral_error - before
        R = (np.linalg.inv(robot.slot_pose()) @ pose)[:3, :3]  # EE axes in the slot frame
        np.testing.assert_allclose(moved, (R @ offset)[:2], atol=2e-6)
        robot.new_pick(np.random.default_rng(3))
        np.testing.assert_array_equal(robot.truth().grasp_offset, offset)  # seeded


@pytest.mark.parametrize("cell_name", ["ram", "ssd"])
def test_the_lead_in_never_narrows_the_gap_and_leaves_flat_wall_tops(request, cell_name):
    """Every slot box stays out of the gap above the floor; the raised wall tops are flat at c."""
    import itertools

    from skills.sim.scene import slot_geoms
    from skills.transforms import pose_matrix

    cell = request.getfixturevalue(f"{cell_name}_cell")
    gap, c = cell.part.thickness + cell.slot.clearance, cell.slot.lead_in
    tops = []
    for name, half, centre, (roll, pitch) in slot_geoms(cell):
        R = pose_matrix((0, 0, 0), np.degrees((roll, pitch, 0.0)))[:3, :3]
        corners = np.array(
            [centre + R @ (np.array(s) * half) for s in itertools.product((-1, 1), repeat=3)]
        )
        if name.startswith(("slot_wall", "slot_lead")):
            assert np.all(np.abs(corners[:, 1]) >= gap / 2 - 1e-12), name
        if name.endswith("_top") and name.startswith("slot_lead"):
            tops.append(corners[:, 2].max())
        assert corners[:, 2].max() <= c + 1e-12, name
    assert tops == pytest.approx([c, c])


def _with_safety(cell, **changes):
    return dataclasses.replace(cell, safety=dataclasses.replace(cell.safety, **changes))


@pytest.mark.sim
def test_a_press_past_the_force_limit_stops_and_holds_with_the_reason(ram_cell, ram_model, rng):
    cell = _with_safety(ram_cell, max_force=15.0)
    with MujocoRobot(cell, rng, model=ram_model) as robot:
        robot.reset_to_pose(robot.slot_pose() @ cell.ee_in_slot(0.002, dy=0.02))  # over the board
        robot.advance(0.2)
        robot.press(25.0, 0.02, 3.0)
        result = run(robot)
        assert result.status is MotionStatus.FAILED
        assert result.reason.startswith("force limit: the estimated contact force reached 1")
        assert "safety.max_force of 15 N" in result.reason
        held = robot.state().pose_ee_in_base[:3, 3].copy()
        robot.advance(0.5)
        assert np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - held) < HOLD_ATOL
        assert np.linalg.norm(robot.wrench_ee()[:3]) < 15.0  # the push has stopped
        assert robot._loop.K[0] == cell.controller.translational_stiffness  # stiffness kept
        robot.press(25.0, 0.02, 3.0)  # pushing on: stopped again
        assert run(robot).reason.startswith("force limit")
        robot.move_relative(np.array([0, 0, -0.005, 0, 0, 0]))  # backing off is never stopped
        assert run(robot).reason == "reached"


@pytest.mark.sim
def test_a_press_out_of_the_workspace_stops_at_its_edge(ram_cell, ram_model, rng):
    from skills.control.model import ArmModel

    z = ArmModel().pose(np.array(ram_cell.home_q))[2, 3]  # where the arm starts
    low = z - 0.003  # the EE's z points down: a press goes down, through this
    box = dataclasses.replace(ram_cell.safety.workspace, low=(0.25, -0.35, low))
    with MujocoRobot(_with_safety(ram_cell, workspace=box), rng, model=ram_model) as robot:
        robot.advance(0.2)
        robot.press(10.0, 0.01, 3.0)
        result = run(robot)
        assert result.status is MotionStatus.FAILED
        assert result.reason.startswith("workspace limit: the motion took the tool point's z to")
        assert "past safety.workspace.low" in result.reason
        robot.advance(0.5)
        assert robot.state().pose_ee_in_base[2, 3] == pytest.approx(low, abs=5e-4)
        robot.move_relative(np.array([0, 0, -0.005, 0, 0, 0]))  # back off, up: back inside
        assert run(robot).reason == "reached"
        assert robot.state().pose_ee_in_base[2, 3] > low + 0.004


@pytest.mark.sim
def test_a_move_to_a_goal_outside_the_workspace_is_refused(ram_robot, ram_cell):
    start = ram_robot.state().pose_ee_in_base.copy()
    goal = start.copy()
    goal[2, 3] = ram_cell.safety.workspace.high[2] + 0.01
    ram_robot.move_to(goal)
    result = ram_robot.motion()
    assert result.status is MotionStatus.FAILED
    assert result.reason.startswith("goal outside the workspace")
    ram_robot.advance(0.3)
    assert np.linalg.norm(ram_robot.state().pose_ee_in_base[:3, 3] - start[:3, 3]) < HOLD_ATOL


@pytest.mark.sim
def test_a_motion_faster_than_the_speed_limit_stops(ram_cell, ram_model, rng):
    cell = _with_safety(ram_cell, max_speed=0.05)  # (a file would be refused: moves plan 0.15)
    with MujocoRobot(cell, rng, model=ram_model) as robot:
        robot.move_relative(np.array([0.1, 0, 0, 0, 0, 0]), speed=0.1)
        result = run(robot)
        assert result.status is MotionStatus.FAILED
        assert result.reason.startswith("speed limit: the tool point moved at 0.05")
        assert "safety.max_speed of 0.05 m/s" in result.reason


@pytest.mark.sim
def test_a_joint_driven_to_its_margin_stops_inside_its_end_and_only_a_move_back_runs(
    ram_cell, ram_model, rng
):
    end = fr3.JOINT_RANGES[1, 6]  # joint 7's upper end
    bound = end - ram_cell.safety.joint_margin
    # Turning the tool about its own axis turns joint 7 alone, here at the full planned
    # 0.6 rad/s, from 0.785 rad at home to past the end.
    with MujocoRobot(ram_cell, rng, model=ram_model) as robot:
        robot.advance(0.2)
        robot.move_relative(np.array([0, 0, 0, 0, 0, end - robot.state().q[6] + 0.1]))
        highest = 0.0
        while robot.motion().status is MotionStatus.RUNNING:
            robot.advance(0.005)
            highest = max(highest, robot.state().q[6])
        result = robot.motion()
        assert result.status is MotionStatus.FAILED
        assert result.reason.startswith(f"joint limit: joint 7 reached {bound:.3f}")
        assert "within the cell's safety.joint_margin (0.020 rad) of its upper end (3.0159" in (
            result.reason
        )
        robot.advance(0.5)
        highest = max(highest, robot.state().q[6])
        assert bound < highest < end  # it brakes past the margin, never to the end
        q7 = robot.state().q[6]
        robot.move_relative(np.array([0, 0, 0, 0, 0, 0.05]))  # further: stopped at once
        assert run(robot).reason.startswith("joint limit: joint 7")
        assert robot.state().q[6] < q7 + 0.005
        robot.move_relative(np.array([0, 0, 0, 0, 0, -0.5]))  # back, away from it
        assert run(robot).reason == "reached"
        assert robot.state().q[6] < q7 - 0.45


def test_the_joint_margin_is_measured_from_each_joints_own_ends():
    from skills.control.limits import JOINT_LIMIT, breach_reason, joint_excess

    low, high = fr3.JOINT_RANGES  # joints 4 and 6 have lopsided ranges
    q = (low + high) / 2
    q[3] = low[3] + 0.005  # joint 4, 0.015 rad past a 0.02 margin at its lower end
    q[5] = high[5] - 0.03  # joint 6, inside the margin
    out = np.zeros(7)
    joint_excess(fr3.JOINT_RANGES, 0.02, q, out)
    assert out[3] == pytest.approx(0.015) and np.count_nonzero(out) == 1
    said = breach_reason(np.array([JOINT_LIMIT, q[3], low[3] + 0.02, 3]), 1.5)
    assert said == (
        "joint limit: joint 4 reached -3.0371 rad, within the cell's safety.joint_margin "
        "(0.020 rad) of its lower end (-3.0421 rad), at t = 1.500 s; holding there"
    )


@pytest.mark.sim
def test_part_faults_need_a_model_of_their_own(ram_cell, ram_model, rng):
    from skills.sim.faults import with_faults

    cell = with_faults(ram_cell, ["wrong_part=true"])
    with pytest.raises(ValueError, match="built into the model: pass no model"):
        MujocoRobot(cell, rng, model=ram_model, faults=True)


@pytest.mark.sim
def test_a_part_landing_on_the_chamfers_very_top_slides_in_on_its_rounded_corner(
    ram_cell, ram_model, rng
):
    """Sent 0.6 mm toward -y (it hangs 0.17 mm further that way), the part's side lands where
    the chamfer meets the wall top. The rounded corner slides down the chamfer and seats; a
    square corner (EDGE_RADIUS near 0) stuck there, 0.3 mm above the opening."""
    truth = descend(ram_cell, ram_model, rng, 0.0, -0.0006)
    assert truth.seated(ram_cell)


@pytest.mark.sim
def test_the_cards_edge_has_rounded_corners_and_keeps_its_outline(ram_cell, ram_model):
    """Four capsules of EDGE_RADIUS round the inserted edge's corners, either side of the
    notch; the edge still ends where the flat strip between them does, the card keeps its
    thickness, and its mass is the cell's (the part as weighed, notch and all)."""
    import mujoco

    from skills.sim.scene import EDGE_RADIUS

    m = ram_model
    ids = [i for i in range(m.ngeom) if m.body(m.geom_bodyid[i]).name == "part"]
    capsules = [i for i in ids if m.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE]
    boxes = [i for i in ids if m.geom_type[i] == mujoco.mjtGeom.mjGEOM_BOX]
    assert len(capsules) == 4 and len(capsules) + len(boxes) == len(ids)
    assert np.allclose(m.geom_size[capsules, 0], EDGE_RADIUS)
    capsule_bottom = max(m.geom_pos[i][2] + m.geom_size[i][0] for i in capsules)
    box_bottom = max(m.geom_pos[i][2] + m.geom_size[i][2] for i in boxes)
    assert capsule_bottom == pytest.approx(box_bottom, abs=1e-9)
    half_t = ram_cell.part.thickness / 2
    assert max(abs(m.geom_pos[i][1]) + m.geom_size[i][0] for i in capsules) == pytest.approx(half_t)
    assert m.body_mass[m.body("part").id] == pytest.approx(ram_cell.part.mass)


@pytest.mark.sim
@pytest.mark.parametrize("name", ["ram", "ssd", "pcie"])
def test_one_render_pass_gives_the_renderers_two_passes_bit_for_bit(name, request):
    from skills.cell import load_cell
    from skills.robot.mujoco import taught_robot
    from skills.teach_data import load_teach
    from tests.conftest import ROOT

    cell = load_cell(ROOT / "cells" / f"{name}.yaml")
    teach = load_teach(cell)
    with taught_robot(cell, teach.robot_seed) as robot:
        for view in (teach.T_global, teach.T_detailed):  # the board far, and the slot near
            robot.reset_to_pose(view)
            rgb, depth = robot.camera._render()
            rgb_2, depth_2 = _two_passes(robot.camera)
            assert rgb.dtype == rgb_2.dtype and depth.dtype == depth_2.dtype
            assert np.array_equal(rgb, rgb_2) and np.array_equal(depth, depth_2)
            assert (depth > 0).mean() > 0.5


def _two_passes(camera, scene_option=None):
    """The colour and the depth image as ``mujoco.Renderer`` gives them, a pass each."""
    r = camera._renderer
    option = camera._seen if scene_option is None else scene_option
    r.update_scene(camera.data, camera=camera.cam_id, scene_option=option)
    rgb = r.render().copy()
    r.enable_depth_rendering()
    r.update_scene(camera.data, camera=camera.cam_id, scene_option=option)
    depth = r.render().astype(np.float32)
    r.disable_depth_rendering()
    return rgb, depth


@pytest.mark.sim
def test_the_camera_never_sees_the_sites_markers(ram_cell):
    """The part edge's site sits on the card's edge in the detailed view: a grey dot a real
    camera would not see. The camera's frame is the scene with every site transparent."""
    from skills.robot.mujoco import taught_robot
    from skills.teach_data import load_teach

    teach = load_teach(ram_cell)
    with taught_robot(ram_cell, teach.robot_seed) as robot:
        robot.reset_to_pose(teach.T_detailed)
        rgb, _ = robot.camera._render()
        marked, _ = _two_passes(robot.camera, mujoco.MjvOption())  # sites drawn, as by default
        robot.model.site_rgba[:, 3] = 0.0
        unmarked, _ = _two_passes(robot.camera, mujoco.MjvOption())
    assert np.any(marked != unmarked)  # the view has a marker in it
    assert np.array_equal(rgb, unmarked)


@pytest.mark.sim
def test_the_depth_noise_is_the_d435is_on_every_pixel_it_can_decide(ram_cell, ram_model):
    from skills.sim.camera import depth_sigma

    robot = MujocoRobot(ram_cell, np.random.default_rng(3), model=ram_model)
    cam, err = ram_cell.camera, ram_cell.uncertainty.camera
    lo, hi = cam.depth_min, cam.depth_max
    # Rows of one true depth each: far inside the range, on its two ends, and well outside.
    rows = np.array([0.12, 0.3, lo, hi, 0.5 * lo, 2.0 * hi], np.float32)
    depth = np.repeat(rows[:, None], 20000, axis=1)
    noisy = robot.camera._noisy(depth)
    for z, row in zip(rows[:2], noisy[:2]):
        kept = row[row > 0]
        assert abs(len(kept) / row.size - (1 - err.depth_dropout)) < 0.003
        sigma = depth_sigma(np.float32(z), cam.fx, err.depth_baseline, err.depth_subpixel)
        assert np.std(kept - z) == pytest.approx(sigma, rel=0.03)
        assert abs(np.mean(kept - z)) < 4 * sigma / np.sqrt(len(kept))
    for row in noisy[2:4]:  # on an end of the range the noise decides: about half come out
        assert 0.45 < np.mean(row > 0) < 0.55
    assert not np.any(noisy[4:])  # far outside the range: no depth, whatever the noise
    assert np.all((noisy == 0) | ((noisy >= lo) & (noisy <= hi)))
