"""`snaketrack calibrate` end to end on the committed calibration set and on frames written to disk, and
each bad input (exit code 2)."""

from __future__ import annotations

import math
import re
import shutil
import time

import cv2
import numpy as np
import pytest
from calibration_scenes import DATA, committed_set, grow, scores_on_truth

from snaketrack import cli
from snaketrack.calibration.calibrate_cli import main
from snaketrack.calibration.frame_sources import FrameSourceError, read_camera
from snaketrack.calibration_file import load_calibration
from snaketrack.colour_model import ColourLut, target_mask


@pytest.fixture
def shots(tmp_path):
    """Eight frames of the committed set as PNG files; returns their folder."""
    folder = tmp_path / "shots"
    folder.mkdir()
    for i, s in enumerate(committed_set()[:8]):
        cv2.imwrite(str(folder / f"shot_{i}.png"), s.bgr)
    return folder


def test_calibrates_the_committed_set(tmp_path, capsys, monkeypatch):
    """The must-show through the command: the set's 36 frames (lights 0.3x-2x, four floors, four skies,
    orange, pink, skin-coloured and wooden things), scored against the true masks."""
    folder = tmp_path / "set"
    shutil.copytree(DATA, folder, ignore=shutil.ignore_patterns("*_mask.png", "photo"))
    monkeypatch.chdir(folder)
    start = time.perf_counter()
    assert main(["s*.png", "--out", "cam.toml"]) == 0
    seconds = time.perf_counter() - start
    printed = capsys.readouterr().out
    assert "colour model: hue 163-5 (326-10 deg), saturation >= 184 (0.72), value >= 12 (0.05)" in printed
    assert re.search(
        r"s03_beige_pink_l1_d\S+\.png +target 100\.0% of +\d+ +background 0\.000% of 15\d\d\d", printed
    )
    assert "target pixels found:         100.00%" in printed and "do not meet the bar" not in printed
    cal = load_calibration(folder / "cam.toml")
    assert cal.made.frame_count == cal.separation.frames_used == 36
    assert cal.separation.target_found == 1.0 and cal.separation.background_taken == 0.0
    shots = committed_set()
    masks = [target_mask(s.bgr, cal.colour_model) for s in shots]
    assert scores_on_truth(masks, shots) == (1.0, 0.0, 1.0, 0.0)  # on the truth: all found, none taken
    assert seconds < 10.0  # measured about 0.6 s, reading the 36 files included
    overlay = cv2.imread(str(folder / "cam_overlay.png"))
    assert overlay is not None and overlay.shape == (200 * 4, 320 * 4, 3)  # 16 tiles of 320 x 200


def test_calibrates_from_images(shots, tmp_path, capsys):
    out = tmp_path / "cam.toml"
    assert main([str(shots / "*.png"), "--out", str(out), "--camera-name", "test cam"]) == 0
    printed = capsys.readouterr().out
    assert "target pixels found" in printed and "background wrongly taken" in printed
    cal = load_calibration(out)
    assert cal.camera.name == "test cam" and (cal.camera.width, cal.camera.height) == (160, 100)
    assert cal.made.frame_count == 8 and cal.made.sources == (str(shots / "*.png"),)
    assert cal.separation.target_found >= 0.95 and cal.separation.background_taken <= 0.001
    overlay = cv2.imread(str(tmp_path / "cam_overlay.png"))
    assert overlay is not None and overlay.ndim == 3


