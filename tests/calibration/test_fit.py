"""The fit on the committed calibration set (rendered frames with true target masks): it finds the target,
separates it from lights, floors, skies and distractors that the old redness model could not, keeps
margin on every bound, and refuses with the colours in the way when a thing of the target's red is in
view."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from calibration_scenes import committed_set, grow, row_column, scores_on_truth, shrink

from snaketrack.calibration.bounds_search import choose_model, pooled_histograms
from snaketrack.calibration.colour_words import colour_names
from snaketrack.calibration.fit import (
    BelowBar,
    FitError,
    FitSettings,
    Inseparable,
    TargetDetection,
    detect_target,
    disc_band_counts,
    fit_colour_model,
    frame_warnings,
)
from snaketrack.calibration.overlay import overlay_image
from snaketrack.colour_model import ColourModel, coverage_row, hsv_of, target_mask


@pytest.fixture(scope="module")
def fitted():
    shots = committed_set()
    start = time.perf_counter()
    result = fit_colour_model([s.bgr for s in shots], names=[s.name for s in shots])
    return shots, result, time.perf_counter() - start


def test_finds_the_target_where_it_is(fitted):
    shots, result, _ = fitted
    assert result.separation.frames_used == len(shots) == 36
    for s, det in zip(shots, result.detections, strict=True):
        assert det is not None, s.name
        # nothing taken for the target lies off the ball (one pixel of slack for the antialiased edge)
        assert not (det.target & ~grow(s.target_mask, 1)).any(), s.name
        assert det.target[s.inner].all(), s.name  # every fully covered pixel is in the blob
        ys, xs = np.nonzero(s.target_mask)
        assert np.hypot(xs.mean() + 0.5 - det.centroid[0], ys.mean() + 0.5 - det.centroid[1]) < 0.5, s.name


def test_separates_the_ball_from_lights_floors_skies_and_distractors(fitted):
    """The must-show: >= 95% of the ball's inner pixels, <= 0.1% of the background, on the true masks."""
    shots, result, _ = fitted
    masks = [target_mask(s.bgr, result.model) for s in shots]
    found, taken, worst_found, worst_taken = scores_on_truth(masks, shots)
    # measured: found 100% of 1215 inner pixels (worst frame 100%), taken 0 of 570,850 (worst frame 0)
    assert found >= 0.95 and taken <= 0.001
    assert worst_found >= 0.95 and worst_taken <= 0.001
    assert found == 1.0 and taken == 0.0
    # the fit's own figures (its detection, not the truth) say the same
    s = result.separation
    assert s.target_found == 1.0 and s.background_taken == 0.0 and s.frames_below_bar == 0
    assert not [w for r in result.frames for w in r.warnings if "bar" in w]


def test_old_redness_model_cannot_separate_the_set():
    """Why the classifier changed: no threshold on redness = (R - max(G, B)) / 255, the old model's per-pixel
    score, keeps 95% of the ball's inner pixels while marking at most 0.1% of the background."""
    shots = committed_set()

    def redness(bgr):
        b, g, r = (bgr[..., i].astype(np.int16) for i in range(3))
        return (r - np.maximum(g, b)) / 255.0

    target = np.concatenate([redness(s.bgr)[s.inner] for s in shots])
    background = np.concatenate([redness(s.bgr)[s.background] for s in shots])
    target_p5, background_q999 = np.percentile(target, 5), np.quantile(background, 0.999)
    # measured: the dim ball's 5th percentile 0.18; an orange box, a wooden floor in bright light 0.53
    assert background_q999 > target_p5 + 0.2
    for threshold in np.unique(np.concatenate([target, background])):
        found, taken = (target >= threshold).mean(), (background >= threshold).mean()
        assert found < 0.95 or taken > 0.001
    # the new classifier on the same pixels
    model = fit_colour_model([s.bgr for s in shots]).model
    assert scores_on_truth([target_mask(s.bgr, model) for s in shots], shots)[:2] == (1.0, 0.0)


