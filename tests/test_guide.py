"""Teaching by guiding: the compliant mode, the views derived from a seat, the scripted hand,
the prompts, and the refusals (a bad seat, nobody answering, Ctrl-C), each leaving the arm
holding and nothing written."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from skills.apps.commands.teach import main as teach_main
from skills.apps.prompts import Prompts
from skills.errors import SkillsError
from skills.robot import commands
from skills.teach_views import (
    YAW_RANGE,
    YAW_STEP,
    board_corners,
    derive_views,
    inside_image,
    nearest_whole_board,
    project,
    room_on_moved_boards,
    seat_yaw,
    slot_view_problem,
)
from skills.transforms import inverse, pose_matrix, rotvec
from tests.conftest import ROOT, ideal

SEAT_ERROR_MM = 0.3  # [mm] the recorded seat against the simulator's seated part (the target)
VIEW_ATOL = 0.001  # [m] a derived view against the shipped cell's
VIEW_ANGLE = 1.0  # [deg]
SPEED_RTOL = 0.1  # a push moves the frictionless arm at F / D to this share
HOLD_ATOL = 5e-4  # [m] drift over half a second of holding after guiding
GLOBAL_VIEW_ATOL = 0.02  # [m] RAM's derived global view against its shipped one (0.42 m up)


def _angle(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(rotvec(A[:3, :3] @ B[:3, :3].T))))


def _nominal_seat(cell) -> np.ndarray:
    return cell.board.pose.matrix() @ cell.seated_in_board()


# --- the constants --------------------------------------------------------------------------


def test_the_guiding_damping_moves_the_arm_at_a_tenth_of_a_metre_a_second_under_20_n():
    speed = commands.GUIDE_PUSH / commands.GUIDE_TRANSLATIONAL_DAMPING
    assert speed == pytest.approx(0.1)
    lever = commands.GUIDE_LEVER
    turn = commands.GUIDE_PUSH * lever / commands.GUIDE_ROTATIONAL_DAMPING  # [rad/s]
    assert turn * lever == pytest.approx(0.1)  # the tool point at the lever: no faster
    assert commands.GUIDE_SPEED < commands.GUIDE_SPEED_LIMIT <= 0.25  # ISO 10218-1


# --- the views ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["ram", "ssd"])
def test_the_detailed_view_from_the_nominal_seat_is_the_shipped_cells(name, request):
    cell = request.getfixturevalue(f"{name}_cell")
    board = cell.board.pose.matrix()
    views = derive_views(cell, _nominal_seat(cell))
    assert np.allclose(views.board, board, atol=1e-9)
    shipped = board @ cell.taught.detailed_view.matrix()
    assert np.linalg.norm(views.detailed[:3, 3] - shipped[:3, 3]) < VIEW_ATOL
    assert _angle(views.detailed, shipped) < VIEW_ANGLE
    assert slot_view_problem(cell, views.detailed, board) == ""


@pytest.mark.parametrize("name", ["ram", "ssd"])
def test_the_global_view_looks_down_at_the_whole_board(name, request):
    cell = request.getfixturevalue(f"{name}_cell")
    board = cell.board.pose.matrix()
    seat = _nominal_seat(cell)
    T = derive_views(cell, seat).global_
    assert T[:3, 2] @ -board[:3, 2] == pytest.approx(1.0, abs=1e-9)  # EE z down the normal
    centre = project(cell, T, board[:3, 3][None])[0][0]
    assert centre == pytest.approx([cell.camera.cx, cell.camera.cy], abs=0.5)  # px
    assert inside_image(cell, *project(cell, T, board_corners(cell, board)), 0.1)
    box = cell.safety.workspace
    assert np.all(T[:3, 3] > box.low) and np.all(T[:3, 3] < box.high)
    # the hand turned from the seat by whole steps, to no less room on moved boards
    turn = seat_yaw(board, T) - seat_yaw(board, seat)
    assert turn / YAW_STEP == pytest.approx(round(turn / YAW_STEP), abs=1e-6)
    assert abs(turn) <= YAW_RANGE
    as_at_seat = nearest_whole_board(cell, board, seat_yaw(board, seat))
    assert room_on_moved_boards(cell, board, T) >= room_on_moved_boards(cell, board, as_at_seat)
    assert room_on_moved_boards(cell, board, T) > 0  # inside the workspace wherever the board is


def test_the_global_views_against_the_shipped_ones(ram_cell, ssd_cell):
    """RAM's is the shipped one 16 mm lower (the board fits the image with its margin there);
    the SSD's is turned 15 deg further than the shipped one (-135 deg, not -120, in the
    board's frame: the most room in the workspace on a moved board of the turns from the
    seat's -90 deg in 15 deg steps) and 66 mm higher (the board's diagonal then spans the
    image; the shipped view leaves its corners 25 px from the edge, inside the 10 % margin)."""
    ram_board = ram_cell.board.pose.matrix()
    T = derive_views(ram_cell, _nominal_seat(ram_cell)).global_
    shipped = ram_board @ ram_cell.taught.global_view.matrix()
    assert np.linalg.norm(T[:3, 3] - shipped[:3, 3]) < GLOBAL_VIEW_ATOL
    assert _angle(T, shipped) < VIEW_ANGLE
    ssd_board = ssd_cell.board.pose.matrix()
    T = derive_views(ssd_cell, _nominal_seat(ssd_cell)).global_
    shipped = ssd_board @ ssd_cell.taught.global_view.matrix()
    assert _angle(T, shipped) == pytest.approx(YAW_STEP, abs=VIEW_ANGLE)


def test_the_views_follow_the_seat_wherever_the_board_is(ram_cell):
    moved = pose_matrix((0.03, -0.02, 0.0), (0, 0, 10)) @ _nominal_seat(ram_cell)
    views = derive_views(ram_cell, moved)
    nominal = derive_views(ram_cell, _nominal_seat(ram_cell))
    for a, b in ((views.detailed, nominal.detailed), (views.global_, nominal.global_)):
        local = inverse(views.board) @ a
        assert np.allclose(local, inverse(nominal.board) @ b, atol=1e-6)


def test_a_camera_that_does_not_see_the_slot_is_named(ram_cell):
    import dataclasses

    from skills.cell import Pose

    away = dataclasses.replace(ram_cell.camera, mount=Pose((0.065, 0.0, -0.09), (0, -90, 0)))
    cell = dataclasses.replace(ram_cell, camera=away)
    seat = _nominal_seat(cell)
    with pytest.raises(SkillsError, match="the slot would not be in the camera's image"):
        derive_views(cell, seat)


# --- the checks on a seat, on a robot that only presses -----------------------------------


class _PressingRobot:
    """Presses and reports a given outcome; holds."""

    def __init__(self, reason: str, travel: float):
        from skills.robot.interface import MotionResult, MotionStatus

        self.result = MotionResult("press", MotionStatus.SUCCEEDED, reason, 0.1, travel)
        self.held = 0

    def press(self, force, max_travel, duration):
        self.asked = (force, max_travel, duration)

    def motion(self):
        return self.result

    def state(self):
        from types import SimpleNamespace

        return SimpleNamespace(time=0.0)

    def advance(self, period):
        pass

    def hold(self):
        self.held += 1


def test_a_seat_that_gives_way_when_pressed_is_refused(ram_cell):
    from skills.apps.guided_teach import check_seat

    robot = _PressingRobot("travel", 0.001)
    with pytest.raises(SkillsError, match="^no resistance when pressed: the part moved 1.0 mm"):
        check_seat(robot, ram_cell, _nominal_seat(ram_cell))
    force, travel, _ = robot.asked
    assert force == ram_cell.press.force
    assert travel == pytest.approx(ram_cell.slot.depth - ram_cell.slot.success_depth)
    assert robot.held  # left holding


def test_a_seat_far_from_the_slots_depth_is_refused(ram_cell):
    from skills.apps.guided_teach import check_seat

    above = _nominal_seat(ram_cell) @ pose_matrix((0, 0, -0.008))  # 8 mm short, on something
    with pytest.raises(SkillsError, match="8.0 mm short of the slot's seat along the insertion"):
        check_seat(_PressingRobot("force", 0.0), ram_cell, above)
    assert check_seat(_PressingRobot("force", 0.0001), ram_cell, _nominal_seat(ram_cell)) == 0.0001


def test_a_real_cells_seat_is_judged_by_the_press_alone(ram_cell):
    """A real cell's file gives no board.pose: there is no nominal seat to compare with."""
    import dataclasses

    from skills.apps.guided_teach import check_seat, seat_depth_problem

    real = dataclasses.replace(ram_cell, board=dataclasses.replace(ram_cell.board, pose=None))
    anywhere = _nominal_seat(ram_cell) @ pose_matrix((0.1, 0.05, -0.02))
    assert seat_depth_problem(real, anywhere) == ""
    assert check_seat(_PressingRobot("force", 0.0002), real, anywhere) == 0.0002
    # a file whose board.pose is the simulator's: on a real arm the press alone judges
    assert check_seat(_PressingRobot("force", 0.0002), ram_cell, anywhere, False) == 0.0002
    with pytest.raises(SkillsError, match="along the insertion axis"):
        check_seat(_PressingRobot("force", 0.0002), ram_cell, anywhere)
    with pytest.raises(SkillsError, match="no resistance when pressed"):
        check_seat(_PressingRobot("travel", 0.0015), real, anywhere)