def test_refuses_exit_2_naming_the_colours_in_the_way(shots, tmp_path, capsys):
    """A box of the ball's own red beside it in every frame: no bounds separate them."""
    for i, s in enumerate(committed_set()[:8]):
        frame = s.bgr.copy()
        ys, xs = np.nonzero(s.target_mask)
        x0 = 4 if xs.mean() > 80 else 150
        frame[88:94, x0 : x0 + 5] = s.bgr[s.inner].mean(axis=0).round() if s.inner.any() else (12, 12, 200)
        cv2.imwrite(str(shots / f"shot_{i}.png"), frame)
    out = tmp_path / "cam.toml"
    assert main([str(shots / "*.png"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("snaketrack calibrate: error: cannot separate the target from the background")
    assert re.search(r"In the way: (dark )?red \(hue \d+ deg, saturation 0\.\d\d, value 0\.\d\d; \d+ pixels\) in \d frames: "
                     r"\S+shot_\d\.png, ", err), err  # fmt: skip
    assert "Traceback" not in err and not out.exists()


def test_unwritable_out_gives_a_message(shots, tmp_path, capsys):
    (tmp_path / "a_file").write_text("not a folder")
    for out in (tmp_path / "a_file" / "cam.toml", tmp_path):
        assert main([str(shots / "*.png"), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"snaketrack calibrate: error: --out {out}: cannot write there"), err
    bad_overlay = ["--out", str(tmp_path / "ok.toml"), "--overlay", str(tmp_path / "a_file" / "o.png")]
    assert main([str(shots / "*.png"), *bad_overlay]) == 2
    assert "--overlay" in capsys.readouterr().err and not (tmp_path / "ok.toml").exists()


def test_refuses_to_overwrite_without_the_flag(shots, tmp_path, capsys):
    out = tmp_path / "cam.toml"
    assert main([str(shots / "*.png"), "--out", str(out)]) == 0
    before = out.read_text()
    assert main([str(shots / "*.png"), "--out", str(out), "--roi", "0,0,160,100"]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "--overwrite" in err
    assert out.read_text() == before
    assert main([str(shots / "*.png"), "--out", str(out), "--roi", "0,0,160,100", "--overwrite"]) == 0
    assert load_calibration(out).made.roi == (0, 0, 160, 100)


def test_through_the_snaketrack_command(shots, tmp_path, capsys):
    assert cli.main(["calibrate", str(shots / "shot_*.png"), "--out", str(tmp_path / "c.toml")]) == 0
    # one frame: nothing to hold back, so no check of the fit; refused unless accepted below the bar
    one = ["calibrate", str(shots / "shot_1.png"), "--out", str(tmp_path / "d.toml")]
    assert cli.main(one) == 2
    assert "only one frame shows the ball" in capsys.readouterr().err and not (tmp_path / "d.toml").exists()
    assert cli.main([*one, "--accept-below-bar"]) == 0


def test_calibrates_from_a_video(tmp_path):
    path = tmp_path / "target.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (160, 100))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG video")
    for s in committed_set()[8:20]:
        writer.write(s.bgr)
    writer.release()
    out = tmp_path / "video.toml"
    assert main(["--video", str(path), "--frames", "5", "--step", "2", "--out", str(out)]) == 0
    cal = load_calibration(out)
    assert cal.made.frame_count == 5 and cal.camera.device == f"video:{path}"
    assert cal.separation.target_found >= 0.95  # JPEG compression blurs the ball's edge


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "give exactly one source"),
        (["{tmp}/none_*.png"], "no files match"),
        (["{tmp}/missing.png"], "no such file"),
        (["{tmp}/not_an_image.png"], "cannot read it as an image"),
        (["{tmp}/grey.png"], "no red target found in any of the 1 frames"),
        (["{tmp}/grey.png", "{tmp}/small.png"], "different sizes"),
        (["--video", "{tmp}/not_an_image.png"], "cannot open it as a video|has no frames OpenCV can decode"),
        (["--video", "{tmp}/missing.avi"], "no such video file"),
        (["{tmp}/grey.png", "--video", "{tmp}/v.avi"], "give exactly one source"),
        (["{tmp}/grey.png", "--roi", "1,2,3"], "expected four whole numbers"),
        (["{tmp}/grey.png", "--roi", "150,90,40,40"], "does not lie inside"),
    ],
)
def test_bad_input_exits_2_with_a_message(tmp_path, capsys, args, message):
    (tmp_path / "not_an_image.png").write_text("hello")
    cv2.imwrite(str(tmp_path / "grey.png"), np.full((100, 160, 3), 128, np.uint8))
    cv2.imwrite(str(tmp_path / "small.png"), np.full((50, 80, 3), 128, np.uint8))
    argv = [a.format(tmp=tmp_path) for a in args] + ["--out", str(tmp_path / "out.toml")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("snaketrack calibrate: error:") and re.search(message, err)
    assert not (tmp_path / "out.toml").exists()


class FakeCapture:
    """Stands in for cv2.VideoCapture: `frames` is what read() returns in turn (None: a failed read)."""

    def __init__(self, frames, opened=True):
        self.frames, self.opened, self.released = list(frames), opened, False

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return self.opened

    def read(self):
        frame = self.frames.pop(0) if self.frames else None
        return frame is not None, frame

    def release(self):
        self.released = True


def test_camera_keeps_frames_after_warm_up():
    frames = [np.full((20, 32, 3), i, np.uint8) for i in range(10)]
    cap = FakeCapture(frames)
    got, names = read_camera(3, max_frames=4, warmup_frames=2, open_capture=lambda i: cap)
    assert [int(f[0, 0, 0]) for f in got] == [2, 3, 4, 5]
    assert names[0] == "camera 3 frame 2" and cap.released


def test_camera_that_does_not_open_or_deliver():
    with pytest.raises(FrameSourceError, match="camera 7 does not open"):
        read_camera(7, open_capture=lambda i: FakeCapture([], opened=False))
    ticks = iter(np.arange(0.0, 100.0, 0.5))
    cap = FakeCapture([])
    with pytest.raises(FrameSourceError, match="no frame within 2 s"):
        read_camera(0, timeout_s=2.0, open_capture=lambda i: cap, clock=lambda: next(ticks))
    assert cap.released


def photo_scene(tmp_path, name: str):
    """A photographic scene's calibration frames (the even ones) with their true masks beside them."""
    from photo_set import PHOTO

    folder = tmp_path / name
    folder.mkdir()
    for i in range(0, 12, 2):
        for suffix in (".jpg", "_mask.png"):
            shutil.copy(PHOTO / name / f"f{i}{suffix}", folder / f"f{i}{suffix}")
    return folder


def test_masks_beside_the_frames_measure_against_the_labels(tmp_path, capsys):
    folder = photo_scene(tmp_path, "rocket")
    out = tmp_path / "cam.toml"
    assert main([str(folder / "*"), "--masks", "beside", "--out", str(out)]) == 0  # the masks are not frames
    printed = capsys.readouterr().out
    assert "from 6 frames" in printed and "figures measured against your labels" in printed
    assert "half a pixel" not in printed  # masks are measured exactly: no disc band
    assert math.isnan(load_calibration(out).separation.disc_band_low)
    assert (
        "chosen: colour table (the HSV box misses the bar (" in printed
        and "the colour table meets it" in printed
    )
    assert re.search(r"held back \(cross-validation, 6 frames\): target 9\d\.\d\d%", printed)
    assert re.search(
        r"f0\.jpg +target +\d+\.\d% of +\d+ +background +\d\.\d+% of \d+ +held back .*\[mask\]", printed
    )
    cal = load_calibration(out)
    assert isinstance(cal.colour_model, ColourLut) and cal.choice.kind == "colour-table"
    assert cal.made.labels == "masks:beside" and cal.separation.measured_against == "labels"
    assert cal.separation.held_out_frames == 6 and cal.separation.held_out_target_found >= 0.95
    overlay = cv2.imread(str(tmp_path / "cam_overlay.png"))
    assert overlay.shape == (2 * 200, 4 * 320, 3)  # all 6 frames on one page


@pytest.mark.parametrize("kind", ["csv points", "toml boxes"])
def test_labels_files_through_the_command(tmp_path, capsys, kind):
    # with boxes `cat` is refused on one held-back frame's rim (94.9%): `astronaut` is accepted
    folder = photo_scene(tmp_path, "cat" if kind == "csv points" else "astronaut")
    rows = []
    for path in sorted(folder.glob("f*.jpg")):
        ys, xs = np.nonzero(cv2.imread(str(path.with_name(f"{path.stem}_mask.png")), 0) > 127)
        rows.append((path.name, xs, ys))
    if kind == "csv points":
        labels = tmp_path / "ball.csv"
        labels.write_text(
            "frame,x,y\n" + "".join(f"{n},{xs.mean() + 2:.1f},{ys.mean():.1f}\n" for n, xs, ys in rows)
        )
    else:
        labels = tmp_path / "ball.toml"
        labels.write_text("".join(
            f'["{n}"]\nbox = [{xs.min() - 4}, {ys.min() - 4}, {np.ptp(xs) + 9}, {np.ptp(ys) + 9}]\n' for n, xs, ys in rows
        ))  # fmt: skip
    out = tmp_path / "cam.toml"
    assert main([str(folder / "f*.jpg"), "--labels", str(labels), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "figures measured against your labels" in printed
    assert ("[point]" if kind == "csv points" else "[box]") in printed
    cal = load_calibration(out)
    assert cal.made.labels == f"labels:{labels}"
    # the figures' dependence on the fitted discs, printed and kept in the file
    sep = cal.separation
    assert sep.disc_band_low <= sep.target_found <= sep.disc_band_high < sep.disc_band_low + 0.03
    assert f"half a pixel smaller or larger: {sep.disc_band_low:.2%} to {sep.disc_band_high:.2%}" in printed


def test_below_the_bar_against_labels_exits_2_unless_accepted(tmp_path, capsys):
    """The workshop scene: a motorcycle of the ball's own red. Refused by frame and figure; with
    --accept-below-bar written, and the report says it is below the bar."""
    folder = photo_scene(tmp_path, "workshop")
    out = tmp_path / "cam.toml"
    argv = [str(folder / "f*.jpg"), "--masks", str(folder), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("snaketrack calibrate: error: no classifier meets the bar")
    assert (
        re.search(r"f0\.jpg found \d+\.\d%, background \d\.\d+%, held back", err) and "Traceback" not in err
    )
    assert not out.exists()
    assert main([*argv, "--accept-below-bar"]) == 0
    printed = capsys.readouterr().out
    assert "BELOW THE BAR: written only because of --accept-below-bar" in printed
    assert "neither classifier meets the bar" in printed and out.exists()


def test_without_labels_the_report_says_whose_figures_they_are(shots, tmp_path, capsys):
    assert main([str(shots / "*.png"), "--out", str(tmp_path / "c.toml")]) == 0
    printed = capsys.readouterr().out
    assert "figures measured against the tool's own detection of the ball, not the truth" in printed
    assert re.search(r"shot_0\.png +target .*\[detection at \(\d+, \d+\)\]", printed), printed
    assert load_calibration(tmp_path / "c.toml").separation.measured_against == "detection"


def with_twin(shot):
    """A copy of the shot's frame with the ball's patch also pasted 60 px to the side: two equal balls."""
    frame = shot.bgr.copy()
    ys, xs = np.nonzero(grow(shot.target_mask, 2))
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    dx = -60 if x0 > 80 else 60
    frame[y0:y1, x0 + dx : x1 + dx] = shot.bgr[y0:y1, x0:x1]
    return frame


def test_an_ambiguous_frame_is_left_out_by_name_and_all_ambiguous_is_refused(tmp_path, capsys):
    near = [s for s in committed_set() if s.inner.sum() >= 30]
    folder = tmp_path / "amb"
    folder.mkdir()
    for i, s in enumerate(near):
        cv2.imwrite(str(folder / f"shot_{i}.png"), with_twin(s) if i == 0 else s.bgr)
    assert main([str(folder / "*.png"), "--out", str(tmp_path / "c.toml")]) == 0
    printed = capsys.readouterr().out
    assert re.search(
        r"shot_0\.png: left out: two ball-like red blobs, at \(\d+, \d+\) and \(\d+, \d+\)", printed
    )
    assert "1 frames were left out as ambiguous" in printed and "label where the ball is" in printed
    for i, s in enumerate(near):
        cv2.imwrite(str(folder / f"shot_{i}.png"), with_twin(s))
    assert main([str(folder / "*.png"), "--out", str(tmp_path / "d.toml")]) == 2
    assert "the ball is ambiguous in every one of the 13 frames" in capsys.readouterr().err


def test_every_frame_is_drawn_on_numbered_pages(tmp_path, monkeypatch):
    folder = tmp_path / "set"
    shutil.copytree(DATA, folder, ignore=shutil.ignore_patterns("*_mask.png", "photo"))
    monkeypatch.chdir(folder)
    assert main(["s*.png", "--out", "cam.toml"]) == 0
    sizes = [cv2.imread(f"cam_overlay{s}.png").shape for s in ("", "_2", "_3")]
    assert sizes == [(800, 1280, 3), (800, 1280, 3), (200, 1280, 3)]  # 16 + 16 + 4 of the 36 frames
    assert not (folder / "cam_overlay_4.png").exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--masks", "beside", "--labels", "{tmp}/l.csv"], "give --masks or --labels, not both"),
        (["--masks", "{tmp}/nowhere"], "no such folder"),
        (["--masks", "{tmp}"], "no mask for any of the 8 frames; name them <frame>_mask.png"),
        (["--labels", "{tmp}/l.csv"], r"frame 'other\.png' is not among the frames given"),
        (["--labels", "{tmp}/missing.csv"], "no such file"),
    ],
)
def test_bad_labels_exit_2_with_a_message(shots, tmp_path, capsys, extra, message):
    (tmp_path / "l.csv").write_text("frame,x,y\nother.png,3,4\n")
    argv = [str(shots / "*.png"), *[a.format(tmp=tmp_path) for a in extra], "--out", str(tmp_path / "o.toml")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("snaketrack calibrate: error:") and re.search(message, err), err
    assert not (tmp_path / "o.toml").exists()


def test_labels_need_image_files(tmp_path, capsys):
    assert main(["--camera", "0", "--labels", "x.csv", "--out", str(tmp_path / "o.toml")]) == 2
    assert "--masks and --labels name frames by file" in capsys.readouterr().err
