"""What the calibration took for the target, drawn for a person to check (uint8 BGR images, no I/O).

- :func:`overlay_image`: one frame with the pixels the classifier takes tinted (green on the target,
  magenta where it wrongly takes background), the target's outline (yellow: where the tool found it;
  cyan: the user's label, with its point or box), and the frame's name and figures written on it;
- :func:`contact_sheet`: several overlays tiled into one image;
- :func:`pages`: every frame's overlay, :data:`TILES_PER_PAGE` to a sheet (what ``snaketrack calibrate
  --overlay`` writes: ``<stem>.png``, then ``<stem>_2.png``, ...).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from snaketrack.calibration.fit import TargetDetection
from snaketrack.colour_model import Classifier, target_mask

TILES_PER_PAGE = 16
"""Overlays on one sheet (4 x 4)."""
TAKEN, WRONG = (0, 255, 0), (255, 0, 255)
"""BGR tints: target pixels the classifier takes; background pixels it takes (wrongly)."""
FOUND_OUTLINE, LABEL_OUTLINE = (0, 255, 255), (255, 255, 0)
"""BGR outlines: the target where the tool found it (yellow); the user's label (cyan)."""


def overlay_image(
    frame_bgr: np.ndarray, detection: TargetDetection | None, model: Classifier, caption: str = ""
) -> np.ndarray:
    """What the calibration took for the target, drawn on a copy of the frame. uint8 BGR, same shape.

    Pixels the classifier takes are tinted green, or magenta where they are background (beyond the
    target's edge ring) and so wrongly taken; the target's outline is drawn in yellow where the tool
    detected it, in cyan where the user labelled it (a point as a cross, a box as a rectangle); a frame
    without a target gets a red border, an ambiguous one an orange border. `caption` is written in the
    top left corner (the caller scales the tile first for it to be legible: see :func:`pages`).
    """
    out = frame_bgr.copy()
    taken = target_mask(frame_bgr, model).astype(bool)
    usable = detection is not None and not detection.ambiguous
    wrong = taken & detection.background if usable else taken
    for where, colour in ((taken & ~wrong, TAKEN), (wrong, WRONG)):
        out[where] = (0.4 * out[where] + 0.6 * np.array(colour)).astype(np.uint8)
    border = None if usable else (0, 0, 255) if detection is None else (0, 140, 255)
    if border is not None:
        cv2.rectangle(out, (0, 0), (out.shape[1] - 1, out.shape[0] - 1), border, 2)
    if detection is not None:
        colour = FOUND_OUTLINE if detection.label is None else LABEL_OUTLINE
        contours, _ = cv2.findContours(
            detection.target.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
        )
        cv2.drawContours(out, contours, -1, colour, 1)
        label = detection.label
        if label is not None and label.point is not None:
            cv2.drawMarker(
                out, (int(label.point[0]), int(label.point[1])), LABEL_OUTLINE, cv2.MARKER_CROSS, 7, 1
            )
        if label is not None and label.box is not None:
            x, y, w, h = label.box
            cv2.rectangle(out, (x, y), (x + w - 1, y + h - 1), LABEL_OUTLINE, 1)
    return out


def _caption(tile: np.ndarray, text: str) -> None:
    """Write up to three lines in the top left corner, white on a darkened band."""
    lines = text.split("\n")[:3]
    band = tile[: 4 + 14 * len(lines)]
    band[:] = (band * 0.35).astype(np.uint8)
    for y, line in enumerate(lines):
        cv2.putText(
            tile, line, (4, 13 + 14 * y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA
        )


def contact_sheet(
    images_bgr: Sequence[np.ndarray], columns: int = 4, tile_width: int = 320, captions: Sequence[str] = ()
) -> np.ndarray:
    """Tile images (each resized to tile_width, aspect kept, captioned) into one uint8 BGR image, row by row."""
    tiles = []
    for k, img in enumerate(images_bgr):
        h, w = img.shape[:2]
        th = max(1, round(h * tile_width / w))
        tile = cv2.resize(img, (tile_width, th), interpolation=cv2.INTER_NEAREST)
        if k < len(captions) and captions[k]:
            _caption(tile, captions[k])
        tiles.append(tile)
    tile_h = max(t.shape[0] for t in tiles)
    tiles = [np.pad(t, ((0, tile_h - t.shape[0]), (0, 0), (0, 0))) for t in tiles]
    columns = min(columns, len(tiles))
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % columns)
    rows = [np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)]
    return np.vstack(rows)


def pages(
    frames_bgr: Sequence[np.ndarray],
    detections: Sequence[TargetDetection | None],
    model: Classifier,
    captions: Sequence[str],
    per_page: int = TILES_PER_PAGE,
) -> list[np.ndarray]:
    """Every frame's overlay, captioned, `per_page` to a contact sheet, in input order."""
    tiles = [overlay_image(f, d, model) for f, d in zip(frames_bgr, detections, strict=True)]
    return [
        contact_sheet(tiles[i : i + per_page], captions=captions[i : i + per_page])
        for i in range(0, len(tiles), per_page)
    ]


def page_paths(first: str, count: int) -> list[str]:
    """The sheets' file names: `first` (e.g. cam_overlay.png), then cam_overlay_2.png, ..."""
    stem, dot, ext = first.rpartition(".")
    if not dot:
        stem, ext = first, "png"
    return [first] + [f"{stem}_{k}.{ext}" for k in range(2, count + 1)]