# --- the prompts ----------------------------------------------------------------------------


def test_prompts_read_lines_and_accept_gives_the_default():
    out = io.StringIO()
    prompts = Prompts(io.StringIO("\nY\n"), out, timeout=5.0)
    assert prompts.ask("first?") == ""
    assert prompts.ask("second?") == "y"
    assert out.getvalue() == "first?\nsecond?\n"
    with pytest.raises(SkillsError, match="the input ended before an answer.*pass --yes"):
        prompts.ask("third?")
    assert Prompts(io.StringIO(""), io.StringIO(), accept=True).ask("anything?") == ""


def test_an_unanswered_prompt_times_out_and_keeps_the_robot_watched():
    read, write = os.pipe()  # nobody writes, nobody closes: no answer, no end
    stream = open(read)  # noqa: SIM115 (closed once its reader has seen the end)
    calls = []
    try:
        prompts = Prompts(stream, io.StringIO(), timeout=0.2)
        start = time.monotonic()
        with pytest.raises(SkillsError, match="nobody answered within 0 s.*--timeout S"):
            prompts.ask("well?", idle=lambda: calls.append(1))
        assert time.monotonic() - start < 2.0
    finally:
        os.close(write)  # the end: the reader thread returns
        prompts._reader.join(5.0)
        stream.close()
    assert calls  # the robot was looked at while waiting


