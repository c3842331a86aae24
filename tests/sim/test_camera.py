"""The two camera sources agree, and the ball shows in the sampled row at every distance and bearing."""

import mujoco
import numpy as np
import pytest

from snaketrack.colour_model import ColourModel, extract_red_row
from snaketrack.sim.cameras import RayCastRowCamera, RenderedCamera
from snaketrack.sim.scene import build_model

POSES = [(d, b) for d in (1.0, 2.0, 4.0, 6.0, 8.0) for b in (-50.0, -30.0, -10.0, 0.0, 15.0, 40.0)]


@pytest.fixture(scope="module")
def scene():
    model = build_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    render = RenderedCamera(model, 320, 200)
    ray = RayCastRowCamera(model)
    yield model, data, render, ray
    render.close()


def _rows(scene, distance, bearing_deg):
    model, data, render, ray = scene
    b = np.radians(bearing_deg)
    data.mocap_pos[model.body("target").mocapid[0]] = (distance * np.cos(b), distance * np.sin(b), 0.2)
    mujoco.mj_forward(model, data)
    cm = ColourModel()
    return extract_red_row(render.frame(data), cm), extract_red_row(ray.frame(data), cm)


def _centroid(row):
    return float((np.arange(len(row)) * row).sum() / row.sum())


@pytest.mark.parametrize("distance,bearing", POSES)
def test_target_shows_in_the_sampled_row_and_both_sources_agree(scene, distance, bearing):
    rendered, cast = _rows(scene, distance, bearing)
    assert rendered.max() > 0 and cast.max() > 0, "the ball must show in the sampled row"
    assert abs(_centroid(rendered) - _centroid(cast)) <= 1.0
    assert abs(int(rendered.argmax()) - int(cast.argmax())) <= 1
    # brightness: the peak intensity and the summed intensity agree
    assert cast.max() == pytest.approx(rendered.max(), abs=0.12)
    assert cast.sum() == pytest.approx(rendered.sum(), abs=0.12, rel=0.2)


def test_target_moves_across_the_row_with_its_bearing(scene):
    columns = [_centroid(_rows(scene, 4.0, b)[1]) for b in (40.0, 20.0, 0.0, -20.0, -40.0)]
    assert np.all(np.diff(columns) > 1.5)  # left of centre (positive bearing) is the low columns
    assert columns[2] == pytest.approx(15.5, abs=0.5)


def test_intensity_falls_with_distance(scene):
    sums = [_rows(scene, d, 10.0)[1].sum() for d in (1.0, 2.0, 4.0, 8.0)]
    assert np.all(np.diff(sums) < 0)


def test_no_target_gives_a_dark_row(scene):
    rendered, cast = _rows(scene, 40.0, 170.0)  # behind the camera
    assert rendered.max() == 0.0 and cast.max() == 0.0


def test_the_rendered_ball_gives_as_much_red_as_the_exact_sphere_at_the_tracking_distance():
    """At 3.5-4.5 m and bearings within 8 deg the policy reads the distance from 1-2 lit pixels, so a few %
    less red in the deploy loop's 640 x 400 render than in the training row moves where it stops. With
    MuJoCo's default tessellation (28 x 16) the rendered ball gave 2.9% less (0.971); the scene's 128 x 64
    gives 0.984."""
    model = build_model()
    assert (model.vis.quality.numslices, model.vis.quality.numstacks) == (128, 64)
    data = mujoco.MjData(model)
    render, ray, cm = RenderedCamera(model, 640, 400), RayCastRowCamera(model), ColourModel()
    rendered = cast = 0.0
    for distance in (3.5, 4.0, 4.5):
        for bearing in np.radians([-8, -4, 0, 4, 8]):
            data.mocap_pos[model.body("target").mocapid[0]] = (
                distance * np.cos(bearing),
                distance * np.sin(bearing),
                0.2,
            )
            mujoco.mj_forward(model, data)
            rendered += extract_red_row(render.frame(data), cm).sum()
            cast += extract_red_row(ray.frame(data), cm).sum()
    render.close()
    assert rendered / cast == pytest.approx(1.0, abs=0.022)
