"""`snaketrack deploy` refuses bad input before the robot moves: exit code 2 and a message that says what."""

import pytest

from snaketrack.deploy import deploy_cli


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--policy", "missing.onnx"], "does not exist; export one with `snaketrack export`"),
        (["--calibration", "BAD"], "not valid TOML"),
        (["--bus", "virtual", "--camera", "missing_video.avi"], "cannot open camera"),
    ],
)
def test_bad_input_exits_2_naming_the_problem(tmp_path, capsys, extra, message):
    (tmp_path / "BAD").write_text("threshold = [")
    extra = [str(tmp_path / a) if a in ("BAD", "missing.onnx", "missing_video.avi") else a for a in extra]
    assert deploy_cli.main(["--duration", "0.5", "--no-record", *extra]) == 2
    assert message in capsys.readouterr().err
