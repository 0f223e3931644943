"""Faults of the simulated camera, injected from the cell's ``faults:`` (or ``--fault``); the
wrench faults act in the simulated arm's compiled loop (:mod:`skills.robot.mujoco_loop`).

Only a run of ``tools/run.py`` (``run_insertion``) injects them: teaching, training, the
studies and the benchmarks never do, whatever the cell says. They are drawn from a random
stream of their own, so a seeded run repeats its faults and draws everything else as it would
without them.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from skills.cell import Cell, Faults, jam_problem
from skills.errors import RobotError, SkillsError

OCCLUDER_DEPTH = 0.15  # [m] the thing in front of the slot, from the camera
OCCLUDER_MARGIN = 1.6  # the patch covers the slot's projection this many times over


class NoFrameError(RobotError):
    """The camera gave no frame."""


def with_faults(cell: Cell, settings: list[str]) -> Cell:
    """Return the cell with ``NAME=VALUE`` faults set (``tools/run.py --fault``).

    Raises:
        SkillsError: an unknown name, or a value out of range, in one line.
    """
    faults = cell.faults
    fields = {f.name: f for f in dataclasses.fields(Faults)}
    for setting in settings:
        name, _, text = setting.partition("=")
        if name not in fields:
            raise SkillsError(
                f"--fault {setting}: unknown fault '{name}'; the faults: {', '.join(fields)}"
            )
        meta = fields[name].metadata
        try:
            if fields[name].type in (bool, "bool"):
                if text not in ("true", "false", ""):
                    raise ValueError
                value = text != "false"
            else:
                value = float(text)
                if not meta["ge"] <= value <= meta["le"]:
                    raise ValueError
        except ValueError:
            if fields[name].type in (bool, "bool"):
                allowed = "true or false"
            else:
                unit = f" {meta['unit']}" if meta["unit"] else ""
                allowed = f"a number in [{meta['ge']:g}, {meta['le']:g}]{unit}"
            raise SkillsError(f"--fault {setting}: {name} takes {allowed}") from None
        faults = dataclasses.replace(faults, **{name: value})
    cell = dataclasses.replace(cell, faults=faults)
    problem = jam_problem(cell)
    if problem:
        raise SkillsError(f"--fault jammed_part: {problem}")
    return cell


def apply(rgb, depth, faults: Faults, rng: np.random.Generator, occluded_box=None):
    """Spoil one frame as the faults say; raise :class:`NoFrameError` for a dropout."""
    if faults.camera_dropout and rng.random() < faults.camera_dropout:
        raise NoFrameError("the camera gave no frame (dropout)")
    if faults.camera_black and rng.random() < faults.camera_black:
        rgb[:] = 0
        depth[:] = 0.0
    elif faults.camera_saturated and rng.random() < faults.camera_saturated:
        rgb[:] = 255
    if faults.depth_holes:
        _holes(depth, faults.depth_holes, rng)
    if occluded_box is not None:
        u0, v0, u1, v1 = occluded_box
        rgb[v0:v1, u0:u1] = (90, 90, 90)
        depth[v0:v1, u0:u1] = OCCLUDER_DEPTH
    return rgb, depth


def _holes(depth: np.ndarray, share: float, rng: np.random.Generator) -> None:
    """Blank round patches of depth until ``share`` of the image has none."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    lost = np.zeros((h, w), bool)
    while lost.mean() < share:
        cu, cv, r = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(10, 40)
        lost |= (u - cu) ** 2 + (v - cv) ** 2 < r * r
    depth[lost] = 0.0


def slot_box(model, data, cam_id: int, cell: Cell, width: int, height: int):
    """The pixel box (u0, v0, u1, v1) around the slot's opening as the true camera sees it."""
    slot = data.site("slot")
    R_slot = slot.xmat.reshape(3, 3)
    half = np.array([cell.part.width / 2 + cell.slot.wall_thickness, 0.01, 0.0])
    corners = [slot.xpos + R_slot @ (half * (sx, sy, 1)) for sx in (-1, 1) for sy in (-1, 1)]
    R = data.cam_xmat[cam_id].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])  # optical frame
    f = height / (2 * np.tan(np.radians(model.cam_fovy[cam_id]) / 2))
    pixels = []
    for p in corners:
        x, y, z = R.T @ (p - data.cam_xpos[cam_id])
        if z <= 0:
            return None
        pixels.append((width / 2 + f * x / z, height / 2 + f * y / z))
    pixels = np.array(pixels)
    centre, size = pixels.mean(0), (pixels.max(0) - pixels.min(0)) * OCCLUDER_MARGIN / 2 + 20
    u0, v0 = np.clip(centre - size, 0, (width, height)).astype(int)
    u1, v1 = np.clip(centre + size, 0, (width, height)).astype(int)
    return (u0, v0, u1, v1) if u1 > u0 and v1 > v0 else None
