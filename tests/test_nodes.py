"""Each node of the skill alone on the simulated cell, with a physical outcome."""

from __future__ import annotations

import dataclasses

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from py_trees.ports import CONST_PREFIX

from skills.apps.runner import TREE_PERIOD, tick_until_done
from skills.apps.trial import draw_board_pose
from skills.nodes import (
    DirectInsert,
    InvestigativePress,
    IsInserted,
    MoveToPose,
    MoveViaRecordedTransform,
    PBVSRoughLocate,
    ResidualRLFineInsert,
    Retreat,
    SpiralSearch,
    TeachCapture,
)
from skills.nodes.pbvs_rough_locate import TOLERANCE
from skills.nodes.poses import taught_pose
from skills.rl.actions import NAMES
from skills.rl.encoding import index
from skills.rl.qtable import Learner, as_policy, hand_made_table, new_table
from skills.robot.interface import MotionStatus
from skills.robot.mujoco import MujocoRobot, taught_robot
from skills.teach_data import load_teach
from skills.transforms import inverse, pose_matrix, rotvec
from skills.vision.frames import RGBDFrame

POSE_ATOL = 0.002  # [m] a move's end against its goal (the arm's friction leaves ~0.3-1 mm)
# [m] rough locate: EE against where the taught view is on the moved board: the servo's stop
# and the global view's largest error (1.34 mm, docs/vision.md)
PBVS_ATOL = TOLERANCE + 0.0015
PBVS_ANGLE_ATOL = 0.5  # [deg]
TRANSFORM_ATOL = 0.002  # [m] recorded-transform move against the detailed view on the board
RETREAT_ATOL = 0.001  # [m]
FINE_TRIALS = 8  # seeded fine-insert trials from 2-3 mm off
FINE_MIN_SEATED = 4  # seated within 10 steps with the hand-made table (measured: 5 of 8)
FIG5_CLEAR = 3.0  # a 25 N press reads |My| over this many thresholds, with the side's sign
FIG5_AMBIGUOUS = 1.25  # a 5 N press reads |My| within this many (noise decides the state)


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


@pytest.fixture(scope="module")
def ram_teach(ram_cell):
    return load_teach(ram_cell)


def make(cls, **ports):
    """Build a node with ports set: '{key}' wires a blackboard key, anything else a constant."""
    node = cls(name=cls.__name__)
    remap = {}
    for port, value in ports.items():
        if isinstance(value, str) and value.startswith("{"):
            remap[port] = "/" + value.strip("{}")
        else:
            remap[port] = "/" + CONST_PREFIX + str(value).replace(".", "__DOT__")
    node.setup_ports(port_remappings=remap)
    return node


def run(node, robot, limit=60.0, **setup):
    """Tick ``node`` every TREE_PERIOD of robot time until it ends; return its status."""
    return tick_until_done(node, robot, setup, limit, TREE_PERIOD)[0]


def robot_for(cell, teach, seed, board=None, model=None):
    return taught_robot(
        cell, teach.robot_seed, np.random.default_rng(seed), model=model, board_pose=board
    )


@pytest.mark.sim
def test_move_to_pose_reaches_the_taught_global_view(ram_cell, ram_model, ram_teach):
    with robot_for(ram_cell, ram_teach, 1, model=ram_model) as robot:
        node = make(MoveToPose, pose="global_view")
        assert run(node, robot, teach=ram_teach, cell=ram_cell) is Status.SUCCESS
        error = robot.state().pose_ee_in_base[:3, 3] - ram_teach.T_global[:3, 3]
    assert np.linalg.norm(error) < POSE_ATOL


@pytest.mark.sim
def test_the_views_of_the_board_from_afar_let_the_hand_count_as_still_sooner(
    ram_cell, ram_model, ram_teach
):
    """A frame of the board 0.4 m away blurs by 0.4 px at about 10 mm/s, the detailed view's
    at 2 mm/s: the move to the global view and the rough locate's steps say so to the arm."""
    from skills.control.servo import STILL_SPEED, Slot
    from skills.nodes.base import still_speed_for

    fx = ram_cell.camera.fx
    far = still_speed_for(ram_teach.global_frame, fx, ram_teach.tool_mask)
    near = still_speed_for(ram_teach.detailed_frame, fx, ram_teach.tool_mask)
    assert 0.008 < far < 0.012 and STILL_SPEED <= near < 0.003  # measured: 9.8, 2.2 mm/s
    blank = dataclasses.replace(ram_teach.global_frame, depth=np.zeros((4, 4), np.float32))
    assert still_speed_for(blank, fx) == STILL_SPEED  # no depth: the near views' limit
    with robot_for(ram_cell, ram_teach, 1, model=ram_model) as robot:
        node = make(MoveToPose, pose="global_view")
        node.setup(robot=robot, cell=ram_cell, teach=ram_teach)
        node.initialise()
        assert robot._loop.command[Slot.STILL_LIMIT] == pytest.approx(far)
        robot.move_to(robot.state().pose_ee_in_base)  # the next command: the near limit again
        assert robot._loop.command[Slot.STILL_LIMIT] == 0.0


