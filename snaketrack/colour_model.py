"""Frame to red intensities: the one function the simulated and the real camera both go through.

A pixel's red intensity is its *redness* ``(R - max(G, B)) / 255`` mapped through a threshold and a
full-scale value and clipped to [0, 1]. Redness is linear in how much of the pixel the target covers
(a red ball over a grey background mixes linearly), so, as in the paper, the intensity grows as the target
comes closer and covers more of each pixel. Calibration (``snaketrack calibrate``) chooses the threshold
and full scale for a camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from snaketrack.interface import POLICY_INTERFACE, CameraGrid


@dataclass(frozen=True)
class ColourModel:
    """Parameters of the redness-to-intensity map."""

    threshold: float = 0.02
    """Redness (in [0, 1]) at and below which a pixel counts as background (intensity 0)."""
    full_scale: float = 0.6
    """Redness at and above which a pixel counts as fully covered by the target (intensity 1)."""

    def __post_init__(self):
        if not (0.0 <= self.threshold < self.full_scale <= 1.0):
            raise ValueError(
                f"colour model needs 0 <= threshold < full_scale <= 1, got threshold={self.threshold}, "
                f"full_scale={self.full_scale}; recalibrate with `snaketrack calibrate`"
            )


def redness(pixels_bgr: np.ndarray) -> np.ndarray:
    """Redness ``(R - max(G, B)) / 255`` of BGR uint8 pixels. Shape (..., 3) -> (...), in [-1, 1]."""
    p = pixels_bgr.astype(np.float32)
    return (p[..., 2] - np.maximum(p[..., 0], p[..., 1])) / 255.0


def red_intensity(pixels_bgr: np.ndarray, model: ColourModel) -> np.ndarray:
    """Red intensity in [0, 1] of BGR uint8 pixels. Shape (..., 3) -> (...), float32."""
    r = redness(pixels_bgr)
    return np.clip((r - model.threshold) / (model.full_scale - model.threshold), 0.0, 1.0).astype(np.float32)


def sample_row_pixels(frame_bgr: np.ndarray, grid: CameraGrid = POLICY_INTERFACE.camera) -> np.ndarray:
    """The sampled row of `frame_bgr` at the policy's grid resolution, by area averaging.

    Args:
        frame_bgr: uint8 image, shape (H, W, 3), BGR as OpenCV delivers it. Either a full frame of any
            size (area-resized to grid.height x grid.width) or, shape (1, grid.width, 3), the already
            averaged sampled row (what the ray-cast camera produces).
    Returns:
        uint8 array, shape (grid.width, 3).
    """
    if not isinstance(frame_bgr, np.ndarray) or frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3:
        shape = getattr(frame_bgr, "shape", None)
        raise ValueError(
            f"expected a BGR frame of shape (H, W, 3), got {type(frame_bgr).__name__} of shape {shape}"
        )
    if frame_bgr.dtype != np.uint8:
        raise ValueError(
            f"expected a uint8 frame, got dtype {frame_bgr.dtype}; convert with frame.astype(np.uint8)"
        )
    h, w = frame_bgr.shape[:2]
    if (h, w) == (1, grid.width):
        return frame_bgr[0]
    if h < grid.height or w < grid.width:
        raise ValueError(f"frame {w}x{h} is smaller than the policy's {grid.width}x{grid.height} grid")
    if (h, w) != (grid.height, grid.width):
        frame_bgr = cv2.resize(frame_bgr, (grid.width, grid.height), interpolation=cv2.INTER_AREA)
    return frame_bgr[grid.row]


def extract_red_row(
    frame_bgr: np.ndarray, model: ColourModel, grid: CameraGrid = POLICY_INTERFACE.camera
) -> np.ndarray:
    """Frame to the policy's red-intensity row: shape (H, W, 3) uint8 BGR -> (grid.width,) float32 in [0, 1]."""
    return red_intensity(sample_row_pixels(frame_bgr, grid), model)
