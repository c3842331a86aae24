"""The same checks on a real robot, when an environment variable names its SocketCAN interface.

    SNAKETRACK_SOCKETCAN=can0 pytest tests/hardware/test_real_bus.py

Skipped otherwise (this sandbox has no SocketCAN). With real servos: the joints must be free to move a
little; the test holds them where they are with low gains for half a second, then turns the torque off.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import load_servo_config

CHANNEL = os.environ.get("SNAKETRACK_SOCKETCAN")

pytestmark = pytest.mark.skipif(not CHANNEL, reason="set SNAKETRACK_SOCKETCAN=can0 to run on a real bus")


def test_enable_hold_disable_on_the_real_bus() -> None:
    config = load_servo_config().replace_bus(interface="socketcan", channel=CHANNEL)
    with ServoBus(config) as bus, SafetyGuard(bus) as guard:
        fb = guard.enable()
        hold = fb.position_rad.copy()
        start = time.monotonic()
        while time.monotonic() - start < 0.5:
            fb = guard.cycle(hold, kp=np.full(8, 2.0), kd=np.full(8, 0.1))
            time.sleep(0.01)
        assert fb.ok
        fb = bus.disable()
        assert all(s in (mit.ServoStatus.DISABLED, mit.ServoStatus.UNKNOWN) for s in fb.status)
