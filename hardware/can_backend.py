"""Open a python-can bus from a :class:`BusConfig`: ``virtual`` (tests, demo) or ``socketcan`` (the robot).

python-can is always opened with ``ignore_config=True``: otherwise ``~/.canrc``, ``can.ini`` and ``CAN_*``
environment variables silently change the interface or channel, and a test meant for the in-process
virtual bus could end up on a real one.
"""

from __future__ import annotations

import queue
import time
from typing import Any

import can
from can.interfaces.virtual import VirtualBus

from snaketrack.hardware.servo_config import BusConfig
from snaketrack.hardware.servo_errors import BusUnavailable

VIRTUAL_RX_QUEUE = 4096
"""Frames a virtual bus holds before a sender's ``send(timeout=...)`` fails; bounds memory on a flood."""


class CopyingVirtualBus(VirtualBus):
    """python-can's virtual bus whose ``send`` copies each frame with the Message constructor (an
    independent frame per receiver, every field as VirtualBus sets it) rather than ``copy.deepcopy``."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            copy = can.Message(
                timestamp=timestamp,
                arbitration_id=msg.arbitration_id,
                is_extended_id=msg.is_extended_id,
                is_remote_frame=msg.is_remote_frame,
                is_error_frame=msg.is_error_frame,
                channel=self.channel_id,
                dlc=msg.dlc,
                data=bytearray(msg.data),  # the constructor keeps a bytearray as given: copy it
                is_fd=msg.is_fd,
                is_rx=bus_queue is not self.queue,
                bitrate_switch=msg.bitrate_switch,
                error_state_indicator=msg.error_state_indicator,
            )
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")


def open_bus(config: BusConfig, **overrides: Any) -> can.BusABC:
    """A python-can bus for ``config``. ``overrides`` go to ``can.Bus`` (e.g. ``receive_own_messages``).

    Raises :class:`BusUnavailable` (a ServoError) with what to check when the interface cannot be opened.
    """
    kwargs: dict[str, Any] = {"receive_own_messages": False}
    if config.interface == "virtual":
        kwargs["rx_queue_size"] = VIRTUAL_RX_QUEUE
    kwargs.update(overrides)
    try:
        if config.interface == "virtual":
            return CopyingVirtualBus(channel=config.channel, **kwargs)
        return can.Bus(interface=config.interface, channel=config.channel, ignore_config=True, **kwargs)
    except (can.CanError, OSError, ImportError, ValueError) as exc:
        hint = ""
        if config.interface == "socketcan":
            hint = (
                f"; is the interface up? `sudo ip link set {config.channel} up type can "
                f"bitrate {config.bitrate}`"
            )
        raise BusUnavailable(f"cannot open CAN bus {config.interface}:{config.channel}: {exc}{hint}") from exc
