"""Camera colour calibration: the colour model that turns a frame into the policy's red-intensity row."""

from snaketrack.calibration.colour_model import ColourModel, extract_red_row, red_intensity, sample_row_pixels

__all__ = ["ColourModel", "extract_red_row", "red_intensity", "sample_row_pixels"]
