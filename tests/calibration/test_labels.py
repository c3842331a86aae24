"""Where the user says the ball is: each label format read into the same labels, each bad label refused by
name, and the ball's region grown from a point or a box close to the true disc."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from calibration_scenes import grow, shrink
from photo_set import point_label, scenes

from snaketrack.calibration.fit import detect_from_label
from snaketrack.calibration.labels import (
    Label,
    LabelError,
    match_labels,
    read_labels_file,
    read_mask_folder,
)


def test_csv_points_and_boxes(tmp_path):
    path = tmp_path / "ball.csv"
    path.write_text("frame,x,y,w,h\na.jpg,10.5,20,,\nshots/b.jpg,3,4,30,40\n\n")
    labels = read_labels_file(path)
    assert labels["a.jpg"].kind == "point" and labels["a.jpg"].point == (10.5, 20.0)
    assert labels["shots/b.jpg"].kind == "box" and labels["shots/b.jpg"].box == (3, 4, 30, 40)
    assert labels["a.jpg"].source == f"{path} row 2"
    matched = match_labels(labels, ["shots/a.jpg", "shots/b.jpg", "shots/c.jpg"], "--labels")
    assert [m.kind if m else None for m in matched] == ["point", "box", None]
    (tmp_path / "points.csv").write_text("frame,x,y\na.jpg,1,2\n")
    assert read_labels_file(tmp_path / "points.csv")["a.jpg"].point == (1.0, 2.0)


def test_toml_points_and_boxes(tmp_path):
    path = tmp_path / "ball.toml"
    path.write_text('["a.jpg"]\npoint = [10.5, 20]\n\n["b.jpg"]\nbox = [3, 4, 30, 40]\n')
    labels = read_labels_file(path)
    assert labels["a.jpg"].point == (10.5, 20.0) and labels["b.jpg"].box == (3, 4, 30, 40)


def test_mask_folder_and_masks_beside(tmp_path):
    (tmp_path / "shots").mkdir()
    (tmp_path / "masks").mkdir()
    mask = np.zeros((20, 30), np.uint8)
    mask[5:10, 6:12] = 255
    cv2.imwrite(str(tmp_path / "shots" / "a_mask.png"), mask)
    cv2.imwrite(str(tmp_path / "masks" / "a.png"), mask)
    frames = [str(tmp_path / "shots" / "a.jpg"), str(tmp_path / "shots" / "b.jpg")]
    for folder in ("beside", str(tmp_path / "masks")):
        found = read_mask_folder(folder, frames)
        assert list(found) == [frames[0]] and found[frames[0]].mask.sum() == 30


@pytest.mark.parametrize(
    ("text", "suffix", "message"),
    [
        ("name,x,y\na.jpg,1,2\n", ".csv", "the first row must be the header frame,x,y"),
        ("frame,x,y\na.jpg,one,2\n", ".csv", r"row 2: x 'one' is not a number"),
        ("frame,x,y\na.jpg\n", ".csv", "row 2: expected frame,x,y or frame,x,y,w,h"),
        ('["a.jpg"]\ncentre = [1, 2]\n', ".toml", r'\["a.jpg"\]: expected a table with point = \[x, y\]'),
        ('["a.jpg"]\npoint = [1, 2, 3]\n', ".toml", "point should be a list of 2 numbers"),
        ('["a.jpg"]\nbox = [1, 2, 3, "4"]\n', ".toml", "box should be a list of 4 numbers"),
        ("a = [", ".toml", "not valid TOML"),
        ("frame,x,y\n", ".txt", "unknown kind of file; give a .csv or a .toml file"),
    ],
)
def test_bad_labels_files_name_the_problem(tmp_path, text, suffix, message):
    path = tmp_path / f"labels{suffix}"
    path.write_text(text)
    with pytest.raises(LabelError, match=message):
        read_labels_file(path)


def test_labels_that_do_not_fit_their_frame_are_refused(tmp_path):
    with pytest.raises(LabelError, match="no such file"):
        read_labels_file(tmp_path / "none.csv")
    with pytest.raises(LabelError, match="no such folder"):
        read_mask_folder(tmp_path / "none", ["a.jpg"])
    with pytest.raises(LabelError, match=r"frame 'x\.jpg' is not among the frames given"):
        match_labels({"x.jpg": Label("l.csv row 2", point=(1, 1))}, ["shots/a.jpg"], "--labels")
    shape = (20, 30)
    cases = [
        (Label("m", mask=np.ones((10, 10), bool)), "the mask is 10x10, its frame 30x20"),
        (Label("m", mask=np.zeros(shape, bool)), "the mask marks no pixel"),
        (Label("p", point=(30.0, 5.0)), r"point \(30.0, 5.0\) lies outside the 30x20 frame"),
        (Label("b", box=(25, 0, 10, 5)), r"box \(25, 0, 10, 5\) .* does not lie inside the 30x20 frame"),
    ]
    for label, message in cases:
        with pytest.raises(LabelError, match=message):
            label.check(shape)


def iou(a, b) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_the_region_grown_from_a_point_or_a_box_is_close_to_the_true_disc():
    """On the photographic set's frames (blur, JPEG, highlights, textured backgrounds), from a point
    2 px right and 1 px up of the ball's centre, and from the true box widened by 4 px each side."""
    ious, boxes, leaks = [], [], []
    for scene in ("astronaut", "cat", "tissue", "hubble", "rocket", "cat_skin"):
        for f in scenes()[scene][:4]:
            d = detect_from_label(f.bgr, point_label(f))
            ious.append(iou(d.target, f.mask))
            leaks.append(float((d.target & ~grow(f.mask, 2)).sum() / f.mask.sum()))
            ys, xs = np.nonzero(f.mask)
            x0, y0 = max(int(xs.min()) - 4, 0), max(int(ys.min()) - 4, 0)
            box = (x0, y0, min(int(xs.max()) + 5, 319) - x0, min(int(ys.max()) + 5, 199) - y0)
            boxes.append(iou(detect_from_label(f.bgr, Label("b", box=box)).target, f.mask))
            assert d.source == "point" and d.inner.sum() == shrink(d.target, 1).sum()
    # measured: median IoU 0.93 (point) and 0.93 (box), worst 0.84 and 0.80; at most 1.7% of the
    # ball's area taken beyond 2 px of it
    assert np.median(ious) >= 0.9 and min(ious) >= 0.75, ious
    assert np.median(boxes) >= 0.9 and min(boxes) >= 0.75, boxes
    assert max(leaks) <= 0.02, leaks


def test_a_mask_label_is_taken_as_given():
    f = scenes()["cat"][0]
    d = detect_from_label(f.bgr, Label("m", mask=f.mask))
    assert np.array_equal(d.target, f.mask) and d.source == "mask"
    assert np.array_equal(d.inner, shrink(f.mask, 1)) and np.array_equal(d.background, ~grow(f.mask, 2))
