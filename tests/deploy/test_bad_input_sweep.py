"""Bad input to the robot-side verbs (deploy, servos, inspect, calibrate): every case exits 2 with a message
that names the problem, prints no traceback, sends no enable frame, and changes no file.

Each case runs in this process (``snaketrack.cli.main``), in a workspace folder that already holds a
recording, a CAN log, a CSV, a plot and a calibration; the folder's files (names, bytes, modification
times) are compared before and after, so a refused run that replaced, truncated or created a file fails.
Deploy and servos cases run on a private virtual channel that a sniffer listens on for enable frames.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from deploykit import BusSniffer

from snaketrack import cli
from snaketrack.hardware import mit_protocol as mit

SERVOS_TOML = (Path(__file__).resolve().parents[2] / "hardware" / "servos.toml").read_text()


def _servo_map(replace: tuple[str, str] | None = None, append: str = "") -> str:
    text = SERVOS_TOML if replace is None else SERVOS_TOML.replace(*replace, 1)
    assert replace is None or text != SERVOS_TOML, replace
    return text + append


BAD_SERVO_MAPS = {
    "binary": b"\x89\xb5\x00\x01\xfe" * 40,
    "empty": "",
    "toml_syntax": "[bus\ninterface = ",
    "can_id_float": _servo_map(("can_id = 5", "can_id = 5.5")),
    "can_id_text": _servo_map(("can_id = 5", 'can_id = "five"')),
    "can_id_range": _servo_map(("can_id = 5", "can_id = 4000")),
    "can_id_duplicate": _servo_map(("can_id = 5", "can_id = 4")),
    "unknown_key": _servo_map(("[safety]", "[safety]\nmax_speed = 3")),
    "unknown_model": _servo_map(('model = "DM8009"', 'model = "DM9999"')),
    "sign": _servo_map(("sign = 1", "sign = 2")),
    "reply_timeout": _servo_map(("[bus]", "[bus]\nreply_timeout_s = 5.0")),
    "missed_float": _servo_map(("max_missed_replies = 2 ", "max_missed_replies = 2.5 ")),
    "register_check_negative": _servo_map(("register_check_every = 1 ", "register_check_every = -1 ")),
    "nan_limit": _servo_map(("max_step_rad = 0.05", "max_step_rad = nan")),
    "seven_joints": SERVOS_TOML[: SERVOS_TOML.rindex("[[joints]]")],
    "renamed_joint": _servo_map(('name = "j8"', 'name = "tail"')),
}
"""Joint-map files that load_servo_config, deploy's pre-flight or the servos tool refuses."""


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """A folder with files a run must not touch, and the bad input files."""
    import cv2

    from snaketrack.deploy import deploy_cli

    ws = tmp_path_factory.mktemp("bad-input")
    (ws / "bad").mkdir()
    for name, content in BAD_SERVO_MAPS.items():
        path = ws / "bad" / f"servos_{name}.toml"
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    (ws / "bad" / "folder.toml").mkdir()
    (ws / "bad" / "garbage.onnx").write_bytes(os.urandom(300))
    (ws / "bad" / "text.onnx").write_text("not a model\n")
    (ws / "bad" / "binary.toml").write_bytes(b"\xff\xfe\x00" * 50)
    (ws / "bad" / "calibration_syntax.toml").write_text("[colour_model\n")
    (ws / "bad" / "calibration_fields.toml").write_text('[colour_model]\nkind = "nonsense"\n')
    (ws / "bad" / "garbage.rrd").write_bytes(os.urandom(2000))
    (ws / "bad" / "empty.rrd").write_bytes(b"")
    (ws / "bad" / "text.rrd").write_text("hello\n")
    (ws / "bad" / "folder.rrd").mkdir()
    # a short video the virtual-bus runs can open as their camera
    writer = cv2.VideoWriter(str(ws / "bad" / "clip.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 20, (64, 40))
    for _ in range(10):
        writer.write(np.full((40, 64, 3), 90, np.uint8))
    writer.release()
    # files a refused run must leave alone; a real recording for the inspect cases
    args = deploy_cli.DeployArgs(
        bus="sim", realtime=False, camera_size=(320, 200), ramp_s=0.2, policy="baseline", duration=0.5,
        recording=ws / "run.rrd", can_log=ws / "can.log",
    )  # fmt: skip
    _, code = deploy_cli.build_and_run(args)
    assert code == 0
    (ws / "out.csv").write_text("tick\n0\n")
    (ws / "out.png").write_bytes(b"\x89PNG old")
    (ws / "kept_calibration.toml").write_text("# kept\n")
    return ws


def _snapshot(folder: Path) -> dict[str, tuple[int, int, bytes]]:
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            st = p.stat()
            out[str(p.relative_to(folder))] = (st.st_size, st.st_mtime_ns, p.read_bytes()[:4096])
    return out


B = "bad/"
DEPLOY = ["deploy", "--bus", "sim", "--no-realtime", "--camera-size", "320", "200", "--duration", "1"]
VIRTUAL = ["deploy", "--bus", "virtual", "--camera", B + "clip.avi", "--duration", "1"]
SERVOS = ["servos", "--interface", "sim"]

CASES: list[tuple[str, list[str], str]] = [
    # deploy: command-line values
    ("duration_zero", [*DEPLOY, "--duration", "0"], "--duration"),
    ("duration_negative", [*DEPLOY, "--duration", "-3"], "--duration"),
    ("duration_nan", [*DEPLOY, "--duration", "nan"], "--duration"),
    ("duration_text", [*DEPLOY, "--duration", "abc"], "duration"),
    ("rate_zero", [*DEPLOY, "--rate", "0"], "--rate"),
    ("rate_negative", [*DEPLOY, "--rate", "-20"], "--rate"),
    ("rate_huge", [*DEPLOY, "--rate", "5000"], "--rate"),
    ("rate_nan", [*DEPLOY, "--rate", "nan"], "--rate"),
    ("camera_size_zero", [*DEPLOY, "--camera-size", "0", "0"], "--camera-size"),
    ("camera_size_huge", [*DEPLOY, "--camera-size", "99999", "400"], "--camera-size"),
    ("camera_size_one_value", [*DEPLOY, "--camera-size", "320"], "camera-size"),
    ("camera_fps_zero", [*DEPLOY, "--camera-fps", "0"], "--camera-fps"),
    ("ramp_negative", [*DEPLOY, "--ramp-s", "-1"], "--ramp-s"),
    ("ramp_long", [*DEPLOY, "--ramp-s", "31"], "--ramp-s"),
    ("ramp_nan", [*DEPLOY, "--ramp-s", "nan"], "--ramp-s"),
    ("joint_speed_zero", [*DEPLOY, "--max-joint-speed", "0"], "--max-joint-speed"),
    ("joint_speed_inf", [*DEPLOY, "--max-joint-speed", "inf"], "--max-joint-speed"),
    ("search_after_zero", [*DEPLOY, "--search-after-s", "0"], "--search-after-s"),
    ("search_timeout_negative", [*DEPLOY, "--search-timeout-s", "-1"], "--search-timeout-s"),
    ("track_unknown", [*DEPLOY, "--track", "spiral"], "--track"),
    ("bearing_large", [*DEPLOY, "--target-bearing", "4"], "--target-bearing"),
    ("bearing_nan", [*DEPLOY, "--target-bearing", "nan"], "--target-bearing"),
    ("bus_unknown", [*DEPLOY, "--bus", "usb"], "bus"),
    ("pace_unknown", [*DEPLOY, "--pace", "fast"], "pace"),
    ("stop_mode_unknown", [*DEPLOY, "--stop-mode", "brake"], "stop-mode"),
    ("head_speed_unknown", [*DEPLOY, "--head-speed", "gps"], "head-speed"),
    (
        "sim_camera_on_virtual",
        ["deploy", "--bus", "virtual", "--camera", "sim"],
        "--camera sim needs --bus sim",
    ),
    ("lockstep_on_virtual", [*VIRTUAL, "--no-realtime"], "--no-realtime"),
    ("sim_head_speed_on_virtual", [*VIRTUAL, "--head-speed", "sim"], "--head-speed sim"),
    ("bearing_on_virtual", [*VIRTUAL, "--target-bearing", "0.2"], "--target-bearing"),
    ("camera_missing_file", ["deploy", "--bus", "virtual", "--camera", B + "nope.mp4"], "nope.mp4"),
    (
        "socketcan_down",
        ["deploy", "--bus", "socketcan", "--channel", "nocan9", "--camera", B + "clip.avi"],
        "cannot open CAN bus socketcan:nocan9",
    ),  # fmt: skip
    # deploy: policies and calibrations
    ("policy_missing", [*DEPLOY, "--policy", B + "nope.onnx"], "nope.onnx"),
    ("policy_garbage", [*DEPLOY, "--policy", B + "garbage.onnx"], "garbage.onnx"),
    ("policy_text", [*DEPLOY, "--policy", B + "text.onnx"], "text.onnx"),
    ("policy_folder", [*DEPLOY, "--policy", B], "bad"),
    ("calibration_missing", [*DEPLOY, "--calibration", B + "nope.toml"], "nope.toml"),
    ("calibration_binary", [*DEPLOY, "--calibration", B + "binary.toml"], "binary.toml"),
    ("calibration_syntax", [*DEPLOY, "--calibration", B + "calibration_syntax.toml"], "calibration_syntax"),
    ("calibration_fields", [*DEPLOY, "--calibration", B + "calibration_fields.toml"], "calibration_fields"),
    ("calibration_folder", [*DEPLOY, "--calibration", B + "folder.toml"], "folder.toml"),
    # deploy: output paths
    ("recording_exists", [*DEPLOY, "--recording", "run.rrd"], "--overwrite"),
    ("recording_folder", [*DEPLOY, "--recording", B + "folder.rrd"], "is a directory"),
    ("recording_suffix", [*DEPLOY, "--recording", "new.mp4"], ".rrd"),
    ("recording_unwritable", [*DEPLOY, "--recording", "/proc/new.rrd"], "cannot be written"),
    ("recording_under_a_file", [*DEPLOY, "--recording", "out.csv/new.rrd"], "not a folder"),
    ("can_log_exists", [*DEPLOY, "--no-record", "--can-log", "can.log"], "--overwrite"),
    ("can_log_suffix", [*DEPLOY, "--can-log", "new.foo"], "unknown file type"),
    ("can_log_folder", [*DEPLOY, "--can-log", B], "unknown file type"),
    ("can_log_unwritable", [*DEPLOY, "--can-log", "/proc/new.log"], "cannot be written"),
    (
        "can_log_is_recording",
        [*DEPLOY, "--recording", "same.rrd", "--can-log", "same.rrd"],
        "unknown file type",
    ),
    # inspect
    ("inspect_missing", ["inspect", "nope.rrd"], "nope.rrd"),
    ("inspect_folder", ["inspect", B + "folder.rrd"], "folder.rrd"),
    ("inspect_garbage", ["inspect", B + "garbage.rrd"], "garbage.rrd"),
    ("inspect_empty", ["inspect", B + "empty.rrd"], "empty.rrd"),
    ("inspect_text", ["inspect", B + "text.rrd"], "text.rrd"),
    ("inspect_csv_exists", ["inspect", "run.rrd", "--csv", "out.csv"], "--overwrite"),
    ("inspect_csv_folder", ["inspect", "run.rrd", "--csv", B], "unknown file type"),
    ("inspect_csv_suffix", ["inspect", "run.rrd", "--csv", "new.txt"], ".csv"),
    ("inspect_csv_unwritable", ["inspect", "run.rrd", "--csv", "/proc/new.csv"], "cannot be written"),
    ("inspect_plot_exists", ["inspect", "run.rrd", "--plot", "out.png"], "--overwrite"),
    ("inspect_plot_suffix", ["inspect", "run.rrd", "--plot", "new.jpg"], ".png"),
    ("inspect_csv_is_plot", ["inspect", "run.rrd", "--csv", "x.csv", "--plot", "x.csv"], ".png"),
    ("inspect_no_argument", ["inspect"], "Missing"),
    # servos
    ("servos_timeout_zero", [*SERVOS, "--timeout", "0", "scan"], "--timeout"),
    ("servos_timeout_long", [*SERVOS, "--timeout", "11", "scan"], "--timeout"),
    ("servos_timeout_text", [*SERVOS, "--timeout", "soon", "scan"], "--timeout"),
    ("servos_interface_unknown", ["servos", "--interface", "usb", "scan"], "--interface"),
    ("servos_command_unknown", [*SERVOS, "spin"], "spin"),
    ("servos_no_command", [*SERVOS], "COMMAND"),
    ("servos_joint_unknown", [*SERVOS, "read", "j9", "PMAX"], "j9"),
    ("servos_register_unknown", [*SERVOS, "read", "j3", "NOSUCH"], "NOSUCH"),
    ("servos_read_all", [*SERVOS, "read", "all", "PMAX"], '"all"'),
    ("servos_value_text", [*SERVOS, "--yes", "write", "j3", "PMAX", "big"], "PMAX"),
    ("servos_value_fraction", [*SERVOS, "--yes", "write", "j3", "TIMEOUT", "1.5"], "TIMEOUT"),
    ("servos_ids_zero", [*SERVOS, "scan", "--ids", "0"], "--ids"),
    ("servos_ids_text", [*SERVOS, "scan", "--ids", "one"], "--ids"),
    ("servos_hold_long", [*SERVOS, "--yes", "enable", "j3", "--hold", "100"], "--hold"),
    (
        "servos_socketcan_down",
        ["servos", "--interface", "socketcan", "--channel", "nocan9", "scan"],
        "cannot open CAN bus socketcan:nocan9",
    ),  # fmt: skip
    ("servos_config_folder", [*SERVOS, "--config", B + "folder.toml", "scan"], "is a directory"),
    ("servos_config_missing", [*SERVOS, "--config", B + "nope.toml", "scan"], "does not exist"),
    # calibrate
    ("calibrate_no_source", ["calibrate"], "exactly one source"),
    ("calibrate_two_sources", ["calibrate", B + "x.png", "--video", B + "clip.avi"], "exactly one source"),
    ("calibrate_roi", ["calibrate", "--video", B + "clip.avi", "--roi", "1,2,3"], "--roi"),
    (
        "calibrate_out_exists",
        ["calibrate", "--video", B + "clip.avi", "--out", "kept_calibration.toml"],
        "--overwrite",
    ),
    ("calibrate_frames_text", ["calibrate", "--video", B + "clip.avi", "--frames", "many"], "frames"),
]
# every bad joint map, through deploy and through the servos tool
CASES += [(f"deploy_servo_map_{n}", [*DEPLOY, "--servo-config", f"{B}servos_{n}.toml"], f"servos_{n}")
          for n in BAD_SERVO_MAPS]  # fmt: skip
CASES += [(f"servos_config_{n}", [*SERVOS, "--config", f"{B}servos_{n}.toml", "scan"], f"servos_{n}")
          for n in BAD_SERVO_MAPS if n not in ("seven_joints", "renamed_joint")]  # fmt: skip
CASES += [
    ("deploy_servo_map_folder", [*DEPLOY, "--servo-config", B + "folder.toml"], "is a directory"),
    ("deploy_servo_map_missing", [*DEPLOY, "--servo-config", B + "nope.toml"], "does not exist"),
]


def test_the_sweep_is_wide() -> None:
    assert len(CASES) >= 80 and len({name for name, _, _ in CASES}) == len(CASES)


@pytest.mark.parametrize(("name", "argv", "expected"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_exits_2_with_a_message_and_touches_nothing(
    workspace: Path, monkeypatch, capsys, name: str, argv: list[str], expected: str
) -> None:
    monkeypatch.chdir(workspace)
    before = _snapshot(workspace)
    with BusSniffer() as sniffer:
        if argv[0] in ("deploy", "servos") and "--channel" not in argv:
            argv = [*argv[:1], "--channel", sniffer.channel, *argv[1:]]
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # an argument parser's own exit
            code = exc.code
    out, err = capsys.readouterr()
    assert code == 2, f"exit code {code}\n{out[-2000:]}\n{err[-2000:]}"
    assert "Traceback" not in out + err, err[-3000:]
    message = " ".join(err.split())
    assert expected.split("/")[-1] in message or expected in message, message[-1500:]
    assert sniffer.enable_frames == 0 and not any(d == mit.ENABLE_FRAME for _, d in sniffer.frames)
    assert _snapshot(workspace) == before, "a refused run changed or created a file"
    assert not (workspace / "logs").exists()
