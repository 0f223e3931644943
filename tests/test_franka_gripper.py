"""The Franka backend's gripper against franky-sim's Franka Hand (TCP 1338).

franky-sim's hand is not a physical one: there is nothing between its fingers, an empty grasp
succeeds at the width asked for, and its fingers settle about 1.6 mm from the goal. These
tests cover the commands, their statuses, the refusals and closing; what a real part does
between the fingers is not covered.

One franky-sim serves the module (it serves one client per port), and one robot the tests;
a test that closes its robot gets a new one for the next.
"""

from __future__ import annotations

import gc
import time
from types import SimpleNamespace

import pytest

from skills.errors import RobotError
from skills.robot.interface import MotionStatus

pytest.importorskip("pylibfranka")
pytestmark = pytest.mark.franky

WIDTH_ATOL = 2.5e-3  # [m] franky-sim's fingers settle ~1.6 mm from the goal
RETURNS_WITHIN = 0.02  # [s] a gripper command's call: one tick of the tree at 50 Hz
OPEN = 0.07  # [m]
PART = 0.02  # [m] the width grasped (nothing is there)
SPEED = 0.05  # [m/s]
FORCE = 20.0  # [N]


@pytest.fixture(scope="module")
def franky():
    """franky-sim on a free loopback address, always stopped (by its PID) afterwards."""
    from skills.robot.franky_sim import FrankySim

    with FrankySim() as server:
        yield server


class Robots:
    """The module's robot, made again after a test closed it (franky-sim takes one client)."""

    def __init__(self, cell, host: str):
        self.cell, self.host = cell, host
        self.current = None

    def get(self):
        from skills.robot.franka import FrankaRobot

        if self.current is None or self.current._closed:
            self.current = FrankaRobot(self.cell, self.host)
        return self.current

    def close(self) -> None:
        """Free franky-sim's ports for a client of the test's own."""
        if self.current is not None:
            self.current.close()


@pytest.fixture(scope="module")
def robots(franky, ram_cell):
    robots = Robots(ram_cell, franky.host)
    yield robots
    robots.close()


@pytest.fixture
def robot(robots):
    robot = robots.get()
    _wait(robot)  # a command left running by the test before ends first
    return robot


def _wait(robot, limit: float = 5.0):
    t = robot.state().time
    while robot.gripper().status is MotionStatus.RUNNING and robot.state().time - t < limit:
        robot.advance(0.02)
    return robot.gripper()


def _open(robot) -> None:
    robot.release(OPEN, SPEED)
    assert _wait(robot).reason == "opened"


def test_a_grasp_returns_at_once_and_succeeds_holding_at_its_width(robot):
    _open(robot)
    start = time.perf_counter()
    robot.grasp(PART, SPEED, FORCE)
    assert time.perf_counter() - start < RETURNS_WITHIN
    assert robot.gripper().status is MotionStatus.RUNNING
    t = robot.state().time
    robot.advance(0.1)  # the arm's loop runs on meanwhile
    assert robot.state().time - t >= 0.1
    assert robot.gripper().status is MotionStatus.RUNNING
    state = _wait(robot)
    assert (state.status, state.reason) == (MotionStatus.SUCCEEDED, "grasped")
    assert state.holding
    assert state.width == pytest.approx(PART, abs=WIDTH_ATOL)
    assert state.max_width == pytest.approx(0.08, abs=WIDTH_ATOL)


def test_a_release_opens_the_fingers_and_lets_go(robot):
    robot.grasp(PART, SPEED, FORCE)
    assert _wait(robot).holding
    robot.release(OPEN, SPEED)
    state = _wait(robot)
    assert (state.status, state.reason) == (MotionStatus.SUCCEEDED, "opened")
    assert not state.holding
    assert state.width == pytest.approx(OPEN, abs=WIDTH_ATOL)


def test_a_command_while_one_runs_is_refused_and_the_first_carries_on(robot):
    robot.grasp(PART, SPEED, FORCE)
    with pytest.raises(RobotError, match=r"the gripper's grasp is still running .* a release"):
        robot.release(OPEN, SPEED)
    assert robot.gripper().status is MotionStatus.RUNNING
    state = _wait(robot)
    assert (state.status, state.reason) == (MotionStatus.SUCCEEDED, "grasped")
    assert state.width == pytest.approx(PART, abs=WIDTH_ATOL)


def test_an_error_from_libfranka_fails_the_grasp_with_its_message(robot):
    _open(robot)  # closing from open, franky-sim's fingers stop ~1.6 mm short (then creep on)
    robot.grasp(PART, SPEED, FORCE, epsilon=1e-4)
    state = _wait(robot)
    assert state.status is MotionStatus.FAILED
    assert state.reason == "CommandException: libfranka gripper: Command failed!"
    assert not state.holding


def test_homing_is_done_when_asked_and_measures_the_stroke(robot):
    _open(robot)
    before = robot.gripper().width
    robot.home_gripper()
    assert robot.gripper().status is MotionStatus.RUNNING
    state = _wait(robot)
    assert (state.status, state.reason) == (MotionStatus.SUCCEEDED, "homed")
    assert state.max_width == pytest.approx(0.08, abs=WIDTH_ATOL)
    assert state.width == pytest.approx(before, abs=WIDTH_ATOL)  # franky-sim goes back


