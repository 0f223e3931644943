"""Teach data of a part: the global and detailed RGB-D images, the poses they were taken at,
the taught seated pose, and g_x_d (global-image pose to detailed-image pose).

Stored as a folder ``<cell folder>/teach/<cell name>/`` with ``teach.json`` (poses, intrinsics,
camera mount, provenance), ``global.npz`` and ``detailed.npz`` (colour and depth) and a picture of
the features; written whole or not at all (:func:`skills.files.replace_folder`).
"""

from __future__ import annotations

import contextlib
import datetime
import json
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from skills.cell import Cell
from skills.config import read_input
from skills.errors import BusyError, ConfigError
from skills.files import (
    recover_folder,
    remove_stale_temporaries,
    replace_folder,
    write_atomic,
    write_json_atomic,
    writing,
)
from skills.transforms import inverse, pose_distance
from skills.vision.frames import RGBDFrame

FORMAT = "skills.teach"
VERSION = 1
TEACH_COMMAND = ".venv/bin/python tools/teach.py --cell {cell}"
# A camera mount this far from the one the teach data was taken with is another calibration:
# the cell files write the mount to 10 um and 0.001 deg, and a calibration moves it by more.
MOUNT_ATOL_MM = 0.05  # [mm]
MOUNT_ATOL_DEG = 0.01  # [deg]
MAX_META_BYTES = 2**20  # teach.json is a few KB
TOOL_RANGE = 0.3  # [m] the hand and the part are nearer than this to the camera
TOOL_DEPTH_MATCH = 0.01  # [m] and appear at the same depth in both taught images
TOOL_MARGIN_PX = 6  # [px] grown by this much (keypoints have a footprint)


@dataclass(frozen=True)
class TeachData:
    """What teaching recorded (poses of the EE in the base frame, measured by the robot)."""

    cell_name: str
    global_frame: RGBDFrame
    detailed_frame: RGBDFrame
    T_seated: np.ndarray  # 4x4 EE pose with the part seated
    robot: str  # the backend that taught it
    created: str  # ISO time
    robot_seed: int = 0  # simulation only: which simulated robot (its calibration errors)

    @property
    def T_global(self) -> np.ndarray:
        """EE pose of the global image."""
        return self.global_frame.pose_ee_in_base

    @property
    def T_detailed(self) -> np.ndarray:
        """EE pose of the detailed image."""
        return self.detailed_frame.pose_ee_in_base

    @property
    def g_x_d(self) -> np.ndarray:
        """The detailed-image pose in the global-image EE frame."""
        return inverse(self.T_global) @ self.T_detailed

    @property
    def tool_mask(self) -> np.ndarray:
        """Pixels showing the robot's own hand and part (they move with the camera).

        They sit at the same depth in both taught images, though the board is 0.4 m further
        in one than in the other: anything nearer than ``TOOL_RANGE`` whose depth agrees
        within ``TOOL_DEPTH_MATCH`` is the tool. Features there would vote for "no motion".
        """
        a, b = self.global_frame.depth, self.detailed_frame.depth
        near = (a > 0) & (b > 0) & (a < TOOL_RANGE) & (b < TOOL_RANGE)
        mask = near & (np.abs(a - b) < TOOL_DEPTH_MATCH)
        kernel = np.ones((2 * TOOL_MARGIN_PX + 1,) * 2, np.uint8)
        return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)

    @property
    def d_x_s(self) -> np.ndarray:
        """The seated pose in the detailed-image EE frame."""
        return inverse(self.T_detailed) @ self.T_seated


def teach_folder(cell: Cell) -> Path:
    """Return where a cell's teach data lives."""
    return cell.directory / "teach" / cell.name


def _frame_meta(frame: RGBDFrame) -> dict:
    return {
        "K": frame.K.tolist(),
        "T_cam_ee": frame.T_cam_ee.tolist(),
        "pose_ee_in_base": frame.pose_ee_in_base.tolist(),
        "time": frame.time,
    }


