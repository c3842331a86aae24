"""What a person sees at the command line: usage lines and examples, --version, clear messages with exit
code 2 instead of tracebacks (inspect on broken files and unwritable outputs, Ctrl-C during start-up), no
stub recording when the camera or the bus cannot be opened, a warning for another camera's calibration."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from deploykit import swallowed_signal
from testkit import default_sigint

from snaketrack import cli
from snaketrack.deploy import deploy_cli, inspect_cli
from snaketrack.deploy.preflight import calibration_camera_warning

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("verb", ["deploy", "inspect"])
def test_help_shows_the_verb_and_its_examples_without_markup(verb, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([verb, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert f"usage: snaketrack {verb}" in out and f"examples:\n  snaketrack {verb}" in out
    assert "``" not in out and "Usage::" not in out and "--no-no-" not in out


def test_deploy_record_flag_pair(capsys):
    with pytest.raises(SystemExit):
        cli.main(["deploy", "--help"])
    out = capsys.readouterr().out
    assert "--record, --no-record" in out and "--json" in out and "--quiet" in out


def test_version(capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("snaketrack ")


def _clip(path: Path, frames: int = 30) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20, (320, 200))
    for _ in range(frames):
        writer.write(np.full((200, 320, 3), 90, np.uint8))
    writer.release()
    return path


@pytest.mark.parametrize("what", ["camera", "bus"])
def test_no_stub_recording_when_the_camera_or_bus_cannot_open(tmp_path, capsys, what):
    camera = str(tmp_path / "missing.avi") if what == "camera" else str(_clip(tmp_path / "clip.avi"))
    rec = tmp_path / "run.rrd"
    code = deploy_cli.main(["--bus", "socketcan", "--channel", "no-such-can9", "--camera", camera,
                            "--camera-size", "320", "200", "--policy", "baseline", "--recording", str(rec)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and ("cannot open camera" if what == "camera" else "cannot open CAN bus") in err, err
    assert not rec.exists()


def test_ctrl_c_during_start_up_is_a_message_not_a_traceback(tmp_path):
    # what the console script does, with a line once the package is imported: the deploy verb's own
    # start-up (its imports, the render, the servo handshake: over a second) is where Ctrl-C lands
    code = ("import sys, snaketrack.cli; print('ready', file=sys.stderr, flush=True); "
            "sys.exit(snaketrack.cli.main(['deploy', '--bus', 'sim', '--policy', 'baseline', '--no-record', "
            "'--duration', '5']))")  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)  # fmt: skip
    assert proc.stderr.readline().strip() == "ready"
    time.sleep(0.3)  # inside main(): its imports alone take longer than this, the loop far longer
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, (out, err)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err and "interrupted" in err, err


def test_a_ctrl_c_swallowed_during_start_up_still_stops_it(tmp_path, capsys, monkeypatch):
    # the CI failure above, made deterministic: the Ctrl-C landed inside PyOpenGL while the simulated camera
    # was being made, PyOpenGL swallowed the KeyboardInterrupt, and the run went on to its full duration
    from snaketrack.sim import backend

    class CameraThatSwallowsCtrlC(backend.SimCamera):
        def __init__(self, *args, **kwargs):
            swallowed_signal(signal.SIGINT)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(backend, "SimCamera", CameraThatSwallowsCtrlC)
    can_log = tmp_path / "can.log"
    code = deploy_cli.main(["--bus", "sim", "--no-realtime", "--camera-size", "320", "200", "--policy", "baseline",
                            "--no-record", "--duration", "2", "--can-log", str(can_log)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "interrupted (Ctrl-C)" in err, err
    assert not can_log.exists()  # stopped before the pre-flight passed: no CAN log, nothing was enabled


@pytest.fixture(scope="module")
def good_recording(tmp_path_factory) -> Path:
    from deploykit import fast_args

    args = fast_args(tmp_path_factory.mktemp("rec"), policy="baseline", duration=1.0)
    summary, code = deploy_cli.build_and_run(args)
    assert code == 0
    return args.recording


@pytest.mark.parametrize("kind, message", [
    ("empty", "is empty (0 bytes)"), ("random", "is not a rerun recording"), ("text", "is not a rerun recording"),
    ("truncated", "rerun rrd optimize -o fixed.rrd broken.rrd"),
])  # fmt: skip
def test_inspect_broken_files_exit_2_with_a_message(tmp_path, capsys, good_recording, kind, message):
    path = tmp_path / f"{kind}.rrd"
    data = good_recording.read_bytes()
    path.write_bytes({"empty": b"", "random": np.random.default_rng(0).bytes(4000), "text": b"hello, not a recording\n",
                      "truncated": data[: len(data) // 2 + 7]}[kind])  # fmt: skip
    assert inspect_cli.main([str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err


@pytest.mark.parametrize("flag", ["--csv", "--plot"])
def test_inspect_unwritable_output_exits_2(tmp_path, capsys, good_recording, flag):
    locked = tmp_path / "locked"
    locked.mkdir()
    target = locked if flag == "--csv" else Path("/proc/no/such/dir/out.png")  # a directory; not creatable
    assert inspect_cli.main([str(good_recording), flag, str(target)]) == 2
    err = capsys.readouterr().err
    assert "snaketrack inspect:" in err and "Traceback" not in err, err


def test_inspect_csv_names_columns_by_field_with_time_and_no_warm_up_row(tmp_path, capsys, good_recording):
    out = tmp_path / "run.csv"
    assert inspect_cli.main([str(good_recording), "--csv", str(out)]) == 0
    header, *rows = out.read_text().splitlines()
    names = header.split(",")
    assert names[:3] == ["tick", "time_s", "obs_joint_pos_1_rad"] and "obs_head_speed_m_s" in names
    assert "joints_measured_j1_rad" in names and "joints_commanded_j8_rad" in names
    data = np.array([[float(v) for v in r.split(",")] for r in rows])
    assert data[0, 0] == 0 and np.all(np.diff(data[:, 1]) > 0)  # from tick 0, time rising
    np.testing.assert_allclose(data[:, 1], data[:, 0] * 0.05, atol=1e-9)


class _Cam:
    def __init__(self, name, device, width, height):
        self.name, self.device, self.width, self.height = name, device, width, height


class _Cal:
    def __init__(self, *cam):
        self.camera = _Cam(*cam)


def test_calibration_for_another_camera_warns():
    assert calibration_camera_warning(_Cal("head cam", "cv2:0", 640, 400), "opencv 0", (640, 400)) is None
    size = calibration_camera_warning(_Cal("head cam", "cv2:0", 640, 480), "opencv 0", (640, 400))
    assert "made at 640x480 px" in size and "aspect ratio" in size
    sim = calibration_camera_warning(
        _Cal("sim head_cam", "mujoco:head_cam", 640, 400), "opencv 0", (640, 400)
    )
    assert "running on 'opencv 0'" in sim
