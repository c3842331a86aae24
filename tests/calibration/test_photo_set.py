"""The must-show on the photographic set, scene by scene (calibrate on the even frames of a scene, test on
its odd frames against the true masks): no scene the tool accepts misses the bar on the truth, its figures
against mask labels are the true figures, it separates as many scenes as the best single HSV box chosen
with the test frames' own true masks, and it picks the colour table where no box can do."""

from __future__ import annotations

import pytest
from photo_set import PHOTO, best_box_separates, evaluate, labels_for, meets, scenes, split

from snaketrack.calibration.errors import BelowBar
from snaketrack.calibration.fit import TABLE, fit_colour_model


def test_the_set_is_small_and_complete():
    assert len(scenes()) == 16 and all(len(frames) == 12 for frames in scenes().values())
    assert sum(p.stat().st_size for p in PHOTO.rglob("*") if p.is_file()) < 3_000_000  # measured 2.4 MB
    # the truth is a disc of 7 to 26 px radius wholly inside the frame
    areas = [int(f.mask.sum()) for frames in scenes().values() for f in frames]
    assert 140 <= min(areas) and max(areas) <= 2200


@pytest.fixture(scope="module")
def with_masks():
    return {scene: evaluate(scene, "masks") for scene in scenes()}


def test_no_accepted_scene_misses_the_bar_on_the_truth(with_masks):
    accepted = [r for r in with_masks.values() if r.accepted]
    assert all(meets(r.true_test) for r in accepted), [(r.scene, r.true_test) for r in accepted]
    # measured: 7 of 16 scenes accepted and separated on their test frames
    assert sum(r.separated for r in with_masks.values()) == 7


def test_the_figures_against_mask_labels_are_the_true_figures(with_masks):
    for r in with_masks.values():
        if r.kind == "none":
            continue
        assert abs(r.reported[0] - r.true_calibration[0]) <= 0.01, r
        assert abs(r.reported[1] - r.true_calibration[1]) <= 0.01, r
        assert r.reported == pytest.approx(r.true_calibration, abs=1e-9)  # measured: the same to the pixel


def test_as_many_scenes_as_the_best_box_with_the_truth(with_masks):
    boxes = {scene: best_box_separates(split(frames)[1])[0] for scene, frames in scenes().items()}
    tool = {scene for scene, r in with_masks.items() if r.separated}
    assert sum(boxes.values()) == 7  # measured: 7 of 16 scenes
    assert len(tool) >= sum(boxes.values())
    # where no single box can separate the test frames, the colour table does
    assert "rocket" in tool and not boxes["rocket"] and with_masks["rocket"].kind == TABLE


def test_a_ball_red_motorcycle_is_refused_by_frame_with_figures():
    cal, _ = split(scenes()["workshop"])
    with pytest.raises(BelowBar) as err:
        fit_colour_model([f.bgr for f in cal], names=[f.name for f in cal], labels=labels_for("masks", cal))
    message = str(err.value)
    assert message.startswith(
        "no classifier meets the bar (95% of the target, at most 0.1% of the background"
    )
    assert "against the labels: no HSV box finds the bar's share of the target" in message
    assert "colour table: found" in message and "Taken as target: red (hue" in message
    assert "workshop/f0.jpg found " in message and "held back " in message
    assert "--accept-below-bar" in message


POINT_WITHIN_A_POINT = ("astronaut", "cat", "coffee_wood", "hopper", "hubble", "rocket")
"""Scenes whose point-label figures are within 1 point of the truth (measured: at most 0.84 points
apart, `hubble`; 0.12 on `coffee_wood`, 1.5 when the disc was refined in sRGB)."""
POINT_ACCEPTED = {"astronaut", "cat", "coffee_wood", "hubble", "rocket"}
"""Of the scenes checked, those accepted with point labels (`hopper` and the misses are refused)."""
POINT_MISSES = {"workshop_shelves": 0.035, "astronaut_suit": 0.18, "hopper_flag": 0.017}
"""Refused scenes whose found share is more than 1 point off the truth, with the most it may be off
(measured: 3.3 and 17.6 points: the circle takes the outline of a thing of nearly the ball's colour
that it touches in one and three frames; 1.6 points: small balls' discs a pixel off, within the
report's half-pixel band)."""


POINT_MISSES_WARNED = {"workshop_shelves": {"workshop_shelves/f8.jpg"},
                       "astronaut_suit": {"astronaut_suit/f4.jpg", "astronaut_suit/f8.jpg"}}  # fmt: skip
"""The frames of POINT_MISSES whose disc the report warns about (measured: overlapping the true ball by
0.44, 0.28 and 0.42; the third wrong disc of `astronaut_suit`, f10, overlaps it by 0.55 and is not)."""


def test_point_label_figures_against_the_truth():
    """From a click near each ball's centre (2 px right and 1 px up): the scenes accepted meet the bar on
    the truth, and the tool's figures, measured on the ball's disc fitted to its outline, are within 1
    point of the true figures (found share; background share within 0.05 points), except where the
    outline is lost against a thing of nearly the ball's colour (POINT_MISSES)."""
    for scene in POINT_WITHIN_A_POINT + tuple(POINT_MISSES):
        r = evaluate(scene, "points")
        assert r.accepted == (scene in POINT_ACCEPTED) and (not r.accepted or meets(r.true_test)), r
        assert abs(r.reported[0] - r.true_calibration[0]) <= POINT_MISSES.get(scene, 0.01), r
        assert abs(r.reported[1] - r.true_calibration[1]) <= 0.0005, r
        low, high = r.reported_band
        assert set(r.disc_warned) == POINT_MISSES_WARNED.get(scene, set()), r
        if not r.disc_warned:  # measured: the truth lies within the half-pixel band on 14 of the 16 scenes
            assert low <= r.true_calibration[0] <= high and low <= r.reported[0] <= high, r
