"""The fit on rendered frames with known target masks: it finds the target, separates it from the
background, and the model it gives puts the target in the right column of the policy's row."""

from __future__ import annotations

import numpy as np
import pytest
from calibration_scenes import SCENES, grow, row_column, scene_frames, shrink

from snaketrack.calibration.fit import (
    FitError,
    FitSettings,
    choose_model,
    detect_target,
    fit_colour_model,
    frame_warnings,
)
from snaketrack.calibration.overlay import overlay_image
from snaketrack.colour_model import ColourModel, extract_red_row, redness


@pytest.fixture(scope="module", params=sorted(SCENES))
def fitted(request):
    frames = scene_frames(request.param)
    return request.param, frames, fit_colour_model([f.bgr for f in frames])


def test_finds_the_target_where_it_is(fitted):
    _, frames, result = fitted
    assert result.separation.frames_used == len(frames)
    for f, det in zip(frames, result.detections, strict=True):
        assert det is not None
        # no pixel taken for the target lies off it (one pixel of slack for the renderer's antialiasing)
        assert not (det.target & ~grow(f.target_mask, 1)).any()
        # the half-maximum blob covers most of the ball (measured: at least 71%)
        assert (det.target & f.target_mask).sum() >= 0.6 * f.target_mask.sum()
        ys, xs = np.nonzero(f.target_mask)
        assert np.hypot(xs.mean() + 0.5 - det.centroid[0], ys.mean() + 0.5 - det.centroid[1]) < 1.0


def test_separates_target_from_background_on_the_true_masks(fitted):
    _, frames, result = fitted
    model = result.model
    for f in frames:
        r = redness(f.bgr)
        covered = shrink(f.target_mask, 1)  # pixels the ball covers fully
        background = ~grow(f.target_mask, 2)  # clear of the ball's antialiased edge
        if covered.any():
            assert (r[covered] > model.threshold).mean() >= 0.98  # measured: 1.0 in every scene
        assert (r[background] > model.threshold).mean() <= 0.001  # measured: 0
    assert result.separation.target_found >= 0.98
    assert result.separation.background_taken <= 0.001


def test_calibrated_model_gives_the_target_column_on_held_out_frames(fitted):
    name, _, result = fitted
    for f in scene_frames(name, held_out=True):
        column = row_column(extract_red_row(f.bgr, result.model))
        # required: within 1 of the 32 columns; measured at most 0.27 in every scene
        assert abs(column - f.column) <= 0.5, (f.distance_m, f.bearing_deg, column, f.column)


def test_threshold_rises_above_a_reddish_floor():
    frames = scene_frames("warm_floor")
    result = fit_colour_model([f.bgr for f in frames])
    floor = np.concatenate([redness(f.bgr)[~grow(f.target_mask, 2)] for f in frames])
    assert result.model.threshold > floor.max()
    # the uncalibrated model would see a target all over this floor
    assert (floor > ColourModel().threshold).mean() > 0.5


def test_full_scale_follows_the_lighting():
    dim = fit_colour_model([f.bgr for f in scene_frames("dim")]).model
    bright = fit_colour_model([f.bgr for f in scene_frames("bright")]).model
    assert dim.full_scale < 0.45 < 0.65 < bright.full_scale


def test_frame_without_target():
    grey = np.full((100, 160, 3), 128, np.uint8)
    assert detect_target(grey) is None
    assert any("no red target" in w for w in frame_warnings(grey, None))
    with pytest.raises(FitError, match="no red target found in any of the 2 frames"):
        fit_colour_model([grey, grey])
    frames = [f.bgr for f in scene_frames("nominal")[:3]] + [grey]
    result = fit_colour_model(frames)
    assert result.separation.frames_used == 3 and result.detections[3] is None
    assert any("1 of 4 frames showed no target" in w for w in result.warnings)
    assert not result.frames[3].target_found and result.frames[3].warnings


def test_dark_and_overexposed_frames_warn():
    frame = scene_frames("nominal")[1].bgr
    dark = (frame * 0.1).astype(np.uint8)
    assert any(w.startswith("too dark") for w in frame_warnings(dark, detect_target(dark)))
    burnt = np.clip(frame.astype(np.int32) * 3, 0, 255).astype(np.uint8)
    warns = frame_warnings(burnt, detect_target(burnt))
    assert any(w.startswith("overexposed") for w in warns)
    assert any(w.startswith("target overexposed") for w in warns)
    assert frame_warnings(frame, detect_target(frame)) == []


def test_region_given_by_hand_limits_the_search():
    f = scene_frames("nominal")[1]  # target at 1.5 m, straight ahead
    frame = f.bgr.copy()
    frame[70:95, 5:45] = (0, 0, 250)  # a bigger, redder decoy on the floor
    auto = detect_target(frame)
    assert auto is not None and auto.centroid[1] > 70  # the decoy wins without help
    ys, xs = np.nonzero(f.target_mask)
    roi = (int(xs.min()) - 5, int(ys.min()) - 5, int(np.ptp(xs)) + 11, int(np.ptp(ys)) + 11)
    det = detect_target(frame, roi)
    assert np.hypot(xs.mean() + 0.5 - det.centroid[0], ys.mean() + 0.5 - det.centroid[1]) < 1.0
    assert det.background[80, 20]  # the decoy now counts as background...
    with pytest.raises(FitError, match="not separable"):  # ...and is redder than the target
        fit_colour_model([frame], [roi])
    with pytest.raises(ValueError, match="does not lie inside"):
        detect_target(frame, (150, 0, 20, 20))


def test_choose_model_rules():
    settings = FitSettings()
    target = np.linspace(0.5, 0.7, 101)
    background = np.zeros(10_000)
    background[:5] = 0.4  # a few stray pixels within the budget do not move the threshold
    model = choose_model(target, background, settings)
    assert model.threshold == settings.min_threshold
    assert model.full_scale == pytest.approx(0.52, abs=1e-3)
    background[:100] = 0.3  # 1% of the background: above the budget
    assert choose_model(target, background, settings).threshold == pytest.approx(0.32)


def test_overlay_marks_what_was_taken():
    f = scene_frames("nominal")[1]
    result = fit_colour_model([f.bgr])
    img = overlay_image(f.bgr, result.detections[0], result.model)
    assert img.shape == f.bgr.shape and img.dtype == np.uint8
    changed = (img != f.bgr).any(axis=2)
    assert changed[shrink(f.target_mask, 1)].all()
    assert not changed[~grow(f.target_mask, 2)].any()


def test_rendered_frame_with_the_target_out_of_view():
    from snaketrack.sim.calibration_frames import render_frames
    from snaketrack.sim.scene import SceneSpec

    (behind,) = render_frames(SceneSpec(), [(-3.0, 0.0, 0.2)], 160, 100)
    assert not behind.target_mask.any()
    assert detect_target(behind.bgr) is None
    with pytest.raises(FitError, match="no red target"):
        fit_colour_model([behind.bgr])


def test_shipped_default_gives_the_column_on_nominal_frames():
    from snaketrack.calibration_file import default_colour_model

    model = default_colour_model()
    for f in scene_frames("nominal", held_out=True):
        assert abs(row_column(extract_red_row(f.bgr, model)) - f.column) <= 0.5
        assert (redness(f.bgr)[~grow(f.target_mask, 2)] > model.threshold).mean() == 0.0
