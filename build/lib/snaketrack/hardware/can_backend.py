"""Open a python-can bus from a :class:`BusConfig`: ``virtual`` (tests, demo) or ``socketcan`` (the robot).

python-can is always opened with ``ignore_config=True``: otherwise ``~/.canrc``, ``can.ini`` and ``CAN_*``
environment variables silently change the interface or channel, and a test meant for the in-process
virtual bus could end up on a real one.
"""

from __future__ import annotations

from typing import Any

import can

from snaketrack.hardware.servo_config import BusConfig
from snaketrack.hardware.servo_errors import ServoError

VIRTUAL_RX_QUEUE = 4096
"""Frames a virtual bus holds before a sender's ``send(timeout=...)`` fails; bounds memory on a flood."""


def open_bus(config: BusConfig, **overrides: Any) -> can.BusABC:
    """A python-can bus for ``config``. ``overrides`` go to ``can.Bus`` (e.g. ``receive_own_messages``).

    Raises :class:`ServoError` with what to check when the interface cannot be opened.
    """
    kwargs: dict[str, Any] = {"receive_own_messages": False}
    if config.interface == "virtual":
        kwargs["rx_queue_size"] = VIRTUAL_RX_QUEUE
    kwargs.update(overrides)
    try:
        return can.Bus(interface=config.interface, channel=config.channel, ignore_config=True, **kwargs)
    except (can.CanError, OSError, ImportError, ValueError) as exc:
        hint = ""
        if config.interface == "socketcan":
            hint = (
                f"; is the interface up? `sudo ip link set {config.channel} up type can "
                f"bitrate {config.bitrate}`"
            )
        raise ServoError(f"cannot open CAN bus {config.interface}:{config.channel}: {exc}{hint}") from exc
