"""A value a node reads from the blackboard is checked when it is read: the wrong type or a
value out of the node's range fails the node cleanly, with the reason, the arm held."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from skills.errors import PortError
from skills.nodes import Retreat
from skills.robot.interface import MotionResult, MotionStatus, RobotState
from tests.conftest import ROOT


class _Robot:
    """Records what a node asks of it; never moves."""

    def __init__(self):
        self.calls = []

    def state(self):
        return RobotState(0.0, np.zeros(7), np.zeros(7), np.eye(4), np.zeros(6), np.zeros(6))

    def move_relative(self, delta, speed=None):
        self.calls.append(("move", float(delta[2])))

    def motion(self):
        return MotionResult("move", MotionStatus.RUNNING)

    def hold(self):
        self.calls.append(("hold",))


@pytest.fixture(autouse=True)
def _clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def _retreat(ram_cell, value):
    node = Retreat(name="back off")
    node.setup_ports({"distance": "/d"})
    robot = _Robot()
    node.setup(robot=robot, cell=ram_cell)  # the key holds nothing yet: nothing to check
    py_trees.blackboard.Blackboard.set("/d", value)  # what another node wrote, at run time
    node.tick_once()
    return node, robot


def test_a_value_out_of_range_from_the_blackboard_fails_the_node_cleanly(ram_cell):
    node, robot = _retreat(ram_cell, 807.0)
    assert node.status is Status.FAILURE
    assert node.feedback_message == "back off (Retreat): distance must be in [0.0001, 0.1], got 807"
    assert robot.calls == [("hold",)]  # held, never moved


def test_a_value_of_the_wrong_type_from_the_blackboard_fails_the_node_cleanly(ram_cell):
    node, robot = _retreat(ram_cell, "abc")
    assert node.status is Status.FAILURE
    assert "port 'distance'" in node.feedback_message and "'abc'" in node.feedback_message
    assert robot.calls == [("hold",)]


def test_a_good_value_from_the_blackboard_runs(ram_cell):
    node, robot = _retreat(ram_cell, 0.008)
    assert node.status is Status.RUNNING and robot.calls == [("move", -0.008)]


def test_a_literal_out_of_range_is_refused_when_the_tree_is_set_up(ram_cell):
    node = Retreat(name="back off")
    node.setup_ports({"distance": "/" + py_trees.ports.CONST_PREFIX + "807"})
    with pytest.raises(PortError, match="distance must be in"):
        node.setup(robot=_Robot(), cell=ram_cell)


WIRED_WRONG = """
tree:
  type: Sequence
  children:
    - {type: MoveToPose, pose: global_view}
    - {type: PBVSRoughLocate, correction: "{board_correction}"}
    - {type: Retreat, distance: "{board_correction}"}
    - {type: IsInserted}
"""


@pytest.mark.sim
def test_a_run_with_a_port_wired_to_the_wrong_type_ends_cleanly_with_its_folder(tmp_path):
    """The rough locate writes a 4x4 correction; a back-off that reads it as its distance
    fails with the reason, and the run still gets its result line, summary and plots."""
    tree = tmp_path / "wired.yaml"
    tree.write_text(WIRED_WRONG)
    run = [sys.executable, "tools/run.py", str(tree), "--cell", "cells/ram.yaml", "--quiet",
           "--json", "--runs", str(tmp_path / "runs")]  # fmt: skip
    done = subprocess.run(run, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr  # not seated: a clean failure, not a crash
    assert "Traceback" not in done.stderr
    result = json.loads(done.stdout.splitlines()[-1])
    assert "Retreat): port 'distance'" in result["message"]
    folder = tmp_path / "runs" / result["run_dir"].rpartition("/")[2]
    last = json.loads((folder / "log.jsonl").read_text().splitlines()[-1])
    assert last["result"] == "FAILURE"
    assert all((folder / f).exists() for f in ("summary.json", "wrench.png", "tree.png"))
