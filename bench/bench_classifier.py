"""Cost of the frame -> target row path with each classifier: the HSV box and the colour table.

Both run through :func:`snaketrack.colour_model.extract_target_row`, the deploy loop's path, on the row
band of a 640 x 400 frame (20 pixel rows: HSV conversion of the band, the classifier, the area average
to the policy's 32 cells). Frames, in the same run and interleaved (box, table, box, table, ...) so that
both see the same machine state:

* ``photo``: a frame of the photographic calibration set (scene ``rocket``, where the colour table is
  chosen), scaled to 640 x 400 and shifted so the ball lies across the band;
* ``worst``: every band pixel inside the table's gate (the ball's red everywhere): the box's cost does not
  depend on the content, nor does the table's (one lookup per pixel), and this shows it.

The table is the one ``snaketrack calibrate`` fits to that scene's calibration frames; the box is its
gate (an HSV box costs the same whatever its bounds: every band pixel goes through the same range
test). Prints the median cost of each (us) and the ratio table / box per frame.

    .venv/bin/python bench/bench_classifier.py [--repeats 3000]
"""

from __future__ import annotations

import argparse
import inspect
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from snaketrack.calibration.fit import TABLE, fit_colour_model
from snaketrack.calibration.labels import Label
from snaketrack.colour_model import ColourLut, extract_target_row

PHOTO = Path(__file__).resolve().parents[1] / "tests" / "calibration" / "data" / "photo" / "rocket"
GRID = inspect.signature(extract_target_row).parameters["grid"].default
"""The policy's camera grid that the deploy path uses."""


def classifiers() -> tuple:
    """(box, table): the table fitted to the scene's even frames with their true masks, and its gate."""
    frames, labels = [], []
    for i in range(0, 12, 2):
        frames.append(cv2.imread(str(PHOTO / f"f{i}.jpg")))
        labels.append(Label(f"f{i}", mask=cv2.imread(str(PHOTO / f"f{i}_mask.png"), 0) > 127))
    result = fit_colour_model(frames, labels=labels, accept_below_bar=True)
    if result.choice.kind != TABLE:
        raise SystemExit(f"expected the colour table for {PHOTO.name}, the fit chose {result.choice.kind}")
    return result.model.gate, result.model


def photo_frame() -> np.ndarray:
    """f1 at 640 x 400, shifted so the ball's centre is on the sampled row."""
    frame = cv2.resize(cv2.imread(str(PHOTO / "f1.jpg")), (640, 400), interpolation=cv2.INTER_LINEAR)
    mask = cv2.resize(cv2.imread(str(PHOTO / "f1_mask.png"), 0), (640, 400)) > 127
    ys, _ = np.nonzero(mask)
    row_centre = (GRID.row + 0.5) * 400 / GRID.height
    return np.roll(frame, int(round(row_centre - ys.mean())), axis=0)


def worst_frame(table: ColourLut) -> np.ndarray:
    """A 640 x 400 frame of one colour inside the table's gate."""
    g = table.gate
    hue = (g.hue_low + g.hue_width // 2) % 180
    hsv = np.full((400, 640, 3), (hue, max(g.min_saturation, 200), max(g.min_value, 180)), np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


def median_us(fn, frame, model, repeats: int) -> float:
    times = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter_ns()
        fn(frame, model)
        times[k] = time.perf_counter_ns() - t0
    return float(np.median(times)) / 1e3


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=3000, help="calls per classifier per round (5 rounds)")
    args = parser.parse_args(argv)
    box, table = classifiers()
    print(f"box: {box}\ntable: {table.cells} cells inside {table.gate}")
    for name, frame in (("photo", photo_frame()), ("worst", worst_frame(table))):
        in_gate = int(np.count_nonzero(extract_target_row(frame, table.gate)))
        costs = {"box": [], "table": []}
        for _ in range(5):  # interleaved rounds
            costs["box"].append(median_us(extract_target_row, frame, box, args.repeats))
            costs["table"].append(median_us(extract_target_row, frame, table, args.repeats))
        b, t = np.median(costs["box"]), np.median(costs["table"])
        print(f"{name:5s} frame 640x400 (row band, {in_gate} of 32 cells touched by the gate): box {b:6.1f} us, "
              f"table {t:6.1f} us, ratio table / box {t / b:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
