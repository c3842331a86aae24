"""The two camera sources agree on the target row, under any light, and the row measures the target only.

- The ray-cast camera casts its rays against the ball analytically; on the same rays MuJoCo's own ray
  caster (``mj_multiRay``) gives the same hits.
- The rendered camera goes render -> classify -> coverage, as a real camera does; at 30 poses from 1 to
  8 m and -50 to +40 deg bearing, with the lights anywhere from 0.3x to 2x nominal and the target, floor
  and sky colours jittered, it agrees with the ray-cast row within 0.05 per cell and 1 cell in the centroid.
"""

import math

import mujoco
import numpy as np
import pytest

from snaketrack.calibration_file import default_colour_model
from snaketrack.colour_model import extract_target_row
from snaketrack.sim.cameras import RayCastRowCamera, RenderedCamera, head_camera_geomgroup
from snaketrack.sim.scene import SceneSpec, build_model, jittered, lit

RNG = np.random.default_rng(14)
AGREEMENT_POSES = [
    (float(d), float(b), float(light))
    for d, b, light in zip(
        RNG.uniform(1.0, 8.0, 30),
        RNG.uniform(-50.0, 40.0, 30),
        np.exp(RNG.uniform(np.log(0.3), np.log(2.0), 30)),
        strict=True,
    )
]
"""(distance m, bearing deg, light scale) of the agreement test, drawn once with a fixed seed."""


def place_target(model, data, distance, bearing_deg):
    b = math.radians(bearing_deg)
    data.mocap_pos[model.body("target").mocapid[0]] = (distance * math.cos(b), distance * math.sin(b), 0.2)
    mujoco.mj_forward(model, data)


def centroid(row):
    return float((np.arange(len(row)) * row).sum() / row.sum())


@pytest.fixture(scope="module")
def nominal():
    model = build_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data, RayCastRowCamera(model)


def multiray_coverage(model, data, camera: RayCastRowCamera) -> np.ndarray:
    """The same rays as `camera`, cast by MuJoCo against the whole scene: share of each cell's rays whose
    first hit is the ball."""
    rot = data.cam_xmat[camera.cam_id].reshape(3, 3)
    dirs = camera.directions @ rot.T
    n = len(dirs)
    geom, dist = np.zeros(n, np.int32), np.zeros(n)
    mujoco.mj_multiRay(model, data, data.cam_xpos[camera.cam_id], dirs.reshape(-1), head_camera_geomgroup(),
                       1, -1, geom, dist, None, n, 100.0)  # fmt: skip
    return (geom == camera.target_geom).reshape(camera.grid.width, camera.per_cell).mean(axis=1)


@pytest.mark.parametrize(
    "distance,bearing", [(d, b) for d in (1.0, 2.5, 4.0, 6.0, 8.0) for b in (-50, -12, 0, 7, 40)]
)
def test_the_analytic_rays_hit_what_mujocos_ray_caster_hits(nominal, distance, bearing):
    model, data, camera = nominal
    place_target(model, data, distance, bearing)
    exact = camera.frame(data)[0]
    cast = multiray_coverage(model, data, camera)
    assert exact.max() > 0, "the ball must show in the sampled row"
    # a ray grazing the sphere may go either way: at most one ray of a cell
    np.testing.assert_allclose(exact, cast, atol=1.0 / camera.per_cell + 1e-6)


@pytest.mark.parametrize("pose", range(len(AGREEMENT_POSES)))
def test_the_rendered_camera_through_the_classifier_agrees_with_the_ray_cast_row(pose):
    distance, bearing, light = AGREEMENT_POSES[pose]
    rng = np.random.default_rng(pose)
    model = build_model(scene=lit(jittered(SceneSpec(), rng), light))
    data = mujoco.MjData(model)
    place_target(model, data, distance, bearing)
    render = RenderedCamera(model, 640, 400)
    try:
        rendered = extract_target_row(render.frame(data), default_colour_model())
    finally:
        render.close()
    cast = RayCastRowCamera(model).frame(data)[0]
    assert rendered.max() > 0 and cast.max() > 0
    assert np.abs(rendered - cast).max() <= 0.05, (rendered.round(3), cast.round(3))
    assert abs(centroid(rendered) - centroid(cast)) <= 1.0


def test_the_target_moves_across_the_row_with_its_bearing(nominal):
    model, data, camera = nominal
    columns = []
    for b in (40.0, 20.0, 0.0, -20.0, -40.0):
        place_target(model, data, 4.0, b)
        columns.append(centroid(camera.frame(data)[0]))
    assert np.all(np.diff(columns) > 1.5)  # left of centre (positive bearing) is the low columns
    assert columns[2] == pytest.approx(15.5, abs=0.5)


def test_coverage_falls_with_distance_as_the_ball_shrinks(nominal):
    """A ball of radius r at distance D spans about 2 r / D rad; a cell of the row is 0.1 rad on a side, so
    at 4 m the ball's disc (about a cell across) covers about pi / 4 of a cell, split between two cells."""
    model, data, camera = nominal
    sums = []
    for d in (1.0, 2.0, 4.0, 8.0):
        place_target(model, data, d, 10.0)
        sums.append(float(camera.frame(data).sum()))
    assert np.all(np.diff(sums) < 0)
    assert sums[2] == pytest.approx(math.pi / 4, rel=0.2)


def test_no_target_gives_an_empty_row(nominal):
    model, data, camera = nominal
    place_target(model, data, 40.0, 170.0)  # behind the camera
    assert camera.frame(data).max() == 0.0