def test_move_to_pose_refuses_an_unknown_pose():
    with pytest.raises(ValueError, match="nowhere"):
        make(MoveToPose, pose="nowhere")


def moved_board(cell, dx, dy, yaw_deg):
    return (
        pose_matrix((dx, dy, 0))
        @ cell.board.pose.matrix()
        @ pose_matrix((0, 0, 0), (0, 0, yaw_deg))
    )


def taught_view_on(board, cell, teach):
    """Where the taught global EE pose is for a board moved to ``board``."""
    return board @ inverse(cell.board.pose.matrix()) @ teach.T_global


@pytest.mark.sim
@pytest.mark.parametrize("dx, dy, yaw", [(0.03, 0.0, 10.0), (-0.02, 0.02, -10.0)])
def test_pbvs_converges_to_the_taught_view(ram_cell, ram_model, ram_teach, dx, dy, yaw):
    board = moved_board(ram_cell, dx, dy, yaw)
    with robot_for(ram_cell, ram_teach, 2, board=board, model=ram_model) as robot:
        robot.reset_to_pose(ram_teach.T_global)
        node = make(PBVSRoughLocate, correction="{correction}")
        setup = {"cell": ram_cell, "rng": np.random.default_rng(0), "teach": ram_teach}
        assert run(node, robot, **setup) is Status.SUCCESS, node.feedback_message
        error = inverse(taught_view_on(board, ram_cell, ram_teach)) @ robot.state().pose_ee_in_base
        correction = py_trees.blackboard.Blackboard.get("/correction")
    assert np.linalg.norm(error[:3, 3]) < PBVS_ATOL
    assert np.degrees(np.linalg.norm(rotvec(error[:3, :3]))) < PBVS_ANGLE_ATOL
    # The correction maps the taught board onto the real one.
    expected = board @ inverse(ram_cell.board.pose.matrix())
    assert np.linalg.norm(correction[:3, 3] - expected[:3, 3]) < 2 * PBVS_ATOL + 0.003


@pytest.mark.sim
@pytest.mark.parametrize("dx, dy, yaw", [(0.03, 0.0, 10.0), (-0.04, 0.03, -12.0)])
def test_the_rough_locate_stops_where_a_further_step_would_not_better_its_correction(
    ram_cell, ram_model, ram_teach, dx, dy, yaw
):
    """Stopped within 3 mm (the default) or servoed on to 0.3 mm, the correction puts the
    slot's seat as well: the global view's estimate is as good within a few mm of it."""
    board = moved_board(ram_cell, dx, dy, yaw)
    expected = board @ inverse(ram_cell.board.pose.matrix()) @ ram_teach.T_seated
    steps, errors = {}, {}
    for tolerance in (None, 0.0003):
        with robot_for(ram_cell, ram_teach, 2, board=board, model=ram_model) as robot:
            robot.reset_to_pose(ram_teach.T_global)
            ports = {} if tolerance is None else {"tolerance": tolerance}
            node = make(PBVSRoughLocate, correction="{correction}", **ports)
            setup = {"cell": ram_cell, "rng": np.random.default_rng(0), "teach": ram_teach}
            assert run(node, robot, **setup) is Status.SUCCESS, node.feedback_message
            seat = py_trees.blackboard.Blackboard.get("/correction") @ ram_teach.T_seated
        steps[tolerance] = node._steps
        errors[tolerance] = float(np.linalg.norm(seat[:3, 3] - expected[:3, 3]))
    assert steps[None] < steps[0.0003]
    assert errors[None] < 0.0015  # the global view's largest error: 1.34 mm (docs/vision.md)
    assert errors[None] < errors[0.0003] + 0.0005


@pytest.mark.sim
def test_pbvs_fails_with_a_reason_when_the_board_is_out_of_view(ram_cell, ram_model, ram_teach):
    board = moved_board(ram_cell, 0.0, 0.6, 0.0)  # far outside the camera's view
    with robot_for(ram_cell, ram_teach, 3, board=board, model=ram_model) as robot:
        robot.reset_to_pose(ram_teach.T_global)
        node = make(PBVSRoughLocate, correction="{correction}")
        setup = {"cell": ram_cell, "rng": np.random.default_rng(0), "teach": ram_teach}
        assert run(node, robot, **setup) is Status.FAILURE
    assert "global view not matched" in node.feedback_message
    assert "inliers" in node.feedback_message


