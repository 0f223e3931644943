"""Teaching by guiding through the Franka backend, against franky-sim.

franky-sim cannot be pushed by a hand and has no board: these tests cover the compliant mode
on and off through the control process, the record prompt, a timeout, Ctrl-C, and the refusal
of a seat that gives way when pressed (a part in the air). That a guided seat is accepted and
taught is covered in simulation (tests/test_guide.py).
"""

from __future__ import annotations

import io
import os
import signal
import threading
import time

import numpy as np
import pytest

from skills.apps.prompts import Prompts
from skills.errors import SkillsError
from skills.robot import commands

pytest.importorskip("pylibfranka")
pytestmark = pytest.mark.franky

HOLD_ATOL = 5e-4  # [m] drift over a second of holding (tests/test_franka.py)
FLOAT_ATOL = 2e-3  # [m] franky-sim's arm, compensated and damped, left alone for half a second


@pytest.fixture
def franky():
    """franky-sim on a free loopback address, always stopped (by its PID) afterwards."""
    from skills.robot.franky_sim import FrankySim

    with FrankySim() as server:
        yield server


def _holding(robot, cell) -> None:
    """Assert the arm is stiff with the cell's stiffness and stays where it is."""
    assert not robot.guiding
    K = robot._loop.K
    assert np.all(K[:3] == cell.controller.translational_stiffness)
    assert np.all(K[3:] == cell.controller.rotational_stiffness)
    held = robot.state().pose_ee_in_base[:3, 3].copy()
    robot.advance(1.0)
    assert np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - held) < HOLD_ATOL


def test_compliant_on_and_off_through_the_control_process(franky, ram_cell):
    from skills.robot.franka import FrankaRobot
    from skills.robot.interface import MotionStatus

    with FrankaRobot(ram_cell, franky.host) as robot:
        robot.advance(0.2)
        start = robot.state().pose_ee_in_base[:3, 3].copy()
        robot.set_guiding(True)
        s = robot._loop  # the state the control process runs the law on
        assert not s.K.any()
        assert np.all(s.D[:3] == commands.GUIDE_TRANSLATIONAL_DAMPING)
        assert np.all(s.D[3:] == commands.GUIDE_ROTATIONAL_DAMPING)
        robot.advance(0.5)
        assert not robot.fault
        assert np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - start) < FLOAT_ATOL
        robot.press(10.0, 0.003, 1.0)
        assert robot.motion().status is MotionStatus.FAILED  # no command while guided
        robot.set_guiding(False)
        # holds where it was guided to: no jump (the two are read from a loop that runs on, so
        # they may differ by the micrometre the arm settles between the reads)
        assert np.allclose(s.T_sp, s.terms.T, atol=1e-5)
        _holding(robot, ram_cell)
        assert not robot.fault


def test_a_seat_that_gives_way_when_pressed_is_refused_with_one_line(
    franky, tmp_path, capsys, monkeypatch
):
    from skills.apps.commands.teach import main

    folder = tmp_path / "ram"
    argv = ["--cell", "cells/ram.yaml", "--guide", "--robot", "franka", "--host", franky.host]
    monkeypatch.setattr("sys.stdin", io.StringIO("\n"))  # Enter at the record prompt
    assert main([*argv, "--camera", "scene", "--out", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert any("Guide the part into its slot by hand" in line for line in err)
    assert err[-1].startswith("error: no resistance when pressed: the part moved 1.0 mm")
    assert err[-1].endswith("guide it fully in and record again")
    assert not folder.exists()


def _guided(robot, cell, prompts):
    from skills.apps.guided_teach import PersonHand, teach_by_guiding

    return teach_by_guiding(robot, cell, PersonHand(), prompts, lambda line: None)


def test_nobody_answering_the_record_prompt_times_out_and_the_arm_holds(franky, ram_cell):
    from skills.robot.franka import FrankaRobot

    read, write = os.pipe()
    stream = open(read)  # noqa: SIM115 (closed once its reader has seen the end)
    prompts = Prompts(stream, io.StringIO(), timeout=1.0)
    try:
        with FrankaRobot(ram_cell, franky.host) as robot:
            robot.advance(0.2)
            with pytest.raises(SkillsError, match="^nobody answered within 1 s"):
                _guided(robot, ram_cell, prompts)
            _holding(robot, ram_cell)
            assert not robot.fault  # the loop ran on while the prompt waited
    finally:
        os.close(write)
        prompts._reader.join(5.0)
        stream.close()


def test_ctrl_c_at_the_record_prompt_leaves_the_arm_holding(franky, ram_cell):
    from skills.robot.franka import FrankaRobot

    # Ctrl-C raises here even if the suite was started where SIGINT is ignored (a background job)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    read, write = os.pipe()
    stream = open(read)  # noqa: SIM115
    prompts = Prompts(stream, io.StringIO(), timeout=30.0)

    def interrupt_at_the_prompt() -> None:  # once the question waits, whatever the start took
        start = time.monotonic()
        while prompts._reader is None and time.monotonic() - start < 20:
            time.sleep(0.01)
        time.sleep(0.2)
        os.kill(os.getpid(), signal.SIGINT)

    try:
        with FrankaRobot(ram_cell, franky.host) as robot:
            robot.advance(0.2)
            timer = threading.Thread(target=interrupt_at_the_prompt, daemon=True)
            timer.start()
            with pytest.raises(KeyboardInterrupt):
                _guided(robot, ram_cell, prompts)
            _holding(robot, ram_cell)
    finally:
        signal.signal(signal.SIGINT, previous)
        os.close(write)
        if prompts._reader is not None:
            prompts._reader.join(5.0)
        stream.close()