@pytest.mark.parametrize("option", [["--yes"], ["--json"], ["--timeout", "5"]])
def test_the_guide_options_need_guide(option, capsys):
    with pytest.raises(SystemExit) as exc:
        teach_main(["--cell", "cells/ram.yaml", *option])
    assert exc.value.code == 2
    assert "are options of --guide" in capsys.readouterr().err


# --- in simulation --------------------------------------------------------------------------


@pytest.mark.sim
def test_a_push_moves_the_compliant_arm_at_force_over_damping_and_off_it_holds(ram_cell):
    from skills.robot.interface import MotionStatus
    from skills.robot.mujoco import MujocoRobot

    cell = ideal(ram_cell, friction=0.0)
    with MujocoRobot(cell, np.random.default_rng(0)) as robot:
        K = robot._loop.K.copy()
        robot.set_guiding(True)
        assert robot.guiding and not robot._loop.K.any()
        robot.move_relative(np.array([0.01, 0, 0, 0, 0, 0]))
        assert robot.motion().status is MotionStatus.FAILED
        assert "being guided by hand" in robot.motion().reason
        with pytest.raises(SkillsError, match="being guided"):
            robot.set_stiffness(1000.0, 100.0)
        hand = robot.model.body("hand").id
        push = 10.0  # [N] along base x, at the tool point
        for _ in range(60):
            tcp = robot.data.site("tcp").xpos
            robot.data.xfrc_applied[hand, :3] = (push, 0.0, 0.0)
            robot.data.xfrc_applied[hand, 3:] = np.cross(tcp - robot.data.xipos[hand], (push, 0, 0))
            robot.advance(0.01)
        speed = robot.state().twist_ee_in_base[0]
        assert speed == pytest.approx(push / commands.GUIDE_TRANSLATIONAL_DAMPING, rel=SPEED_RTOL)
        robot.data.xfrc_applied[hand] = 0.0
        robot.set_guiding(False)
        assert np.array_equal(robot._loop.K, K)
        assert np.allclose(robot._loop.T_sp, robot.state().pose_ee_in_base)  # no jump
        robot.advance(0.3)  # the push's momentum spent
        held = robot.state().pose_ee_in_base[:3, 3]
        robot.advance(0.5)
        assert np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - held) < HOLD_ATOL