@pytest.mark.sim
def test_move_via_recorded_transform_lands_over_the_slot(ram_cell, ram_model, ram_teach):
    board = moved_board(ram_cell, 0.02, -0.01, 5.0)
    with robot_for(ram_cell, ram_teach, 4, board=board, model=ram_model) as robot:
        robot.reset_to_pose(taught_view_on(board, ram_cell, ram_teach))
        node = make(MoveViaRecordedTransform)
        assert run(node, robot, cell=ram_cell, teach=ram_teach) is Status.SUCCESS
        goal = board @ inverse(ram_cell.board.pose.matrix()) @ ram_teach.T_detailed
        error = robot.state().pose_ee_in_base[:3, 3] - goal[:3, 3]
        depth = robot.truth().inserted_depth
    assert np.linalg.norm(error) < TRANSFORM_ATOL
    assert depth < 0  # the part is still above the opening


@pytest.mark.sim
def test_press_stops_on_force_on_the_board(ram_cell, ram_robot):
    # Beside the slot, 1 mm over the board (the opening is 8 mm above it).
    ram_robot.reset_to_pose(ram_robot.slot_pose() @ ram_cell.ee_in_slot(-0.007, dy=0.02))
    node = make(InvestigativePress, wrench="{w}", reason="{why}", travel="{travel}")
    assert run(node, ram_robot, cell=ram_cell) is Status.SUCCESS
    bb = py_trees.blackboard.Blackboard
    assert bb.get("/why") == "force"
    assert bb.get("/w")[2] == pytest.approx(-ram_cell.press.force, abs=2.0)


@pytest.mark.sim
def test_press_stops_on_travel_in_free_space(ram_cell, ram_robot):
    node = make(InvestigativePress, max_travel=0.002, reason="{why}", travel="{travel}")
    assert run(node, ram_robot, cell=ram_cell) is Status.SUCCESS
    bb = py_trees.blackboard.Blackboard
    assert bb.get("/why") == "travel"
    assert 0.002 <= bb.get("/travel") < 0.0025


def without_friction(cell):
    """The cell with the arm's joint friction off (model error and sensor noise stay)."""
    u = cell.uncertainty
    model = dataclasses.replace(u.model, joint_friction_scale=0.0)
    return dataclasses.replace(cell, uncertainty=dataclasses.replace(u, model=model))


def press_moment(cell, teach, dx, force):
    """My [Nm] read by a press of ``force`` with the part ``dx`` along the slot, 0.5 mm up."""
    with robot_for(cell, teach, 5) as robot:
        robot.reset_to_pose(robot.slot_pose() @ cell.ee_in_slot(0.0005, dx=dx))
        robot.advance(0.3)
        node = make(InvestigativePress, force=force, wrench="{w}", reason="{why}")
        assert run(node, robot, cell=cell) is Status.SUCCESS
        assert py_trees.blackboard.Blackboard.get("/why") == "force"
        return py_trees.blackboard.Blackboard.get("/w")[4]


@pytest.mark.sim
def test_investigative_press_makes_the_moment_readable(ram_cell, ram_teach):
    """The paper's Fig. 5: pressed onto one end of the slot, the part's moment My tells the
    side only when pressed hard: at 5 N it is within noise of the 0.4 Nm threshold, at 25 N
    it is several times over it, with the sign of the side.

    Joint friction is off so that the arm sets the part down exactly over the slot across its
    width (with friction it may rest on a wall top instead, which has no end moment).
    """
    cell = without_friction(ram_cell)
    threshold = cell.contact.moment_threshold
    for side in (1, -1):
        gentle = side * press_moment(cell, ram_teach, side * 0.0025, 5.0)
        firm = side * press_moment(cell, ram_teach, side * 0.0025, 25.0)
        assert firm > FIG5_CLEAR * threshold
        assert gentle < FIG5_AMBIGUOUS * threshold


def fine_insert(cell, model, teach, seed, policy, max_steps):
    rng = np.random.default_rng(seed)
    offset = rng.uniform(0.002, 0.003, 2) * rng.choice([-1, 1], 2)
    with robot_for(cell, teach, seed, model=model) as robot:
        start = teach.T_detailed @ pose_matrix((offset[0], offset[1], 0.0))
        robot.reset_to_pose(start)
        node = make(
            ResidualRLFineInsert,
            max_steps=max_steps,
            inserted="{inserted}",
            depth="{depth}",
            steps="{steps}",
            presses="{presses}",
        )
        setup = {"cell": cell, "rng": rng, "teach": teach, "policy": policy}
        status = run(node, robot, limit=120.0, **setup)
        return status, robot.truth().inserted_depth, node


