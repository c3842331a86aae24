"""Writes startup_handshake.log next to this file: the CAN traffic of the start-up handshake, the enable,
one control tick and the torque-off of the shipped joint map (8 x DM8009) against the simulated servos.

    .venv/bin/python tests/hardware/data/make_startup_capture.py

The servo timeout is the shipped 0.1 s (TIMEOUT = 2000 x 50 us); the reply timeout is raised to 50 ms so
that a busy machine still captures every reply (the capture is made once and committed, not in CI).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import load_servo_config
from snaketrack.hardware.sim_servos import SimServos

OUT = Path(__file__).with_name("startup_handshake.log")


def main() -> None:
    config = load_servo_config().replace(
        bus={"channel": "capture-startup", "reply_timeout_s": 0.05}, safety={"max_reply_age_s": 0.5}
    )
    OUT.unlink(missing_ok=True)
    with SimServos(config), ServoBus(config, log_path=OUT) as bus:
        bus.enable()
        fb = bus.cycle(np.zeros(config.num_joints))
        assert fb.ok, fb.errors
        bus.disable()
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
