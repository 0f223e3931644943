"""The tools' Franka options: bad combinations and an absent robot give one line and exit 2."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(f"tool_{name}", ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def _exit_code(main, argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse
        return exc.code


@pytest.mark.parametrize(
    ("tool", "argv", "says"),
    [
        ("run", ["insert", "--cell", "ram", "--robot", "franka"], "--robot franka needs --host"),
        ("run", ["insert", "--cell", "ram", "--host", "127.0.0.1"], "--host is for --robot franka"),
        ("run", ["--demo", "robot", "--cell", "ram", "--robot", "franka", "--host", "h"],
         "simulation only"),
        ("teach", ["--cell", "cells/ram.yaml", "--robot", "franka"], "needs --host"),
        ("bench", ["vision", "--host", "127.0.0.1"], "only franka takes --host"),
    ],
)
def test_bad_franka_options_are_one_usage_error(tool, argv, says, capsys):
    assert _exit_code(_tool(tool), argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert says in err[-1]
    assert not any("Traceback" in line for line in err)


def test_no_robot_at_the_address_is_one_error_line(capsys, monkeypatch, tmp_path):
    pytest.importorskip("pylibfranka")
    from skills.robot.franky_sim import free_address

    monkeypatch.chdir(ROOT)
    host = free_address()  # nothing serves there
    runs = tmp_path / "runs"  # not the clone's runs/: a test leaves nothing in the clone
    argv = ["trees/insert.yaml", "--cell", "ram", "--robot", "franka", "--host", host,
            "--motion-only", "--quiet", "--runs", str(runs)]
    assert _tool("run")(argv) == 2
    err = _errors(capsys)
    assert len(err) == 1
    assert err[0].startswith(f"error: cannot connect to the Franka at {host}")
    assert _tool("bench")(["franka", "--host", host, "--cell", "ram"]) == 2
    err = _errors(capsys)
    assert len(err) == 1
    assert err[0].startswith(f"error: cannot connect to the Franka at {host}")


def _errors(capsys) -> list[str]:
    """Standard error's lines, less the one-time note that the 1 kHz loop is being compiled
    (printed when this test is the first to need it)."""
    lines = capsys.readouterr().err.strip().splitlines()
    return [line for line in lines if not line.startswith("compiling ")]


def test_the_realsense_camera_without_its_library_says_how_to_install_it(ram_cell):
    try:
        import pyrealsense2  # noqa: F401

        pytest.skip("pyrealsense2 is installed")
    except ImportError:
        pass
    from skills.errors import RobotError
    from skills.robot.realsense import RealSenseCamera

    with pytest.raises(RobotError, match=r"needs pyrealsense2 .*pip install -e '\.\[realsense\]'"):
        RealSenseCamera(ram_cell)