@pytest.mark.sim
def test_fine_insert_seats_from_a_few_mm_off(ram_cell, ram_model, ram_teach):
    """From 2-3 mm off in x and y (the paper's ablation start), within its 10 steps.

    With the hand-made table (the demo policy); a trained table does better (docs/results.md).
    """
    seated = 0
    for seed in range(20, 20 + FINE_TRIALS):
        py_trees.blackboard.Blackboard.clear()
        table = hand_made_table(ram_cell)
        status, depth, node = fine_insert(ram_cell, ram_model, ram_teach, seed, table, 10)
        # The robot's verdict agrees with the simulator's depth.
        assert (status is Status.SUCCESS) == (depth >= ram_cell.slot.success_depth)
        seated += status is Status.SUCCESS
    assert seated >= FINE_MIN_SEATED


@pytest.mark.sim
def test_fine_insert_step_limit_ends_a_bad_policy(ram_cell, ram_model, ram_teach):
    q = np.zeros((3**6, 6))
    q[:, 5] = 1.0  # always back out (-z)
    status, depth, node = fine_insert(
        ram_cell, ram_model, ram_teach, 13, new_table(ram_cell, "test", q), 3
    )
    assert status is Status.FAILURE
    assert "not seated after 3 steps" in node.feedback_message
    assert depth < ram_cell.slot.success_depth
    assert len(node._stall) == 3  # the stall rule's bookkeeping of this run ...
    node.initialise()
    assert node._stall == [] and node._tried == set()  # ... is not carried into the next


@pytest.mark.sim
def test_retreat_backs_off_along_the_insertion_axis(ram_cell, ram_robot):
    start = ram_robot.state().pose_ee_in_base.copy()
    node = make(Retreat, distance=0.01)
    assert run(node, ram_robot, cell=ram_cell) is Status.SUCCESS
    moved = inverse(start) @ ram_robot.state().pose_ee_in_base
    assert moved[2, 3] == pytest.approx(-0.01, abs=RETREAT_ATOL)
    assert np.linalg.norm(moved[:2, 3]) < RETREAT_ATOL


@pytest.mark.sim
@pytest.mark.parametrize("inserted, expected", [(True, Status.SUCCESS), (False, Status.FAILURE)])
def test_is_inserted_reads_the_fine_insert_verdict(ram_cell, ram_robot, inserted, expected):
    bb = py_trees.blackboard.Blackboard
    bb.set("/inserted", inserted)
    bb.set("/depth", 0.0055 if inserted else 0.0002)
    node = make(IsInserted, inserted="{inserted}", depth="{depth}")
    assert run(node, ram_robot, cell=ram_cell) is expected
    if not inserted:
        assert "not seated (depth 0.2 mm" in node.feedback_message


@pytest.mark.sim
@pytest.mark.parametrize(
    ("ports", "said"),
    [
        ({"inserted": "{inserted}"}, "no node wrote 'inserted'"),
        ({}, "its 'inserted' port is not wired"),
    ],
    ids=["key-never-written", "port-left-out"],
)
def test_is_inserted_without_a_verdict_says_so_not_not_seated(ram_cell, ram_robot, ports, said):
    node = make(IsInserted, **ports)
    assert run(node, ram_robot, cell=ram_cell) is Status.FAILURE
    assert said in node.feedback_message and "not seated" not in node.feedback_message
    assert "--check" in node.feedback_message


@pytest.mark.sim
def test_teach_capture_records_the_frame_and_pose(ram_cell, ram_robot):
    ram_robot.reset_to_pose(taught_pose("global_view", ram_cell, None))
    node = make(TeachCapture, view="global", frame="{frame}")
    assert run(node, ram_robot, cell=ram_cell) is Status.SUCCESS
    frame = py_trees.blackboard.Blackboard.get("/frame")
    assert isinstance(frame, RGBDFrame)
    assert (frame.depth > 0).mean() > 0.3
    np.testing.assert_allclose(frame.pose_ee_in_base, ram_robot.state().pose_ee_in_base, atol=1e-3)


@pytest.mark.sim
def test_teach_capture_refuses_a_blank_frame(ram_cell, ram_robot, monkeypatch):
    real = ram_robot.capture

    def black():
        f = real()
        return (
            f._replace(rgb=np.zeros_like(f.rgb))
            if hasattr(f, "_replace")
            else RGBDFrame(
                np.zeros_like(f.rgb), f.depth, f.K, f.T_cam_ee, f.pose_ee_in_base, f.time
            )
        )

    monkeypatch.setattr(ram_robot, "capture", black)
    node = make(TeachCapture, view="global", frame="{frame}")
    assert run(node, ram_robot, cell=ram_cell) is Status.FAILURE
    assert node.feedback_message.startswith("global: the frame is black (mean level 0)")


def test_board_draw_stays_within_the_cell_ranges(ram_cell):
    rng = np.random.default_rng(0)
    for _ in range(50):
        _, (dx, dy, yaw) = draw_board_pose(ram_cell, rng)
        r = ram_cell.board.randomisation
        assert abs(dx) <= r.xy and abs(dy) <= r.xy and abs(yaw) <= r.yaw_deg


