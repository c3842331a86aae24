"""The simulated head camera: two sources of what the policy sees.

- :class:`RenderedCamera` renders the head camera offscreen with MuJoCo (``MUJOCO_GL=egl``, shadows off)
  at any resolution, as BGR uint8 like OpenCV: what the deploy path's simulated camera uses. Its frames go
  through the same classifier and coverage row as a real camera's
  (:func:`snaketrack.colour_model.extract_target_row`).
- :class:`RayCastRowCamera` computes the row's target coverage directly: the share of each cell's
  sub-rays that hit the ball. Training uses this one.

The robot's own geoms are hidden from the head camera in both sources.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from snaketrack.hardware.robot_description import ROBOT_GEOM_GROUP
from snaketrack.interface import PAPER_INTERFACE, CameraGrid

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
    """Target coverage of the sampled row's cells, from rays cast against the ball. Returns (1, grid.width)
    float32 in [0, 1]: the mask :func:`snaketrack.colour_model.coverage_row` takes as the row itself.

    Each cell is sampled at `subsamples` = (across, down) ray directions spread evenly over the cell (a
    pinhole camera, square pixels, the grid's field of view). A ray hits the ball of radius r whose centre
    lies at distance D along direction c exactly when its angle to c is at most asin(r / D), so the rays are
    cast analytically: one 3-vector product per ray, no scene query. Nothing else in the scene can hide
    the ball from the head camera: the robot's geoms are invisible to it and the floor lies below the ball.
    ``tests/sim/test_camera.py`` checks the result against ``mujoco.mj_multiRay`` on the same rays and
    against the rendered camera through the colour classifier.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        grid: CameraGrid = PAPER_INTERFACE.camera,
        subsamples: tuple[int, int] = (12, 8),
        camera: str = HEAD_CAMERA,
    ):
        self.model = model
        self.grid = grid
        self.cam_id = model.camera(camera).id
        self.target_geom = model.geom("target").id
        self.target_radius = float(model.geom_size[self.target_geom, 0])
        nx, ny = subsamples
        self.per_cell = nx * ny
        self.directions = row_ray_directions(grid, subsamples)
        """Unit ray directions in the camera frame (x right, y up, looking along -z), shape
        (grid.width * nx * ny, 3), cell by cell from the left."""
        cells = self.directions.reshape(grid.width, self.per_cell, 3)
        self._cell_rays = cells
        """The same directions grouped by cell, (grid.width, nx * ny, 3) (a view)."""
        centres = cells.mean(axis=1)
        self._cell_axes = centres / np.linalg.norm(centres, axis=1, keepdims=True)
        """Each cell's mean ray direction, (grid.width, 3)."""
        self._cell_spread = np.arccos(np.clip(np.einsum("crk,ck->cr", cells, self._cell_axes), -1, 1)).max(
            axis=1
        )
        """Largest angle (rad) between a cell's rays and its axis, (grid.width,): a ball whose cone is
        farther than this from the axis cannot be hit by any of the cell's rays."""
        self._max_spread = float(self._cell_spread.max())
        self._data = None
        self._views = ()

    def _data_views(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views of `data` that :meth:`frame` reads, made once per MjData (its arrays never move): the
        camera's rotation transposed (3, 3) (world to camera frame), the ball's centre (3,) and the
        camera's position (3,), in m."""
        if data is not self._data:
            rot = data.cam_xmat[self.cam_id].reshape(3, 3)
            self._views = (rot.T, data.geom_xpos[self.target_geom], data.cam_xpos[self.cam_id])
            self._data = data
        return self._views

    def frame(self, data: mujoco.MjData) -> np.ndarray:
        world_to_cam, ball, cam = self._data_views(data)
        centre = world_to_cam @ (ball - cam)  # the ball's centre in the camera frame
        dist = math.sqrt(centre.dot(centre))  # np.linalg.norm(centre), as norm computes it, to the bit
        if dist <= self.target_radius:
            return np.ones((1, self.grid.width), dtype=np.float32)
        unit = centre / dist
        cone = math.asin(self.target_radius / dist)
        out = np.zeros((1, self.grid.width), dtype=np.float32)
        reach = cone + self._cell_spread  # farthest angle from each cell's axis at which it sees the ball
        if cone + self._max_spread > math.pi:  # only for cells wider than 90 deg
            reach = np.minimum(reach, math.pi)
        (near,) = (self._cell_axes @ unit >= np.cos(reach)).nonzero()
        if near.size:  # only cells the ball's cone can reach are cast
            hits = self._cell_rays[near] @ unit >= math.cos(cone)  # (near.size, nx * ny)
            # the share of each cell's rays that hit: their mean, as a float64 sum over the count
            out[0, near] = hits.sum(axis=1, dtype=np.float64) / self.per_cell
        return out

    def close(self) -> None:
        pass


def row_ray_directions(grid: CameraGrid, subsamples: tuple[int, int]) -> np.ndarray:
    """Unit ray directions through `subsamples` = (across, down) points of each cell of the sampled row, in
    the camera frame (x right, y up, looking along -z): shape (grid.width * across * down, 3), cell by cell
    from the left."""
    nx, ny = subsamples
    tan_half_y = math.tan(math.radians(grid.fovy_deg) / 2)
    px = tan_half_y * 2 / grid.height  # cell size on the z = -1 image plane
    cols = (np.arange(grid.width)[:, None] + (np.arange(nx) + 0.5)[None, :] / nx).reshape(-1)
    rows = grid.row + (np.arange(ny) + 0.5) / ny
    u = (cols - grid.width / 2) * px
    v = (grid.height / 2 - rows) * px
    uu = np.repeat(u.reshape(grid.width, nx), ny, axis=1).reshape(-1)
    vv = np.tile(np.repeat(v[None, :], nx, axis=0).reshape(-1), grid.width)
    dirs = np.stack([uu, vv, -np.ones_like(uu)], axis=1)
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
