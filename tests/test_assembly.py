"""An assembly: its file's errors, the simulated fingers holding a part by friction, and the
nodes that pick, release and choose slots (in simulation, seeded)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from skills.apps.assembly import load_slots
from skills.assembly import is_assembly, load_assembly, part_cells
from skills.errors import ConfigError, RobotError
from skills.nodes import Pick, PocketWasEmpty, Release, UseSlot
from skills.robot.interface import MotionStatus
from skills.robot.mujoco_assembly import assembly_robot
from skills.transforms import pose_matrix

ROOT = Path(__file__).resolve().parents[1]
ASSEMBLY = ROOT / "cells" / "assembly.yaml"
pytestmark = pytest.mark.sim  # the fingers, the parts and the nodes run in the simulated cell


@pytest.fixture(scope="module")
def assembly():
    return load_assembly(ASSEMBLY)


@pytest.fixture()
def robot(assembly):
    with assembly_robot(assembly, 0, np.random.default_rng(0)) as r:
        r.reset(np.array(assembly.robot_cell.home_q))
        r.activate("dimm_a")
        yield r


def _until(robot, done, cap=10.0):
    t0 = robot.state().time
    while robot.state().time - t0 < cap:
        robot.advance(0.02)
        if done():
            return robot.state().time - t0
    raise AssertionError("not done in time")


def _over_pocket(robot, assembly, slot, height=0.0):
    robot.reset_to_pose(assembly.pick_pose(slot) @ pose_matrix((0, 0, -height)))
    robot.place_parts(None)


# ------------------------------------------------------------------------------ the file


def test_the_shipped_assembly_loads_and_refers_to_the_part_cells(assembly):
    assert assembly.slots == ("dimm_a", "dimm_b", "m2")
    assert assembly.cells["dimm_a"].part == assembly.cells["dimm_b"].part
    assert assembly.cells["m2"].part.name.startswith("M.2")
    assert is_assembly(ASSEMBLY) and not is_assembly(ROOT / "cells" / "ram.yaml")
    assert ASSEMBLY not in part_cells(ROOT / "cells")


def _mutated(tmp_path: Path, old: str, new: str) -> Path:
    for name in ("ram.yaml", "ssd.yaml"):
        shutil.copy(ROOT / "cells" / name, tmp_path / name)
    shutil.copytree(ROOT / "cells" / "assets", tmp_path / "assets")
    text = ASSEMBLY.read_text()
    assert old in text
    path = tmp_path / "assembly.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "says"),
    [
        ("cell: ram.yaml\n    pose", "cell: dimm.yaml\n    pose", "part cell that does not exist"),
        ("pocket: m2\n", "pocket: dimm_b\n", "already the pocket of slot dimm_b"),
        ("pocket: m2\n", "pocket: nowhere\n", "names no pocket of the tray"),
        ("- name: dimm_b            #", "- name: dimm_a            #", "names two slots"),
        ("- name: m2\n      cell: ssd.yaml", "- name: m2\n      cell: ram.yaml", "does not fit"),
        ("end_play: 0.0010", "end_play: -0.001", "must be > 0"),
        ("force: 70.0", "force: 200.0", "must be <= 70"),
        ("fingertip: [0.08, 0.017]", "fingertip: [0.5, 0.017]", "gripper.fingertip must be"),
        (
            "gripper:",
            "free_space:\n  max_velocity: [2.0, 2.0]\n  max_acceleration: [4.0, 10.0]\n"
            "  max_jerk: [100.0, 250.0]\ngripper:",
            "free_space.max_velocity must be within the arm's Cartesian limits [1.7, 2.5]",
        ),
        (
            "gripper:",
            "free_space:\n  max_velocity: [0.5, 2.0]\n  max_acceleration: [-1.0, 10.0]\n"
            "  max_jerk: [100.0, 250.0]\ngripper:",
            "free_space.max_acceleration must be > 0, got [-1.0, 10.0]",
        ),
        (
            "gripper:",
            "free_space:\n  max_velocity: [1.2, 2.0]\n  max_acceleration: [4.0, 10.0]\n"
            "  max_jerk: [100.0, 250.0]\ngripper:",
            "free_space.max_velocity must be under the part cells' safety.max_speed (1.0 m/s)",
        ),
    ],
)
def test_a_bad_assembly_is_one_located_line(tmp_path, old, new, says):
    path = _mutated(tmp_path, old, new)
    with pytest.raises(ConfigError) as err:
        load_assembly(path)
    assert re.match(rf"{re.escape(str(path))}:\d+: ", str(err.value)), err.value
    assert says in str(err.value)


def test_an_assemblys_free_space_limits_reach_every_slot(tmp_path):
    given = "free_space:\n  max_velocity: [0.3, 1.0]\n  max_acceleration: [2.0, 5.0]\n"
    given += "  max_jerk: [50.0, 100.0]\ngripper:"
    assembly = load_assembly(_mutated(tmp_path, "gripper:", given))
    for cell in assembly.cells.values():
        assert cell.controller.limits(free_space=True) == ((0.3, 1.0), (2.0, 5.0), (50.0, 100.0))
        assert cell.controller.limits() == ((0.15, 0.6), (0.6, 2.0), (6.0, 20.0))  # near the board


def test_part_cells_that_disagree_on_the_robot_are_refused(tmp_path):
    path = _mutated(tmp_path, "name: assembly", "name: assembly")
    ssd = tmp_path / "ssd.yaml"
    ssd.write_text(ssd.read_text().replace("fx: 615.0", "fx: 600.0"))
    with pytest.raises(ConfigError, match="one arm, one camera"):
        load_assembly(path)


def test_missing_teach_data_says_how_to_teach(assembly, tmp_path):
    with pytest.raises(ConfigError, match="tools/teach.py"):
        load_slots(assembly, tmp_path)


# --------------------------------------------------------------------------- the fingers


def test_a_grasp_holds_the_part_by_friction_and_a_release_lets_go(robot, assembly):
    _over_pocket(robot, assembly, "dimm_a")
    thickness = assembly.cells["dimm_a"].part.thickness
    robot.grasp(thickness, 0.05, 40.0, thickness / 2)
    assert robot.gripper().status is MotionStatus.RUNNING
    _until(robot, lambda: robot.gripper().status is not MotionStatus.RUNNING)
    state = robot.gripper()
    assert state.status is MotionStatus.SUCCEEDED and state.holding, state
    assert abs(state.width - thickness) < thickness / 2
    before = robot.part_pose("dimm_a")[:3, 3].copy()
    robot.move_relative(np.array([0, 0, -0.03, 0, 0, 0]), 0.05)
    _until(robot, lambda: robot.motion().status is not MotionStatus.RUNNING)
    lifted = robot.part_pose("dimm_a")[:3, 3] - before
    assert lifted[2] > 0.028  # it came up with the hand (base z)
    assert np.linalg.norm(robot.part_in_tcp()[:3, 3]) < 0.001  # and sits in it as taught
    robot.release(0.02, 0.05)
    _until(robot, lambda: robot.gripper().status is not MotionStatus.RUNNING)
    assert robot.gripper().status is MotionStatus.SUCCEEDED and not robot.gripper().holding


def test_a_grasp_on_nothing_fails_and_says_so(assembly):
    with assembly_robot(assembly, 0, empty=("dimm_a",)) as robot:
        robot.reset(np.array(assembly.robot_cell.home_q))
        robot.activate("dimm_a")
        _over_pocket(robot, assembly, "dimm_a")
        thickness = assembly.cells["dimm_a"].part.thickness
        robot.grasp(thickness, 0.05, 40.0, thickness / 2)
        _until(robot, lambda: robot.gripper().status is not MotionStatus.RUNNING)
        state = robot.gripper()
    assert state.status is MotionStatus.FAILED and not state.holding
    assert "nothing grasped" in state.reason and state.width < thickness / 2


def test_a_part_without_friction_drops_and_the_width_says_so(robot, assembly):
    _over_pocket(robot, assembly, "dimm_a")
    thickness = assembly.cells["dimm_a"].part.thickness
    robot.grasp(thickness, 0.05, 40.0, thickness / 2)
    _until(robot, lambda: robot.gripper().status is not MotionStatus.RUNNING)
    robot.move_relative(np.array([0, 0, -0.04, 0, 0, 0]), 0.05)
    _until(robot, lambda: robot.motion().status is not MotionStatus.RUNNING)
    assert robot.gripper().holding
    robot.drop_part("dimm_a")
    _until(robot, lambda: not robot.gripper().holding, cap=2.0)
    assert robot.gripper().width < thickness / 2


@pytest.mark.parametrize(
    ("call", "says"),
    [
        (lambda r: r.grasp(0.2, 0.05, 40.0), "width"),
        (lambda r: r.grasp(0.001, 0.5, 40.0), "speed"),
        (lambda r: r.grasp(0.001, 0.05, 500.0), "force"),
        (lambda r: r.grasp(0.001, 0.05, 40.0, 0.0), "epsilon"),
        (lambda r: r.release(-0.01, 0.05), "width"),
    ],
)
def test_gripper_values_out_of_range_are_refused(robot, call, says):
    with pytest.raises(RobotError, match=says):
        call(robot)


def test_a_single_part_cell_has_no_fingers_to_grasp_with(ram_robot):
    with pytest.raises(RobotError, match="fixed"):
        ram_robot.grasp(0.001, 0.05, 40.0)
    assert ram_robot.gripper().holding


# ------------------------------------------------------------------------------ the nodes


def _tick(root, robot, slots, cap=20.0):
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=py_trees.common.Duration.INFINITE, robot=robot, slots=slots,
               rng=np.random.default_rng(0))
    t0 = robot.state().time
    while robot.state().time - t0 < cap:
        tree.tick()
        if root.status in (Status.SUCCESS, Status.FAILURE):
            return root.status
        robot.advance(0.02)
    raise AssertionError("the tree did not end")


def _sequence(*nodes):
    root = py_trees.composites.Sequence(name="test", memory=True)
    root.add_children(list(nodes))
    return root


def _node(cls, name, **ports):
    node = cls(name=name)
    mapping = {}
    for port, value in ports.items():
        key = f"/test/{name}/{port}"
        py_trees.blackboard.Blackboard.set(key, value)
        mapping[port] = key
    node.setup_ports(mapping)
    return node


@pytest.fixture()
def slots(assembly):
    py_trees.blackboard.Blackboard.clear()
    return load_slots(assembly)


def test_use_slot_chooses_the_cell_the_nodes_see(robot, slots):
    use = _node(UseSlot, "use", slot="m2")
    assert _tick(_sequence(use), robot, slots) is Status.SUCCESS
    assert slots.active == "m2" and use.cell is slots.assembly.cells["m2"]
    assert use.teach is slots.teach["m2"]


def test_use_slot_refuses_a_slot_the_assembly_has_not(robot, slots):
    use = _node(UseSlot, "use", slot="dimm_c")
    assert _tick(_sequence(use), robot, slots) is Status.FAILURE
    assert "no slot 'dimm_c'" in use.feedback_message and "dimm_a" in use.feedback_message


def test_pick_then_release_of_a_seated_part(robot, slots):
    root = _sequence(_node(UseSlot, "use", slot="dimm_a"), _node(Pick, "pick"))
    assert _tick(root, robot, slots) is Status.SUCCESS
    assert robot.gripper().holding and slots.records["dimm_a"].held
    release = _node(Release, "release", inserted=True)
    assert _tick(_sequence(release), robot, slots) is Status.SUCCESS
    assert not robot.gripper().holding and slots.records["dimm_a"].seated


def test_release_keeps_a_part_that_is_not_seated(robot, slots):
    root = _sequence(_node(UseSlot, "use", slot="dimm_a"), _node(Pick, "pick"))
    assert _tick(root, robot, slots) is Status.SUCCESS
    release = _node(Release, "release", inserted=False)
    assert _tick(_sequence(release), robot, slots) is Status.FAILURE
    assert "keeps it" in release.feedback_message and robot.gripper().holding


def test_pick_from_an_empty_pocket_fails_and_the_slot_may_be_skipped(assembly):
    py_trees.blackboard.Blackboard.clear()
    slots = load_slots(assembly)
    with assembly_robot(assembly, 0, empty=("dimm_b",)) as robot:
        robot.reset(np.array(assembly.robot_cell.home_q))
        pick = _node(Pick, "pick")
        root = _sequence(_node(UseSlot, "use", slot="dimm_b"), pick)
        assert _tick(root, robot, slots) is Status.FAILURE
        assert "nothing to pick in pocket dimm_b" in pick.feedback_message
        assert _tick(_sequence(_node(PocketWasEmpty, "skip", skip=True)), robot, slots) is (
            Status.SUCCESS
        )
        stop = _node(PocketWasEmpty, "stop", skip=False)
        assert _tick(_sequence(stop), robot, slots) is Status.FAILURE
        assert "stopping" in stop.feedback_message


def test_a_dropped_part_fails_the_next_node_and_backs_off(robot, slots):
    root = _sequence(_node(UseSlot, "use", slot="dimm_a"), _node(Pick, "pick"))
    assert _tick(root, robot, slots) is Status.SUCCESS
    robot.drop_part("dimm_a")
    _until(robot, lambda: not robot.gripper().holding, cap=2.0)
    before = robot.state().pose_ee_in_base[:3, 3].copy()
    release = _node(Release, "release", inserted=True)
    assert _tick(_sequence(release), robot, slots) is Status.FAILURE
    assert "gone from the hand" in release.feedback_message
    assert "backed off 30 mm" in release.feedback_message
    lifted = robot.state().pose_ee_in_base[2, 3] - before[2]
    assert 0.025 < lifted < 0.035  # up along the tool axis (down, at a pick): 30 mm
    assert robot.motion().status is not MotionStatus.RUNNING  # and holding there


def test_slot_nodes_need_an_assembly(ram_robot, ram_cell):
    from skills.errors import SkillsError

    with pytest.raises(SkillsError, match="needs an assembly"):
        _node(Pick, "pick").setup(robot=ram_robot, cell=ram_cell)


@pytest.mark.parametrize(
    ("text", "says"),
    [
        (None, "no teach data for the tray"),
        ('{"format": "skills.tray", "assembly": "other", "picks": {}}', "not the tray teach data"),
        (
            '{"format": "skills.tray", "assembly": "assembly", "picks": {"dimm_a": [1]}}',
            "unreadable",
        ),
        ("not json", "unreadable"),
    ],
)
def test_bad_tray_teach_data_says_how_to_teach_it(assembly, tmp_path, text, says):
    from skills.apps.assembly import load_picks

    if text is not None:
        (tmp_path / "tray.json").write_text(text)
    with pytest.raises(ConfigError, match=says) as err:
        load_picks(assembly, tmp_path)
    assert "tools/teach.py --cell" in str(err.value)