@pytest.mark.sim
def test_direct_insert_seats_an_aligned_part(ram_cell, ram_model, ram_teach):
    cell = without_friction(ram_cell)  # an exactly aligned start
    with robot_for(cell, ram_teach, 6) as robot:
        robot.reset_to_pose(robot.slot_pose() @ cell.ee_in_slot(cell.taught.approach_height))
        node = make(DirectInsert, inserted="{inserted}", depth="{depth}")
        assert run(node, robot, cell=cell, teach=ram_teach) is Status.SUCCESS, node.feedback_message
        assert robot.truth().seated(cell)


@pytest.mark.sim
def test_direct_insert_fails_when_off_the_slot(ram_cell, ram_model, ram_teach):
    with robot_for(ram_cell, ram_teach, 6, model=ram_model) as robot:
        start = robot.slot_pose() @ ram_cell.ee_in_slot(ram_cell.taught.approach_height, dy=0.002)
        robot.reset_to_pose(start)
        node = make(DirectInsert, inserted="{inserted}", depth="{depth}")
        assert run(node, robot, cell=ram_cell, teach=ram_teach) is Status.FAILURE
        assert "did not go in" in node.feedback_message
        assert not py_trees.blackboard.Blackboard.get("/inserted")


@pytest.mark.sim
def test_spiral_search_finds_the_slot_from_a_millimetre_off(ram_cell, ram_model, ram_teach):
    with robot_for(ram_cell, ram_teach, 7, model=ram_model) as robot:
        start = robot.slot_pose() @ ram_cell.ee_in_slot(0.002, dx=0.0004, dy=0.0012)
        robot.reset_to_pose(start)
        node = make(SpiralSearch, inserted="{inserted}", depth="{depth}")
        status = run(node, robot, limit=120.0, cell=ram_cell, teach=ram_teach)
        assert status is Status.SUCCESS, node.feedback_message
        assert robot.truth().seated(ram_cell)


@pytest.mark.sim
def test_spiral_search_fails_when_the_slot_is_beyond_its_radius(ram_cell, ram_model, ram_teach):
    with robot_for(ram_cell, ram_teach, 7, model=ram_model) as robot:
        start = robot.slot_pose() @ ram_cell.ee_in_slot(0.002, dx=0.0, dy=0.008)
        robot.reset_to_pose(start)
        node = make(SpiralSearch, inserted="{inserted}", depth="{depth}", radius=0.003)
        status = run(node, robot, limit=120.0, cell=ram_cell, teach=ram_teach)
        assert status is Status.FAILURE
        assert "searched out to 3.0 mm without finding the opening" in node.feedback_message
        assert not robot.truth().seated(ram_cell)


@pytest.mark.sim
def test_spiral_press_follows_an_archimedean_spiral(ram_cell, ram_robot):
    """In free space (no drop), the tool point's path: radius = pitch x turns."""
    start = ram_robot.state().pose_ee_in_base.copy()
    pitch, speed = 0.001, 0.004
    ram_robot.press(5.0, 0.05, 1.5, spiral=(pitch, speed, 0.01))
    radii = []
    while ram_robot.motion().status is MotionStatus.RUNNING:
        ram_robot.advance(TREE_PERIOD)
        local = inverse(start) @ ram_robot.state().pose_ee_in_base
        radii.append(np.hypot(local[0, 3], local[1, 3]))
    # Path length ~ b theta^2 / 2: after 1.5 s at 4 mm/s, theta = sqrt(2 s / b).
    b = pitch / (2 * np.pi)
    expected = b * np.sqrt(2 * speed * 1.5 / b)
    assert radii[-1] == pytest.approx(expected, abs=0.0008)  # the arm lags the set-point


@pytest.mark.parametrize("name", ["teach_direct", "teach_spiral", "vision_direct", "vision_spiral"])
def test_baseline_trees_load(name):
    from skills.trees import load_tree
    from tests.conftest import ROOT

    root = load_tree(ROOT / "trees" / "baselines" / f"{name}.yaml")
    assert root.name == name


@pytest.mark.sim
def test_dynamic_alpha_gives_vision_more_weight_far_from_the_slot(ram_cell, ram_robot):
    node = make(ResidualRLFineInsert, alpha=0.5, alpha_far=0.1, alpha_range=0.002)
    node.setup(robot=ram_robot, cell=ram_cell, rng=np.random.default_rng(0), teach=1, policy=1)
    at = [node._alpha(np.array([d, 0, 0, 0, 0, 0])) for d in (0.0, 0.001, 0.003)]
    assert at == pytest.approx([0.5, 0.3, 0.1])
    unscheduled = dataclasses.replace(ram_cell, rl=dataclasses.replace(ram_cell.rl, alpha_far=None))
    fixed = make(ResidualRLFineInsert, alpha=0.5)
    fixed.setup(robot=ram_robot, cell=unscheduled, rng=np.random.default_rng(0), teach=1, policy=1)
    assert fixed._alpha(np.array([0.003, 0, 0, 0, 0, 0])) == 0.5