BAD = [
    ("grasp", (-0.001, SPEED, FORCE, 0.005), r"grasp width must be >= 0 and <= 0.08 m"),
    ("grasp", (0.081, SPEED, FORCE, 0.005), r"grasp width must be >= 0 and <= 0.08 m"),
    ("grasp", (PART, 0.0, FORCE, 0.005), r"grasp speed must be > 0 and <= 0.1 m/s"),
    ("grasp", (PART, 0.11, FORCE, 0.005), r"grasp speed must be > 0 and <= 0.1 m/s"),
    ("grasp", (PART, SPEED, 0.0, 0.005), r"grasp force must be > 0 and <= 140 N"),
    ("grasp", (PART, SPEED, 141.0, 0.005), r"grasp force must be > 0 and <= 140 N"),
    ("grasp", (PART, SPEED, FORCE, 0.0), r"grasp epsilon must be > 0 m \(libfranka refuses 0\)"),
    ("grasp", (float("nan"), SPEED, FORCE, 0.005), r"grasp width must be .* got nan"),
    ("release", (0.09, SPEED), r"release width must be >= 0 and <= 0.08 m"),
    ("release", (OPEN, -0.01), r"release speed must be > 0 and <= 0.1 m/s"),
]


@pytest.mark.parametrize(("command", "args", "message"), BAD)
def test_values_out_of_the_hands_range_are_refused_before_anything_is_sent(command, args, message):
    from skills.robot.franka_hand import FrankaHand
    from skills.robot.franky_sim import free_address

    hand = FrankaHand(free_address())  # nobody there: a command sent would fail to connect
    with pytest.raises(RobotError, match=message):
        getattr(hand, command)(*args)
    assert hand._process is None


def test_the_robot_refuses_them_too_and_its_gripper_is_untouched(robot):
    before = robot.gripper()
    with pytest.raises(RobotError, match=r"grasp force must be > 0 and <= 140 N .* got 200"):
        robot.grasp(PART, SPEED, 200.0)
    after = robot.gripper()
    assert (after.status, after.reason) == (before.status, before.reason)


def test_a_grasp_that_stops_outside_its_tolerance_fails_naming_the_widths():
    from skills.robot.franka_hand import run_command

    class StoppedShort:  # a real hand closing on nothing: grasp returns False
        def grasp(self, *args):
            return False

        def read_once(self):
            return SimpleNamespace(width=0.0002, max_width=0.08, is_grasped=False)

    assert run_command(StoppedShort(), "grasp", (0.0013, SPEED, FORCE, 0.0005)) == (
        False,
        "nothing grasped: the fingers stopped at 0.2 mm, not 1.3 +- 0.5 mm",
    )


def test_no_hand_at_the_address_is_a_clear_error_once_the_gripper_is_used():
    from skills.robot.franka_hand import FrankaHand
    from skills.robot.franky_sim import free_address

    hand = FrankaHand(free_address())
    expected = r"cannot connect to the Franka Hand at 127\.0\.0\.\d+:1338 .*: check that"
    with pytest.raises(RobotError, match=expected):
        hand.state()
    with pytest.raises(RobotError, match=expected):  # and again, without a new attempt
        hand.grasp(PART, SPEED, FORCE, 0.005)
    hand.close()


def test_leaving_the_with_block_mid_grasp_lets_it_end_and_the_fingers_stay_shut(robot, franky):
    import pylibfranka

    with robot:
        _open(robot)
        robot.grasp(PART, SPEED, FORCE)
        start = time.perf_counter()
    assert time.perf_counter() - start < 3.0  # the grasp's 0.6 s, then the arm's session ends
    assert not robot._hand._process.is_alive()
    hand = pylibfranka.Gripper(franky.host)  # the robot's connection is gone: one of our own
    try:
        state = hand.read_once()
        assert state.is_grasped
        assert state.width == pytest.approx(PART, abs=WIDTH_ATOL)
    finally:
        del hand
        gc.collect()  # disconnect: franky-sim serves one client


def test_a_hand_that_never_answers_fails_the_grasp_past_its_bound(robots, franky, monkeypatch):
    import os
    import signal

    from skills.robot import franka_hand

    robots.close()  # the hand's port for a hand of this test's own
    monkeypatch.setattr(franka_hand, "SETTLE", 0.2)  # the bound: 0.08 m at 0.1 m/s, + 0.2 s
    hand = franka_hand.FrankaHand(franky.host)
    try:
        hand.grasp(PART, 0.1, FORCE, 0.005)
        os.kill(hand._process.pid, signal.SIGSTOP)  # as libfranka waiting for ever
        start = time.perf_counter()
        while hand.state().status is MotionStatus.RUNNING and time.perf_counter() - start < 5:
            time.sleep(0.02)
        state = hand.state()
        assert state.status is MotionStatus.FAILED
        assert state.reason.endswith(":1338 is lost: no answer to the grasp within 1.0 s")
        with pytest.raises(RobotError, match=r"127\.0\.0\.\d+:1338 is lost"):
            hand.release(OPEN, SPEED)
    finally:
        hand.close()