def test_bounds_keep_margin_on_both_sides(fitted):
    """Each bound can move some way either side and the classifier still meets the bar on the truth:
    the fit picks the middle of the feasible range, not the loosest bounds that pass."""
    shots, result, _ = fitted
    m = result.model
    # measured: hue 163-5 (326-10 deg), saturation >= 184, value >= 12
    assert (m.hue_low, m.hue_high, m.min_saturation, m.min_value) == (163, 5, 184, 12)
    moves = {"hue_low": 8, "hue_high": 2, "min_saturation": 24, "min_value": 8}
    for field, step in moves.items():
        for sign in (-1, 1):
            value = (getattr(m, field) + sign * step) % (180 if field.startswith("hue") else 256)
            moved = ColourModel(**{**m.__dict__, field: value})
            found, taken, _, _ = scores_on_truth([target_mask(s.bgr, moved) for s in shots], shots)
            assert found >= 0.95 and taken <= 0.001, (field, value, found, taken)


def test_coverage_row_of_the_classifier_matches_the_true_mask(fitted):
    """The row from the classifier's mask against the row from the true mask (pixel centres on the ball).
    The classifier leaves out edge pixels that are mostly background (their saturation is diluted), the
    true mask keeps every pixel whose centre is on the ball: they differ by a few pixels of a 5 x 5 cell."""
    shots, result, _ = fitted
    worst_cell = worst_column = 0.0
    for s in shots:
        row = coverage_row(target_mask(s.bgr, result.model))
        truth = coverage_row(s.target_mask.astype(np.uint8))
        worst_cell = max(worst_cell, float(np.abs(row - truth).max()))
        if truth.sum() > 0:
            worst_column = max(worst_column, abs(row_column(row) - row_column(truth)))
    # measured: worst cell 0.16 (4 of a cell's 25 pixels), worst centroid 0.15 columns
    assert worst_cell <= 0.2 and worst_column <= 0.2, (worst_cell, worst_column)


def with_red_patch(shot, x0, y0, w, h):
    """A copy of the shot's frame with a rectangle painted in the ball's own mean colour."""
    frame = shot.bgr.copy()
    frame[y0 : y0 + h, x0 : x0 + w] = shot.bgr[shot.inner].mean(axis=0).round().astype(np.uint8)
    return frame


def test_refuses_and_names_the_colours_when_a_thing_of_the_targets_red_is_in_view():
    shots = [s for s in committed_set() if s.inner.sum() >= 40][:4]  # near views: the ball is large
    frames, rois = [], []
    for s in shots:
        ys, xs = np.nonzero(s.target_mask)
        x0 = 5 if xs.mean() > 80 else 120  # a red box on the other side, half the ball's size
        frames.append(with_red_patch(s, x0, 60, 6, 6))
        rois.append((int(xs.min()) - 3, int(ys.min()) - 3, int(np.ptp(xs)) + 7, int(np.ptp(ys)) + 7))
    names = [f"a_{i:02d}.png" for i in range(len(frames))]
    with pytest.raises(Inseparable) as err:
        fit_colour_model(frames, rois, names=names)
    message = str(err.value)
    assert "cannot separate the target from the background" in message
    pattern = (
        r"red \(hue (\d+) deg, saturation (0\.\d\d), value (0\.\d\d); 144 pixels\) in 4 frames: a_00\.png"
    )
    match = re.search(pattern, message)
    assert match, message
    hue = int(match.group(1))
    assert min(hue, 360 - hue) <= 8 and float(match.group(2)) >= 0.85  # the ball's own red
    assert "--roi" in message


def test_a_frame_that_misses_the_bar_warns_by_name(fitted):
    shots, _, _ = fitted
    frames = [s.bgr for s in shots]
    i = int(np.argmax([s.inner.sum() for s in shots]))  # a near view: the ball stays the largest red blob
    frames[i] = with_red_patch(shots[i], 150, 90, 5, 5)  # 25 red pixels: 0.16% of that frame's background
    result = fit_colour_model(frames, names=[s.name for s in shots])
    warns = result.frames[i].warnings
    assert any(
        re.match(r"takes 0\.1\d% of the background as target \(bar 0\.1%\): red \(hue", w) for w in warns
    )
    assert result.separation.frames_below_bar == 1
    assert result.separation.background_taken <= 0.001  # pooled, the set still meets the bar
    assert any("1 of 36 frames do not meet the bar" in w for w in result.warnings)


