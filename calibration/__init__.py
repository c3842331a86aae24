"""Camera colour calibration: the per-pixel target classifier (an HSV box, or a colour lookup table where
one box is not enough) fitted to frames of the target, with the user's labels of where it is."""

from snaketrack.calibration_file import (
    Calibration,
    default_colour_model,
    load_calibration,
    save_calibration,
)
from snaketrack.colour_model import ColourLut, ColourModel, extract_target_row, target_mask

__all__ = [
    "Calibration",
    "ColourLut",
    "ColourModel",
    "default_colour_model",
    "extract_target_row",
    "load_calibration",
    "save_calibration",
    "target_mask",
]