@pytest.mark.sim
def test_an_arm_guided_too_fast_goes_stiff_and_says_why(ram_cell):
    from skills.robot.mujoco import MujocoRobot

    with MujocoRobot(ideal(ram_cell), np.random.default_rng(0)) as robot:
        robot.set_guiding(True)
        hand = robot.model.body("hand").id
        for _ in range(100):
            robot.data.xfrc_applied[hand, :3] = (0.0, 80.0, 0.0)  # a shove: 0.4 m/s
            robot.advance(0.01)
            if not robot.guiding:
                break
        robot.data.xfrc_applied[hand] = 0.0
        assert not robot.guiding
        assert robot.stops()[-1].startswith("guiding stopped: the arm was guided at 0.2")
        assert "faster than 0.25 m/s (ISO 10218-1's reduced speed)" in robot.stops()[-1]


def _guide_json(capsys, argv) -> tuple[int, dict | None, str]:
    code = teach_main(argv)
    out, err = capsys.readouterr()
    return code, (json.loads(out) if out.strip() else None), err


@pytest.mark.sim
@pytest.mark.parametrize("name", ["ram", "ssd"])
def test_the_scripted_hand_seats_the_part_and_the_seat_is_recorded(name, tmp_path, capsys):
    folder = tmp_path / name
    argv = ["--cell", f"cells/{name}.yaml", "--guide", "--yes", "--json", "--out", str(folder)]
    code, result, err = _guide_json(capsys, argv)
    assert code == 0, err
    assert set(result) == {"seat_error_mm", "global_view", "detailed_view", "seat", "teach_dir"}
    assert result["seat_error_mm"] <= SEAT_ERROR_MM
    assert "guiding: lowering the part into its slot" in err  # the progress lines, on stderr
    taught = json.loads((folder / "teach.json").read_text())
    seat = np.array(taught["T_seated"])
    assert seat[:3, 3] == pytest.approx(result["seat"]["xyz"], abs=1e-5)
    assert (folder / "features.png").exists()


@pytest.mark.sim
def test_the_prompts_drive_the_guided_teach_and_a_no_writes_nothing(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "ram"
    argv = ["--cell", "cells/ram.yaml", "--guide", "--out", str(folder)]
    monkeypatch.setattr(sys, "stdin", io.StringIO("\nmaybe\nn\n"))
    assert teach_main(argv) == 2
    out, err = capsys.readouterr()
    assert "press Enter to record the seat" in err
    assert "Teach these views (what they show: " in err
    assert "answer y or n, not 'maybe'" in out
    assert err.strip().splitlines()[-1] == (
        "error: nothing taught: the views were declined; the arm holds there"
    )
    assert not folder.exists()


@pytest.mark.sim
def test_a_part_held_above_its_slot_is_refused_and_the_arm_holds(ram_cell):
    from skills.apps.guided_teach import ScriptedHand, teach_by_guiding
    from skills.robot.mujoco import taught_robot

    lines = []
    with taught_robot(ram_cell, 0) as robot:
        hand = ScriptedHand(robot, lines.append, goal_height=0.01)  # 10 mm over the opening
        with pytest.raises(SkillsError, match="^no resistance when pressed: the part moved 1.0"):
            teach_by_guiding(robot, ram_cell, hand, Prompts(accept=True), lines.append)
        assert not robot.guiding
        assert np.array_equal(robot._loop.K[:3], [ram_cell.controller.translational_stiffness] * 3)
        assert not robot.data.xfrc_applied.any()  # the hand let go
        held = robot.state().pose_ee_in_base[:3, 3]
        robot.advance(0.5)
        assert np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - held) < HOLD_ATOL
        assert robot.truth().inserted_depth < 0  # it never went in


