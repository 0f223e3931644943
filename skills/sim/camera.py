"""The simulated eye-in-hand RGB-D camera: offscreen rendering, D435i-like depth noise, and a
calibration error (the true mount and focal length differ from what the frame reports)."""

from __future__ import annotations

import mujoco
import numpy as np

from skills.cell import Cell, Faults
from skills.sim.faults import apply as apply_faults
from skills.sim.faults import slot_box
from skills.sim.uncertainty import Realisation
from skills.vision.frames import RGBDFrame

FAULT_SEED = 20261215  # the injected faults' own random stream
# Depth noise is drawn only for the pixels it can decide: those whose true depth lies within
# this many standard deviations of the camera's range. A normal draw beyond 12 sigma has a
# chance of 4e-33, so no pixel further out would ever come out valid (the part in the hand,
# inside the minimum range, is a third of a detailed frame and needs no draw).
NOISE_REACH = 12.0


def depth_sigma(z: np.ndarray, focal_px: float, baseline: float, subpixel: float) -> np.ndarray:
    """Return the stereo depth RMS error sigma_z = z^2 subpixel / (f baseline) [m]."""
    return z * z * subpixel / (focal_px * baseline)


class SimCamera:
    """Renders the wrist camera of a MuJoCo cell.

    The renderer is created on first use, so a robot built only for control costs no GL
    context. The true camera pose is the nominal mount times the drawn mount error, and the
    true focal length is the nominal one times the drawn scale; the frame reports the nominal
    (calibrated) values, as a real calibrated camera does.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        cell: Cell,
        rng: np.random.Generator,
        hidden: Realisation,
        faults: bool = False,
    ):
        self.model, self.data, self.cell, self.rng = model, data, cell, rng
        # the cell's faults, if this camera is to have them, from a stream of their own: a
        # run with a fault draws everything else as the same run without it
        self._faults = cell.faults if faults and cell.faults != Faults() else None
        self._fault_rng = np.random.default_rng(FAULT_SEED)
        self.cam_id = model.camera("wrist").id
        self.K = cell.camera.matrix()
        self.T_cam_ee = cell.camera.mount.matrix()
        err = hidden.T_mount_error
        pos, quat = model.cam_pos[self.cam_id].copy(), model.cam_quat[self.cam_id].copy()
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat)
        R = R.reshape(3, 3)
        # A MuJoCo camera frame is the optical frame turned about x; the error acts in the latter.
        flip = np.diag([1.0, -1.0, -1.0])
        R_opt = R @ flip
        model.cam_pos[self.cam_id] = pos + R_opt @ err[:3, 3]
        new_q = np.zeros(4)
        mujoco.mju_mat2Quat(new_q, np.ascontiguousarray(R_opt @ err[:3, :3] @ flip).ravel())
        model.cam_quat[self.cam_id] = new_q
        fy = cell.camera.fy * hidden.focal_scale
        model.cam_fovy[self.cam_id] = np.degrees(2 * np.arctan(cell.camera.height / (2 * fy)))
        self._renderer: mujoco.Renderer | None = None
        # What the camera sees: the model's visible geoms, never its sites (the tool point's,
        # the part edge's, the slot's markers, which no real camera would see).
        self._seen = mujoco.MjvOption()
        self._seen.sitegroup[:] = 0

    def _render(self) -> tuple[np.ndarray, np.ndarray]:
        """Render the colour and the depth image in one pass and read both back at once.

        ``mujoco.Renderer`` renders and reads the two separately (its depth pass in
        segmentation colours): the same pixels, bit for bit (tests/test_robot_mujoco.py), for
        twice the rendering and the read-back.
        """
        if self._renderer is None:
            self._renderer = mujoco.Renderer(
                self.model, self.cell.camera.height, self.cell.camera.width
            )
        r = self._renderer
        r.update_scene(self.data, camera=self.cam_id, scene_option=self._seen)
        rgb = np.empty((r.height, r.width, 3), np.uint8)
        z = np.empty((r.height, r.width), np.float32)
        mujoco.mjr_render(r._rect, r.scene, r._mjr_context)
        mujoco.mjr_readPixels(rgb, z, r._rect, r._mjr_context)
        return np.flipud(rgb), np.flipud(self._metric_depth(z))

    def _metric_depth(self, z: np.ndarray) -> np.ndarray:
        """The depth buffer (reversed Z, as MuJoCo renders) to distance along the axis [m], as
        ``mujoco.Renderer`` converts it (in float64, then float32)."""
        extent = self.model.stat.extent
        far = np.float32(self.model.vis.map.zfar * extent)
        near = np.float32(self.model.vis.map.znear * extent)
        c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
        return (d / (z.astype(np.float64) + c)).astype(np.float32)

    def capture(self, pose_ee_in_base: np.ndarray, time: float) -> RGBDFrame:
        """Render one frame with the cell's depth noise, dropout and range limits."""
        rgb, depth = self._render()
        faults = self._faults
        if faults is not None:
            box = None
            if faults.slot_occluded:
                cam = self.cell.camera
                box = slot_box(self.model, self.data, self.cam_id, self.cell, cam.width, cam.height)
            rgb, depth = apply_faults(rgb, depth, faults, self._fault_rng, box)
        depth = self._noisy(depth)
        return RGBDFrame(rgb, depth, self.K.copy(), self.T_cam_ee.copy(), pose_ee_in_base, time)

    def _noisy(self, depth: np.ndarray) -> np.ndarray:
        """Return the depth image as the camera measures it: the stereo noise on each pixel
        (independent, ``depth_sigma``), the cell's share of pixels dropped, and 0 outside the
        camera's range [depth_min, depth_max] (what the D435i reports as no depth)."""
        cam, err = self.cell.camera, self.cell.uncertainty.camera
        sigma = depth_sigma(depth, cam.fx, err.depth_baseline, err.depth_subpixel)
        reach = NOISE_REACH * sigma
        near = np.flatnonzero((depth + reach >= cam.depth_min) & (depth - reach <= cam.depth_max))
        z = depth.ravel()[near]
        z += self.rng.standard_normal(len(near), dtype=np.float32) * sigma.ravel()[near]
        valid = (z >= cam.depth_min) & (z <= cam.depth_max)
        if err.depth_dropout > 0:
            valid &= self.rng.random(len(near), dtype=np.float32) >= err.depth_dropout
        out = np.zeros(depth.shape, np.float32)
        out.ravel()[near[valid]] = z[valid]
        return out

    def close(self) -> None:
        """Free the GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
