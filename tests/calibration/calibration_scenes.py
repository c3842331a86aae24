"""Test data shared by the calibration tests: the committed calibration set and mask helpers.

``data/`` holds 36 rendered 160x100 frames (``<name>.png``) with their true target masks
(``<name>_mask.png``, 255 where a pixel's centre sees the ball), made by
:func:`snaketrack.sim.calibration_frames.write_calibration_set` (seed 14): lights 0.3x-2x nominal;
grey, brown, green and beige floors; grey, blue, warm and pink skies; an orange box, a pink cylinder,
skin-coloured and wooden things beside the ball; the ball at 1.5-6 m and -40 to +40 deg. Regenerate with::

    .venv/bin/python -c "from snaketrack.sim.calibration_frames import write_calibration_set as w; w('tests/calibration/data')"
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

DATA = Path(__file__).resolve().parent / "data"
WIDTH, HEIGHT = 160, 100


@dataclass(frozen=True)
class Shot:
    """One committed frame with its truth."""

    name: str
    """File name of the frame, e.g. "s03_beige_pink_l1_d3.4_b-36.png"."""
    bgr: np.ndarray
    """Shape (H, W, 3) uint8 BGR."""
    target_mask: np.ndarray
    """Pixels whose centre sees the ball, shape (H, W) bool."""

    @property
    def inner(self) -> np.ndarray:
        """Pixels the ball covers fully: the true mask eroded by 1 px, shape (H, W) bool."""
        return shrink(self.target_mask, 1)

    @property
    def background(self) -> np.ndarray:
        """Pixels clear of the ball and its antialiased edge: beyond the true mask grown by 2 px."""
        return ~grow(self.target_mask, 2)


@functools.cache
def committed_set() -> tuple[Shot, ...]:
    """The committed frames and masks, in name order."""
    shots = []
    for path in sorted(DATA.glob("s*.png")):
        if path.stem.endswith("_mask"):
            continue
        frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
        mask = cv2.imread(str(path.with_name(f"{path.stem}_mask.png")), cv2.IMREAD_GRAYSCALE)
        shots.append(Shot(path.name, frame, mask > 127))
    assert len(shots) == 36, f"expected 36 committed frames in {DATA}, found {len(shots)}"
    return tuple(shots)


def grow(mask: np.ndarray, px: int) -> np.ndarray:
    """`mask` dilated by `px` pixels (square), shape (H, W) bool."""
    k = 2 * px + 1
    return cv2.dilate(mask.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)


def shrink(mask: np.ndarray, px: int) -> np.ndarray:
    """`mask` eroded by `px` pixels (square), shape (H, W) bool."""
    k = 2 * px + 1
    return cv2.erode(mask.astype(np.uint8), np.ones((k, k), np.uint8), borderValue=0).astype(bool)


def scores_on_truth(masks: list[np.ndarray], shots) -> tuple[float, float, float, float]:
    """(pooled share of true inner pixels taken, pooled share of true background taken, worst frame's
    inner share, worst frame's background share) of classifier masks (H, W), one per shot."""
    found = inner = taken = background = 0
    worst_found, worst_taken = 1.0, 0.0
    for m, s in zip(masks, shots, strict=True):
        m = m.astype(bool)
        found += int(m[s.inner].sum())
        inner += int(s.inner.sum())
        taken += int(m[s.background].sum())
        background += int(s.background.sum())
        if s.inner.any():
            worst_found = min(worst_found, float(m[s.inner].mean()))
        worst_taken = max(worst_taken, float(m[s.background].mean()))
    return found / inner, taken / background, worst_found, worst_taken


def row_column(row: np.ndarray) -> float:
    """Coverage-weighted column (cell centres at +0.5) of a row, shape (W,); NaN for an empty row."""
    total = float(row.sum())
    if total <= 0:
        return float("nan")
    return float((row * (np.arange(row.size) + 0.5)).sum() / total)
