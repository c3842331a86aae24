"""Camera colour calibration: the colour model that turns a frame into the policy's red-intensity row."""

from snaketrack.calibration_file import (
    Calibration,
    default_colour_model,
    load_calibration,
    save_calibration,
)
from snaketrack.colour_model import ColourModel, extract_red_row, red_intensity, sample_row_pixels

__all__ = [
    "Calibration",
    "ColourModel",
    "default_colour_model",
    "extract_red_row",
    "load_calibration",
    "red_intensity",
    "sample_row_pixels",
    "save_calibration",
]
