"""The deploy loop on the simulated robot through the virtual CAN bus (lockstep, faster than real time)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from snaketrack.deploy.deploy_cli import DeployArgs, build_and_run
from snaketrack.deploy.inspect_cli import read_recording, summarize_recording
from snaketrack.hardware import mit_protocol as mit

FAST = dict(bus="sim", realtime=False, camera_size=(320, 200), ramp_s=0.5, track="random", track_seed=1)


def _args(tmp_path, **kw):
    return DeployArgs(**{**FAST, "record": tmp_path / "run.rrd", "can_log": tmp_path / "can.log", **kw})


def _disable_ids(can_log) -> set[int]:
    """CAN ids that got a disable (torque off) frame, from the candump log."""
    ids = set()
    for line in can_log.read_text().splitlines():
        frame = line.split()[2]  # "(time) channel 001#FFFFFFFFFFFFFFFD [R|T]"
        cid, data = frame.split("#")
        if bytes.fromhex(data) == mit.DISABLE_FRAME:
            ids.add(int(cid, 16))
    return ids


@pytest.mark.parametrize("policy", ["baseline", "onnx"])
def test_runs_hundreds_of_ticks_and_recording_matches(tmp_path, policy_file, policy):
    args = _args(tmp_path, policy="baseline" if policy == "baseline" else str(policy_file), duration=12.0)
    summary, code = build_and_run(args)
    assert code == 0 and summary["stop_reason"] == "duration reached" and not summary["fault"]
    assert summary["ticks"] == 240 and summary["ramp_ticks"] == 10
    assert summary["torque_off_tick"] - summary["stop_tick"] <= 2
    assert _disable_ids(args.can_log) == set(range(1, 9))
    info, cols, faults, stored = read_recording(args.record)
    s = summarize_recording(info, cols, faults, stored)
    assert stored is not None and s["ticks"] == 240 and s["ramp_ticks"] == 10
    assert s["latency_ms_p50"] == pytest.approx(summary["compute_ms_p50"], rel=1e-6)
    assert s["tracking"]["ate"] == pytest.approx(summary["tracking"]["ate"], rel=1e-6)
    assert cols["/policy/obs"].shape[1] == 49 and cols["/policy/action"].shape[1] == 8
    run = cols["/loop/phase"][:, 0] == 1
    assert np.isfinite(cols["/joints/measured"][run]).all()
    if policy == "baseline":
        # the servos followed the smooth gait: the reply of tick k+1 shows the command of tick k
        err = np.abs(cols["/joints/measured"][run][1:] - cols["/joints/commanded"][run][:-1])
        assert np.median(err) < 0.5
        assert s["tracking"]["distance_min"] > 2.0 and s["tracking"]["ate"] < 0.1


def test_lost_camera_stops_within_two_ticks(tmp_path):
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 20, (320, 200))
    for _ in range(30):
        writer.write(np.full((200, 320, 3), 90, np.uint8))
    writer.release()
    args = _args(tmp_path, camera=str(video), policy="baseline", duration=10.0)
    summary, code = build_and_run(args)
    assert code == 1 and summary["fault"] and "camera" in summary["stop_reason"], {
        k: summary[k] for k in ("ticks", "stop_tick", "ramp_ticks")
    }
    assert summary["ticks"] == 29  # 30 frames: one read at connect, 29 in the run, then none
    assert summary["torque_off_tick"] - summary["stop_tick"] <= 2
    assert _disable_ids(args.can_log) == set(range(1, 9))
    _, _, faults, _ = read_recording(args.record)
    assert any("camera" in t for _, _, t in faults)


def test_silent_servo_stops_within_two_ticks(tmp_path):
    silenced = {}

    def on_tick(loop, k, phase):
        if phase == 1 and k == 40:
            loop.sim.servos.silence(3)
            silenced["tick"] = k

    args = _args(tmp_path, policy="baseline", duration=10.0)
    summary, code = build_and_run(args, on_tick=on_tick)
    assert code == 1 and "StaleFeedback" in summary["stop_reason"] and "j3" in summary["stop_reason"]
    assert summary["stop_tick"] - silenced["tick"] <= 2
    assert _disable_ids(args.can_log) >= set(range(1, 9)) - {3}
    _, _, faults, _ = read_recording(args.record)
    assert any("StaleFeedback" in t for _, _, t in faults)


def test_non_finite_output_stops(tmp_path, monkeypatch):
    from snaketrack.controller import GaitEquationController

    real_act = GaitEquationController.act
    monkeypatch.setattr(
        GaitEquationController, "act", lambda self, s: real_act(self, s) * (np.nan if s.time_s > 1.0 else 1)
    )
    args = _args(tmp_path, policy="baseline", duration=5.0)
    summary, code = build_and_run(args)
    assert code == 1 and "controller" in summary["stop_reason"] and summary["ticks"] == 21
    assert _disable_ids(args.can_log) == set(range(1, 9))
