"""Helpers of the deploy tests: fast lockstep arguments, the CAN log's disable frames, a bus sniffer, a
signal whose exception is swallowed."""

from __future__ import annotations

import signal
import threading
import uuid

import can

from snaketrack.deploy.deploy_cli import DeployArgs
from snaketrack.hardware import mit_protocol as mit

FAST = dict(bus="sim", realtime=False, camera_size=(320, 200), ramp_s=0.5, track="random", track_seed=1)
"""A lockstep run of the simulated robot with a small render: deterministic, no wall-clock dependence."""


def fast_args(tmp_path, **kw) -> DeployArgs:
    return DeployArgs(**{**FAST, "recording": tmp_path / "run.rrd", "can_log": tmp_path / "can.log", **kw})


def ids_sent(can_log, payload: bytes) -> set[int]:
    """CAN ids that got a frame with `payload`, from the candump log."""
    ids = set()
    for line in can_log.read_text().splitlines():
        frame = line.split()[2]  # "(time) channel 001#FFFFFFFFFFFFFFFD [R|T]"
        cid, data = frame.split("#")
        if bytes.fromhex(data) == payload:
            ids.add(int(cid, 16))
    return ids


def command_frames(can_log, can_id: int = 1) -> int:
    """MIT command frames (not enable, disable, zero or clear) sent to `can_id`, from the candump log; a
    last line cut short by a kill is skipped."""
    n = 0
    for line in can_log.read_text(errors="replace").splitlines():
        parts = line.split()
        if len(parts) < 3 or "#" not in parts[2]:
            continue
        cid, data = parts[2].split("#", 1)
        try:
            payload = bytes.fromhex(data)
        except ValueError:
            continue
        if (
            int(cid, 16) == can_id
            and len(payload) == 8
            and mit.classify_frame(payload) is mit.FrameKind.COMMAND
        ):
            n += 1
    return n


def disable_ids(can_log) -> set[int]:
    """CAN ids that got a disable (torque off) frame, from the candump log."""
    return ids_sent(can_log, mit.DISABLE_FRAME)


class BusSniffer:
    """Every frame sent on a virtual CAN channel while in the with-block (python-can's virtual bus delivers
    each frame to every other bus on the channel). ``channel``: a fresh name to pass as --channel."""

    def __init__(self):
        self.channel = f"sniff-{uuid.uuid4().hex[:8]}"
        self.frames: list[tuple[int, bytes]] = []
        self._stop = threading.Event()

    def __enter__(self) -> BusSniffer:
        self._bus = can.Bus(interface="virtual", channel=self.channel)
        self._thread = threading.Thread(target=self._listen, daemon=True)
        self._thread.start()
        return self

    def _listen(self) -> None:
        while not self._stop.is_set():
            msg = self._bus.recv(timeout=0.05)
            if msg is not None:
                self.frames.append((msg.arbitration_id, bytes(msg.data)))

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        self._bus.shutdown()

    @property
    def enable_frames(self) -> int:
        return sum(1 for _, data in self.frames if data == mit.ENABLE_FRAME)


def swallowed_signal(signum: int) -> None:
    """Send ``signum`` to this process and swallow what its handler raises, as PyOpenGL does with one that
    lands inside a ctypes call (it becomes ctypes.ArgumentError, and the call is retried)."""
    try:
        signal.raise_signal(signum)
    except (KeyboardInterrupt, SystemExit):
        pass
