"""Vision: back-projection, rigid fits, RANSAC, the PBVS law, and locate on rendered frames."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from skills.errors import VisionError
from skills.transforms import inverse, make_transform, pose_matrix, rotvec, rotvec_matrix
from skills.vision import (
    Features,
    back_project,
    camera_twist_to_ee,
    draw_located,
    ee_error_from_camera,
    fit_rigid,
    fit_rigid_batch,
    keyframe,
    locate,
    match,
    pbvs_velocity,
    ransac_rigid,
    visual_error,
)
from skills.vision.frames import RGBDFrame
from skills.vision.pbvs import inlier_threshold

EXACT_ATOL = 1e-9  # [m, rad] noise-free fits
RANSAC_NOISE = 2e-4  # [m] inlier noise of the synthetic RANSAC test
RANSAC_THRESHOLD = 2e-3  # [m]
RANSAC_POS_ATOL = 2e-4  # [m]
RANSAC_ROT_ATOL = 0.05  # [deg]
# Located against the motion computed from the two EE poses and the *calibrated* mount. The
# cell's calibration error (mount 1 mm and 0.3 deg per axis, focal 1 %) is in the rendered
# frames, so the camera truly moved by the conjugate of that motion by the mount error: for
# 2.3 cm and 5 deg this differs by up to 0.3 mm and 0.04 deg, and the focal error scales the
# lateral part by up to 1 % (0.2 mm). The rest is depth noise and keypoint placement: over 60
# frames per view (docs/vision.md) at most 1.34 mm / 0.10 deg in the global view, 0.33 mm /
# 0.09 deg in the detailed one. A rough locate needs the slot inside the detailed view.
LOCATE_POS_ATOL = 2e-3  # [m]
LOCATE_ROT_ATOL = 0.5  # [deg]
TWIST_STEP = 1e-3  # [s] time a twist is applied for in the numerical check
TWIST_ATOL = 1e-6  # [m, rad] its second-order error is ~5e-8 here, the lever arm term 1e-4
PBVS_TIME_CONSTANTS = 5.0  # servo for this many 1/gain
PBVS_REMAINING = 0.01  # of the initial error left after that (e^-5 = 0.0067)
PBVS_PATH_ATOL = 1e-4  # [m] camera centre off the straight line to the taught one
SEED = 7

OFFSETS = {
    "slide 2 cm, yaw 5 deg": pose_matrix([0.02, 0.0, 0.0], [0.0, 0.0, 5.0]),
    "lift 1 cm, tilt 3 deg, yaw -4 deg": pose_matrix([-0.005, 0.01, -0.01], [3.0, -2.0, -4.0]),
}
VIEWS = ("global_view", "detailed_view")


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    return rotvec_matrix(rng.normal(size=3))


def angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(rotvec(R))))


# --- back-projection and fits ----------------------------------------------------------------


def test_back_project_inverts_the_projection():
    K = np.array([[615.0, 0.0, 320.0], [0.0, 610.0, 240.0], [0.0, 0.0, 1.0]])
    depth = np.full((480, 640), 0.3, np.float32)
    pixels = np.array([[100.0, 50.0], [320.0, 240.0], [600.0, 400.0]])
    xyz, kept = back_project(pixels, depth, K)
    assert kept.all()
    projected = xyz[:, :2] / xyz[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    np.testing.assert_allclose(projected, pixels, atol=1e-6)
    np.testing.assert_allclose(xyz[:, 2], 0.3, atol=1e-6)


def test_back_project_drops_pixels_without_depth_and_ignores_dropped_neighbours():
    K = np.array([[600.0, 0.0, 10.0], [0.0, 600.0, 10.0], [0.0, 0.0, 1.0]])
    depth = np.full((20, 20), 0.25, np.float32)
    depth[4:7, 4:7] = 0.0  # a whole window without depth
    depth[14, 14] = np.nan  # one bad pixel inside an otherwise good window
    depth[13, 15] = 0.0
    xyz, kept = back_project(np.array([[5.0, 5.0], [14.0, 14.0]]), depth, K)
    assert kept.tolist() == [False, True]
    assert np.isnan(xyz[0]).all()
    assert xyz[1, 2] == pytest.approx(0.25)


def test_kabsch_recovers_a_known_transform_exactly(rng):
    R, t = random_rotation(rng), rng.uniform(-0.1, 0.1, 3)
    P = rng.uniform(-0.2, 0.2, (30, 3))
    T = fit_rigid(P, P @ R.T + t)
    np.testing.assert_allclose(T[:3, :3], R, atol=EXACT_ATOL)
    np.testing.assert_allclose(T[:3, 3], t, atol=EXACT_ATOL)


def test_batched_kabsch_equals_one_at_a_time(rng):
    P = rng.uniform(-0.2, 0.2, (5, 8, 3))
    Q = rng.uniform(-0.2, 0.2, (5, 8, 3))
    R, t = fit_rigid_batch(P, Q)
    for b in range(5):
        T = fit_rigid(P[b], Q[b])
        np.testing.assert_allclose(R[b], T[:3, :3], atol=EXACT_ATOL)
        np.testing.assert_allclose(t[b], T[:3, 3], atol=EXACT_ATOL)


def test_kabsch_recovers_a_transform_of_planar_points(rng):
    # A planar set leaves the third singular vector's sign free: without the guard the fit
    # can come out as a reflection.
    R, t = random_rotation(rng), rng.uniform(-0.1, 0.1, 3)
    P = np.column_stack([rng.uniform(-0.1, 0.1, (20, 2)), np.zeros(20)])
    T = fit_rigid(P, P @ R.T + t)
    np.testing.assert_allclose(T[:3, :3], R, atol=EXACT_ATOL)


def test_reflection_guard_returns_a_rotation_for_mirrored_points(rng):
    P = rng.uniform(-0.1, 0.1, (20, 3))
    mirrored = P * [1.0, 1.0, -1.0]
    T = fit_rigid(P, mirrored)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=EXACT_ATOL)


def synthetic_pairs(rng, n=200, outlier_fraction=0.4):
    R, t = random_rotation(rng), rng.uniform(-0.05, 0.05, 3)
    P = rng.uniform([-0.15, -0.1, 0.3], [0.15, 0.1, 0.6], (n, 3))
    Q = P @ R.T + t + rng.normal(0.0, RANSAC_NOISE, (n, 3))
    outliers = rng.permutation(n)[: int(outlier_fraction * n)]
    Q[outliers] = rng.uniform([-0.15, -0.1, 0.3], [0.15, 0.1, 0.6], (len(outliers), 3))
    truth = np.ones(n, bool)
    truth[outliers] = False
    return P, Q, make_transform(R, t), truth


def test_ransac_recovers_a_transform_with_40_percent_outliers(rng):
    P, Q, T_true, truth = synthetic_pairs(rng)
    fit = ransac_rigid(P, Q, np.random.default_rng(SEED), RANSAC_THRESHOLD)
    np.testing.assert_allclose(fit.T[:3, 3], T_true[:3, 3], atol=RANSAC_POS_ATOL)
    assert angle_deg(fit.T[:3, :3].T @ T_true[:3, :3]) < RANSAC_ROT_ATOL
    assert np.array_equal(fit.inliers, truth)
    assert fit.rms < RANSAC_THRESHOLD


def test_ransac_is_deterministic_for_a_seed(rng):
    P, Q, _, _ = synthetic_pairs(rng)
    a = ransac_rigid(P, Q, np.random.default_rng(SEED), RANSAC_THRESHOLD)
    b = ransac_rigid(P, Q, np.random.default_rng(SEED), RANSAC_THRESHOLD)
    np.testing.assert_array_equal(a.T, b.T)


def test_ransac_gives_up_on_collinear_or_too_few_points():
    line = np.outer(np.linspace(0.0, 0.2, 30), [1.0, 0.5, 0.0]) + [0.0, 0.0, 0.4]
    rng = np.random.default_rng(SEED)
    assert ransac_rigid(line, line + 0.01, rng, RANSAC_THRESHOLD) is None
    assert ransac_rigid(line[:2], line[:2], rng, RANSAC_THRESHOLD) is None


def test_inlier_threshold_grows_with_depth():
    near, far = inlier_threshold(np.array([0.13, 0.5]), 615.0)
    assert 0.8e-3 < near < 1.5e-3
    assert 4e-3 < far < 6e-3


def test_match_keeps_each_train_feature_once():
    rng = np.random.default_rng(SEED)
    train = Features(rng.uniform(0, 600, (50, 2)), rng.integers(0, 256, (50, 32), np.uint8))
    query = Features(train.points[[3, 3, 7]], train.descriptors[[3, 3, 7]])
    pairs = match(query, train)
    assert sorted(pairs[:, 1].tolist()) == [3, 7]


# --- the law and the frames ----------------------------------------------------------------


def test_visual_error_is_translation_and_rotation_vector():
    w = np.array([0.1, -0.2, 0.05])
    T = make_transform(rotvec_matrix(w), [0.01, 0.02, -0.03])
    np.testing.assert_allclose(visual_error(T), [0.01, 0.02, -0.03, *w], atol=EXACT_ATOL)


def step(T: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """Apply a body twist (v, w) for dt (first order)."""
    return T @ make_transform(rotvec_matrix(w * dt), v * dt)


def test_camera_twist_to_ee_moves_the_camera_as_asked(ram_cell):
    rng = np.random.default_rng(SEED)
    X = ram_cell.camera.mount.matrix()
    v_c, w_c = rng.normal(0.0, 0.1, 3), rng.normal(0.0, 0.6, 3)
    T_ee = pose_matrix([0.5, 0.0, 0.4], [180.0, 0.0, 90.0])
    twist_ee = camera_twist_to_ee(v_c, w_c, X)
    camera_after = step(T_ee @ X, v_c, w_c, TWIST_STEP)
    ee_after = step(T_ee, twist_ee[:3], twist_ee[3:], TWIST_STEP)
    np.testing.assert_allclose(ee_after @ X, camera_after, atol=TWIST_ATOL)
    # The check has teeth: dropping the lever arm term misses by far more than the tolerance.
    R = X[:3, :3]
    naive = step(T_ee, R @ v_c, R @ w_c, TWIST_STEP)
    assert np.abs(naive @ X - camera_after).max() > 10 * TWIST_ATOL


def test_pbvs_law_converges_along_a_straight_line():
    gain, dt = 2.0, 1e-3
    T = make_transform(rotvec_matrix([0.1, -0.05, 0.2]), [0.03, -0.02, 0.05])
    start = visual_error(T)
    for _ in range(int(PBVS_TIME_CONSTANTS / gain / dt)):
        v, w = pbvs_velocity(T, gain)
        T = step(T, v, w, dt)
        # The camera centre in the taught frame stays on the line from its start to 0.
        off_line = T[:3, 3] - (T[:3, 3] @ start[:3]) / (start[:3] @ start[:3]) * start[:3]
        assert np.linalg.norm(off_line) < PBVS_PATH_ATOL
    assert np.linalg.norm(visual_error(T)) < PBVS_REMAINING * np.linalg.norm(start)


def test_ee_error_from_camera_is_the_ee_pose_in_the_taught_ee_frame(ram_cell):
    X = ram_cell.camera.mount.matrix()
    T_ee_taught = pose_matrix([0.5, 0.0, 0.47], [180.0, 0.0, 90.0])
    T_ee = T_ee_taught @ pose_matrix([0.01, -0.02, 0.005], [2.0, -1.0, 6.0])
    T_cstar_c = inverse(T_ee_taught @ X) @ (T_ee @ X)
    expected = inverse(T_ee_taught) @ T_ee
    np.testing.assert_allclose(ee_error_from_camera(T_cstar_c, X), expected, atol=EXACT_ATOL)


# --- locate on rendered frames of the RAM cell ---------------------------------------------


@pytest.fixture(scope="module")
def frames(ram_cell, ram_model):
    """Every frame the module uses, rendered once in a fixed order (seeded noise)."""
    from skills.robot.mujoco import MujocoRobot

    shots = {}
    with MujocoRobot(ram_cell, np.random.default_rng(SEED), model=ram_model) as robot:
        for view in VIEWS:
            taught = ram_cell.board.pose.matrix() @ getattr(ram_cell.taught, view).matrix()
            robot.reset_to_pose(taught)
            shots[view, "taught"] = robot.capture()
            for name, offset in OFFSETS.items():
                robot.reset_to_pose(taught @ offset)
                shots[view, name] = robot.capture()
        # Turned 60 deg away from the global view: walls and floor, no board.
        start = ram_cell.board.pose.matrix() @ ram_cell.taught.global_view.matrix()
        robot.reset_to_pose(start @ pose_matrix([0.0, 0.0, 0.0], [-60.0, 0.0, 0.0]))
        shots["away"] = robot.capture()
    return shots


@pytest.fixture(scope="module")
def global_keyframe(frames):
    return keyframe(frames["global_view", "taught"])


def true_camera_motion(taught: RGBDFrame, current: RGBDFrame) -> np.ndarray:
    return inverse(taught.pose_ee_in_base @ taught.T_cam_ee) @ (
        current.pose_ee_in_base @ current.T_cam_ee
    )


@pytest.mark.sim
@pytest.mark.parametrize("offset", list(OFFSETS))
@pytest.mark.parametrize("view", VIEWS)
def test_locate_recovers_the_camera_motion(frames, view, offset):
    taught, current = frames[view, "taught"], frames[view, offset]
    located = locate(current, taught, np.random.default_rng(SEED))
    truth = true_camera_motion(taught, current)
    error = inverse(truth) @ located.T_cstar_c
    assert np.linalg.norm(located.T_cstar_c[:3, 3] - truth[:3, 3]) < LOCATE_POS_ATOL
    assert angle_deg(error[:3, :3]) < LOCATE_ROT_ATOL
    assert located.inliers >= 100
    assert located.inliers <= located.matches


@pytest.mark.sim
def test_locate_with_a_keyframe_equals_locate_with_the_frame(frames, global_keyframe):
    current = frames["global_view", next(iter(OFFSETS))]
    a = locate(current, frames["global_view", "taught"], np.random.default_rng(SEED))
    b = locate(current, global_keyframe, np.random.default_rng(SEED))
    np.testing.assert_array_equal(a.T_cstar_c, b.T_cstar_c)


@pytest.mark.sim
def test_locate_of_the_taught_frame_itself_is_the_identity(frames, global_keyframe):
    located = locate(frames["global_view", "taught"], global_keyframe, np.random.default_rng(1))
    np.testing.assert_allclose(located.T_cstar_c, np.eye(4), atol=EXACT_ATOL)


def spoiled(frame: RGBDFrame, what: str) -> RGBDFrame:
    if what == "black":
        return dataclasses.replace(frame, rgb=np.zeros_like(frame.rgb))
    if what == "saturated":
        return dataclasses.replace(frame, rgb=np.full_like(frame.rgb, 255))
    if what == "no depth":
        return dataclasses.replace(frame, depth=np.zeros_like(frame.depth))
    # The colours of the taught scene on depths that fit no rigid motion.
    rng = np.random.default_rng(SEED)
    depth = rng.uniform(0.2, 0.6, frame.depth.shape).astype(np.float32)
    return dataclasses.replace(frame, depth=depth)


@pytest.mark.sim
@pytest.mark.parametrize(
    "what, words",
    [
        ("black", "blank"),
        ("saturated", "saturated"),
        ("no depth", "depth on 0%"),
        ("scrambled depth", "agree on one motion"),
    ],
)
def test_locate_refuses_a_spoiled_frame(frames, global_keyframe, what, words):
    current = spoiled(frames["global_view", next(iter(OFFSETS))], what)
    with pytest.raises(VisionError) as caught:
        locate(current, global_keyframe, np.random.default_rng(SEED))
    assert words in caught.value.reason
    assert isinstance(caught.value.inliers, int)
    assert caught.value.inliers < 20


@pytest.mark.sim
def test_keyframe_refuses_a_blank_taught_frame(frames):
    with pytest.raises(VisionError, match="taught frame is blank"):
        keyframe(spoiled(frames["global_view", "taught"], "black"))


@pytest.mark.sim
def test_locate_refuses_a_view_without_the_board(frames, global_keyframe):
    with pytest.raises(VisionError) as caught:
        locate(frames["away"], global_keyframe, np.random.default_rng(SEED))
    assert "out of view" in caught.value.reason
    assert caught.value.inliers < 20


def strip_frame(shift_px: int) -> RGBDFrame:
    """A flat textured strip 10 px tall at 0.3 m on a grey background, shifted sideways."""
    rng = np.random.default_rng(SEED)
    rgb = np.full((480, 640, 3), 128, np.uint8)
    texture = rng.integers(0, 256, (10, 800), np.uint8)
    rgb[235:245] = np.roll(texture, shift_px, axis=1)[:, :640, None]
    K = np.array([[615.0, 0.0, 320.0], [0.0, 615.0, 240.0], [0.0, 0.0, 1.0]])
    return RGBDFrame(rgb, np.full((480, 640), 0.3, np.float32), K, np.eye(4), np.eye(4), 0.0)


def test_locate_refuses_inliers_along_a_line():
    with pytest.raises(VisionError) as caught:
        locate(strip_frame(6), strip_frame(0), np.random.default_rng(SEED))
    assert "along a line" in caught.value.reason
    assert caught.value.inliers >= 20


@pytest.mark.sim
def test_draw_located_gives_a_png_ready_picture(frames, global_keyframe):
    current = frames["global_view", next(iter(OFFSETS))]
    located = locate(current, global_keyframe, np.random.default_rng(SEED))
    image = draw_located(current.rgb, frames["global_view", "taught"].rgb, located)
    h, w = current.rgb.shape[:2]
    assert image.dtype == np.uint8
    assert image.shape[0] > h and image.shape[1] == 2 * w
    ok, png = cv2.imencode(".png", image[..., ::-1])
    assert ok and len(png) > 1000


@pytest.mark.parametrize("seed", range(5))
def test_a_frames_spread_is_numpys_std(seed):
    from skills.vision.frames import _std

    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    image[:, : int(rng.integers(0, 64))] = rng.integers(0, 256)  # part of it flat
    assert _std(image) == pytest.approx(float(image.std()), abs=1e-9)
    flat = np.full((48, 64, 3), 7, np.uint8)
    assert _std(flat) == pytest.approx(0.0, abs=1e-9)
