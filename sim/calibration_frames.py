"""Rendered head-camera frames of the simulated scene with the truth about the target (needs MuJoCo).

Used to make the shipped simulated-camera calibration (:mod:`snaketrack.sim.make_default_calibration`)
and by the calibration tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from snaketrack.hardware.robot_description import SnakeSpec
from snaketrack.interface import POLICY_INTERFACE, CameraGrid
from snaketrack.sim.cameras import HEAD_CAMERA, RenderedCamera, head_camera_geomgroup
from snaketrack.sim.scene import SceneSpec, build_model


@dataclass(frozen=True)
class SimFrame:
    """One rendered frame and where the target truly is in it."""

    bgr: np.ndarray
    """The head camera's image, shape (H, W, 3) uint8 BGR."""
    target_mask: np.ndarray
    """Pixels whose centre sees the target (segmentation render), shape (H, W) bool."""
    column: float
    """Column of the target centre's projection on the policy's grid, in [0, grid.width), pixel centres
    at +0.5; NaN when the target is behind the camera."""
    distance_m: float
    bearing_deg: float
    """Bearing of the target from the camera's forward axis (positive to the left, as +y is)."""


def target_positions(distances_m: Sequence[float], bearings_deg: Sequence[float], height_m: float = 0.2):
    """World positions (x, y, z) of the target at each distance and bearing from the origin along +x."""
    return [
        (d * math.cos(math.radians(b)), d * math.sin(math.radians(b)), height_m)
        for d in distances_m
        for b in bearings_deg
    ]


def render_frames(
    scene: SceneSpec,
    positions: Sequence[tuple[float, float, float]],
    width: int = 160,
    height: int = 100,
    grid: CameraGrid = POLICY_INTERFACE.camera,
) -> list[SimFrame]:
    """Render the head camera with the target (mocap body "target") at each world position (m)."""
    model = build_model(snake=SnakeSpec(), scene=scene)
    data = mujoco.MjData(model)
    camera = RenderedCamera(model, width, height)
    seg = mujoco.Renderer(model, height=height, width=width)
    seg.enable_segmentation_rendering()
    option = mujoco.MjvOption()
    option.geomgroup[:] = head_camera_geomgroup()
    target_geom = model.geom("target").id
    mocap = model.body("target").mocapid[0]
    cam_id = model.camera(HEAD_CAMERA).id
    tan_half_x = math.tan(math.radians(model.cam_fovy[cam_id]) / 2) * width / height
    out = []
    try:
        for pos in positions:
            data.mocap_pos[mocap] = pos
            mujoco.mj_forward(model, data)
            bgr = camera.frame(data)
            seg.update_scene(data, camera=HEAD_CAMERA, scene_option=option)
            ids = seg.render()
            mask = (ids[..., 0] == target_geom) & (ids[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM))
            cam_pos, rot = data.cam_xpos[cam_id], data.cam_xmat[cam_id].reshape(3, 3)
            p = rot.T @ (np.asarray(pos) - cam_pos)  # camera frame: x right, y up, looking along -z
            column = (p[0] / -p[2] / tan_half_x + 1) / 2 * grid.width if p[2] < 0 else math.nan
            forward, rel = -rot[:, 2], np.asarray(pos) - cam_pos
            bearing = math.degrees(math.atan2(rel[1], rel[0]) - math.atan2(forward[1], forward[0]))
            out.append(SimFrame(bgr, mask, float(column), float(np.hypot(rel[0], rel[1])), bearing))
    finally:
        camera.close()
        seg.close()
    return out