def save_teach(data: TeachData, folder: Path, picture_png: bytes | None, force: bool) -> Path:
    """Write teach data to ``folder`` whole (temporary folder, then rename).

    Raises:
        ConfigError: the folder exists and ``force`` is false.
    """
    folder = Path(folder)
    recover_folder(folder)  # a replacement stopped half-way: the old data is the data
    if folder.exists() and not force and (not folder.is_dir() or any(folder.iterdir())):
        raise ConfigError(f"{folder}: teach data exists; pass --force to replace it")
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    remove_stale_temporaries(folder, keep=tmp)
    for name, frame in (("global", data.global_frame), ("detailed", data.detailed_frame)):
        with open(tmp / f"{name}.npz", "wb") as f:
            np.savez_compressed(f, rgb=frame.rgb, depth=frame.depth)
    if picture_png is not None:
        write_atomic(tmp / "features.png", picture_png)
    write_json_atomic(
        tmp / "teach.json",
        {
            "format": FORMAT,
            "version": VERSION,
            "cell": data.cell_name,
            "robot": data.robot,
            "robot_seed": data.robot_seed,
            "created": data.created,
            "global": _frame_meta(data.global_frame),
            "detailed": _frame_meta(data.detailed_frame),
            "T_seated": data.T_seated.tolist(),
            "g_x_d": data.g_x_d.tolist(),
        },
    )
    replace_folder(tmp, folder)
    return folder


ROTATION_ATOL = 1e-6  # a taught pose's rotation is orthonormal to this (JSON keeps 17 digits)


