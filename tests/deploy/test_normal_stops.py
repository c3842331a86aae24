"""Normal stops exit 0 with the reason logged and the torque off on every joint: duration reached, Ctrl-C
(SIGINT) and SIGTERM on a run with --duration inf, and the end of a video file used as the camera.
Signals are sent to this process from inside a lockstep run, so no test depends on the machine's speed; a
signal whose exception a library swallows on its way (PyOpenGL does, mid-call) still stops the run normally."""

from __future__ import annotations

import math
import os
import signal

import cv2
import numpy as np
import pytest
from deploykit import disable_ids, fast_args, swallowed_signal

from snaketrack.deploy import deploy_cli
from snaketrack.deploy.deploy_cli import build_and_run
from snaketrack.deploy.inspect_cli import read_recording


def _check_normal_stop(args, summary, code, reason: str) -> None:
    assert code == 0 and not summary["fault"] and reason in summary["stop_reason"], summary["stop_reason"]
    assert summary["torque_off_tick"] - summary["stop_tick"] <= 2
    assert disable_ids(args.can_log) == set(range(1, 9))
    _, _, faults, stored = read_recording(args.recording)
    assert stored is not None and stored["exit_code"] == 0
    assert any(reason in text and level == "INFO" for _, level, text in faults), faults
    assert any("torque off" in text for _, _, text in faults)


def test_duration_reached(tmp_path):
    args = fast_args(tmp_path, policy="baseline", duration=2.0)
    summary, code = build_and_run(args)
    _check_normal_stop(args, summary, code, "duration reached")
    assert summary["ticks"] == 40


@pytest.mark.parametrize("signum, reason", [(signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM")])
def test_signal_on_an_endless_run(tmp_path, signum, reason):
    def on_tick(loop, k, phase):
        if phase == 1 and k == 30:
            os.kill(os.getpid(), signum)  # the guard's handler raises in this (the main) thread

    args = fast_args(tmp_path, policy="baseline", duration=math.inf)
    before = signal.getsignal(
        signal.SIGINT
    )  # default_int_handler, or SIG_IGN when launched in the background
    summary, code = build_and_run(args, on_tick=on_tick)
    _check_normal_stop(args, summary, code, reason)
    assert 30 - 10 <= summary["ticks"] <= 30 - 10 + 1  # 10 ramp ticks, then the run until tick 30
    assert signal.getsignal(signal.SIGINT) is before  # handlers restored


@pytest.mark.parametrize("signum, reason", [(signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM")])
def test_a_signal_swallowed_in_the_loop_still_stops_it_normally(tmp_path, signum, reason):
    def on_tick(loop, k, phase):
        if phase == 1 and k == 30:
            swallowed_signal(signum)

    args = fast_args(tmp_path, policy="baseline", duration=math.inf)
    summary, code = build_and_run(args, on_tick=on_tick)
    _check_normal_stop(args, summary, code, reason)
    # the tick that lost the exception goes on; the next one meets the guard's latched stop
    assert summary["ticks"] <= 30 - 10 + 1


def test_end_of_video_file(tmp_path, capsys):
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 20, (320, 200))
    for _ in range(30):
        writer.write(np.full((200, 320, 3), 90, np.uint8))
    writer.release()
    args = fast_args(tmp_path, camera=str(video), policy="baseline", duration=10.0, search=False)
    summary, code = build_and_run(args)
    _check_normal_stop(args, summary, code, "end of the video file")
    assert summary["ticks"] == 29  # 30 frames: one read at pre-flight, 29 in the run, then none


def test_cli_exit_code_and_json_summary(tmp_path, capsys):
    code = deploy_cli.main(["--bus", "sim", "--no-realtime", "--camera-size", "320", "200", "--ramp-s", "0.5",
                            "--duration", "1", "--policy", "baseline", "--no-record", "--json", "--quiet"])  # fmt: skip
    out = capsys.readouterr().out
    import json

    summary = json.loads(out)
    assert code == 0 and summary["exit_code"] == 0 and summary["ticks"] == 20