def test_frame_without_target():
    grey = np.full((100, 160, 3), 128, np.uint8)
    assert detect_target(grey) is None
    with pytest.raises(FitError, match="no red target found in any of the 2 frames"):
        fit_colour_model([grey, grey])
    frames = [s.bgr for s in committed_set()[:12]] + [grey]
    result = fit_colour_model(frames)
    assert result.separation.frames_used == 12 and result.detections[12] is None
    assert any("1 of 13 frames showed no target" in w for w in result.warnings)
    assert not result.frames[12].target_found
    assert any("no red target found" in w for w in result.frames[12].warnings)
    # three frames of three scenes are too few: held back in turn, each shows a floor the others lack
    with pytest.raises(
        BelowBar, match=r"frame 1 found 100\.0%, background 0\.000%, held back 100\.0% / 0\.18"
    ):
        fit_colour_model(frames[:3])


def test_dark_and_overexposed_frames_warn():
    frame = committed_set()[8].bgr
    assert frame_warnings(frame) == []
    assert any(w.startswith("too dark") for w in frame_warnings((frame * 0.1).astype(np.uint8)))
    burnt = np.clip(frame.astype(np.int32) * 3, 0, 255).astype(np.uint8)
    assert any(w.startswith("overexposed") for w in frame_warnings(burnt))


def test_region_given_by_hand_limits_the_search():
    s = max(committed_set(), key=lambda s: s.inner.sum())  # the nearest view of the ball
    frame = with_red_patch(s, 2, 70, 40, 25)  # a bigger decoy of the ball's own red
    auto = detect_target(frame)
    ys, xs = np.nonzero(s.target_mask)
    # the round, shaded ball wins over the larger flat decoy (the largest blob would be the decoy)
    assert (
        auto is not None
        and np.hypot(xs.mean() + 0.5 - auto.centroid[0], ys.mean() + 0.5 - auto.centroid[1]) < 0.5
    )
    assert not auto.ambiguous
    roi = (int(xs.min()) - 5, int(ys.min()) - 5, int(np.ptp(xs)) + 11, int(np.ptp(ys)) + 11)
    det = detect_target(frame, roi)
    assert np.hypot(xs.mean() + 0.5 - det.centroid[0], ys.mean() + 0.5 - det.centroid[1]) < 0.5
    assert det.background[80, 20]  # the decoy now counts as background...
    with pytest.raises(Inseparable, match=r"red \(hue"):  # ...and cannot be told from the ball
        fit_colour_model([frame], [roi])
    with pytest.raises(ValueError, match="does not lie inside"):
        detect_target(frame, (150, 0, 20, 20))


def hsv_rows(hue, sat, val):
    """HSV pixels (N, 3) uint8 from arrays of hue (OpenCV units), saturation and value."""
    return np.stack(np.broadcast_arrays(hue, sat, val), axis=1).astype(np.uint8)