def _array_headers(path: Path, expected: dict) -> None:
    """Check an .npz archive's arrays from their headers, before anything is decompressed:
    the names, each array's shape and type (``expected``: name -> (shape, dtype)).

    Raises:
        ConfigError: a damaged archive, a missing or extra array, a wrong shape or type.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            names = sorted(archive.namelist())
            if names != sorted(f"{k}.npy" for k in expected):
                raise ConfigError(f"{path}: holds {names}, expected {sorted(expected)} arrays")
            for name, (shape, dtype) in expected.items():
                with archive.open(f"{name}.npy") as f:
                    version = np.lib.format.read_magic(f)
                    header = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    found, _, kind = header(f)
                if found != shape or kind != np.dtype(dtype):
                    raise ConfigError(
                        f"{path}: '{name}' is {kind} {found}, expected {np.dtype(dtype)} {shape} "
                        "(the cell's camera); teach again"
                    )
    except ConfigError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ConfigError(f"{path}: damaged image archive ({exc}); teach again") from None


def _matrix(value, shape: tuple, where: str) -> np.ndarray:
    m = np.array(value, float)
    if m.shape != shape or not np.all(np.isfinite(m)):
        raise ConfigError(f"{where} must be a finite {shape[0]}x{shape[1]} matrix, got {value!r}")
    return m


def _pose(value, where: str) -> np.ndarray:
    """A rigid transform: finite, 4x4, a proper rotation, [0 0 0 1] below."""
    T = _matrix(value, (4, 4), where)
    R = T[:3, :3]
    with np.errstate(all="ignore"):  # huge entries overflow: not a rotation either way
        rigid = np.allclose(R.T @ R, np.eye(3), atol=ROTATION_ATOL) and np.linalg.det(R) > 0
    if not rigid or not np.allclose(T[3], (0, 0, 0, 1)):
        raise ConfigError(
            f"{where} must be a rigid transform (a rotation, no scale), got {value!r}"
        )
    return T


def _intrinsics(value, width: int, height: int, where: str) -> np.ndarray:
    K = _matrix(value, (3, 3), where)
    usable = K[0, 0] > 0 and K[1, 1] > 0 and 0 < K[0, 2] < width and 0 < K[1, 2] < height
    if not usable or not np.allclose(K[2], (0, 0, 1)) or K[1, 0] != 0:
        raise ConfigError(
            f"{where} must be a camera matrix (fx, fy > 0, the principal point in the "
            f"{width}x{height} image, [0 0 1] below), got {value!r}"
        )
    return K


def _load_frame(folder: Path, name: str, meta: dict, cell: Cell) -> RGBDFrame:
    path = folder / f"{name}.npz"
    h, w = cell.camera.height, cell.camera.width
    _array_headers(path, {"rgb": ((h, w, 3), np.uint8), "depth": ((h, w), np.float32)})
    with np.load(path) as npz:
        rgb, depth = npz["rgb"], npz["depth"]
    if not np.all(np.isfinite(depth)) or depth.min() < 0:
        raise ConfigError(f"{path}: the depth image holds NaN, infinite or negative values")
    where = f"{folder / 'teach.json'}: {name}"
    return RGBDFrame(
        rgb,
        depth,
        _intrinsics(meta["K"], w, h, f"{where}.K"),
        _pose(meta["T_cam_ee"], f"{where}.T_cam_ee"),
        _pose(meta["pose_ee_in_base"], f"{where}.pose_ee_in_base"),
        _finite(meta["time"], f"{where}.time"),
    )


def _finite(value, where: str) -> float:
    number = float(value)
    if not np.isfinite(number):
        raise ConfigError(f"{where} must be a finite number, got {value!r}")
    return number


def load_teach(cell: Cell, folder: Path | None = None) -> TeachData:
    """Return the teach data of ``cell``.

    Raises:
        ConfigError: missing, unreadable or made for another cell; the message says how to
            make it.
    """
    folder = Path(folder) if folder is not None else teach_folder(cell)
    hint = teach_hint(cell, folder)
    if not folder.exists():  # a replacement stopped half-way leaves the old data aside
        with contextlib.suppress(BusyError, OSError), writing(folder, "teach data"):
            recover_folder(folder)
    meta_path = folder / "teach.json"
    if not meta_path.exists():
        raise ConfigError(f"{folder}: no teach data; make it with: {hint}")
    try:
        meta = json.loads(read_input(meta_path, MAX_META_BYTES).decode("utf-8"))
        if not isinstance(meta, dict):
            raise ConfigError(f"{meta_path}: not teach data (a JSON object); teach again")
        if meta.get("format") != FORMAT or meta.get("version") != VERSION:
            raise ConfigError(
                f"{meta_path}: not teach data of version {VERSION}; teach again with: {hint}"
            )
        if meta["cell"] != cell.name:
            raise ConfigError(
                f"{meta_path}: taught for cell '{meta['cell']}', not '{cell.name}'; "
                f"teach again with: {hint}"
            )
        seed = meta.get("robot_seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"{meta_path}: robot_seed must be a whole number >= 0, got {seed!r}")
        frames = [_load_frame(folder, v, meta[v], cell) for v in ("global", "detailed")]
        _check_mount(cell, frames[0].T_cam_ee, meta_path, hint)
        return TeachData(
            meta["cell"],
            *frames,
            _pose(meta["T_seated"], f"{meta_path}: T_seated"),
            str(meta["robot"]),
            str(meta["created"]),
            seed,
        )
    except ConfigError:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(
            f"{folder}: unreadable teach data ({exc}); teach again with: {hint}"
        ) from exc


def teach_hint(cell: Cell, folder: Path | None = None) -> str:
    """Return the command that teaches ``cell`` (into ``folder`` if it is not the cell's own):
    by guiding when the cell gives no taught views."""
    hint = TEACH_COMMAND.format(cell=cell.path)
    if cell.taught.global_view is None or cell.taught.detailed_view is None:
        hint += " --guide"
    if folder is not None and Path(folder) != teach_folder(cell):
        hint += f" --out {folder}"
    return hint


def _check_mount(cell: Cell, T_cam_ee: np.ndarray, where: Path, hint: str) -> None:
    """Teach data taken with another camera mount than the cell's is stale: its views were
    taken through a camera the cell no longer describes (a calibration since)."""
    mm, deg = pose_distance(T_cam_ee, cell.camera.mount.matrix())
    if mm > MOUNT_ATOL_MM or deg > MOUNT_ATOL_DEG:
        raise ConfigError(
            f"{where}: taught with the camera mounted {mm:.2f} mm and {deg:.3f} deg from "
            f"the cell's camera.mount (calibrated since?); teach again with: {hint} --force"
        )


def now() -> str:
    """Return the current time, ISO 8601, seconds."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
