"""Analysis: does the disagreement between a point label's grown region and its fitted disc mark the frames
whose disc is wrong?

For every frame of the photographic calibration set (`tests/calibration/data/photo/`), a point label as the
set's evaluation places it (the true centre moved by (2, -1) px) and a box label (the true box widened by 4
px) go through `detect_from_label`'s steps: the grown region (`grow_from_point`) and the ball's disc
(`ball_disc`). Printed per frame: the disc's agreement with the region (IoU, the share of the region outside
the disc, the share of the disc outside the region) and with the true mask (IoU, and the true inner pixels
the disc leaves out), sorted by the true IoU, so that a threshold on the label-only columns can be read off.

    .venv/bin/python lab/label_disc_check.py [points|boxes]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "calibration"))
from calibration_scenes import shrink  # noqa: E402
from photo_set import box_label, point_label, scenes  # noqa: E402

from snaketrack.calibration.fit import FitSettings, label_seed  # noqa: E402
from snaketrack.calibration.regions import ball_disc, grow_from_point  # noqa: E402
from snaketrack.colour_model import hsv_of  # noqa: E402


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(int((a | b).sum()), 1)


def main() -> int:
    mode = sys.argv[1] if len(sys.argv) > 1 else "points"
    s = FitSettings()
    rows = []
    for scene, frames in scenes().items():
        for f in frames:
            label = point_label(f) if mode == "points" else box_label(f)
            hsv = hsv_of(f.bgr)
            point, within = label_seed(label, hsv.shape[:2])
            region = grow_from_point(hsv, point, within, s.grow)
            if region is None:
                rows.append((scene, f.name, float("nan"), 0, 0, 0, 0))
                continue
            disc = ball_disc(f.bgr, region, point, within, s.disc)
            if disc is None:
                disc = region
            core = shrink(f.mask, 1)
            rows.append((
                scene, f.name, iou(disc, f.mask), float((core & ~disc).sum()) / max(int(core.sum()), 1),
                iou(region, disc), float((region & ~disc).sum()) / max(int(region.sum()), 1),
                float((disc & ~region).sum()) / max(int(disc.sum()), 1),
            ))  # fmt: skip
    rows.sort(key=lambda r: r[2])
    print(f"{'frame':34s} {'trueIoU':>7s} {'missed':>7s} {'regIoU':>7s} {'reg-out':>7s} {'disc-out':>8s}")
    for _scene, name, t, missed, ri, ro, do in rows:
        print(f"{name:34s} {t:7.3f} {missed:7.3f} {ri:7.3f} {ro:7.3f} {do:8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