def test_choose_model_centres_every_bound_between_target_and_background():
    rng = np.random.default_rng(0)
    n, m = 20_000, 80_000
    target = hsv_rows(rng.integers(-3, 4, n) % 180, rng.integers(200, 256, n), rng.integers(100, 256, n))
    background = np.concatenate(
        [
            hsv_rows(rng.integers(12, 20, n), rng.integers(150, 256, n), rng.integers(50, 256, n)),  # orange
            hsv_rows(rng.integers(150, 170, n), rng.integers(100, 256, n), 200),  # magenta
            hsv_rows(rng.integers(0, 180, m), rng.integers(0, 80, m), rng.integers(0, 256, m)),  # greys
        ]
    )
    model = choose_model(pooled_histograms(target, background))
    # hue: target 177-3, orange from 12, magenta to 169: the bounds sit about midway
    assert 172 <= model.hue_low <= 175 and 6 <= model.hue_high <= 9
    assert 120 <= model.min_saturation <= 160  # between the greys (< 80) and the target (>= 200)
    assert 40 <= model.min_value <= 60  # the target's darkest is 100; nothing below needs a bound
    with pytest.raises(Inseparable):  # the same red in the background: nothing separates
        choose_model(pooled_histograms(target, np.concatenate([background, target[: n // 10]])))


def test_colour_names():
    hue = np.array([0, 12, 12, 24, 22, 340, 0, 120, 220, 0, 0])
    sat = np.array([0.94, 0.85, 0.9, 0.45, 0.6, 0.5, 0.3, 0.6, 0.5, 0.05, 0.05])
    val = np.array([0.85, 0.9, 0.3, 0.9, 0.4, 0.9, 0.95, 0.5, 0.8, 0.5, 0.95])
    assert list(colour_names(hue, sat, val)) == [
        "red", "orange", "brown", "skin-coloured or beige", "brown", "pink", "pink", "green", "blue", "grey",
        "white",
    ]  # fmt: skip


def test_overlay_marks_what_was_taken(fitted):
    shots, result, _ = fitted
    s = max(shots, key=lambda s: s.inner.sum())
    frame = with_red_patch(s, 2, 80, 6, 6)
    det = detect_target(frame)
    img = overlay_image(frame, det, result.model)
    assert img.shape == frame.shape and img.dtype == np.uint8
    changed = (img != frame).any(axis=2)
    assert changed[shrink(s.target_mask, 1)].all()
    assert (img[82, 4] > img[82, 4].min() + 50).sum() == 2  # the red patch: tinted magenta (blue and red)
    assert not changed[~grow(s.target_mask, 2)][:60].any()  # nothing above the floor's patch is marked


def test_hsv_bins_match_the_classifier():
    """The fit's histogram figures equal the classifier's own decision (bounds on bin edges are exact)."""
    s = committed_set()[5]
    hsv = hsv_of(s.bgr)
    model = fit_colour_model([s.bgr], accept_below_bar=True).model  # one frame: nothing held back
    assert model.min_saturation % 4 == 0 and model.min_value % 4 == 0
    det = detect_target(s.bgr)
    ok = (hsv[..., 1] >= model.min_saturation) & (hsv[..., 2] >= model.min_value)
    h = hsv[..., 0].astype(int)
    inside = ((h - model.hue_low) % 180) <= ((model.hue_high - model.hue_low) % 180)
    assert np.array_equal(ok & inside, target_mask(s.bgr, model).astype(bool))
    assert target_mask(s.bgr, model)[det.inner].all()


def test_rendered_frame_with_the_target_out_of_view():
    from snaketrack.sim.calibration_frames import render_frames
    from snaketrack.sim.scene import SceneSpec

    (behind,) = render_frames(SceneSpec(), [(-3.0, 0.0, 0.2)], 160, 100)
    assert not behind.target_mask.any()
    assert detect_target(behind.bgr) is None
    with pytest.raises(FitError, match="no red target"):
        fit_colour_model([behind.bgr])


def test_settings_are_the_bar():
    s = FitSettings().search
    assert (s.target_share, s.background_budget) == (0.95, 0.001)


def test_the_disc_band_moves_the_fitted_disc_half_a_pixel_each_way():
    """A classifier that takes a disc of radius 6.5 px, scored on a fitted circle of radius 8 px: shrunk by
    half a pixel its inner pixels (eroded by one) are all taken; grown by half a pixel its rim is not."""
    h, w = 40, 40
    ys, xs = np.mgrid[0:h, 0:w]

    def disc(r):
        return (xs + 0.5 - 20.0) ** 2 + (ys + 0.5 - 20.0) ** 2 < r**2

    taken = disc(6.5)
    detection = TargetDetection(disc(8.0), shrink(disc(8.0), 1), ~grow(disc(8.0), 2), (12, 12, 16, 16),
                                (20.0, 20.0), source="point", circle=(20.0, 20.0, 8.0))  # fmt: skip
    found_small, inner_small, found_large, inner_large = disc_band_counts(taken, detection)
    assert inner_small == shrink(disc(7.5), 1).sum() and found_small == inner_small
    assert inner_large == shrink(disc(8.5), 1).sum() and found_large == (shrink(disc(8.5), 1) & taken).sum()
    assert (found_small, inner_small, found_large, inner_large) == (120, 120, 124, 156)
    mask_labelled = TargetDetection(disc(8.0), shrink(disc(8.0), 1), ~grow(disc(8.0), 2), (12, 12, 16, 16),
                                    (20.0, 20.0), source="mask")  # fmt: skip
    assert disc_band_counts(taken, mask_labelled) is None
