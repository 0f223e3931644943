"""franky-sim, the libfranka network protocol served by a simulated FR3, as a process of its own.

It serves on fixed ports (1337, 1338), so a free endpoint is a free loopback address. It is
ready once it prints ``Connect to the server using``; it is stopped by its PID (SIGTERM, then
SIGKILL). A client in the server's own Python process would dead-lock on the interpreter lock,
and a probe that connects counts as its one client, so neither is done.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

from skills.errors import RobotError

READY = "Connect to the server using"
START_TIMEOUT = 30.0  # [s]
SERVER_PRIORITY = 70  # below the client's control loop (80)


def free_address() -> str:
    """A loopback address whose port 1337 is free."""
    for last in range(20, 250):
        host = f"127.0.0.{last}"
        with socket.socket() as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((host, 1337))
            except OSError:
                continue
            return host
    raise RobotError("no free loopback address for franky-sim (127.0.0.20-249 are all taken)")


def _executable() -> str:
    beside = Path(sys.executable).with_name("franky-sim")  # the venv's, if not on PATH
    exe = shutil.which("franky-sim") or (str(beside) if beside.exists() else None)
    if exe is None:
        raise RobotError("franky-sim is not installed: pip install -e '.[franka]'")
    return exe


class FrankySim:
    """Start franky-sim on a free loopback address; stop it on leaving the ``with`` block.

    Args:
        realtime: run the server at a realtime priority if the system allows it, so that the
            client's timing is measured rather than the simulated robot's.
    """

    def __init__(self, realtime: bool = True):
        self.host = free_address()
        self.priority = "normal"
        self._lines: list[str] = []
        self.process = subprocess.Popen(
            [_executable(), "-s", "mujoco", "--hostname", self.host],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            start_new_session=True,
        )
        ready = threading.Event()

        def drain():
            for line in self.process.stdout:
                self._lines = (self._lines + [line.rstrip()])[-20:]
                if READY in line:
                    ready.set()

        threading.Thread(target=drain, daemon=True).start()
        if not ready.wait(START_TIMEOUT):
            self.stop()
            tail = "\n".join(self._lines[-5:])
            raise RobotError(f"franky-sim did not start within {START_TIMEOUT:.0f} s:\n{tail}")
        if realtime:
            self.priority = self._raise_priority()

    def _raise_priority(self) -> str:
        try:
            for task in os.listdir(f"/proc/{self.process.pid}/task"):
                os.sched_setscheduler(int(task), os.SCHED_FIFO, os.sched_param(SERVER_PRIORITY))
            return f"SCHED_FIFO {SERVER_PRIORITY}"
        except (AttributeError, OSError):
            return "normal (no permission for a realtime priority)"

    def kill(self) -> None:
        """Kill the server at once (a robot lost mid-motion)."""
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGKILL)
            self.process.wait(5.0)

    def stop(self) -> None:
        """Stop the server: SIGTERM, then SIGKILL if it has not ended within 5 s. (A simulator
        needs no clean shutdown; on SIGINT, its Ctrl+C, it often ended only at the 5 s.)"""
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(5.0)
            except subprocess.TimeoutExpired:
                self.kill()

    def __enter__(self) -> FrankySim:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
