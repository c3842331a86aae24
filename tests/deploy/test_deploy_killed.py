"""A deploy process stopped by SIGTERM turns the torque off within two ticks; a SIGKILLed one's recording
can still be inspected."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from snaketrack.deploy.inspect_cli import read_recording, summarize_recording
from snaketrack.hardware import mit_protocol as mit

ROOT = Path(__file__).resolve().parents[2]


def _start(tmp_path: Path, name: str) -> tuple[subprocess.Popen, Path, Path]:
    rec, can_log = tmp_path / f"{name}.rrd", tmp_path / f"{name}.log"
    cmd = [sys.executable, "-m", "snaketrack.cli", "deploy", "--bus", "sim", "--policy", "baseline", "--duration", "60",
           "--camera-size", "320", "200", "--ramp-s", "0.5", "--record", str(rec), "--can-log", str(can_log)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # wait until the run phase has been logged for a while
        if can_log.exists() and can_log.stat().st_size > 60_000:
            return proc, rec, can_log
        time.sleep(0.2)
    proc.kill()
    raise AssertionError(f"deploy did not start: {proc.communicate()[0][-2000:]}")


def test_sigterm_turns_torque_off_within_two_ticks(tmp_path):
    proc, rec, can_log = _start(tmp_path, "term")
    sent = time.time()
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM, out
    disables = {}
    for line in can_log.read_text().splitlines():
        stamp, _, frame = line.split()[:3]
        cid, data = frame.split("#")
        if bytes.fromhex(data) == mit.DISABLE_FRAME:
            disables.setdefault(int(cid, 16), float(stamp.strip("()")))
    assert set(disables) == set(range(1, 9))
    assert max(disables.values()) - sent < 0.1  # two ticks at 20 Hz
    info, cols, faults, stored = read_recording(rec)
    assert stored is not None  # clean file: the handler exits normally
    assert any("SIGTERM" in t for _, _, t in faults)
    assert any("torque off" in t for _, _, t in faults)


def test_killed_recording_is_inspectable(tmp_path):
    proc, rec, _ = _start(tmp_path, "kill")
    time.sleep(0.5)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    info, cols, faults, stored = read_recording(rec)
    s = summarize_recording(info, cols, faults, stored)
    assert stored is None and not s["complete"]
    assert s["what"]["controller"] == "gait_equation" and s["ticks"] > 20
    assert s["latency_ms_p50"] > 0 and "tracking" in s
    out = subprocess.run([sys.executable, "-m", "snaketrack.cli", "inspect", str(rec)], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert out.returncode == 0 and "incomplete" in out.stdout, out.stderr
