"""Hand-eye calibration: the target, the solvers on synthetic views, the cell file's mount lines,
and the whole tool on the simulated cell and through the Franka backend on franky-sim."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from skills.apps import calibrate as cal
from skills.apps.commands import calibrate as command
from skills.cell import load_cell
from skills.control.model import ArmModel
from skills.errors import ConfigError
from skills.robot.interface import MotionStatus
from skills.transforms import (
    inverse,
    make_transform,
    pose_distance,
    pose_matrix,
    pose_record,
    rotvec_matrix,
)
from skills.vision import charuco, handeye

ROOT = Path(__file__).resolve().parents[1]
TRUE_MOUNT = pose_matrix((0.0671, 0.0013, -0.0874), (0.9, -24.2, 1.4))
K = np.array([[615.0, 0, 320.0], [0, 615.0, 240.0], [0, 0, 1.0]])


def _copy_cell(tmp_path: Path, text_edit=None) -> Path:
    folder = tmp_path / "cell"
    folder.mkdir()
    shutil.copytree(ROOT / "cells" / "assets", folder / "assets")
    text = (ROOT / "cells" / "ram.yaml").read_text()
    path = folder / "ram.yaml"
    path.write_text(text_edit(text) if text_edit else text)
    return path


def _synthetic_views(cell, n=15, noise_px=0.05, seed=1, camera=K):
    """EE poses around the target and the corners a pinhole ``camera`` sees from each."""
    rng = np.random.default_rng(seed)
    T_target = charuco.target_matrix(cell.calibration)
    corners = charuco.corners_in_target(cell.calibration.target)
    poses, detections = [], []
    for T_cam in cal.candidate_views(cell, ArmModel(), (320.0, 240.0), n):
        T_ee = T_target @ T_cam @ inverse(TRUE_MOUNT)
        uv = charuco.project(camera, inverse(T_ee @ TRUE_MOUNT) @ T_target, corners)
        poses.append(T_ee)
        detections.append(
            charuco.Detection(
                np.arange(len(corners)), uv + rng.normal(0, noise_px, uv.shape), corners
            )
        )
    return poses, detections


# --- the target ---------------------------------------------------------------------------


def test_the_printed_target_is_found_and_its_pose_recovered(ram_cell):
    """The target's image, seen through a known pose (a homography of the print), gives back
    that pose from its corners."""
    target = ram_cell.calibration.target
    px_per_m = 8000.0
    printed = charuco.image(target, px_per_m)
    sx, sy = charuco.size(target)
    T_target_in_cam = pose_matrix((0.01, -0.005, 0.38), (170, 12, 25))
    # print pixel (col, row) -> target frame (x, y) -> image
    to_target = np.array([[1 / px_per_m, 0, -sx / 2], [0, -1 / px_per_m, sy / 2], [0, 0, 1]])
    R, t = T_target_in_cam[:3, :3], T_target_in_cam[:3, 3]
    H = K @ np.column_stack([R[:, 0], R[:, 1], t]) @ to_target
    frame = cv2.warpPerspective(
        printed, H, (640, 480), flags=cv2.INTER_AREA, borderValue=(200,) * 3
    )
    found = charuco.detect(target, frame)
    assert found is not None and len(found.ids) == 24
    pose = charuco.target_pose(found, K)
    assert pose.reprojection_px < 0.5
    assert np.linalg.norm(pose.T_target_in_cam[:3, 3] - t) < 1e-3
    assert np.allclose(pose.T_target_in_cam[:3, :3], R, atol=5e-3)


def test_a_frame_without_the_target_has_no_detection(ram_cell):
    gray = np.full((480, 640, 3), 128, np.uint8)
    assert charuco.detect(ram_cell.calibration.target, gray) is None


# --- the solvers ----------------------------------------------------------------------------


def test_every_method_solves_clean_views_and_the_refinement_finds_the_mount(ram_cell):
    poses, detections = _synthetic_views(ram_cell)
    seen = [charuco.target_pose(d, K).T_target_in_cam for d in detections]
    solutions = handeye.solve_all(poses, seen, detections, K)
    assert {s.method for s in solutions} >= {"tsai", "park", "horaud", "daniilidis"}
    assert [s.residual.reprojection_px for s in solutions] == sorted(
        s.residual.reprojection_px for s in solutions
    )
    best, K_found = handeye.refine(solutions[0], poses, seen, detections, K)
    mm, deg = pose_distance(best.T_cam_ee, TRUE_MOUNT)
    linear_mm, linear_deg = pose_distance(solutions[0].T_cam_ee, TRUE_MOUNT)
    assert mm < linear_mm and deg < linear_deg
    assert mm < 0.3 and deg < 0.02
    assert best.residual.reprojection_px < 0.1  # the corners' noise, 0.05 px a coordinate
    assert np.allclose(K_found, K, rtol=1e-3)


def test_a_focal_length_a_percent_off_is_found_with_the_mount(ram_cell):
    """The views are made with a camera whose focal length is 1 % longer than the cell says."""
    true_K = K.copy()
    true_K[0, 0] = true_K[1, 1] = 621.15
    poses, detections = _synthetic_views(ram_cell, camera=true_K)
    result = cal.solve(ram_cell, poses, detections, len(poses))
    mm, deg = pose_distance(result.T_cam_ee, TRUE_MOUNT)
    assert mm < 0.3 and deg < 0.05
    assert result.K[0, 0] == pytest.approx(621.15, rel=1e-3)


def test_views_turning_about_one_axis_are_refused_as_degenerate(ram_cell):
    T_target = charuco.target_matrix(ram_cell.calibration)
    poses, detections = [], []
    corners = charuco.corners_in_target(ram_cell.calibration.target)
    down = cal.down_camera(ram_cell, ArmModel())
    for k in range(14):  # every view rolled about the optical axis only
        T_cam = cal.camera_view(
            ram_cell, down, np.array([0, 0, 1.0]), np.radians(4 * k - 26), (320, 240)
        )
        T_ee = T_target @ T_cam @ inverse(TRUE_MOUNT)
        uv = charuco.project(K, inverse(T_ee @ TRUE_MOUNT) @ T_target, corners)
        poses.append(T_ee)
        detections.append(charuco.Detection(np.arange(len(corners)), uv, corners))
    with pytest.raises(cal.CalibrationError, match="degenerate views"):
        cal.solve(ram_cell, poses, detections, len(poses))


def test_views_that_disagree_are_refused_as_untrustworthy(ram_cell):
    """The camera was knocked on its mount half-way through: no one mount explains the views."""
    poses, detections = _synthetic_views(ram_cell)
    knocked = make_transform(rotvec_matrix([0.0, 0.01, 0.0]), [0.003, 0.0, 0.0])
    for i in range(7, len(poses)):
        poses[i] = poses[i] @ knocked
    with pytest.raises(cal.CalibrationError, match="too large to trust"):
        cal.solve(ram_cell, poses, detections, len(poses))


def test_the_planned_views_spread_the_rotation_axes_and_the_distance(ram_cell):
    views = cal.candidate_views(ram_cell, ArmModel(), (420.0, 240.0), 20)
    largest, smallest = handeye.rotation_spread(views)
    assert smallest > 2 * cal.MIN_ROTATION_SPREAD_DEG
    distance = [np.linalg.norm(v[:3, 3]) for v in views]
    assert max(distance) / min(distance) > 1.3
    for view in views:  # each puts the target's centre on the aimed pixel
        uv = charuco.project(K, inverse(view), np.zeros((1, 3)))[0]
        assert np.allclose(uv, (420.0, 240.0), atol=1e-6)


# --- the cell file --------------------------------------------------------------------------


def test_write_mount_changes_only_the_mount_numbers(tmp_path):
    path = _copy_cell(tmp_path)
    before = path.read_text()
    cal.write_mount(path, TRUE_MOUNT)
    after = path.read_text()
    old_line = "  mount: {xyz: [0.065, 0.0, -0.09], rpy_deg: [0, -25, 0]}"
    new = pose_record(TRUE_MOUNT)
    new_line = f"  mount: {{xyz: {new['xyz']}, rpy_deg: {new['rpy_deg']}}}"
    assert after == before.replace(old_line, new_line)
    mount = load_cell(path).camera.mount
    assert pose_distance(mount.matrix(), TRUE_MOUNT)[0] < 0.01  # written to 10 um


def test_write_mount_keeps_a_block_mapping_and_its_comments(tmp_path):
    block = (
        "  mount:                 # from the bracket's drawing\n"
        "    xyz:                 # m\n"
        "      - 0.065\n"
        "      - 0.0\n"
        "      - -0.09\n"
        "    rpy_deg: [0, -25, 0] # deg\n"
    )
    path = _copy_cell(
        tmp_path,
        lambda text: text.replace(
            "  mount: {xyz: [0.065, 0.0, -0.09], rpy_deg: [0, -25, 0]}\n", block
        ),
    )
    cal.write_mount(path, TRUE_MOUNT)
    text = path.read_text()
    assert "# from the bracket's drawing" in text and "    rpy_deg: [0.9, -24.2, 1.4] # deg" in text
    assert pose_distance(load_cell(path).camera.mount.matrix(), TRUE_MOUNT)[0] < 0.01


def test_write_mount_into_a_file_that_is_no_cell_writes_nothing(tmp_path):
    path = _copy_cell(tmp_path, lambda text: text.replace("  fx: 615.0", "  fx: -615.0"))
    before = path.read_bytes()
    with pytest.raises(ConfigError, match="camera.fx"):
        cal.write_mount(path, TRUE_MOUNT)
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["assets", "ram.yaml"]


def test_a_cell_file_without_a_mount_is_one_error(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("camera: {fx: 1}\n")
    with pytest.raises(ConfigError, match="no camera.mount"):
        cal.write_mount(path, TRUE_MOUNT)


@pytest.mark.parametrize(
    ("edit", "says"),
    [
        (("squares: [7, 5]", "squares: [2, 5]"), "calibration.target.squares must be at least 3"),
        (("marker: 0.022", "marker: 0.031"), "calibration.target.marker must be smaller"),
        (("DICT_4X4_50", "DICT_4X4_5"), "calibration.target.dictionary must be one of"),
        (("squares: [7, 5]", "squares: [15, 9]"), "has 50 markers"),
        (("square: 0.030 ", "square: -0.030 "), "calibration.target.square must be > 0"),
    ],
)
def test_bad_calibration_sections_name_file_line_and_key(tmp_path, edit, says):
    path = _copy_cell(tmp_path, lambda text: text.replace(*edit))
    with pytest.raises(ConfigError, match=says) as error:
        load_cell(path)
    assert str(error.value).startswith(f"{path}:")


# --- the command line -----------------------------------------------------------------


def _run(argv, capsys) -> tuple[int, str, str]:
    try:
        code = command.main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--poses", "8"], "--poses must be at least 12"),
        (["--robot", "franka"], "needs --host"),
        (["--robot", "franka", "--host", "h", "--true-mount-offset", "5", "2"], "simulated cell"),
        (["--true-mount-offset", "-1", "2"], "MM DEG >= 0"),
    ],
)
def test_bad_options_are_one_usage_error(argv, says, capsys):
    code, _, err = _run(["--cell", "cells/ram.yaml", *argv], capsys)
    assert code == 2 and says in err.strip().splitlines()[-1]


def test_a_cell_without_a_calibration_section_is_refused(tmp_path, capsys):
    def drop(text):
        start = text.index("\ncalibration:")
        return text[:start] + text[text.index("\ncontroller:") :]

    path = _copy_cell(tmp_path, drop)
    code, _, err = _run(["--cell", str(path)], capsys)
    assert code == 2
    assert err.strip() == (
        f"error: {path}: the cell has no calibration: section (the target and where it lies); "
        "see docs/setting-up.md"
    )


# --- on the simulated cell -------------------------------------------------------------


@pytest.mark.sim
def test_the_tool_calibrates_a_mount_5_mm_and_2_deg_off_and_writes_it(tmp_path, capsys):
    path = _copy_cell(tmp_path)
    before = path.read_text()
    argv = ["--cell", str(path), "--true-mount-offset", "5", "2", "--write", "--json"]
    argv += ["--runs", str(tmp_path / "runs")]
    code, out, err = _run(argv, capsys)
    assert code == 0, err
    report = json.loads(out)  # one JSON object, the human lines on stderr
    assert {"mount_error_mm", "mount_error_deg", "reprojection_px", "poses_used", "method"} <= set(
        report
    )
    assert report["mount_error_mm"] <= 0.3 and report["mount_error_deg"] <= 0.1
    assert report["poses_used"] >= cal.MIN_VIEWS
    assert set(report["methods"]) >= set(handeye.METHODS)
    assert "view 15/15" in err and "against the simulator's true mount" in err
    folder = Path(report["run_dir"])
    assert folder.parent == tmp_path / "runs"
    assert json.loads((folder / "calibration.json").read_text())["mount"] == report["mount"]
    picture = cv2.imread(str(folder / "calibration.png"))
    assert picture.shape == (3 * 240, 5 * 320, 3)  # 15 views, 5 a row
    written = load_cell(path).camera.mount
    assert [list(written.xyz), list(written.rpy_deg)] == [
        report["mount"]["xyz"],
        report["mount"]["rpy_deg"],
    ]
    changed = [
        (a, b)
        for a, b in zip(before.splitlines(), path.read_text().splitlines(), strict=True)
        if a != b
    ]
    assert len(changed) == 1 and changed[0][0].startswith("  mount:")


class _Blind:
    """A robot whose camera sees nothing (a black frame) from the ``from_view``-th frame on."""

    def __init__(self, robot, from_view):
        self.robot, self.from_view, self.frames = robot, from_view, 0

    def __getattr__(self, name):
        return getattr(self.robot, name)

    def capture(self):
        frame = self.robot.capture()
        self.frames += 1
        if self.frames > self.from_view:
            return dataclasses.replace(frame, rgb=np.zeros_like(frame.rgb))
        return frame


def _assert_holding(robot):
    assert robot.motion().status is not MotionStatus.RUNNING
    pose = robot.state().pose_ee_in_base
    robot.advance(0.5)
    assert np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - pose[:3, 3]) < 5e-4


@pytest.mark.sim
@pytest.mark.parametrize(
    ("blind_from", "says"),
    [(1, "no target in view"), (8, "too few detections: the target was found in 7 of 15")],
)
def test_a_target_not_seen_is_one_error_and_the_arm_holds(ram_cell, blind_from, says):
    robot, _ = cal.sim_robot(ram_cell, 0)
    with robot:
        with pytest.raises(cal.CalibrationError, match=says):
            cal.calibrate(_Blind(robot, blind_from), ram_cell, 15, progress=lambda _: None)
        _assert_holding(robot)


@pytest.mark.sim
def test_a_target_out_of_reach_is_refused_before_the_arm_goes_there(ram_cell):
    far = dataclasses.replace(
        ram_cell.calibration,
        pose=dataclasses.replace(ram_cell.calibration.pose, xyz=(0.95, 0.6, 0.05)),
    )
    cell = dataclasses.replace(ram_cell, calibration=far)
    robot, _ = cal.sim_robot(cell, 0)
    with robot:
        with pytest.raises(cal.CalibrationError, match="out of reach: the view 0.4 m above"):
            cal.calibrate(robot, cell, 15, progress=lambda _: None)
        _assert_holding(robot)


# --- through the Franka backend on franky-sim ------------------------------------------


@pytest.mark.franky
def test_the_tool_calibrates_through_the_franka_backend_on_franky_sim(tmp_path, capsys):
    pytest.importorskip("pylibfranka")
    from skills.robot.franky_sim import FrankySim

    path = _copy_cell(tmp_path)
    with FrankySim() as server:
        argv = ["--cell", str(path), "--robot", "franka", "--host", server.host]
        argv += ["--runs", str(tmp_path / "runs")]
        code, out, err = _run([*argv, "--camera", "scene", "--poses", "12", "--json"], capsys)
    assert code == 0, err
    report = json.loads(out)
    assert report["poses_used"] == 12
    assert report["mount_error_mm"] <= 0.5 and report["mount_error_deg"] <= 0.1
    assert not report["written"]


def test_a_misplaced_corner_is_dropped_and_the_rest_solved_again(ram_cell):
    poses, detections = _synthetic_views(ram_cell, noise_px=0.03)
    clean = cal.solve(ram_cell, poses, detections, len(poses))
    bad = detections[4]
    points = bad.image_points.copy()
    points[3] += (2.5, -1.5)  # a corner the detector put 3 px off
    detections[4] = bad._replace(image_points=points)
    result = cal.solve(ram_cell, poses, detections, len(poses))
    assert result.corners_dropped == 1
    assert pose_distance(result.T_cam_ee, clean.T_cam_ee)[0] < 0.02
