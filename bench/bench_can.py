"""Cost of one control tick (8 commands out, 8 replies in) on python-can's virtual bus.

Compares, in the same run and on the same frames:

* ``codec``: encoding 8 commands and decoding 8 replies, no bus (the pure-Python floor of the layer);
* ``bare-1thread``: python-can only, one thread plays host and servos: 8 send, 8 recv, 8 send, 8 recv;
* ``bare-responder``: python-can only, a responder thread answers each frame with a fixed reply, as the
  simulated servos do, so the thread hand-offs are included;
* ``ServoBus.cycle``: the layer against :class:`SimServos` (clamp, encode, send, collect, route by reply id
  and servo id, decode, feedback);
* ``SafetyGuard.cycle``: the same plus the target filter, the command limits and the feedback checks.

Ticks run back to back (no sleep): ticks/s is the rate the layer sustains; p50/p99/max are per tick.
The virtual bus runs in-process and shares the GIL with the servo thread: on a real SocketCAN bus at
1 Mbit/s the 16 frames alone take about 2 ms of wire time.

    python bench/bench_can.py [--ticks 2000]
"""

from __future__ import annotations

import argparse
import threading
import time
from collections.abc import Callable

import can
import numpy as np

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import load_servo_config
from snaketrack.hardware.sim_servos import SimServos

N = 8
DM8009 = mit.SERVO_MODELS["DM8009"]
"""The shipped joint map's servo (hardware/servos.toml)."""
REPLY_IDS = tuple(range(0x11, 0x19))
"""The shipped joint map's reply ids (one MST_ID per servo)."""
COMMAND = mit.encode_command(mit.MitCommand(0.3, 0.0, 20.0, 0.5, 0.0), DM8009)
REPLIES = [
    mit.encode_reply(mit.MitReply(i, 0.3, 0.0, 0.1, status=mit.ServoStatus.ENABLED), DM8009)
    for i in range(1, 9)
]


def _virtual(channel: str) -> can.BusABC:
    return can.Bus(interface="virtual", channel=channel, ignore_config=True, receive_own_messages=False)


def _measure(tick: Callable[[], None], ticks: int, warmup: int = 100) -> np.ndarray:
    for _ in range(warmup):
        tick()
    out = np.empty(ticks)
    for k in range(ticks):
        start = time.perf_counter()
        tick()
        out[k] = time.perf_counter() - start
    return out


def bench_codec(ticks: int) -> np.ndarray:
    cmd = mit.MitCommand(0.3, 0.0, 20.0, 0.5, 0.0)

    def tick() -> None:
        for _ in range(N):
            mit.encode_command(cmd, DM8009)
        for data in REPLIES:
            mit.decode_reply(data, DM8009)

    return _measure(tick, ticks)


def bench_bare_one_thread(ticks: int) -> np.ndarray:
    host, servo = _virtual("bench-bare-1"), _virtual("bench-bare-1")
    commands = [can.Message(arbitration_id=i, data=COMMAND, is_extended_id=False) for i in range(1, 9)]
    replies = [
        can.Message(arbitration_id=r, data=d, is_extended_id=False)
        for r, d in zip(REPLY_IDS, REPLIES, strict=True)
    ]

    def tick() -> None:
        for m in commands:
            host.send(m)
        for _ in range(N):
            servo.recv(0.1)
        for m in replies:
            servo.send(m)
        for _ in range(N):
            host.recv(0.1)

    try:
        return _measure(tick, ticks)
    finally:
        host.shutdown()
        servo.shutdown()


def bench_bare_responder(ticks: int) -> np.ndarray:
    host, servo = _virtual("bench-bare-2"), _virtual("bench-bare-2")
    commands = [can.Message(arbitration_id=i, data=COMMAND, is_extended_id=False) for i in range(1, 9)]
    replies = {
        i: can.Message(arbitration_id=REPLY_IDS[i - 1], data=REPLIES[i - 1], is_extended_id=False)
        for i in range(1, 9)
    }
    stop = threading.Event()

    def respond() -> None:
        while not stop.is_set():
            msg = servo.recv(0.01)
            if msg is not None:
                servo.send(replies[msg.arbitration_id])

    thread = threading.Thread(target=respond, daemon=True)
    thread.start()

    def tick() -> None:
        for m in commands:
            host.send(m)
        got = 0
        while got < N:
            if host.recv(0.1) is None:
                raise RuntimeError("responder lost a frame")
            got += 1

    try:
        return _measure(tick, ticks)
    finally:
        stop.set()
        thread.join(1.0)
        host.shutdown()
        servo.shutdown()


def bench_layer(ticks: int, guarded: bool) -> tuple[np.ndarray, int]:
    # The start-up handshake (enable) runs before the measured ticks; the servo-side and host watchdogs are
    # set wide so that a loaded machine's pauses cannot trip them mid-benchmark.
    config = load_servo_config().replace(
        bus={"channel": f"bench-layer-{guarded}", "reply_timeout_s": 0.05},
        safety={"max_reply_age_s": 1.0, "servo_timeout_s": 1.0, "host_watchdog_s": 5.0},
    )
    targets = np.zeros(N)
    with SimServos(config) as sim, ServoBus(config) as bus:
        if guarded:
            with SafetyGuard(bus, handle_signals=False) as guard:
                guard.enable()
                out = _measure(lambda: guard.cycle(targets), ticks)
        else:
            bus.enable()
            out = _measure(lambda: bus.cycle(targets), ticks)
        sim.check()
        return out, bus.stats.missing_replies


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=2000, help="measured ticks per variant")
    args = parser.parse_args()
    results: dict[str, np.ndarray] = {}
    results["codec"] = bench_codec(args.ticks)
    results["bare-1thread"] = bench_bare_one_thread(args.ticks)
    results["bare-responder"] = bench_bare_responder(args.ticks)
    results["ServoBus.cycle"], missing_bus = bench_layer(args.ticks, guarded=False)
    results["SafetyGuard.cycle"], missing_guard = bench_layer(args.ticks, guarded=True)

    base = np.median(results["bare-responder"])
    print(f"one tick = {N} commands out + {N} replies in, virtual bus, {args.ticks} ticks back to back")
    print(
        f"{'variant':<20}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'ticks/s':>10}{'p50 / bare-responder':>23}"
    )
    for name, t in results.items():
        p50, p99, worst = np.percentile(t, [50, 99, 100]) * 1e3
        print(
            f"{name:<20}{p50:9.3f}{p99:9.3f}{worst:9.3f}{len(t) / t.sum():10.0f}{np.median(t) / base:23.2f}"
        )
    print(f"missing replies: ServoBus {missing_bus}, SafetyGuard {missing_guard}")
    print("goal: an 8-servo exchange (ServoBus.cycle) at p50 around 0.5 ms on the virtual bus")


if __name__ == "__main__":
    main()
