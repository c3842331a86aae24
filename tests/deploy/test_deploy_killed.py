"""A deploy process stopped by SIGTERM is a normal stop: exit 0, the torque off on every joint within two
ticks of the stop, a complete recording. A SIGKILLed one's recording can still be inspected. Timeouts
here are generous (a loaded machine); how fast the torque goes off in wall time is bench/bench_deploy.py's."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from deploykit import command_frames, disable_ids

from snaketrack.deploy.inspect_cli import read_recording, summarize_recording

ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 180.0
"""Longest wait (s) for the run phase to be under way."""


def _start(tmp_path: Path, name: str) -> tuple[subprocess.Popen, Path, Path]:
    rec, can_log = tmp_path / f"{name}.rrd", tmp_path / f"{name}.log"
    # lockstep (--no-realtime): the signal path is the robot's, while no wall-clock bound of the loop (stale
    # feedback, watchdogs) can stop the run early on a loaded machine
    cmd = [sys.executable, "-m", "snaketrack.cli", "deploy", "--bus", "sim", "--no-realtime", "--policy", "baseline", "--duration", "inf",
           "--camera-size", "320", "200", "--ramp-s", "0.5", "--recording", str(rec), "--can-log", str(can_log)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline and proc.poll() is None:  # wait until the run phase has been logged
        if can_log.exists() and can_log.stat().st_size > 60_000:
            return proc, rec, can_log
        time.sleep(0.2)
    proc.kill()
    raise AssertionError(f"deploy did not start: {proc.communicate()[0][-3000:]}")


def test_sigterm_is_a_normal_stop_with_the_torque_off(tmp_path):
    proc, rec, can_log = _start(tmp_path, "term")
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out[-3000:]
    assert "SIGTERM received" in out and "normal stop" in out
    assert disable_ids(can_log) == set(range(1, 9))
    info, cols, faults, stored = read_recording(rec)
    assert stored is not None and stored["exit_code"] == 0 and not stored["fault"]  # clean file
    assert stored["torque_off_tick"] - stored["stop_tick"] <= 2
    assert any("SIGTERM" in t for _, _, t in faults)
    assert any("torque off" in t for _, _, t in faults)
    assert not (tmp_path / "term.rrd.journal").exists()  # a closed recording holds everything
    verify = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(rec)], capture_output=True, text=True,
                            timeout=300)  # fmt: skip
    assert verify.returncode == 0, verify.stderr[-2000:]  # rerun's own check: the footer is there


def test_killed_recording_is_inspectable(tmp_path):
    proc, rec, can_log = _start(tmp_path, "kill")
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=120)
    info, cols, faults, stored = read_recording(rec)
    s = summarize_recording(info, cols, faults, stored)
    assert stored is None and not s["complete"]
    assert s["what"]["controller"] == "gait_equation" and s["ticks"] >= 10
    # nothing lost but the tick being written: the write-ahead journal holds what rerun had not flushed.
    # The CAN log (flushed every exchange) is the reference: 2 commands to j1 a run tick, 1 a ramp tick.
    can_ticks = (command_frames(can_log) - s["ramp_ticks"]) // 2
    assert 0 <= can_ticks - s["ticks"] <= 1, (can_ticks, s["ticks"])
    assert any("read from kill.rrd.journal" in t for _, _, t in faults)
    assert s["latency_ms_p50"] > 0 and "tracking" in s
    out = subprocess.run([sys.executable, "-m", "snaketrack.cli", "inspect", str(rec)], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)  # fmt: skip
    assert out.returncode == 0 and "incomplete" in out.stdout, out.stderr
