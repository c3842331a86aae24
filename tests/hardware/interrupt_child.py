"""Child process of test_interrupt.py: drives simulated servos at 100 Hz until a signal stops it.

Usage: python interrupt_child.py LOG_PATH CHANNEL MODE, MODE "with" (context managers) or "bare" (no
with-block: the torque-off must come from ServoBus's interpreter-exit hook). Prints "ready" once enabled.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import load_servo_config
from snaketrack.hardware.sim_servos import SimServos


def _loop(guard: SafetyGuard) -> None:
    guard.enable()
    print("ready", flush=True)
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < 30.0:  # the parent signals long before; never run forever
        guard.cycle(0.3 * np.sin(0.05 * k + np.arange(8)))
        k += 1
        time.sleep(0.01)


def main(log_path: str, channel: str, mode: str) -> None:
    # Generous timeouts (as in conftest.generous): a loaded machine must not make the child stop by itself.
    config = load_servo_config().replace(
        bus={"channel": channel, "reply_timeout_s": 0.9},
        safety={"max_reply_age_s": 2.5, "host_watchdog_s": 10.0, "servo_timeout_s": 5.0},
    )
    if mode == "with":
        with SimServos(config), ServoBus(config, log_path=log_path) as bus, SafetyGuard(bus) as guard:
            _loop(guard)
    else:
        _servos = SimServos(config)  # its daemon thread keeps answering during interpreter exit
        bus = ServoBus(config, log_path=log_path)
        _loop(SafetyGuard(bus))


if __name__ == "__main__":
    main(*sys.argv[1:4])
