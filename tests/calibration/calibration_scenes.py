"""Rendered calibration scenes shared by the calibration tests: frames with their true target masks.

Frames are rendered once per test session (about 2 s for all scenes at 160x100).
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from snaketrack.sim.calibration_frames import SimFrame, render_frames, target_positions
from snaketrack.sim.scene import SceneSpec

WIDTH, HEIGHT = 160, 100

SCENES: dict[str, SceneSpec] = {
    "nominal": SceneSpec(),
    "dim": SceneSpec(headlight_ambient=0.25, headlight_diffuse=0.3, top_light_diffuse=0.3),
    "bright": SceneSpec(headlight_ambient=0.5, headlight_diffuse=0.6, top_light_diffuse=0.55),
    "dark_floor_blue_sky": SceneSpec(floor_rgb=(0.25, 0.27, 0.3), sky_rgb=(0.45, 0.6, 0.9)),
    "green_floor_white_sky": SceneSpec(floor_rgb=(0.3, 0.5, 0.3), sky_rgb=(0.95, 0.95, 0.95)),
    # a brownish floor is a little red itself (redness about 0.13): the threshold has to rise above it
    "warm_floor": SceneSpec(floor_rgb=(0.6, 0.45, 0.4), sky_rgb=(0.85, 0.85, 0.8)),
}
"""Lighting and background colours the calibration must cope with."""

FIT_POSITIONS = target_positions((1.5, 2.5, 3.5, 5.0), (-30.0, 0.0, 30.0))
"""Target positions (m) of the frames a calibration is fitted to."""
HELD_OUT_POSITIONS = target_positions((2.0, 3.0, 4.0, 6.0), (-40.0, -10.0, 15.0, 40.0))
"""Other positions (m), for checking a fitted model on frames it has not seen."""


@functools.cache
def scene_frames(name: str, held_out: bool = False) -> tuple[SimFrame, ...]:
    """The rendered frames of one scene (cached for the session)."""
    positions = HELD_OUT_POSITIONS if held_out else FIT_POSITIONS
    return tuple(render_frames(SCENES[name], positions, WIDTH, HEIGHT))


def grow(mask: np.ndarray, px: int) -> np.ndarray:
    """`mask` dilated by `px` pixels (square), shape (H, W) bool."""
    k = 2 * px + 1
    return cv2.dilate(mask.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)


def shrink(mask: np.ndarray, px: int) -> np.ndarray:
    """`mask` eroded by `px` pixels (square), shape (H, W) bool."""
    k = 2 * px + 1
    return cv2.erode(mask.astype(np.uint8), np.ones((k, k), np.uint8), borderValue=0).astype(bool)


def row_column(intensities: np.ndarray) -> float:
    """Intensity-weighted column (pixel centres at +0.5) of a red row, shape (W,); NaN for an empty row."""
    total = float(intensities.sum())
    if total <= 0:
        return float("nan")
    return float((intensities * (np.arange(intensities.size) + 0.5)).sum() / total)
