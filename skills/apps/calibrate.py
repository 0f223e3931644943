"""Hand-eye calibration of the wrist camera on the simulated cell or a Franka: plan views of the
cell's ChArUco target, visit them, find the target in each, solve AX = XB, and write the mount.

The views spread the rotation axes (Tsai and Lenz's condition for a well-posed AX = XB): each
tilts off the target's normal towards another azimuth and rolls about the optical axis, so
the rotations between them turn about every axis. Each is checked before the arm moves: the
arm reaches it inside the cell's workspace and joint margins, and the target lies in the part
of the image the hand does not cover. A frame is taken only once the hand is still.
"""

from __future__ import annotations

import dataclasses
import datetime
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from skills.cell import Cell, load_cell
from skills.control import fr3
from skills.control.model import ArmModel
from skills.errors import ConfigError, SkillsError
from skills.files import new_folder, write_atomic, write_json_atomic
from skills.robot.interface import MotionStatus, Robot
from skills.transforms import inverse, make_transform, pose_distance, pose_record, rotvec_matrix
from skills.vision import charuco, handeye

MIN_VIEWS = 12  # the and the literature's floor for a well-conditioned AX = XB
DEFAULT_VIEWS = 15
# [px] a mount whose corners land further than this (RMS) from where it puts them is not
# trusted: a ChArUco calibration on a sharp camera leaves 0.1-0.5 px; 1 px means something
# moved (a loose camera, a target that slid) or the printed square is not the cell's.
MAX_REPROJECTION_PX = 1.0
# [deg] the views' relative rotations must turn about every axis by this much (the smallest
# singular value of their rotation vectors, RMS): below it one direction of the mount's
# translation is barely observed.
MIN_ROTATION_SPREAD_DEG = 4.0
VIEW_SPEED = 0.10  # [m/s] between views: at most the cell's planned speed
# A frame is taken once the tool point has moved less than STILL_SPEED for STILL_TIME: at
# 2 mm/s a 33 ms exposure (the D435's longest at 30 fps) smears the image by 0.07 mm, 0.1 px
# at 0.35 m; the arm settles from a 0.1 m/s move in about 0.15 s at the cell's stiffness.
STILL_SPEED = 0.002  # [m/s]
STILL_TURN = 0.01  # [rad/s]
STILL_TIME = 0.2  # [s]
SETTLE_TIMEOUT = 3.0  # [s] a hand that never comes to rest is a fault
TICK = 0.01  # [s] robot time between looks at the motion
IMAGE_MARGIN_PX = 12  # [px] the target's corners stay this far inside the image
# of the target's corners must fall in the image, clear of the hand: the detector needs only
# the markers beside a corner, so a view that loses a column to the hand still gives a pose
VISIBLE_SHARE = 0.75
# [rad] a view's joint angles keep this far inside each joint's range: the arm's null space
# is free under the Cartesian impedance law, so the joints it takes on the way may differ
# from the inverse kinematics' by a few tenths of a radian
JOINT_COMFORT = 0.3
CANDIDATES = 64  # views tried by the planner to find the ones asked for


class CalibrationError(SkillsError):
    """The calibration could not be done, or its result cannot be trusted (the message says
    what to do)."""


class MotionStoppedError(CalibrationError):
    """A move between views was stopped by a safety limit or a fault (the arm holds)."""


@dataclass(frozen=True)
class CalibrationResult:
    """The outcome of a calibration."""

    T_cam_ee: np.ndarray  # the mount found (camera optical frame in the EE frame)
    method: str  # the solver kept
    reprojection_px: float
    spread_mm: float
    spread_deg: float
    views_planned: int
    views_used: int
    methods: dict  # every solver's residual: {name: (reprojection_px, spread_mm, spread_deg)}
    K: np.ndarray  # the intrinsics found with it (focal lengths refined, principal point kept)
    rotation_spread_deg: tuple[float, float]  # largest and smallest (handeye.rotation_spread)
    robot_s: float  # robot time the calibration took
    T_target_in_base: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    views: tuple = ()  # (image, EE pose, detection) of every view the target was found in
    corners_dropped: int = 0  # corners left out as outliers of the first fit

    def mount_pose(self) -> dict:
        """Return the mount as a cell's pose: {xyz [m], rpy_deg [deg]}."""
        return pose_record(self.T_cam_ee)


