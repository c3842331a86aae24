"""The gait-equation controller's perception: steering moment, target coverage, and the distance estimate."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from snaketrack.calibration_file import default_colour_model
from snaketrack.colour_model import target_mask
from snaketrack.controller import GaitEquationController, GaitParams, Sensed
from snaketrack.interface import PAPER_INTERFACE


def _row_with_ball(first_col: int, width_px: int = 2) -> np.ndarray:
    """A (1, 32, 3) BGR row, pure red over `width_px` columns from `first_col`, grey elsewhere."""
    row = np.full((1, 32, 3), 90, np.uint8)
    row[0, first_col : first_col + width_px] = (0, 0, 230)
    return row


def _estimated_distance(params: GaitParams, frame: np.ndarray) -> float:
    ctrl = GaitEquationController(params, camera="raycast")
    n = PAPER_INTERFACE.num_joints
    ctrl.act(Sensed(0.0, np.zeros(n), np.zeros(n), 0.0, frame))
    return ctrl._distance


def test_a_centred_ball_reads_the_same_with_and_without_the_perspective_correction():
    frame = _row_with_ball(15)  # columns 15-16: centroid on the optical axis
    plain = _estimated_distance(GaitParams(), frame)
    corrected = _estimated_distance(replace(GaitParams(), coverage_cos_power=1.0), frame)
    assert corrected == pytest.approx(plain, rel=1e-9)


@pytest.mark.parametrize("power", [1.0, 2.0])
def test_an_off_axis_ball_is_read_farther_by_cos_theta_to_the_power(power):
    frame = _row_with_ball(26)  # columns 26-27, centroid 26.5: moment (26.5 + 0.5 - 16) / 16
    moment, _ = GaitEquationController(camera="raycast").perceive(target_mask(frame, default_colour_model()))
    assert moment == pytest.approx(11 / 16)
    theta = math.atan(moment * math.tan(math.radians(PAPER_INTERFACE.camera.fovx_deg) / 2))
    plain = _estimated_distance(GaitParams(), frame)
    corrected = _estimated_distance(replace(GaitParams(), coverage_cos_power=power), frame)
    # a single row's coverage falls with the distance itself, so the estimate scales by 1 / cos ** p
    assert corrected == pytest.approx(plain / math.cos(theta) ** power, rel=1e-9)
    assert math.degrees(theta) == pytest.approx(47.7, abs=0.1)  # atan(1.1)
