"""Camera colour calibration: the per-pixel target classifier (HSV bounds) fitted to frames of the target."""

from snaketrack.calibration_file import (
    Calibration,
    default_colour_model,
    load_calibration,
    save_calibration,
)
from snaketrack.colour_model import ColourModel, extract_target_row, target_mask

__all__ = [
    "Calibration",
    "ColourModel",
    "default_colour_model",
    "extract_target_row",
    "load_calibration",
    "save_calibration",
    "target_mask",
]
