"""What the calibration took for the target, drawn for a person to check (uint8 BGR images, no I/O).

- :func:`overlay_image`: one frame with the pixels the classifier takes tinted (green on the target,
  magenta where it wrongly takes background) and the detected target outlined;
- :func:`contact_sheet`: several overlays tiled into one image (what ``snaketrack calibrate --overlay``
  writes).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from snaketrack.calibration.fit import TargetDetection
from snaketrack.colour_model import ColourModel, target_mask


def overlay_image(frame_bgr: np.ndarray, detection: TargetDetection | None, model: ColourModel) -> np.ndarray:
    """What the calibration took for the target, drawn on a copy of the frame. uint8 BGR, same shape.

    Pixels the classifier takes are tinted green, or magenta where they are background (beyond the
    target's edge ring) and so wrongly taken; the detected target's outline is drawn in yellow; a frame
    without a target gets a red border.
    """
    out = frame_bgr.copy()
    taken = target_mask(frame_bgr, model).astype(bool)
    wrong = taken & detection.background if detection is not None else taken
    for where, colour in ((taken & ~wrong, (0, 255, 0)), (wrong, (255, 0, 255))):
        out[where] = (0.4 * out[where] + 0.6 * np.array(colour)).astype(np.uint8)
    if detection is None:
        cv2.rectangle(out, (0, 0), (out.shape[1] - 1, out.shape[0] - 1), (0, 0, 255), 2)
    else:
        contours, _ = cv2.findContours(
            detection.target.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
        )
        cv2.drawContours(out, contours, -1, (0, 255, 255), 1)
    return out


def contact_sheet(images_bgr: Sequence[np.ndarray], columns: int = 4, tile_width: int = 320) -> np.ndarray:
    """Tile images (each resized to tile_width, aspect kept) into one uint8 BGR image, row by row."""
    tiles = []
    for img in images_bgr:
        h, w = img.shape[:2]
        th = max(1, round(h * tile_width / w))
        tiles.append(cv2.resize(img, (tile_width, th), interpolation=cv2.INTER_NEAREST))
    tile_h = max(t.shape[0] for t in tiles)
    tiles = [np.pad(t, ((0, tile_h - t.shape[0]), (0, 0), (0, 0))) for t in tiles]
    columns = min(columns, len(tiles))
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % columns)
    rows = [np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)]
    return np.vstack(rows)
