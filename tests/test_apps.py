"""The applications' shared pieces, without the simulator: shipped data, the trial start, the
worker pool and the ``skills`` command."""

from __future__ import annotations

import os

import numpy as np
import pytest

from skills import resources
from skills.apps import trial
from skills.apps.commands.main import main as skills_main
from skills.apps.pool import WorkerPool
from skills.errors import ConfigError
from tests.conftest import ROOT

SEED = 11


def test_shipped_trees_and_cells_are_found_by_name_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resources.find("trees", "insert") == ROOT / "trees" / "insert.yaml"
    assert resources.find("trees", "trees/insert.yaml") == ROOT / "trees" / "insert.yaml"
    assert resources.find("trees", "insert.xml") == ROOT / "trees" / "insert.xml"
    assert resources.find("cells", "cells/ssd.yaml") == ROOT / "cells" / "ssd.yaml"
    assert resources.names("cells") == ["assembly", "pcie", "ram", "ssd"]
    assert "baselines/teach_spiral" in resources.names("trees")


def test_a_file_given_by_path_wins_over_a_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "insert.yaml").write_text("tree: {type: Retreat}\n")
    assert resources.find("trees", "insert.yaml").resolve() == tmp_path / "insert.yaml"


def test_an_unknown_name_lists_what_is_shipped():
    with pytest.raises(ConfigError, match="nope: no such file.*shipped: assembly, pcie, ram, ssd"):
        resources.find("cells", "nope")
    with pytest.raises(ValueError, match="'trees' or 'cells'"):
        resources.shipped("policies")


def test_a_clone_is_not_the_installed_copy():
    assert not resources.is_installed(ROOT / "cells" / "ram.yaml")


class _Recorder:
    """Stands in for the simulated robot: records what the trial start does, in order."""

    def __init__(self):
        self.calls = []

    def set_board_pose(self, T):
        self.calls.append(("board", T.copy()))

    def reseed(self, rng):
        self.calls.append(("reseed", rng))

    def new_pick(self, rng):
        self.calls.append(("pick", rng.uniform()))  # a pick draws from the trial's stream

    def reset(self, q):
        self.calls.append(("home", np.array(q)))

    def reset_to_pose(self, T):
        self.calls.append(("view", T.copy()))


def test_a_trial_draws_board_then_offset_then_noise_and_pick(ram_cell):
    robot, rng = _Recorder(), np.random.default_rng(SEED)
    view = np.eye(4)
    start = trial.start_trial(robot, ram_cell, rng, moved=True, view=view)
    again = np.random.default_rng(SEED)  # the documented order, drawn by hand
    board, offset = trial.draw_board_pose(ram_cell, again)
    xy = trial.initial_offset(ram_cell, again)
    pick = again.uniform()
    assert [c[0] for c in robot.calls] == ["board", "reseed", "pick", "view"]
    np.testing.assert_array_equal(robot.calls[0][1], board)
    assert start.board_offset == offset and start.start_offset == tuple(xy)
    assert robot.calls[1][1] is rng and robot.calls[2][1] == pick
    np.testing.assert_allclose(robot.calls[3][1][:2, 3], xy)
    lo, hi = ram_cell.rl.initial_error
    assert all(lo <= abs(v) <= hi for v in xy)


def test_a_trial_on_the_taught_board_from_home_draws_only_the_noise_and_pick(ram_cell):
    robot = _Recorder()
    start = trial.start_trial(robot, ram_cell, np.random.default_rng(SEED), moved=False)
    assert start == trial.TrialStart(trial.NOT_MOVED, (0.0, 0.0))
    np.testing.assert_array_equal(robot.calls[0][1], ram_cell.board.pose.matrix())
    assert robot.calls[2][1] == np.random.default_rng(SEED).uniform()  # nothing drawn before
    assert robot.calls[-1][0] == "home"


_STATE = {}


def _init(offset):
    _STATE["offset"] = offset


def _add(x):
    return x + _STATE["offset"]


@pytest.mark.parametrize("workers", [1, 2])
def test_the_worker_pool_sets_each_worker_up_once_and_keeps_job_order(workers):
    with WorkerPool(workers, _init, (100,)) as pool:
        assert list(pool.imap(_add, range(7))) == [100, 101, 102, 103, 104, 105, 106]


def _threads(name):
    return os.environ.get(name)


def test_the_pools_workers_run_their_libraries_single_threaded_and_leave_ours_as_it_was(
    monkeypatch,
):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # set by the user: left as it is
    with WorkerPool(2, _init, (0,)) as pool:
        names = ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"]
        assert list(pool.imap(_threads, names)) == ["1", "3"]
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["OMP_NUM_THREADS"] == "3"


def test_the_skills_command_lists_its_commands_and_refuses_an_unknown_one(capsys):
    assert skills_main(["--help"]) == 0
    assert "evaluate" in capsys.readouterr().out
    assert skills_main(["fly"]) == 2
    assert "unknown command 'fly'" in capsys.readouterr().err
    assert skills_main([]) == 2


def test_a_slowed_run_scales_the_planned_motion_and_keeps_the_safety_limits(ram_cell):
    from skills.apps.commands.run import slowed

    slow = slowed(ram_cell, 0.25)
    assert slow.controller.max_velocity == pytest.approx((0.0375, 0.15))
    assert slow.controller.max_acceleration == pytest.approx((0.15, 0.5))
    assert slow.controller.max_jerk == pytest.approx((1.5, 5.0))
    assert slow.safety == ram_cell.safety
    assert slow.controller.translational_stiffness == ram_cell.controller.translational_stiffness


@pytest.mark.parametrize("speed", ["0.05", "1.5"])
def test_a_speed_outside_its_range_is_a_usage_error(speed, capsys):
    from skills.apps.commands.run import main as run_main

    with pytest.raises(SystemExit) as exit_:
        run_main(["trees/insert.yaml", "--cell", "ram", "--speed", speed])
    assert exit_.value.code == 2
    assert "--speed must be within 0.1 and 1" in capsys.readouterr().err