@pytest.mark.sim
def test_ctrl_c_while_guiding_leaves_the_arm_holding(ram_cell, monkeypatch):
    from skills.apps.guided_teach import ScriptedHand, teach_by_guiding
    from skills.robot.mujoco import taught_robot

    with taught_robot(ram_cell, 0) as robot:
        advance = robot.advance
        calls = []

        def interrupted(period):
            calls.append(period)
            if len(calls) == 100:  # a second into guiding
                raise KeyboardInterrupt
            advance(period)

        monkeypatch.setattr(robot, "advance", interrupted)
        hand = ScriptedHand(robot, lambda line: None)
        with pytest.raises(KeyboardInterrupt):
            teach_by_guiding(robot, ram_cell, hand, Prompts(accept=True), lambda line: None)
        monkeypatch.setattr(robot, "advance", advance)
        assert not robot.guiding
        assert not robot.data.xfrc_applied.any()
        robot.advance(0.3)
        held = robot.state().pose_ee_in_base[:3, 3]
        robot.advance(0.5)
        assert np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - held) < HOLD_ATOL


@pytest.mark.sim
def test_ctrl_c_at_a_prompt_exits_130_and_writes_nothing(tmp_path):
    folder = tmp_path / "ram"
    argv = [sys.executable, "tools/teach.py", "--cell", "cells/ram.yaml", "--guide"]
    proc = subprocess.Popen(
        [*argv, "--out", str(folder)],
        cwd=ROOT,
        stdin=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        # as from a terminal, even if the suite runs where SIGINT is ignored (a background job)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        err = ""
        while "press Enter to record the seat" not in err:
            line = proc.stderr.readline()
            assert line, f"the tool ended early: {err}"
            err += line
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    assert rest.strip().splitlines()[-1] == "interrupted: nothing taught; the arm holds where it is"
    assert not folder.exists()


@pytest.mark.sim
def test_a_global_view_guided_to_by_hand_replaces_the_derived_one(ram_cell):
    from skills.apps.guided_teach import ScriptedHand, teach_by_guiding
    from skills.robot.mujoco import taught_robot
    from skills.teach_views import derive_views

    class ViewGuidingHand(ScriptedHand):
        """The scripted hand, and a person who then pushes the arm 1-2 cm along base y."""

        can_guide_views = True

        def guide_view(self, robot, prompts, idle):
            hand = robot.model.body("hand").id
            for _ in range(30):
                robot.data.xfrc_applied[hand, :3] = (0.0, 10.0, 0.0)
                robot.advance(0.01)
            robot.data.xfrc_applied[hand] = 0.0
            robot.advance(0.2)
            prompts.ask("Enter when there")

    lines = []
    answers = io.StringIO("\ng\n\ny\n")  # record; guide a better view; there; teach them
    with taught_robot(ram_cell, 0) as robot:
        hand = ViewGuidingHand(robot, lines.append)
        guided = teach_by_guiding(
            robot, ram_cell, hand, Prompts(answers, io.StringIO()), lines.append
        )
    derived = derive_views(ram_cell, guided.T_seat).global_
    moved = guided.frames["global"].pose_ee_in_base[:3, 3] - derived[:3, 3]
    assert 0.005 < moved[1] < 0.03  # [m] where the hand took it, not the derived view
    assert abs(moved[0]) < 0.005


@pytest.mark.parametrize(
    ("files", "force", "says"),
    [
        (
            {"notes.txt": "mine"},
            True,
            "holds files that are not teach data, which teaching "
            "would replace; give a new or empty folder with --out",
        ),
        ({"teach.json": "{}"}, False, "teach data exists; pass --force to replace it"),
    ],
)
def test_a_teach_folder_is_replaced_only_when_it_holds_teach_data(
    tmp_path, capsys, files, force, says
):
    folder = tmp_path / "out"
    folder.mkdir()
    for name, text in files.items():
        (folder / name).write_text(text)
    argv = ["--cell", "cells/ram.yaml", "--guide", "--yes", "--out", str(folder)]
    assert teach_main([*argv, *(["--force"] if force else [])]) == 2
    assert capsys.readouterr().err.strip() == f"error: {folder}: {says}"
    assert {p.name: p.read_text() for p in folder.iterdir()} == files  # nothing lost


@pytest.mark.sim
def test_an_empty_folder_takes_teach_data(tmp_path, capsys):
    folder = tmp_path / "made-for-it"
    folder.mkdir()
    assert teach_main(["--cell", "cells/ram.yaml", "--guide", "--yes", "--out", str(folder)]) == 0
    assert (folder / "teach.json").exists(), capsys.readouterr().err
