"""Faults injected in simulation: each run ends in a safe state, with a clear reason in the
tree's result and in the last line of the run log."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from skills.errors import SkillsError
from skills.nodes.poses import DEPTH_ERROR
from skills.sim.faults import with_faults
from skills.sim.scene import build_model, slot_geoms, wrong_notch_offsets

TREE = Path(__file__).resolve().parents[1] / "trees" / "insert.yaml"


def _run(cell, faults, tmp_path, seed=0):
    from skills.apps.insertion import run_insertion

    result = run_insertion(with_faults(cell, faults), TREE, seed, tmp_path)
    text = (Path(result.run_dir) / "log.jsonl").read_text()
    records = [json.loads(line) for line in text.splitlines()]
    return result, records[-1]


@pytest.mark.parametrize(
    ("fault", "reason"),
    [
        ("camera_dropout=1", "camera: the camera gave no frame (dropout) (3 frames in a row)"),
        ("camera_black=1", "camera: the frame is black (mean level 0)"),
        ("camera_saturated=1", "camera: the frame is white (saturated) (mean level 255)"),
        ("depth_holes=0.9", "has depth: check the camera's range and what it sees"),
    ],
)
@pytest.mark.sim
def test_a_camera_that_shows_nothing_stops_the_rough_locate_before_any_contact(
    ram_cell, tmp_path, fault, reason
):
    result, last = _run(ram_cell, [fault], tmp_path)
    assert not result.success and not result.seated_truth
    assert result.message.startswith("rough locate: ") and reason in result.message
    assert result.max_contact_force_n == 0.0  # it stopped in free space, holding
    assert last["result"] == "FAILURE" and reason in last["message"]


@pytest.mark.sim
def test_a_camera_that_drops_some_frames_is_waited_through(ram_cell, tmp_path):
    result, last = _run(ram_cell, ["camera_dropout=0.3"], tmp_path)
    assert result.success and result.seated_truth
    assert last == {"t": last["t"], "result": "SUCCESS", "message": "insert: done"}


@pytest.mark.sim
def test_with_the_slot_occluded_the_robot_never_claims_a_part_it_did_not_seat(
    ram_cell, ram_model, tmp_path
):
    import numpy as np

    from skills.robot.mujoco import MujocoRobot
    from skills.sim.faults import OCCLUDER_DEPTH
    from skills.teach_data import load_teach

    cell = with_faults(ram_cell, ["slot_occluded=true"])
    with MujocoRobot(cell, np.random.default_rng(0), model=ram_model, faults=True) as robot:
        robot.reset_to_pose(load_teach(ram_cell).T_detailed)
        frame = robot.capture()
    covered = np.all(frame.rgb == (90, 90, 90), axis=2)
    assert covered.mean() > 0.2  # the patch is there, over the slot at the detailed view
    assert np.median(frame.depth[covered]) == pytest.approx(OCCLUDER_DEPTH, abs=0.005)
    # the fine insert goes on from the last fit it had (the features around the occluder)
    result, last = _run(ram_cell, ["slot_occluded=true"], tmp_path)
    assert result.success == result.seated_truth
    assert last["result"] == ("SUCCESS" if result.success else "FAILURE")


@pytest.mark.sim
def test_the_fine_insert_without_a_camera_names_it_when_it_gives_up(ram_cell):
    import numpy as np
    import py_trees

    from skills.apps.runner import tick_until_done
    from skills.nodes import ResidualRLFineInsert
    from skills.robot.mujoco import MujocoRobot
    from skills.teach_data import load_teach

    cell = with_faults(ram_cell, ["camera_dropout=1"])
    teach = load_teach(ram_cell)
    py_trees.blackboard.Blackboard.clear()
    node = ResidualRLFineInsert(name="fine insert")
    node.setup_ports(port_remappings={})
    from skills.transforms import pose_matrix

    board = pose_matrix((0.0, 0.006, 0.0)) @ cell.board.pose.matrix()  # 6 mm from where taught
    with MujocoRobot(cell, np.random.default_rng(0), board_pose=board, faults=True) as robot:
        robot.reset_to_pose(teach.T_detailed)
        setup = {"cell": cell, "rng": np.random.default_rng(0), "teach": teach}
        from skills.rl.qtable import choose_policy

        setup["policy"] = choose_policy(cell, None)
        status, _ = tick_until_done(node, robot, setup, cap=60.0)
    assert status.value == "FAILURE"
    assert "frames without a fit; camera: the camera gave no frame (dropout))" in (
        node.feedback_message
    )


@pytest.mark.parametrize(
    ("setting", "says"),
    [
        ("camera_drop=1", "unknown fault 'camera_drop'; the faults: camera_dropout"),
        ("camera_black=2", "camera_black takes a number in [0, 1]"),
        ("camera_black=x", "camera_black takes a number in [0, 1]"),
        ("wrench_drift=-1", "wrench_drift takes a number in [0, 50] N/s"),
        ("slot_occluded=maybe", "slot_occluded takes true or false"),
        ("jammed_part=0.005", "jammed_part: must be less than slot.success_depth (0.005 m)"),
        ("wrong_part=2", "wrong_part takes true or false"),
    ],
)
def test_a_bad_fault_setting_is_one_clear_error(ram_cell, setting, says):
    with pytest.raises(SkillsError, match=None) as info:
        with_faults(ram_cell, [setting])
    assert says in str(info.value) and "\n" not in str(info.value)


@pytest.mark.sim
def test_a_spike_in_the_wrench_estimate_stops_the_motion_like_a_collision(ram_cell, tmp_path):
    result, last = _run(ram_cell, ["wrench_spikes=100"], tmp_path)
    reason = "force limit: the estimated contact force reached 100"
    assert not result.success and reason in result.message
    assert result.max_contact_force_n == 0.0  # nothing was touched: the arm held in free space
    assert last["result"] == "FAILURE" and reason in last["message"]


@pytest.mark.sim
def test_a_drifting_force_bias_is_caught_before_the_part_touches_anything(ram_cell, tmp_path):
    result, last = _run(ram_cell, ["wrench_drift=5"], tmp_path)  # 20 N by the fine insert
    assert not result.success and not result.seated_truth
    assert "with nothing touching (free space over the slot), over 15 N" in result.message
    assert result.max_contact_force_n == 0.0
    assert last["result"] == "FAILURE"


@pytest.mark.sim
def test_a_slow_drift_is_tared_away(ram_cell, tmp_path):
    result, _ = _run(ram_cell, ["wrench_drift=0.5"], tmp_path)  # 2 N by the fine insert
    assert result.success and result.seated_truth


@pytest.mark.sim
def test_the_wrong_part_and_a_jam_exist_only_in_a_faulty_model(ram_cell):
    cell = with_faults(ram_cell, ["wrong_part=true", "jammed_part=0.002"])
    assert "slot_debris" not in [g[0] for g in slot_geoms(cell)]
    debris = [g for g in slot_geoms(cell, faults=True) if g[0] == "slot_debris"]
    assert len(debris) == 1 and debris[0][2][2] + debris[0][1][2] == pytest.approx(-0.002)
    # the wrong part's notch clears the key nowhere: the key stops its edge
    (wrong,) = wrong_notch_offsets(cell)
    play = (cell.part.notch_width + cell.slot.key_width) / 2
    assert abs(wrong - cell.slot.key_offset) > play
    right, faulty = build_model(cell), build_model(cell, faults=True)

    def notch_start(model):  # the x where the part's right-hand edge piece begins
        g = model.geom("part_column1")
        return g.pos[0] - g.size[0]

    assert notch_start(right) == pytest.approx(cell.part.notch_offset + cell.part.notch_width / 2)
    assert notch_start(faulty) == pytest.approx(wrong + cell.part.notch_width / 2)
    faulty.geom("slot_debris")  # the jam is in the faulty model only
    with pytest.raises(KeyError):
        right.geom("slot_debris")


@pytest.mark.parametrize(
    ("fault", "stops_at"),
    [
        ("wrong_part=true", 0.003),  # the RAM slot's key: 6 mm deep less its 3 mm height
        ("jammed_part=0.002", 0.002),
    ],
)
@pytest.mark.sim
def test_a_part_that_cannot_go_in_ends_held_with_the_reason(ram_cell, tmp_path, fault, stops_at):
    result, last = _run(ram_cell, [fault], tmp_path)
    assert not result.success and not result.seated_truth
    # On what stops it, never past it; the edge's centre at most half the part's width times
    # its tilt higher (the rough locate leaves up to 0.5 deg; the fine insert turns nothing).
    tilt = ram_cell.part.width / 2 * np.tan(np.radians(0.5)) * 1000
    assert stops_at * 1000 - tilt <= result.inserted_depth_mm <= stops_at * 1000 + 0.05
    said = re.search(
        r"the part stops ([0-9.]+) mm in, short of the seat \(5\.0 mm\)", result.message
    )
    # the robot's view: the true stop within its depth error and the message's 0.1 mm
    assert said and float(said[1]) == pytest.approx(
        result.inserted_depth_mm, abs=DEPTH_ERROR * 1000 + 0.05
    )
    assert "Check that it is the right part for this slot (its key)" in result.message
    assert result.max_contact_force_n < ram_cell.safety.max_force  # pushed at 25 N, no harder
    assert last["result"] == "FAILURE" and said[0] in last["message"]


def test_only_pushes_stopped_in_a_row_at_one_depth_inside_the_slot_are_called_stuck(ram_cell):
    from skills.apps.training import fine_insert_node

    node = fine_insert_node(10)
    node.setup(robot=1, cell=ram_cell, rng=1, teach=1, policy=1)
    cases = {
        (0.0030, 0.0031, 0.0030): True,  # 3 mm in, 5 mm is seated
        (None, 0.0030, 0.0031, 0.0030): True,  # the last 3 in a row count
        (0.0030, 0.0031, None): False,  # the last push was not stopped
        (0.0030, 0.0026, 0.0030): False,  # 0.4 mm apart: it moved
        (0.0003, 0.0003, 0.0003): False,  # at the mouth: misaligned, not stuck
        (0.0079, 0.0079, 0.0080): False,  # deeper than the seat: beside the slot
        (0.0030, 0.0030): False,  # too few
    }
    for checks, stuck in cases.items():
        node._checks = list(checks)
        assert ("the part stops" in node._stuck_note()) is stuck, checks
