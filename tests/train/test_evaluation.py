"""run_episode: what it records, which camera it gives a controller, and that runs repeat exactly."""

import numpy as np
import pytest

from snaketrack import metrics
from snaketrack.controller import GaitEquationController
from snaketrack.train.evaluation import END_STEPS, controller_camera, run_episode, start_seeds
from snaketrack.train.report import LOST_AFTER_STEPS


def test_baseline_keeps_the_target_in_view_for_3000_steps_on_the_line():
    # the ray-cast row keeps this a few seconds; the committed report uses the 128 x 80 render
    tr = run_episode(GaitEquationController(camera="raycast"), "line", seed=1, pace="authors", steps=3000)
    assert tr.end_reason == END_STEPS and tr.steps == 3000
    assert metrics.first_lost_step(tr.visible, LOST_AFTER_STEPS) is None
    assert tr.time[-1] == np.float64(150.0)
    assert tr.head_xy.shape == tr.target_xy.shape == (3000, 2)
    assert tr.heading.shape == tr.distance.shape == tr.bearing.shape == tr.visible.shape == (3000,)
    assert tr.snapshot_steps.tolist() == [0, 1000, 2000, 3000]
    assert tr.body_xy.shape == (4, 9, 2) and tr.snapshot_target_xy.shape == (4, 2)
    np.testing.assert_allclose(tr.distance, metrics.distances(tr.head_xy, tr.target_xy), atol=1e-9)
    np.testing.assert_allclose(
        tr.phi, metrics.bearing_errors(tr.head_xy, tr.heading, tr.target_xy), atol=1e-9
    )
    assert 3.0 < tr.distance.mean() < 5.0
    assert tr.head_xy[-1, 0] > 30.0  # it went somewhere: the target moves 45 m in 150 s at most


def test_same_seed_same_run():
    a = run_episode(GaitEquationController(camera="raycast"), "random", seed=5, pace="constant", steps=150)
    b = run_episode(GaitEquationController(camera="raycast"), "random", seed=5, pace="constant", steps=150)
    for name in ("head_xy", "target_xy", "heading", "distance", "bearing", "visible", "body_xy"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_start_seed_draws_other_initial_joints_on_the_same_track():
    assert start_seeds(7, 3) == [7, 100_007, 200_007] and start_seeds(7, 1) == [7]
    with pytest.raises(ValueError, match="starts must be at least 1"):
        start_seeds(7, 0)
    runs = {
        s: run_episode(GaitEquationController(camera="raycast"), "random", seed=5, pace="constant", steps=40,
                       start_seed=s)
        for s in (None, 5, 100_005)
    }  # fmt: skip
    for name in ("head_xy", "target_xy", "body_xy"):  # the default start is the track's own seed
        np.testing.assert_array_equal(getattr(runs[None], name), getattr(runs[5], name))
    # the same track: the target's path along it does not depend on the robot at constant pace
    np.testing.assert_array_equal(runs[5].target_xy, runs[100_005].target_xy)
    bend = np.abs(runs[5].body_xy[0] - runs[100_005].body_xy[0]).max()
    assert 1e-4 < bend < 0.1  # other initial joint angles (within +-0.05 rad), the same place
    assert not np.array_equal(runs[5].head_xy, runs[100_005].head_xy)


class _Spy:
    """A motionless controller that records the frame and mask shapes it is given."""

    name = "spy"

    def __init__(self, camera=None):
        if camera is not None:
            self.camera = camera
        self.shapes = []

    def reset(self):
        self.shapes.clear()

    def act(self, sensed):
        frame = None if sensed.frame_bgr is None else sensed.frame_bgr.shape
        self.shapes.append((frame, sensed.target_mask.shape))
        assert sensed.joint_pos.shape == sensed.joint_vel.shape == (8,)
        return np.zeros(8)


def test_camera_comes_from_the_controller_or_defaults_to_the_row():
    assert controller_camera(GaitEquationController()) == "render"
    assert controller_camera(_Spy()) == "raycast"
    spy = _Spy()
    tr = run_episode(spy, "line", seed=1, steps=3)
    # the ray-cast camera gives the row's coverage only; the rendered one the frame and its classified mask
    assert tr.camera == "raycast" and spy.shapes == [(None, (1, 32))] * 3
    spy = _Spy(camera="render")
    tr = run_episode(spy, "line", seed=1, steps=3)
    assert tr.camera == "render" and spy.shapes == [((80, 128, 3), (80, 128))] * 3
