"""Fixtures of the servo-layer tests: every test gets its own virtual CAN channel."""

from __future__ import annotations

import itertools
import os

import pytest

from snaketrack.hardware.servo_config import ServoConfig, load_servo_config

_channels = itertools.count()


@pytest.fixture
def config() -> ServoConfig:
    """The packaged joint map on a private virtual channel.

    The reply timeout (40 ms) is wider than the robot's 5 ms: the simulated servos are a thread that a busy
    test machine may not schedule for a while, and a test that expects an answer must not see it late. It
    stays well below the simulated firmware watchdog (100 ms), which a tick that waits out a dropped reply
    must not trip. Stale feedback means 0.3 s without a valid reply. Only the 100 Hz test runs tighter."""
    channel = f"test-{os.getpid()}-{next(_channels)}"
    return load_servo_config().replace(
        bus={"interface": "virtual", "channel": channel, "reply_timeout_s": 0.04},
        safety={"max_reply_age_s": 0.3},
    )