@pytest.mark.sim
def test_dynamic_alpha_falls_back_to_the_cells_schedule(ram_cell, ram_robot):
    rl = dataclasses.replace(ram_cell.rl, alpha=0.4, alpha_far=0.0, alpha_range=0.002)
    cell = dataclasses.replace(ram_cell, rl=rl)
    node = make(ResidualRLFineInsert)
    node.setup(robot=ram_robot, cell=cell, rng=np.random.default_rng(0), teach=1, policy=1)
    at = [node._alpha(np.array([d, 0, 0, 0, 0, 0])) for d in (0.0, 0.001, 0.004)]
    assert at == pytest.approx([0.4, 0.2, 0.0])


def _global_view_at(cell, xyz, workspace_high=None):
    safety = cell.safety
    if workspace_high is not None:  # and no force limit: a stretched arm strains
        box = dataclasses.replace(safety.workspace, high=workspace_high)
        safety = dataclasses.replace(safety, workspace=box, max_force=1e9)
    view = dataclasses.replace(cell.taught.global_view, xyz=xyz)
    return dataclasses.replace(
        cell, taught=dataclasses.replace(cell.taught, global_view=view), safety=safety
    )


@pytest.mark.sim
def test_move_to_pose_fails_when_the_pose_is_out_of_reach(ram_cell, ram_model):

    far = _global_view_at(ram_cell, (0.0, 0.173, 1.4), workspace_high=(0.8, 0.4, 2.0))
    node = make(MoveToPose, pose="global_view")
    with MujocoRobot(far, np.random.default_rng(0), model=ram_model) as robot:
        assert run(node, robot, cell=far) is Status.FAILURE
    # out of reach: stopped short of it, or (a fast move) at a joint's end on the way
    message = node.feedback_message
    assert "short of global_view" in message or "joint limit: joint" in message


@pytest.mark.sim
def test_move_to_pose_refuses_a_pose_outside_the_workspace(ram_cell, ram_robot):
    start = ram_robot.state().pose_ee_in_base[:3, 3].copy()
    node = make(MoveToPose, pose="global_view")
    assert run(node, ram_robot, cell=_global_view_at(ram_cell, (0.0, 0.173, 0.7))) is Status.FAILURE
    assert "goal outside the workspace" in node.feedback_message
    assert "safety.workspace is low [0.25, -0.35, 0.065], high [0.8, 0.4, 0.65]" in (
        node.feedback_message
    )
    assert np.linalg.norm(ram_robot.state().pose_ee_in_base[:3, 3] - start) < 1e-3  # not moved


@pytest.mark.parametrize(
    "cls, port, value",
    [
        (Retreat, "distance", -0.008),
        (InvestigativePress, "force", 500.0),
        (ResidualRLFineInsert, "alpha", 1.5),
        (MoveToPose, "timeout", -5.0),
    ],
)
@pytest.mark.sim
def test_out_of_range_parameters_are_refused_at_setup(ram_cell, ram_robot, cls, port, value):
    from skills.errors import SkillsError

    ports = {port: value}
    if cls is MoveToPose:
        ports["pose"] = "global_view"
    node = make(cls, **ports)
    with pytest.raises(SkillsError, match=f"{port} must be in"):
        node.setup(robot=ram_robot, cell=ram_cell, rng=np.random.default_rng(0), teach=1, policy=1)


def test_a_part_beside_the_slot_at_the_seated_depth_is_not_seated(ram_cell):
    from skills.nodes.poses import LATERAL_TOLERANCE, seated_pose
    from skills.transforms import pose_matrix

    T_seated = pose_matrix((0.5, 0.0, 0.06), (180, 0, 90))
    assert seated_pose(ram_cell, T_seated, T_seated)
    beside = T_seated @ pose_matrix((0.0, 2 * LATERAL_TOLERANCE, 0.0))
    assert not seated_pose(ram_cell, T_seated, beside)
    short = T_seated @ pose_matrix((0.0, 0.0, -0.002))  # 2 mm short along the axis
    assert not seated_pose(ram_cell, T_seated, short)
    within = T_seated @ pose_matrix((0.5 * LATERAL_TOLERANCE, -0.5 * LATERAL_TOLERANCE, 0.0))
    assert seated_pose(ram_cell, T_seated, within)