# --- planning -------------------------------------------------------------------------------


def tool_mask(depth: np.ndarray, distance: float) -> np.ndarray:
    """Return the pixels the hand covers: nearer than half the target's distance, or with no
    depth at all (a hand inside the camera's minimum range reads none), cleaned of isolated
    dropouts."""
    near = (depth <= 0) | (depth < 0.5 * distance)
    kernel = np.ones((7, 7), np.uint8)
    return cv2.morphologyEx(near.astype(np.uint8), cv2.MORPH_OPEN, kernel).astype(bool)


def aim_pixel(mask: np.ndarray) -> tuple[float, float]:
    """Return where in the image the views put the target's centre: the middle of the part of
    the image the hand leaves free."""
    free = np.argwhere(~mask)
    if len(free) < mask.size * 0.25:
        raise CalibrationError(
            "the hand covers most of the camera's image (or the camera gives no depth): "
            "calibrate with the hand empty and the camera's view clear"
        )
    v, u = free.mean(axis=0)
    return float(u), float(v)


def _turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` onto unit vector ``b``."""
    axis = np.cross(a, b)
    angle = np.arctan2(np.linalg.norm(axis), float(np.dot(a, b)))
    if np.linalg.norm(axis) < 1e-12:
        return np.eye(3)
    return rotvec_matrix(axis / np.linalg.norm(axis) * angle)


def down_camera(cell: Cell, arm: ArmModel) -> np.ndarray:
    """Return the camera's rotation in the target frame looking straight down on the target,
    turned about its axis as the hand is at ``home_q`` (views about it keep the wrist near the
    middle of its range)."""
    T_target = charuco.target_matrix(cell.calibration)
    T_home = arm.pose(np.array(cell.home_q))
    R_cam = T_target[:3, :3].T @ T_home[:3, :3] @ cell.camera.mount.matrix()[:3, :3]
    return _turn(R_cam[:, 2], np.array([0.0, 0.0, -1.0])) @ R_cam


def camera_view(
    cell: Cell,
    R_down: np.ndarray,
    view_dir: np.ndarray,
    roll: float,
    aim: tuple[float, float],
    scale: float = 1.0,
) -> np.ndarray:
    """Return a camera pose in the target frame: at ``view_dir`` (unit, target frame) from the
    target's centre, the straight-down view ``R_down`` (:func:`down_camera`) tilted onto it
    and rolled by ``roll`` [rad] about the optical axis, the centre on the ``aim`` pixel at
    ``scale`` times ``calibration.distance`` along the axis."""
    ray = np.linalg.solve(cell.camera.matrix(), [aim[0], aim[1], 1.0])
    R = _turn(np.array([0.0, 0.0, -1.0]), -view_dir) @ R_down @ rotvec_matrix([0, 0, roll])
    R = R @ _turn(ray / np.linalg.norm(ray), np.array([0.0, 0.0, 1.0]))  # the aimed ray on it
    # the centre lies along the aimed ray, at the planned distance along the optical axis
    distance = cell.calibration.distance * scale
    return make_transform(R, view_dir * distance * np.linalg.norm(ray))


def candidate_views(
    cell: Cell, arm: ArmModel, aim: tuple[float, float], count: int = CANDIDATES
) -> list:
    """Return camera poses in the target frame: tilts from a third to all of
    ``calibration.tilt_deg`` towards azimuths a golden angle apart, rolls of 10-25 deg
    alternating in sign, distances 0.8-1.4 times ``calibration.distance``, each with the
    target's centre at the ``aim`` pixel (low-discrepancy sequences: no two views alike)."""
    tilt = np.radians(cell.calibration.tilt_deg)
    golden = np.pi * (3 - np.sqrt(5))
    R_down = down_camera(cell, arm)
    views = []
    for k in range(count):
        theta = tilt * (1 / 3 + (2 / 3) * ((k * 0.618034) % 1.0))
        phi = k * golden
        roll = np.radians(10.0 + 15.0 * ((k * 0.414214) % 1.0)) * (1 if k % 2 else -1)
        view_dir = np.array(
            [np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)]
        )
        # nearer and further (0.8-1.4 times the distance): the arm's own travel along the
        # optical axis then fixes the focal length, which tilts alone leave loosely tied to
        # the distance (over 0.8-1.2 the mount's error along the axis was twice as large)
        scale = 0.8 + 0.6 * ((k * 0.754878) % 1.0)
        views.append(camera_view(cell, R_down, view_dir, roll, aim, scale))
    return views


def _visible(cell: Cell, T_cam_in_target: np.ndarray, mask: np.ndarray) -> bool:
    cam = cell.camera
    K = cell.camera.matrix()
    T_target_in_cam = inverse(T_cam_in_target)
    uv = charuco.project(K, T_target_in_cam, charuco.corners_in_target(cell.calibration.target))
    outline = charuco.project(K, T_target_in_cam, charuco.outline(cell.calibration.target))
    if not np.isfinite(outline).all():  # the target partly behind the camera
        return False
    m = IMAGE_MARGIN_PX
    inside = (
        np.isfinite(uv).all(axis=1)
        & (uv[:, 0] >= m)
        & (uv[:, 0] < cam.width - m)
        & (uv[:, 1] >= m)
        & (uv[:, 1] < cam.height - m)
    )
    pixels = np.rint(uv[inside]).astype(int)
    clear = ~mask[pixels[:, 1], pixels[:, 0]]
    return bool(clear.sum() >= VISIBLE_SHARE * len(uv))


def plan_views(
    cell: Cell, arm: ArmModel, aim: tuple[float, float], mask: np.ndarray, count: int, q0
) -> list[np.ndarray]:
    """Return up to ``count`` EE poses in the base frame from which the target is seen whole
    and clear of the hand, that the arm reaches inside the cell's workspace and joint margins,
    ordered around the target (short moves between them)."""
    T_target = charuco.target_matrix(cell.calibration)
    T_ee_cam = inverse(cell.camera.mount.matrix())
    box = cell.safety.workspace
    margin = cell.safety.joint_margin
    chosen = []
    for T_cam_t in candidate_views(cell, arm, aim):
        if len(chosen) == count:
            break
        if not _visible(cell, T_cam_t, mask):
            continue
        T_ee = T_target @ T_cam_t @ T_ee_cam
        p = T_ee[:3, 3]
        if np.any(p < box.low) or np.any(p > box.high):
            continue
        try:
            q = arm.inverse_kinematics(T_ee, np.asarray(q0, float))
        except ValueError:
            continue
        lo, hi = fr3.JOINT_RANGES
        if np.any(q < lo + margin + JOINT_COMFORT) or np.any(q > hi - margin - JOINT_COMFORT):
            continue
        chosen.append(T_ee)
    # around the target by azimuth: each move turns the hand a little
    centre = T_target[:3, 3]
    angle = [np.arctan2(*(T[:2, 3] - centre[:2])[::-1]) for T in chosen]
    return [chosen[i] for i in np.argsort(angle)]


def look_pose(cell: Cell, arm: ArmModel) -> np.ndarray:
    """Return the EE pose with the camera straight above the target's centre at the planned
    distance (its optical axis down the target's normal)."""
    cam = cell.camera
    T_cam = camera_view(
        cell, down_camera(cell, arm), np.array([0.0, 0.0, 1.0]), 0.0, (cam.cx, cam.cy)
    )
    return charuco.target_matrix(cell.calibration) @ T_cam @ inverse(cam.mount.matrix())


# --- running --------------------------------------------------------------------------------


def _go(robot: Robot, T_ee: np.ndarray, what: str) -> None:
    """Move to a pose and wait until the hand is still (raises with the reason otherwise)."""
    robot.move_to(T_ee, speed=min(VIEW_SPEED, robot.cell.controller.max_velocity[0]))
    while robot.motion().status is MotionStatus.RUNNING:
        robot.advance(TICK)
    result = robot.motion()
    if result.status is not MotionStatus.SUCCEEDED:
        raise MotionStoppedError(f"the move to {what} stopped: {result.reason}; the arm holds")
    still_since, start = None, robot.state().time
    while True:
        state = robot.state()
        speed = np.linalg.norm(state.twist_ee_in_base[:3])
        turn = np.linalg.norm(state.twist_ee_in_base[3:])
        if speed < STILL_SPEED and turn < STILL_TURN:
            still_since = state.time if still_since is None else still_since
            if state.time - still_since >= STILL_TIME:
                return
        else:
            still_since = None
        if state.time - start > SETTLE_TIMEOUT:
            raise CalibrationError(
                f"the hand did not come to rest at {what} within {SETTLE_TIMEOUT:.0f} s "
                f"(still moving at {speed * 1000:.1f} mm/s); the arm holds"
            )
        robot.advance(TICK)


def calibrate(
    robot: Robot, cell: Cell, views: int = DEFAULT_VIEWS, progress: Callable[[str], None] = print
) -> CalibrationResult:
    """Calibrate the wrist camera's mount on ``robot`` from views of the cell's target.

    Raises:
        CalibrationError: no target section, too few views reachable or with the target found,
            a degenerate set, or a residual too large to trust (the message says what to do).
    """
    if cell.calibration is None:
        raise CalibrationError(
            f"{cell.path}: the cell has no calibration: section; add the target's geometry and "
            "where it lies (docs/setting-up.md)"
        )
    if views < MIN_VIEWS:
        raise CalibrationError(f"at least {MIN_VIEWS} views are needed, asked for {views}")
    target = cell.calibration.target
    t0 = robot.state().time
    arm = ArmModel()  # the nominal FR3's kinematics, for planning
    look = look_pose(cell, arm)
    box = cell.safety.workspace
    try:
        if np.any(look[:3, 3] < box.low) or np.any(look[:3, 3] > box.high):
            raise ValueError("outside the workspace")
        arm.inverse_kinematics(look, np.array(cell.home_q))
    except ValueError as exc:
        raise CalibrationError(
            f"the target at calibration.pose {list(cell.calibration.pose.xyz)} m is out of "
            f"reach: the view {cell.calibration.distance} m above it is {exc} "
            f"(tool point at {np.round(look[:3, 3], 3).tolist()} m); place the target where "
            "the arm works, and give its pose"
        ) from None
    progress("looking at the target from above, to see where the hand is in the image")
    _go(robot, look, "the view above the target")
    first = robot.capture()
    mask = tool_mask(first.depth, cell.calibration.distance)
    aim = aim_pixel(mask)
    planned = plan_views(cell, arm, aim, mask, views, robot.state().q)
    if len(planned) < views:
        raise CalibrationError(
            f"only {len(planned)} of the {views} views asked for are reachable inside "
            f"safety.workspace with the target clear of the hand: move the target "
            f"(calibration.pose) nearer the middle of the arm's reach, or change "
            f"calibration.distance ({cell.calibration.distance} m) or calibration.tilt_deg"
        )
    poses, detections, images, frames_seen = [], [], [], 0
    for i, T_ee in enumerate(planned):
        _go(robot, T_ee, f"view {i + 1}")
        frame = robot.capture()
        found = charuco.detect(target, frame.rgb)
        frames_seen += 1
        corners = 0 if found is None else len(found.ids)
        progress(f"view {i + 1}/{len(planned)}: {corners} corners")
        if found is not None:
            poses.append(frame.pose_ee_in_base.copy())
            detections.append(found)
            images.append(cv2.resize(frame.rgb, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA))
    robot.hold()
    if not detections:
        raise CalibrationError(
            f"no target in view: the ChArUco target ({target.squares[0]}x{target.squares[1]}, "
            f"{target.dictionary}) was found in none of the {frames_seen} views; check it lies "
            f"at calibration.pose, face up, lit, and printed with the cell's dictionary"
        )
    if len(detections) < MIN_VIEWS:
        raise CalibrationError(
            f"too few detections: the target was found in {len(detections)} of "
            f"{frames_seen} views (at least {MIN_VIEWS} with {charuco.MIN_CORNERS} corners "
            "each); check the lighting, that nothing covers it (the board, a cable), and that "
            "it lies flat at calibration.pose"
        )
    result = solve(cell, poses, detections, len(planned), robot.state().time - t0)
    return dataclasses.replace(result, views=tuple(zip(images, poses, detections, strict=True)))


# [px] a corner further than this from the first fit's prediction, and more than
# OUTLIER_RATIO times the fit's RMS, is a misplaced detection
OUTLIER_PX = 1.0
OUTLIER_RATIO = 6.0


def _solve_once(cell: Cell, poses: list, detections: list):
    # The principal point stays the camera's own (its factory calibration): free, it trades
    # off against the mount's rotation and the views cannot tell them apart. The focal
    # lengths are refined with the mount (handeye.refine).
    K = cell.camera.matrix()
    seen = [charuco.target_pose(d, K).T_target_in_cam for d in detections]
    solutions = handeye.solve_all(poses, seen, detections, K)
    if not solutions:
        raise CalibrationError("no hand-eye method found a mount from these views")
    best, K = handeye.refine(solutions[0], poses, seen, detections, K)
    return solutions, best, K


def _without_outliers(best, K, poses: list, detections: list) -> list:
    limit = max(OUTLIER_PX, OUTLIER_RATIO * best.residual.reprojection_px)
    kept = []
    for T_ee, found in zip(poses, detections, strict=True):
        predicted = inverse(T_ee @ best.T_cam_ee) @ best.T_target_in_base
        error = np.linalg.norm(
            charuco.project(K, predicted, found.object_points) - found.image_points, axis=1
        )
        good = error <= limit
        if good.sum() < charuco.MIN_CORNERS:
            return detections  # a view would lose too much: keep every corner
        kept.append(
            charuco.Detection(found.ids[good], found.image_points[good], found.object_points[good])
        )
    return kept


def solve(
    cell: Cell, poses: list, detections: list, planned: int, robot_s: float = 0.0
) -> CalibrationResult:
    """Solve for the mount from the views found (the arm's EE poses and the target's corners).

    Raises:
        CalibrationError: a degenerate set of views, or a residual too large to trust.
    """
    largest, smallest = handeye.rotation_spread(poses)
    if smallest < MIN_ROTATION_SPREAD_DEG:
        raise CalibrationError(
            f"degenerate views: their rotations turn about one axis only (spread {largest:.1f} "
            f"and {smallest:.1f} deg, at least {MIN_ROTATION_SPREAD_DEG} needed about every "
            "axis); the views must tilt in different directions and roll about the optical "
            "axis: move the target (calibration.pose) nearer the middle of the arm's reach, "
            "where every view can be reached, or raise calibration.tilt_deg"
        )
    solutions, best, K = _solve_once(cell, poses, detections)
    # A corner the detector misplaced (a marker cut by the image's edge or the hand) pulls
    # the fit: once, every corner far off the fit's prediction is dropped and all is solved
    # again, if every view keeps enough corners.
    kept = _without_outliers(best, K, poses, detections)
    dropped = sum(len(a.ids) - len(b.ids) for a, b in zip(detections, kept, strict=True))
    if dropped:
        solutions, best, K = _solve_once(cell, poses, kept)
        detections = kept
    methods = {s.method: tuple(round(v, 4) for v in s.residual) for s in solutions}
    methods[best.method] = tuple(round(v, 4) for v in best.residual)
    result = CalibrationResult(
        best.T_cam_ee,
        best.method,
        best.residual.reprojection_px,
        best.residual.spread_mm,
        best.residual.spread_deg,
        planned,
        len(detections),
        methods,
        K,
        (largest, smallest),
        robot_s,
        best.T_target_in_base,
        corners_dropped=dropped,
    )
    if result.reprojection_px > MAX_REPROJECTION_PX:
        raise CalibrationError(
            f"the calibration's residual is too large to trust: the target's corners land "
            f"{result.reprojection_px:.2f} px (RMS) from where the mount puts them, at most "
            f"{MAX_REPROJECTION_PX} px; check that the camera and the target are fixed firmly "
            "and that calibration.target.square is the printed size; nothing written"
        )
    return result


def report(cell: Cell, result: CalibrationResult, truth: np.ndarray | None, written: bool) -> dict:
    """Return the outcome as the tool's JSON: the mount, its residuals, every method's, and
    (against a simulator's truth; null on a real camera) its error."""
    error_mm = error_deg = None
    if truth is not None:
        error_mm, error_deg = (round(v, 4) for v in pose_distance(result.T_cam_ee, truth))
    return {
        "cell": cell.path,
        "mount": result.mount_pose(),
        "mount_error_mm": error_mm,
        "mount_error_deg": error_deg,
        "reprojection_px": round(result.reprojection_px, 4),
        "spread_mm": round(result.spread_mm, 4),
        "spread_deg": round(result.spread_deg, 4),
        "poses_used": result.views_used,
        "poses_planned": result.views_planned,
        "corners_dropped": result.corners_dropped,
        "method": result.method,
        "methods": {
            name: dict(zip(("reprojection_px", "spread_mm", "spread_deg"), values, strict=True))
            for name, values in result.methods.items()
        },
        "focal_px": [round(float(result.K[0, 0]), 2), round(float(result.K[1, 1]), 2)],
        "rotation_spread_deg": [round(v, 2) for v in result.rotation_spread_deg],
        "robot_s": round(result.robot_s, 1),
        "written": written,
    }


def summary(report: dict) -> list[str]:
    """Return the outcome for people, a few lines."""
    m = report["mount"]
    lines = [
        f"{'method':<22} {'reprojection px':>16} {'target spread mm':>17} {'deg':>6}",
        *(
            f"{name:<22} {v['reprojection_px']:>16.3f} {v['spread_mm']:>17.3f} "
            f"{v['spread_deg']:>6.3f}"
            for name, v in report["methods"].items()
        ),
        f"kept: {report['method']}, from {report['poses_used']} of {report['poses_planned']} "
        f"views ({report['robot_s']} s on the arm)",
        f"camera.mount: {{xyz: {m['xyz']}, rpy_deg: {m['rpy_deg']}}}",
    ]
    if report["mount_error_mm"] is not None:
        lines.append(
            f"against the simulator's true mount: {report['mount_error_mm']:.3f} mm, "
            f"{report['mount_error_deg']:.3f} deg"
        )
    focal = report["focal_px"]
    lines.append(f"focal lengths the views agree on: fx {focal[0]} px, fy {focal[1]} px")
    lines.append(
        f"written to {report['cell']}" if report["written"] else "not written (--write does it)"
    )
    return lines


def picture(result: CalibrationResult) -> bytes:
    """Return a PNG of every view: the corners found (green) and where the mount puts them
    (red), with each view's reprojection error."""
    tiles = []
    for i, (small, T_ee, found) in enumerate(result.views):
        tile = np.ascontiguousarray(small.copy())
        predicted = inverse(T_ee @ result.T_cam_ee) @ result.T_target_in_base
        uv = charuco.project(result.K, predicted, found.object_points)
        error = float(np.sqrt(np.mean(np.sum((uv - found.image_points) ** 2, axis=1))))
        for (u0, v0), (u1, v1) in zip(found.image_points / 2, uv / 2, strict=True):
            cv2.circle(tile, (int(round(u0)), int(round(v0))), 4, (0, 200, 0), 1, cv2.LINE_AA)
            if np.isfinite(u1) and np.isfinite(v1):
                cv2.drawMarker(
                    tile, (int(round(u1)), int(round(v1))), (230, 0, 0), cv2.MARKER_CROSS, 6
                )
        text = f"view {i + 1}: {len(found.ids)} corners, {error:.2f} px"
        cv2.rectangle(tile, (0, 0), (tile.shape[1], 24), (30, 30, 30), -1)
        cv2.putText(
            tile, text, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
        )
        tiles.append(tile)
    if not tiles:
        raise ValueError("no views to draw")
    columns = 5
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (-len(tiles) % columns)
    rows = [np.concatenate(tiles[r : r + columns], axis=1) for r in range(0, len(tiles), columns)]
    ok, png = cv2.imencode(".png", np.concatenate(rows, axis=0)[..., ::-1])
    if not ok:
        raise RuntimeError("could not encode the calibration picture")
    return png.tobytes()


def save(runs: Path, report: dict, result: CalibrationResult) -> Path:
    """Write ``calibration.json`` and ``calibration.png`` into a new folder of ``runs``."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    folder = new_folder(Path(runs), f"calibrate-{stamp}")
    write_json_atomic(folder / "calibration.json", report)
    write_atomic(folder / "calibration.png", picture(result))
    return folder


# --- the cell file --------------------------------------------------------------------------


def _node(root: yaml.Node, path: str, where: Path) -> yaml.Node:
    node = root
    for key in path.split("."):
        if not isinstance(node, yaml.MappingNode):
            raise ConfigError(f"{where}: {path} is not a mapping of keys; cannot update it")
        for k, v in node.value:
            if isinstance(k, yaml.ScalarNode) and k.value == key:
                node = v
                break
        else:
            raise ConfigError(f"{where}: no {path} to update")
    return node


def write_mount(path: Path, T_cam_ee: np.ndarray) -> str:
    """Write a mount into a cell file: only the six numbers of ``camera.mount.xyz`` and
    ``camera.mount.rpy_deg`` change, every other byte (comments and layout) stays. The file is
    checked as a cell before it replaces the old one (whole or not at all).

    Returns the new file's text.

    Raises:
        ConfigError: the file is not a cell, or the new mount makes it invalid.
    """
    path = Path(path)
    text = path.read_bytes().decode("utf-8")
    root = yaml.compose(text)
    pose = pose_record(T_cam_ee)
    spans = []
    for key in ("xyz", "rpy_deg"):
        node = _node(root, f"camera.mount.{key}", path)
        items = node.value if isinstance(node, yaml.SequenceNode) else []
        if len(items) != 3 or not all(isinstance(i, yaml.ScalarNode) for i in items):
            raise ConfigError(f"{path}: camera.mount.{key} is not a list of 3 numbers")
        # each number in place: the list's layout, its comments and the rest stay as they are
        spans += [
            (item.start_mark.index, item.end_mark.index, repr(float(value)))
            for item, value in zip(items, pose[key], strict=True)
        ]
    for start, end, new in sorted(spans, reverse=True):
        text = text[:start] + new + text[end:]
    check = path.with_name(f".{path.name}.calibrated")
    try:
        write_atomic(check, text)
        load_cell(check)  # a cell still, with the new mount
    finally:
        check.unlink(missing_ok=True)
    write_atomic(path, text)
    return text


# --- the simulated cell ---------------------------------------------------------------------


def mount_offset(mm: float, deg: float, seed: int) -> np.ndarray:
    """A mount error of exactly ``mm`` [mm] and ``deg`` [deg], in directions drawn from ``seed``
    (the true mount is the cell's times this)."""
    rng = np.random.default_rng([seed, 4242])
    t, w = rng.normal(size=3), rng.normal(size=3)
    t *= mm / 1000 / np.linalg.norm(t)
    w *= np.radians(deg) / np.linalg.norm(w)
    return make_transform(rotvec_matrix(w), t)


def sim_robot(cell: Cell, seed: int, true_mount_offset: tuple[float, float] | None = None):
    """Return simulated robot ``seed`` in the cell with its calibration target, the true mount
    off the cell's by that robot's drawn calibration error or by ``true_mount_offset`` (mm,
    deg), and that true mount (the simulator's truth, for scoring)."""
    from skills.robot.mujoco import MujocoRobot  # MuJoCo only for the simulated cell
    from skills.sim import uncertainty
    from skills.sim.scene import build_model

    hidden = uncertainty.robot(cell, seed)
    if true_mount_offset is not None:
        hidden = dataclasses.replace(hidden, T_mount_error=mount_offset(*true_mount_offset, seed))
    model = build_model(cell, calibration_target=True)
    robot = MujocoRobot(cell, np.random.default_rng(seed), model=model, hidden=hidden)
    return robot, cell.camera.mount.matrix() @ hidden.T_mount_error
