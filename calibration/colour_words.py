"""Background colours described in words, for the messages of ``snaketrack calibrate``.

:func:`colour_names` names HSV colours element-wise ("orange", "pink", "skin-coloured or beige", ...);
:func:`describe_colours` groups pixels by name with their typical hue, saturation and value and the
frames they appear in, e.g. "orange (hue 19 deg, saturation 0.95, value 0.90; 120 pixels) in 4 frames:
a_03.png, ...". Hues in OpenCV units (2 deg each) unless a name says degrees.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from snaketrack.colour_model import HUE_UNITS


def circular_mean_hue(hues: np.ndarray) -> float:
    """Mean of OpenCV hues (any shape, units of 2 deg) on the circle, in [0, 180)."""
    angle = np.asarray(hues, dtype=np.float64) * (2 * np.pi / HUE_UNITS)
    mean = np.arctan2(np.sin(angle).mean(), np.cos(angle).mean())
    return float(mean * HUE_UNITS / (2 * np.pi)) % HUE_UNITS


def colour_names(hue_deg: np.ndarray, saturation: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Words for HSV colours, element-wise: hue in degrees [0, 360), saturation and value in [0, 1].

    Returns an array of str of the inputs' (broadcast) shape.
    """
    h, s, v = np.broadcast_arrays(
        np.asarray(hue_deg, float), np.asarray(saturation, float), np.asarray(value, float)
    )
    reddish = (h < 10) | (h >= 345)
    warm = (h >= 10) & (h < 45)
    conditions = [
        v < 0.15,
        (s < 0.12) & (v > 0.85),
        s < 0.12,
        reddish & (s < 0.6) & (v > 0.5),
        reddish & (v < 0.45),
        reddish,
        warm & (v < 0.5),
        warm & (s < 0.55),
        warm,
        h < 70,
        h < 170,
        h < 260,
        h < 300,
    ]
    words = ["black", "white", "grey", "pink", "dark red", "red", "brown", "skin-coloured or beige", "orange",
             "yellow", "green", "blue", "purple"]  # fmt: skip
    return np.select(conditions, words, default="pink")


@dataclass(frozen=True)
class ColourGroup:
    """Pixels of one named colour: their typical HSV and the frames they appear in."""

    name: str
    hue_deg: float
    """Circular mean hue (deg)."""
    saturation: float
    """Median saturation in [0, 1]."""
    value: float
    """Median value in [0, 1]."""
    pixels: int
    frames: tuple[int, ...]
    """Indices of the frames that show them."""

    def describe(self, names: Sequence[str]) -> str:
        shown = ", ".join(names[i] for i in self.frames[:4]) + (", ..." if len(self.frames) > 4 else "")
        many = "frame" if len(self.frames) == 1 else "frames"
        return (
            f"{self.name} (hue {self.hue_deg:.0f} deg, saturation {self.saturation:.2f}, value "
            f"{self.value:.2f}; {self.pixels} pixels) in {len(self.frames)} {many}: {shown}"
        )


def describe_colours(pixels_per_frame: Sequence[np.ndarray]) -> list[ColourGroup]:
    """Group HSV pixels (per frame, each (N, 3) uint8, OpenCV units) by colour name, most pixels first."""
    groups: dict[str, list[tuple[int, np.ndarray]]] = {}
    for i, px in enumerate(pixels_per_frame):
        if len(px) == 0:
            continue
        words = colour_names(px[:, 0] * 2.0, px[:, 1] / 255.0, px[:, 2] / 255.0)
        for word in np.unique(words):
            groups.setdefault(str(word), []).append((i, px[words == word]))
    out = []
    for word, parts in groups.items():
        allpx = np.concatenate([p for _, p in parts])
        out.append(
            ColourGroup(
                word,
                circular_mean_hue(allpx[:, 0]) * 2.0,
                float(np.median(allpx[:, 1])) / 255.0,
                float(np.median(allpx[:, 2])) / 255.0,
                len(allpx),
                tuple(i for i, _ in parts),
            )
        )
    return sorted(out, key=lambda g: -g.pixels)
