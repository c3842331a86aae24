"""The simulated head camera: two interchangeable sources of its BGR image.

- :class:`RenderedCamera` renders the head camera offscreen with MuJoCo (``MUJOCO_GL=egl``, shadows off)
  at any resolution: what the deploy path's simulated camera uses, and the reference.
- :class:`RayCastRowCamera` casts rays (``mj_multiRay``) through sub-pixel points of the sampled row only,
  shades the hits the way MuJoCo's renderer lights this scene (a headlight plus one light from straight
  above, no specular, no shadows) and averages them per pixel: the row a render would give after area
  averaging, at a fraction of the cost. Training uses this one.

Both return BGR uint8 images, as OpenCV does, which go through the one red-intensity function
:func:`snaketrack.colour_model.extract_red_row`. The robot's own geoms are hidden from the
head camera in both sources.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from snaketrack.hardware.robot_description import ROBOT_GEOM_GROUP
from snaketrack.interface import POLICY_INTERFACE, CameraGrid
from snaketrack.sim.scene import SceneSpec

HEAD_CAMERA = "head_cam"


def head_camera_geomgroup() -> np.ndarray:
    """MuJoCo geom-group visibility for the head camera: every group but the robot's own, shape (6,)."""
    groups = np.ones(6, dtype=np.uint8)
    groups[ROBOT_GEOM_GROUP] = 0
    return groups


class RenderedCamera:
    """MuJoCo offscreen render of the head camera. Returns (height, width, 3) uint8 BGR."""

    def __init__(self, model: mujoco.MjModel, width: int = 32, height: int = 20, camera: str = HEAD_CAMERA):
        self.renderer = mujoco.Renderer(model, height=height, width=width)
        self.camera = camera
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = head_camera_geomgroup()

    def frame(self, data: mujoco.MjData) -> np.ndarray:
        self.renderer.update_scene(data, camera=self.camera, scene_option=self.option)
        rgb = self.renderer.render()
        return np.ascontiguousarray(rgb[:, :, ::-1])

    def close(self) -> None:
        self.renderer.close()


class RayCastRowCamera:
    """Ray-cast image of the sampled row only. Returns (1, grid.width, 3) uint8 BGR.

    Each pixel of the row is sampled at `subsamples` = (across, down) points spread evenly over the pixel
    and the shaded colours are averaged, as the renderer's multisampling and the area resize do.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        scene: SceneSpec = SceneSpec(),
        grid: CameraGrid = POLICY_INTERFACE.camera,
        subsamples: tuple[int, int] = (6, 4),
        camera: str = HEAD_CAMERA,
    ):
        self.model = model
        self.grid = grid
        self.cam_id = model.camera(camera).id
        self.target_geom = model.geom("target").id
        self.floor_geom = model.geom("floor").id
        self.geomgroup = head_camera_geomgroup()
        nx, ny = subsamples
        self.per_pixel = nx * ny
        # ray directions in the camera frame (x right, y up, looking along -z), row-major per pixel
        tan_half_y = math.tan(math.radians(grid.fovy_deg) / 2)
        px = tan_half_y * 2 / grid.height  # pixel size on the z = -1 image plane
        cols = (np.arange(grid.width)[:, None] + (np.arange(nx) + 0.5)[None, :] / nx).reshape(-1)
        rows = grid.row + (np.arange(ny) + 0.5) / ny
        u = (cols - grid.width / 2) * px
        v = (grid.height / 2 - rows) * px
        uu = np.repeat(u.reshape(grid.width, nx), ny, axis=1).reshape(-1)
        vv = np.tile(np.repeat(v[None, :], nx, axis=0).reshape(-1), grid.width)
        dirs = np.stack([uu, vv, -np.ones_like(uu)], axis=1)
        self._dirs_cam = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        self.nray = len(self._dirs_cam)
        self._geomid = np.zeros(self.nray, dtype=np.int32)
        self._dist = np.zeros(self.nray)
        self._normal = np.zeros((self.nray, 3))
        self.set_scene(scene)

    def set_scene(self, scene: SceneSpec) -> None:
        """Colours and light strengths to shade with (domain randomization changes them)."""
        self.scene = scene
        self._target_rgb = np.array(scene.target_rgb)
        self._floor_rgb = np.array(scene.floor_rgb)
        self._sky_rgb = np.array(scene.sky_rgb)

    def frame(self, data: mujoco.MjData) -> np.ndarray:
        m, s = self.model, self.scene
        rot = data.cam_xmat[self.cam_id].reshape(3, 3)
        world_dirs = self._dirs_cam @ rot.T
        mujoco.mj_multiRay(
            m, data, data.cam_xpos[self.cam_id], world_dirs.reshape(-1), self.geomgroup, 1, -1,
            self._geomid, self._dist, self._normal.reshape(-1), self.nray, 100.0,
        )  # fmt: skip
        forward = -rot[:, 2]
        normal = self._normal
        light = (
            s.headlight_ambient
            + s.headlight_diffuse * np.maximum(0.0, -(normal @ forward))
            + s.top_light_diffuse * np.maximum(0.0, normal[:, 2])
        )
        colour = np.empty((self.nray, 3))
        colour[:] = self._sky_rgb
        hit_target = self._geomid == self.target_geom
        hit_other = (self._geomid >= 0) & ~hit_target
        colour[hit_target] = self._target_rgb * light[hit_target, None]
        colour[hit_other] = self._floor_rgb * light[hit_other, None]
        row = np.clip(colour, 0.0, 1.0).reshape(self.grid.width, self.per_pixel, 3).mean(axis=1)
        return np.round(row[None, :, ::-1] * 255.0).astype(np.uint8)

    def close(self) -> None:
        pass
