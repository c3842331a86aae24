"""`snaketrack calibrate` end to end on the committed calibration set and on frames written to disk, and
each bad input (exit code 2)."""

from __future__ import annotations

import re
import shutil
import time

import cv2
import numpy as np
import pytest
from calibration_scenes import DATA, committed_set, scores_on_truth

from snaketrack import cli
from snaketrack.calibration.calibrate_cli import main
from snaketrack.calibration.frame_sources import FrameSourceError, read_camera
from snaketrack.calibration_file import load_calibration
from snaketrack.colour_model import target_mask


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
    shutil.copytree(DATA, folder, ignore=shutil.ignore_patterns("*_mask.png"))
    monkeypatch.chdir(folder)
    start = time.perf_counter()
    assert main(["s*.png", "--out", "cam.toml"]) == 0
    seconds = time.perf_counter() - start
    printed = capsys.readouterr().out
    assert "colour model: hue 163-5 (326-10 deg), saturation >= 184 (0.72), value >= 16 (0.06)" in printed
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
    assert re.search(r"In the way: red \(hue \d+ deg, saturation 0\.\d\d, value 0\.\d\d; \d+ pixels\) in \d frames: "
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


def test_through_the_snaketrack_command(shots, tmp_path):
    assert cli.main(["calibrate", str(shots / "shot_1.png"), "--out", str(tmp_path / "c.toml")]) == 0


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
