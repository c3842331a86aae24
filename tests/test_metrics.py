"""The paper's metrics on hand-made trajectories with known answers."""

import math

import numpy as np
import pytest

from snaketrack import metrics


def test_ate_is_zero_at_the_desired_distance_whatever_the_bearing():
    assert metrics.ate(np.full(5, 4.0), np.linspace(0, 1, 5)) == 0.0


def test_ate_is_zero_with_the_target_centred_whatever_the_distance():
    assert metrics.ate(np.array([1.0, 9.0]), np.zeros(2)) == 0.0


def test_ate_and_its_running_curve_by_hand():
    d = np.array([2.0, 6.0, 4.0, 5.0])
    phi = np.radians([60.0, 30.0, 45.0, -120.0])  # sign ignored
    # terms: 2/4*1 = 0.5, 2/4*0.5 = 0.25, 0, 1/4*2 = 0.5
    assert metrics.step_errors(d, phi) == pytest.approx([0.5, 0.25, 0.0, 0.5])
    assert metrics.ate(d, phi) == pytest.approx(0.3125)
    assert metrics.ate_curve(d, phi) == pytest.approx([0.5, 0.375, 0.25, 0.3125])


def test_ate_of_an_empty_run_is_nan_and_shapes_must_match():
    assert math.isnan(metrics.ate(np.array([]), np.array([])))
    with pytest.raises(ValueError, match="same shape"):
        metrics.ate(np.ones(3), np.ones(2))


def test_distance_stats_by_hand():
    s = metrics.distance_stats(np.array([3.0, 5.0, 3.0, 5.0]))
    assert s.to_dict() == {"mean": 4.0, "std": 1.0, "min": 3.0, "max": 5.0}
    with pytest.raises(ValueError):
        metrics.distance_stats(np.array([]))


def test_distances_and_bearing_errors_from_positions():
    head = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    target = np.array([[3.0, 4.0], [1.0, 3.0], [-1.0, -math.tan(math.radians(10))]])
    heading = np.array([0.0, math.pi / 2, math.radians(170)])
    assert metrics.distances(head, target) == pytest.approx([5.0, 2.0, 1 / math.cos(math.radians(10))])
    # 53.13 deg off; dead ahead; -170 deg vs 170 deg is 20 deg across the wrap
    expected = [math.atan2(4, 3), 0.0, math.radians(20)]
    assert metrics.bearing_errors(head, heading, target) == pytest.approx(expected)


def test_first_lost_step_needs_a_full_run_out_of_view():
    v = np.array([True, False, False, True, False, False, False])
    assert metrics.first_lost_step(v, 3) == 6
    assert metrics.first_lost_step(v, 2) == 2
    assert metrics.first_lost_step(v, 4) is None
    assert metrics.first_lost_step(np.ones(10, bool), 1) is None
    assert metrics.time_in_view(v) == pytest.approx(2 / 7)
    with pytest.raises(ValueError):
        metrics.first_lost_step(v, 0)
