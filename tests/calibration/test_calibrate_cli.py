"""`snaketrack calibrate` end to end on rendered frames written to disk, and each bad input (exit code 2)."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
from calibration_scenes import scene_frames

from snaketrack import cli
from snaketrack.calibration.calibrate_cli import main
from snaketrack.calibration.frame_sources import FrameSourceError, read_camera
from snaketrack.calibration_file import load_calibration


@pytest.fixture
def shots(tmp_path):
    """Eight rendered frames of the nominal scene as PNG files; returns their folder."""
    folder = tmp_path / "shots"
    folder.mkdir()
    for i, f in enumerate(scene_frames("nominal")[:8]):
        cv2.imwrite(str(folder / f"shot_{i}.png"), f.bgr)
    return folder


def test_calibrates_from_images(shots, tmp_path, capsys):
    out = tmp_path / "cam.toml"
    assert main([str(shots / "*.png"), "--out", str(out), "--camera-name", "test cam"]) == 0
    printed = capsys.readouterr().out
    assert "target pixels found" in printed and "background wrongly taken" in printed
    cal = load_calibration(out)
    assert cal.camera.name == "test cam" and (cal.camera.width, cal.camera.height) == (160, 100)
    assert cal.made.frame_count == 8 and cal.made.sources == (str(shots / "*.png"),)
    assert cal.separation.target_found >= 0.98 and cal.separation.background_taken <= 0.001
    assert cal.colour_model.threshold == pytest.approx(0.02)
    overlay = cv2.imread(str(tmp_path / "cam_overlay.png"))
    assert overlay is not None and overlay.ndim == 3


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
    for f in scene_frames("nominal"):
        writer.write(f.bgr)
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
