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
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from skills.cell import Cell
from skills.errors import BusyError, ConfigError
from skills.files import (
    recover_folder,
    remove_stale_temporaries,
    replace_folder,
    write_atomic,
    write_json_atomic,
    writing,
)
from skills.transforms import inverse
from skills.vision.frames import RGBDFrame

FORMAT = "skills.teach"
VERSION = 1
TEACH_COMMAND = "python tools/teach.py --cell {cell}"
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
    if folder.exists() and not force:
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


def _load_frame(folder: Path, name: str, meta: dict, cell: Cell) -> RGBDFrame:
    with np.load(folder / f"{name}.npz") as npz:
        rgb, depth = npz["rgb"], npz["depth"]
    expected = (cell.camera.height, cell.camera.width)
    if rgb.shape[:2] != expected or depth.shape != expected:
        raise ConfigError(
            f"{folder / (name + '.npz')}: image is {rgb.shape[1]}x{rgb.shape[0]}, the cell's "
            f"camera is {expected[1]}x{expected[0]}; teach again"
        )
    return RGBDFrame(
        rgb,
        depth,
        np.array(meta["K"], float),
        np.array(meta["T_cam_ee"], float),
        np.array(meta["pose_ee_in_base"], float),
        float(meta["time"]),
    )


def load_teach(cell: Cell, folder: Path | None = None) -> TeachData:
    """Return the teach data of ``cell``.

    Raises:
        ConfigError: missing, unreadable or made for another cell; the message says how to
            make it.
    """
    folder = Path(folder) if folder is not None else teach_folder(cell)
    hint = TEACH_COMMAND.format(cell=cell.path)
    if not folder.exists():  # a replacement stopped half-way leaves the old data aside
        with contextlib.suppress(BusyError, OSError), writing(folder, "teach data"):
            recover_folder(folder)
    meta_path = folder / "teach.json"
    if not meta_path.exists():
        raise ConfigError(f"{folder}: no teach data; make it with: {hint}")
    try:
        meta = json.loads(meta_path.read_text())
        if meta.get("format") != FORMAT or meta.get("version") != VERSION:
            raise ConfigError(
                f"{meta_path}: not teach data of version {VERSION}; teach again with: {hint}"
            )
        if meta["cell"] != cell.name:
            raise ConfigError(
                f"{meta_path}: taught for cell '{meta['cell']}', not '{cell.name}'; "
                f"teach again with: {hint}"
            )
        return TeachData(
            meta["cell"],
            _load_frame(folder, "global", meta["global"], cell),
            _load_frame(folder, "detailed", meta["detailed"], cell),
            np.array(meta["T_seated"], float),
            meta["robot"],
            meta["created"],
            int(meta.get("robot_seed", 0)),
        )
    except ConfigError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(
            f"{folder}: unreadable teach data ({exc}); teach again with: {hint}"
        ) from exc


def now() -> str:
    """Return the current time, ISO 8601, seconds."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
