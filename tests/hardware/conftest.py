"""Fixtures of the servo-layer tests: every test gets its own virtual CAN channel.

Timeouts here are generous on purpose: the simulated servos are a thread that a loaded CI machine may
not schedule for a while, and a test that expects an answer must never see it late. Nothing here asserts
on wall-clock time; the rates the layer sustains live in bench/bench_can.py.
"""

from __future__ import annotations

import itertools
import os

import pytest

from snaketrack.hardware.servo_config import ServoConfig, load_servo_config

_channels = itertools.count()

REPLY_TIMEOUT_S = 0.9
"""Reply timeout of every test bus (s): far above any scheduling delay of the simulated servos' thread
(0.16 s was seen on this 2-core machine with a training and a soak run beside the tests; 0.5 s was
exceeded once in a 250-tick run)."""


def fresh_channel() -> str:
    """A virtual channel name no other test uses."""
    return f"test-{os.getpid()}-{next(_channels)}"


def generous(config: ServoConfig) -> ServoConfig:
    """``config`` on a private virtual channel with the generous timeouts of this test suite: replies 0.9 s,
    stale after 2.5 s, host watchdog 10 s, the servos' own watchdog 5 s (above any tick that waits out a
    missing reply)."""
    return config.replace(
        bus={"interface": "virtual", "channel": fresh_channel(), "reply_timeout_s": REPLY_TIMEOUT_S},
        safety={"max_reply_age_s": 2.5, "host_watchdog_s": 10.0, "servo_timeout_s": 5.0},
    )


@pytest.fixture
def config() -> ServoConfig:
    """The packaged joint map (8 Damiao DM8009) with :func:`generous` timeouts on a private channel."""
    return generous(load_servo_config())


@pytest.fixture
def make_config():
    """``make_config(cfg)``: any config with the suite's generous timeouts on a private channel."""
    return generous
