"""The Franka backend against franky-sim, started as its own process on a free loopback address."""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import threading
import time

import numpy as np
import pytest

from skills.robot.interface import MotionStatus

pytest.importorskip("pylibfranka")
pytestmark = pytest.mark.franky


def _free_address() -> str:
    """A loopback address whose port 1337 is free (franky-sim's ports are fixed)."""
    for last in range(20, 250):
        host = f"127.0.0.{last}"
        with socket.socket() as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((host, 1337))
            except OSError:
                continue
            return host
    raise RuntimeError("no free loopback address for franky-sim")


@pytest.fixture
def franky():
    """Start franky-sim, wait until it says it is ready, and always stop it by its PID."""
    exe = shutil.which("franky-sim")
    if exe is None:
        pytest.skip("franky-sim is not installed (pip install -e '.[franka]')")
    host = _free_address()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [exe, "-s", "mujoco", "--hostname", host],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        start_new_session=True,
    )
    try:
        ready = threading.Event()

        def drain():
            for line in proc.stdout:
                if re.search(r"Connect to the server using", line):
                    ready.set()

        threading.Thread(target=drain, daemon=True).start()
        if not ready.wait(30.0):
            raise RuntimeError("franky-sim did not start within 30 s")
        yield host, proc
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGINT)
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(5.0)


def _wait(robot, limit: float = 10.0) -> None:
    t = robot.state().time
    while robot.motion().status is MotionStatus.RUNNING and robot.state().time - t < limit:
        robot.advance(0.02)


def test_holds_moves_and_presses_on_travel(franky, ram_cell):
    from skills.robot.franka import FrankaRobot

    host, _ = franky
    with FrankaRobot(ram_cell, host) as robot:
        p0 = robot.state().pose_ee_in_base[:3, 3].copy()
        robot.advance(1.0)
        assert np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - p0) < 0.0005  # holds
        robot.move_relative(np.array([0.02, 0, 0, 0, 0, 0]))
        _wait(robot)
        assert robot.motion().reason == "reached"
        robot.advance(0.5)
        moved = robot.state().pose_ee_in_base[:3, 3] - p0
        assert moved[0] == pytest.approx(0.02, abs=0.002)  # joint friction leaves < 1 mm
        robot.press(10.0, 0.003, 3.0)  # free space: nothing to push on
        _wait(robot)
        assert robot.motion().reason == "travel"
        assert robot.motion().travel >= 0.003
        assert not robot.fault


def test_a_stalled_loop_is_a_fault_with_its_reason(franky, ram_cell):
    from skills.robot.franka import FrankaRobot

    host, _ = franky
    with FrankaRobot(ram_cell, host, stall_after=0.05) as robot:
        robot.advance(0.2)
        robot.move_relative(np.array([0.0, 0.0, 0.01, 0, 0, 0]))
        with robot._lock:  # the main thread holds the loop up for 0.2 s
            time.sleep(0.2)
        robot.advance(0.1)
        assert "stalled" in robot.fault
        assert robot.motion().status is MotionStatus.FAILED
        assert "stalled" in robot.motion().reason


def test_the_server_killed_mid_motion_ends_in_a_failure(franky, ram_cell):
    from skills.robot.franka import FrankaRobot

    host, proc = franky
    with FrankaRobot(ram_cell, host) as robot:
        robot.advance(0.2)
        robot.move_relative(np.array([0.03, 0, 0, 0, 0, 0]), speed=0.02)
        robot.advance(0.2)
        os.kill(proc.pid, signal.SIGKILL)
        start = time.perf_counter()
        robot.advance(5.0)  # returns once the loop has failed
        assert time.perf_counter() - start < 4.0
        assert robot.fault
        assert robot.motion().status is MotionStatus.FAILED
        robot.move_relative(np.array([0.01, 0, 0, 0, 0, 0]))  # later commands fail at once
        assert robot.motion().status is MotionStatus.FAILED