def test_a_part_stopped_short_of_the_success_depth_is_not_seated(ram_cell):
    """A module wedged against the key 0.4 mm short of the success depth was once called
    seated (the depth check then allowed 0.5 mm short); now the estimate must pass the success
    depth by more than its own error, and a part deeper than the floor by a mm is beside it."""
    from skills.nodes.poses import DEPTH_ERROR, FLOOR_MARGIN, seated_depth

    slot = ram_cell.slot
    assert not seated_depth(ram_cell, slot.success_depth - 0.0004)
    assert not seated_depth(ram_cell, slot.success_depth)
    assert not seated_depth(ram_cell, slot.success_depth + 0.9 * DEPTH_ERROR)
    assert seated_depth(ram_cell, slot.success_depth + 1.1 * DEPTH_ERROR)
    assert seated_depth(ram_cell, slot.depth)
    assert not seated_depth(ram_cell, slot.depth + 1.1 * FLOOR_MARGIN)


class _StillRobot:
    """A robot that stays where it is with one wrench estimate, and records presses."""

    def __init__(self, pose, wrench):
        self.pose, self.wrench, self.presses = pose, np.asarray(wrench, float), []
        self.free_travels = []  # each press's free travel [m]

    def state(self):
        return dataclasses.make_dataclass("S", ["pose_ee_in_base", "wrench_ee", "time"])(
            self.pose, self.wrench, 0.0
        )

    def press(self, force, travel, duration, free_travel=0.0):
        self.presses.append(force)
        self.free_travels.append(free_travel)

    def hold(self):
        pass

    def still_for(self):
        return 1.0  # still for as long as anyone asks


def _fine_insert_after_a_step(cell, robot, seat):
    """The node as initialise() leaves it after one step, its seat estimate ``seat`` (no
    camera needed)."""
    node = make(ResidualRLFineInsert)
    node.setup(
        robot=robot, cell=cell, rng=np.random.default_rng(0), teach=1,
        policy=hand_made_table(cell),
    )
    node._T_seated, node._bias, node._checks = seat, np.zeros(6), []
    node._pending = ((0, 0, 0, 0, 0, 0), 4)  # the step's (state, action), waiting for its reward
    node._steps, node._presses, node._vision_misses, node._return = 1, 0, 0, 0.0
    node._camera_problem, node._learner = "", as_policy(node.policy)
    return node


@pytest.mark.parametrize(
    ("wrench", "presses", "seated"),
    [
        ([0, 0, 0, 0, 1.0, 0], 1, False),  # a moment, nothing pushing back: press first
        ([0, 0, -9.0, 0, 1.0, 0], 0, True),  # a moment under a push: read, and seated
        ([0, 0, -9.0, 0, 0, 0], 1, False),  # a push with no moment: unclear, press
    ],
)
def test_the_fine_insert_pushes_before_it_calls_a_part_seated(ram_cell, wrench, presses, seated):
    seat = ram_cell.board.pose.matrix() @ ram_cell.seated_in_board()
    robot = _StillRobot(seat, wrench)
    status = _fine_insert_after_a_step(ram_cell, robot, seat)._after_move()
    assert len(robot.presses) == presses
    assert (status is Status.SUCCESS) == seated


@pytest.mark.parametrize("above", [0.004, 0.0005, -0.002])
def test_the_fine_insert_presses_at_a_steps_speed_to_a_mm_short_of_the_opening(ram_cell, above):
    """The press's free travel ends FREE_MARGIN short of the opening by the seat estimate;
    from less than that above it, or in the slot, there is none."""
    from skills.nodes.residual_rl_fine_insert import FREE_MARGIN

    seat = ram_cell.board.pose.matrix() @ ram_cell.seated_in_board()
    # the seated pose pulled back along the insertion axis (EE z): the edge `above` the opening
    pose = seat @ pose_matrix((0.0, 0.0, -(ram_cell.slot.depth + above)))
    robot = _StillRobot(pose, np.zeros(6))  # nothing touches: unclear, so a press
    _fine_insert_after_a_step(ram_cell, robot, seat)._after_move()
    assert robot.free_travels == [pytest.approx(max(0.0, above - FREE_MARGIN), abs=1e-9)]


class _StepRobot(_StillRobot):
    """A still robot that also takes the fine insert's step moves (and records how)."""

    def move_to(self, pose, speed, contact_speed=0.0, brisk=False):
        self.moves = getattr(self, "moves", 0) + 1
        self.how = (contact_speed, brisk)


