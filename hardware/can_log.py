"""The raw CAN traffic log of a :class:`~snaketrack.hardware.servo_bus.ServoBus`, in time order.

Frames are stamped when they are handed to the interface (sent) or when the interface received them (the
bus's own timestamp: the kernel's for SocketCAN, the sender's ``send`` for the virtual bus), collected for
one exchange and written sorted by that stamp, so a candump ``.log`` never goes backwards even though the
replies to the first commands arrive while the last commands are still being sent. A stamp earlier than
the last one written (a clock step) is raised to it. Text logs are flushed to the kernel after every
exchange, so a killed process keeps its log up to the last exchange.
"""

from __future__ import annotations

import io
import logging
import time
from pathlib import Path

import can

log = logging.getLogger(__name__)

SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc")
"""The file types a CAN log may have (python-can's writers): candump ``.log``, Vector ``.asc`` and
``.blf``, ``.csv``, PEAK ``.trc``."""
MAX_DEFERRED_FRAMES = 100_000
"""Most frames a deferred log holds before :meth:`FrameLog.start` (the pre-flight sends a few hundred)."""


class FrameLog:
    """Collects frames with :meth:`add`, writes them in time order with :meth:`flush`. ``path``: the file,
    in the format of its suffix (``.log`` candump, ``.asc``, ``.blf``, ...; see ``can.Logger``); None keeps
    nothing. Logging never raises into control: a write error is logged once and logging stops.

    ``deferred``: open nothing yet; frames are kept in memory (at most :data:`MAX_DEFERRED_FRAMES`) until
    :meth:`start` creates the file and writes them. A log closed before :meth:`start` leaves no file: a run
    refused before it started touches no file."""

    def __init__(self, path: str | Path | None, *, deferred: bool = False) -> None:
        self._path = None if path is None else str(path)
        self._deferred = deferred and path is not None
        self._writer: can.io.generic.MessageWriter | None = None
        if self._path is not None and not self._deferred:
            self._writer = can.Logger(self._path)
        self._pending: list[can.Message] = []
        self._held: list[can.Message] = []
        self._last = -float("inf")

    @property
    def active(self) -> bool:
        return self._writer is not None or self._deferred

    def start(self) -> None:
        """Create the file of a deferred log and write what was held. Does nothing otherwise. Raises what
        opening the file raises (OSError); nothing has been written then."""
        if not self._deferred:
            return
        Path(self._path).parent.mkdir(parents=True, exist_ok=True)
        self._writer = can.Logger(self._path)
        self._deferred = False
        self._pending, held = self._held + self._pending, []
        self._held = held
        self.flush()

    def add(self, msg: can.Message) -> None:
        """Queue ``msg``; a frame without a timestamp is stamped now (s, ``time.time()``)."""
        if self._writer is None and not self._deferred:
            return
        if not msg.timestamp:
            msg.timestamp = time.time()
        self._pending.append(msg)

    def flush(self) -> None:
        """Write the queued frames sorted by timestamp (stable: send order for equal stamps)."""
        if self._deferred:
            self._held.extend(self._pending[: max(0, MAX_DEFERRED_FRAMES - len(self._held))])
            self._pending.clear()
            return
        if self._writer is None or not self._pending:
            self._pending.clear()
            return
        frames = sorted(self._pending, key=lambda m: m.timestamp)
        self._pending.clear()
        try:
            for msg in frames:
                if msg.timestamp < self._last:
                    msg.timestamp = self._last
                self._last = msg.timestamp
                self._writer.on_message_received(msg)
            # Text logs (candump .log, .asc, .csv, .trc) go to the kernel at every exchange: a process that
            # is killed keeps its CAN log up to its last exchange (one write a tick; .blf buffers blocks).
            file = getattr(self._writer, "file", None)
            if isinstance(file, io.TextIOBase):
                file.flush()
        except Exception:  # noqa: BLE001 - logging must never stop control
            log.exception("writing the CAN log failed; logging stops")
            self._writer = None

    def close(self) -> None:
        """Flush and close the file (a deferred log that never started: drop what it held, create nothing).
        Safe to call twice."""
        if self._deferred:
            self._deferred = False
            self._held.clear()
            self._pending.clear()
            return
        self.flush()
        if self._writer is not None:
            writer, self._writer = self._writer, None
            try:
                writer.stop()
            except Exception:  # noqa: BLE001
                log.exception("closing the CAN log failed")
