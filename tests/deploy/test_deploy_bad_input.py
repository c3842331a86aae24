"""Bad input exits 2 with a message that says what is wrong, and never enables a servo: every frame on
the virtual bus is captured and none of them is an enable command."""

from __future__ import annotations

from importlib import resources

import numpy as np
import onnx
import pytest
from deploykit import BusSniffer
from onnx import numpy_helper
from testkit import make_policy_file

from snaketrack.deploy import deploy_cli

RUN = ["--bus", "sim", "--no-realtime", "--camera-size", "320", "200", "--ramp-s", "0.5", "--duration", "1",
       "--no-record", "--policy", "baseline"]  # fmt: skip
PACKAGED_MAP = resources.files("snaketrack.hardware").joinpath("servos.toml").read_text()


def _servo_map(tmp_path, change: str):
    text = PACKAGED_MAP
    if change == "7 joints":
        text = text[: text.rindex("[[joints]]")]
    elif change == "9 joints":
        text += '\n[[joints]]\nname = "j9"\ncan_id = 9\nreply_id = 0x19\n'
    elif change == "renamed joint":
        text = text.replace('name = "j3"', 'name = "joint3"')
    elif change == "string can_id":
        text = text.replace("can_id = 4\n", 'can_id = "four"\n')
    elif change == "string timeout":
        text = text.replace("reply_timeout_s = 0.005", 'reply_timeout_s = "fast"')
    assert text != PACKAGED_MAP, change
    path = tmp_path / "servos.toml"
    path.write_text(text)
    return ["--servo-config", str(path)]


def _broken_calibration(tmp_path):
    (tmp_path / "bad.toml").write_text("threshold = [")
    return ["--calibration", str(tmp_path / "bad.toml")]


def _nan_policy(tmp_path):
    path = make_policy_file(tmp_path / "nan.onnx")
    model = onnx.load(str(path))
    for init in model.graph.initializer:
        if init.name == "b2":
            init.CopyFrom(numpy_helper.from_array(np.full(8, np.nan, np.float32), "b2"))
    onnx.save(model, str(path))
    return ["--policy", str(path)]


CASES = {
    "duration -5": (["--duration", "-5"], "--duration must be > 0"),
    "duration nan": (["--duration", "nan"], "--duration must be > 0"),
    "rate 0": (["--rate", "0"], "--rate must be a finite number > 0"),
    "rate inf": (["--rate", "inf"], "--rate must be a finite number > 0"),
    "track spiral": (["--track", "spiral"], "unknown --track 'spiral'"),
    "camera size 0": (["--camera-size", "0", "0"], "--camera-size must be"),
    "ramp negative": (["--ramp-s", "-1"], "--ramp-s must be"),
    "NaN policy": (_nan_policy, "non-finite joint targets"),
    "7 joints": (lambda p: _servo_map(p, "7 joints"), "has 7 joints"),
    "9 joints": (lambda p: _servo_map(p, "9 joints"), "has 9 joints"),
    "renamed joint": (lambda p: _servo_map(p, "renamed joint"), "'joint3' where 'j3' is expected"),
    "string can_id": (lambda p: _servo_map(p, "string can_id"), "can_id"),
    "string reply_timeout_s": (lambda p: _servo_map(p, "string timeout"), "reply_timeout_s"),
    "missing policy": (["--policy", "missing.onnx"], "does not exist"),
    "broken calibration": (lambda p: _broken_calibration(p), "not valid TOML"),
    "missing camera file": (
        ["--bus", "virtual", "--realtime", "--camera", "missing_video.avi"],
        "cannot open camera",
    ),
    "camera sim on virtual bus": (["--bus", "virtual"], "--camera sim needs --bus sim"),
    "target bearing nan": (
        ["--target-bearing", "nan"],
        "--target-bearing must be within -pi..pi rad, got nan",
    ),
    "target bearing on virtual bus": (
        ["--bus", "virtual", "--realtime", "--camera", "missing.avi", "--target-bearing", "0.1"],
        "--target-bearing places the simulated target: it needs --bus sim",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_exits_2_without_enabling(tmp_path, capsys, case):
    extra, message = CASES[case]
    extra = extra(tmp_path) if callable(extra) else extra
    with BusSniffer() as sniffer:
        code = deploy_cli.main([*RUN, "--channel", sniffer.channel, *extra])
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err and "Traceback" not in err, err
    assert sniffer.enable_frames == 0


def test_a_valid_run_is_seen_by_the_sniffer(tmp_path, capsys):
    """The check above is not vacuous: the same sniffer sees the enable frames of a good run."""
    with BusSniffer() as sniffer:
        code = deploy_cli.main([*RUN, "--channel", sniffer.channel])
    assert code == 0, capsys.readouterr().err
    assert sniffer.enable_frames == 8