@pytest.mark.parametrize(
    ("above", "brisk"), [(0.0045, True), (0.0025, False), (0.0, False), (-0.002, False)]
)
def test_a_fine_insert_step_that_ends_clear_of_the_opening_is_brisk_and_unbraked(
    ram_cell, above, brisk
):
    """The step (+z, 1.5 mm by the camera here) is brisk without the contact brake only
    where it ends FREE_MARGIN short of the opening by the seat estimate."""
    from skills.nodes.residual_rl_fine_insert import CONTACT_SPEED

    seat = ram_cell.board.pose.matrix() @ ram_cell.seated_in_board()
    pose = seat @ pose_matrix((0.0, 0.0, -(ram_cell.slot.depth + above)))
    node = _fine_insert_at_seat(ram_cell, hand_made_table(ram_cell))
    node.robot = _StepRobot(pose, np.zeros(6))
    node._visual_error = lambda: np.array([0.0, 0.0, -0.005, 0.0, 0.0, 0.0])  # 1.5 mm at k_p
    node._state = (0, 0, 0, 0, 0, 0)  # free: the table answers +z
    node._sense_and_move()
    assert node.robot.how == ((0.0, True) if brisk else (CONTACT_SPEED, False))


def _fine_insert_at_seat(cell, policy):
    seat = cell.board.pose.matrix() @ cell.seated_in_board()
    node = make(ResidualRLFineInsert)
    node.setup(
        robot=_StepRobot(seat, np.zeros(6)), cell=cell, rng=np.random.default_rng(0),
        teach=1, policy=policy,
    )
    node.initialise = lambda: None  # no camera: the state is set by the test
    node._T_seated, node._bias, node._checks = seat, np.zeros(6), []
    node._steps = node._presses = node._vision_misses = 0
    node._return, node._pending, node._goal = 0.0, None, None
    node._stall, node._tried = [], set()
    node._learner = as_policy(policy)
    node._visual_error = lambda: np.zeros(6)
    return node


def _actions(node, states):
    """The action the node takes at each of ``states`` (one step each)."""
    taken = []
    for state in states:
        node._state = state
        node._sense_and_move()
        taken.append(node._pending[1])
    return taken


def test_a_greedy_table_whose_step_leaves_a_pushed_state_unchanged_tries_its_next_action(
    ram_cell,
):
    table = new_table(ram_cell, "test")
    end = (0, 0, -1, 0, -1, 0)  # pushed back, a moment: the part on an end or on the key
    order = [1, 3, 0, 5, 4, 2]  # the table's ranking of the six actions in that state
    table.q[index(end), order] = [6.0, 5.0, 4.0, 3.0, 2.0, 1.0]
    node = _fine_insert_at_seat(ram_cell, table)
    # the best action twice (one unchanged step may be friction), then the next best, each
    # once, and round the table's order again once all six were tried
    assert _actions(node, [end] * 9) == [1, 1, *order[1:], 1, 3]
    # a changed state starts over: the best action again, twice before the next
    side = (1, 0, 0, 0, 0, 0)
    table.q[index(side), 0] = 1.0
    assert _actions(node, [side, end, end, end]) == [0, 1, 1, 3]


def test_a_state_not_pushed_back_keeps_the_tables_answer(ram_cell):
    table = new_table(ram_cell, "test")
    side = (1, 0, 0, 0, 0, 0)  # a side wall's friction, nothing pushing back along the axis
    table.q[index(side), 2] = 1.0
    node = _fine_insert_at_seat(ram_cell, table)
    assert _actions(node, [side] * 5) == [2] * 5


def test_a_learner_explores_by_epsilon_not_by_the_stall_rule(ram_cell):
    table = new_table(ram_cell, "test")
    end = (0, 0, -1, 0, -1, 0)
    table.q[index(end), 4] = 1.0
    learner = Learner(table, epsilon=0.0, learning_rate=0.0, discount=0.9)
    node = _fine_insert_at_seat(ram_cell, learner)
    assert _actions(node, [end] * 5) == [4] * 5


def test_in_the_free_state_a_greedy_table_pushes_on(ram_cell):
    table = new_table(ram_cell, "test")
    free = (0, 0, 0, 0, 0, 0)  # nothing over its threshold, the press's reading too
    table.q[index(free), NAMES.index("+x")] = 1.0  # a blind lateral move, as training left it
    node = _fine_insert_at_seat(ram_cell, table)
    assert _actions(node, [free] * 3) == [NAMES.index("+z")] * 3
    learner = Learner(table, epsilon=0.0, learning_rate=0.0, discount=0.9)
    assert learner.act(free, np.random.default_rng(0)) == NAMES.index("+x")  # training explores


def test_where_no_rule_applies_a_greedy_table_draws_as_the_table_does(ram_cell):
    table = new_table(ram_cell, "test")
    tied = (0, 0, -1, 0, 1, 0)
    table.q[index(tied), [0, 3, 5]] = 1.0  # three best actions: the tie is broken at random
    policy = as_policy(table)
    for seed in range(5):
        one, two = np.random.default_rng(seed), np.random.default_rng(seed)
        assert policy.act(tied, one) == table.greedy(tied, two)
        assert one.random() == two.random()  # and the generator is left where it was
