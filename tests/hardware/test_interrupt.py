"""Torque off when the process is interrupted: a child process drives simulated servos, is sent SIGINT or
SIGTERM, and its CAN log (the virtual bus is in-process only) must end with every servo disabled."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import can
import pytest
from testkit import default_sigint

from snaketrack.hardware import mit_protocol as mit

CHILD = Path(__file__).with_name("interrupt_child.py")


def _run_and_interrupt(tmp_path: Path, signum: int, mode: str) -> tuple[int, list[can.Message]]:
    log_path = tmp_path / "traffic.log"
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAN_")}
    proc = subprocess.Popen(
        [sys.executable, str(CHILD), str(log_path), f"interrupt-{os.getpid()}", mode],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=default_sigint,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 30.0)
        assert ready and proc.stdout.readline().strip() == "ready", proc.stderr.read() if not ready else ""
        ready, _, _ = select.select([proc.stdout], [], [], 0.2)  # let it run some ticks
        proc.send_signal(signum)
        returncode = proc.wait(timeout=15.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5.0)
    return returncode, list(can.LogReader(log_path))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("signum", "mode"), [(signal.SIGINT, "with"), (signal.SIGTERM, "with"), (signal.SIGTERM, "bare")]
)
def test_interrupt_turns_the_torque_off(tmp_path: Path, signum: int, mode: str) -> None:
    returncode, frames = _run_and_interrupt(tmp_path, signum, mode)
    if signum == signal.SIGTERM:
        assert returncode == 128 + signal.SIGTERM
    else:
        assert returncode != 0  # KeyboardInterrupt
    sent = [m for m in frames if m.arbitration_id in range(1, 9)]  # commands (replies: 0x11..0x18)
    commands = [m for m in sent if bytes(m.data) not in (mit.ENABLE_FRAME, mit.DISABLE_FRAME)]
    assert len(commands) >= 8 * 5, "the child should have run some control ticks before the signal"
    # The last frame each servo got is a disable, and every servo confirmed it is disabled.
    last_to = {m.arbitration_id: bytes(m.data) for m in sent}
    assert last_to == {i: mit.DISABLE_FRAME for i in range(1, 9)}
    first_disable = next(k for k, m in enumerate(frames) if bytes(m.data) == mit.DISABLE_FRAME)
    replies_after = [m for m in frames[first_disable:] if m.arbitration_id in range(0x11, 0x19)]
    disabled = {m.data[0] & 0xF for m in replies_after if m.data[0] >> 4 == mit.ServoStatus.DISABLED}
    assert disabled == set(range(1, 9))
    # Torque-off went out once: one disable per servo after the last command, not one per exit path.
    last_command = max(k for k, m in enumerate(frames) if m in commands)
    disables = [m for m in frames[last_command:] if bytes(m.data) == mit.DISABLE_FRAME]
    assert sorted(m.arbitration_id for m in disables) == list(range(1, 9))
    # The candump log runs forward in time.
    stamps = [m.timestamp for m in frames]
    assert stamps == sorted(stamps)
