"""Fixtures of the servo-layer tests: every test gets its own virtual CAN channel."""

from __future__ import annotations

import itertools
import os

import pytest
from snaketrack.hardware.servo_config import ServoConfig, load_servo_config

_channels = itertools.count()


@pytest.fixture
def config() -> ServoConfig:
    """The packaged joint map on a private virtual channel. The reply timeout is wider than the robot's
    5 ms because the test machine may be busy with other work; the protocol logic is the same."""
    channel = f"test-{os.getpid()}-{next(_channels)}"
    return load_servo_config().replace_bus(interface="virtual", channel=channel, reply_timeout_s=0.02)
