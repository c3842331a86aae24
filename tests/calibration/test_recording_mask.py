"""The deploy recording logs what the calibrated classifier takes beside each camera image
(/camera/mask), so a wrong calibration is visible in rerun."""

from __future__ import annotations

import warnings

import numpy as np
from photo_set import scenes

from snaketrack.colour_model import ColourModel


def test_the_classified_mask_is_recorded_beside_the_camera_image(tmp_path):
    import rerun.chunk as rc

    from snaketrack.deploy.recording import Recorder

    frame = scenes()["cat"][0]
    model = ColourModel(hue_low=170, hue_high=6, min_saturation=100, min_value=40)
    rec = Recorder(
        tmp_path / "mask.rrd", {"what": "test"}, simulated=False, background=False, image_size=(80, 50)
    )
    rec.classifier = model
    for k in range(3):
        rec.log_tick(k, 0.05 * k, {"/loop/phase": 1.0}, frame.bgr, np.zeros(32, np.float32))
    rec.close()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        store = rc.RrdReader(str(tmp_path / "mask.rrd")).stream().collect()
    tab = store.reader(index="tick", contents=["/camera/mask", "/camera/image"]).to_arrow_table()
    buffers = [c for c in tab.column_names if c.startswith("/camera/mask:SegmentationImage:buffer")]
    assert buffers and tab.num_rows == 3 and tab.column(buffers[0]).null_count == 0
    mask = np.frombuffer(bytes(tab.column(buffers[0])[0].as_py()[0]), np.uint8).reshape(50, 80)
    ys, xs = np.nonzero(frame.mask)  # the ball's true place, in the 80 x 50 image's pixels
    assert mask[int(ys.mean() / 4), int(xs.mean() / 4)] == 1 and 0 < mask.sum() < 0.05 * mask.size


def test_a_deploy_run_records_the_mask_of_its_calibration(tmp_path):
    """Through the deploy command on the simulated robot: the loop hands the recorder the classifier of
    the calibration it runs with, and every logged camera image has its mask."""
    import sys
    from pathlib import Path

    import rerun.chunk as rc

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "deploy"))
    from deploykit import fast_args

    from snaketrack.deploy.deploy_cli import build_and_run

    args = fast_args(tmp_path, policy="baseline", duration=2.0)
    _, code = build_and_run(args)
    assert code == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        store = rc.RrdReader(str(args.recording)).stream().collect()
    masks = store.reader(index="tick", contents=["/camera/mask"]).to_arrow_table()
    images = store.reader(index="tick", contents=["/camera/image"]).to_arrow_table()
    buffer = next(c for c in masks.column_names if c.startswith("/camera/mask:SegmentationImage:buffer"))
    assert masks.num_rows == images.num_rows > 10
    taken = [np.frombuffer(bytes(v[0]), np.uint8).sum() for v in masks.column(buffer).to_pylist() if v]
    assert len(taken) == masks.num_rows and min(taken) > 0  # the ball is in view the whole run
