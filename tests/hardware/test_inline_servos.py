"""The simulated servos without a thread (lockstep runs) and the copying virtual bus under them."""

from __future__ import annotations

import threading

import can
import numpy as np
import pytest

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.can_backend import VIRTUAL_RX_QUEUE, CopyingVirtualBus, open_bus
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.sim_servos import PDInertiaDynamics, SimServos
from tests.hardware.conftest import fresh_channel


class SteppedClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _plain_virtual(channel: str) -> can.BusABC:
    return can.Bus(interface="virtual", channel=channel, ignore_config=True, receive_own_messages=False)


def test_copying_bus_delivers_what_virtual_bus_delivers() -> None:
    channel = fresh_channel()
    sender, reference = CopyingVirtualBus(channel=channel), _plain_virtual(channel)
    receiver = _plain_virtual(channel)
    try:
        for msg in (
            can.Message(arbitration_id=0x11, is_extended_id=False, data=bytes(range(8))),
            can.Message(arbitration_id=0x1ABCDE, is_extended_id=True, data=b"\x01\x02\x03"),
            can.Message(arbitration_id=0x7, is_extended_id=False, is_remote_frame=True, dlc=4),
            can.Message(arbitration_id=0x8, is_extended_id=False, is_error_frame=True),
            can.Message(
                arbitration_id=0x9,
                is_fd=True,
                bitrate_switch=True,
                error_state_indicator=True,
                data=bytes(range(12)),
            ),  # fmt: skip
        ):
            sender.send(msg)
            ours = receiver.recv(1.0)
            reference.recv(1.0)  # the sender's frame also reached this bus: drop it
            reference.send(msg)  # python-can's own virtual bus, deepcopy and all
            theirs = receiver.recv(1.0)
            fields = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "dlc", "data",
                      "is_fd", "is_rx", "bitrate_switch", "error_state_indicator", "channel")  # fmt: skip
            assert {f: getattr(ours, f) for f in fields} == {f: getattr(theirs, f) for f in fields}
            assert ours.data is not msg.data  # an independent copy: the sender may reuse its frame
            if len(msg.data):
                msg.data[0] ^= 0xFF
                assert ours.data[0] != msg.data[0]
        while sender.recv(0.0) is not None:  # the reference bus's frames
            pass
        sender.send(can.Message(arbitration_id=1, is_extended_id=False, data=b"\x00"))
        assert sender.recv(0.0) is None  # its own frames are not echoed back (receive_own_messages False)
    finally:
        for bus in (sender, reference, receiver):
            bus.shutdown()


def test_copying_bus_full_receiver_is_a_send_error() -> None:
    channel = fresh_channel()
    sender, receiver = CopyingVirtualBus(channel=channel), CopyingVirtualBus(channel=channel, rx_queue_size=2)
    try:
        msg = can.Message(arbitration_id=1, is_extended_id=False, data=b"\x00")
        sender.send(msg)
        sender.send(msg)
        with pytest.raises(can.CanOperationError, match="one or more recipients"):
            sender.send(msg, timeout=0.01)
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_open_bus_virtual_is_the_copying_bus(config: ServoConfig) -> None:
    bus = open_bus(config.bus)
    try:
        assert isinstance(bus, CopyingVirtualBus) and bus.queue.maxsize == VIRTUAL_RX_QUEUE
    finally:
        bus.shutdown()


def test_unthreaded_servos_answer_inside_send(config: ServoConfig) -> None:
    clock = SteppedClock()
    with SimServos(config, clock=clock, threaded=False) as sim, ServoBus(config, clock=clock) as bus:
        assert not any(t.name == "sim-servos" for t in threading.enumerate())
        host = bus._bus
        frame = can.Message(
            arbitration_id=config.joints[0].can_id, is_extended_id=False, data=mit.ENABLE_FRAME
        )
        host.send(frame)
        reply = host.recv(0.0)  # already there when send returned: no thread, no wait
        assert reply is not None and reply.arbitration_id == config.reply_id_of(config.joints[0])
        assert sim.is_enabled(config.joints[0].can_id)
        fb = bus.enable()
        assert not fb.missing and sim.frames_received > 1


def test_unthreaded_poll_steps_physics_to_the_clock(config: ServoConfig) -> None:
    clock = SteppedClock()
    dyn = PDInertiaDynamics.for_config(config)
    with SimServos(config, dynamics=dyn, clock=clock, threaded=False, watchdog_timeout_s=None) as sim:
        with ServoBus(config, clock=clock) as bus:
            bus.enable()
            bus.cycle(np.full(8, 0.3))
            before = sim.states.position_rad.copy()
            sim.poll()  # the clock has not moved: nothing to step
            np.testing.assert_array_equal(sim.states.position_rad, before)
            for _ in range(40):
                clock.t += 0.05
                sim.poll()
                fb = bus.cycle(np.full(8, 0.3))
            assert fb.position_rad == pytest.approx(np.full(8, 0.3), abs=0.02)


def test_unthreaded_watchdog_and_delayed_replies_run_at_poll(config: ServoConfig) -> None:
    clock = SteppedClock()
    can_id = config.joints[2].can_id
    with SimServos(config, clock=clock, threaded=False, watchdog_timeout_s=0.15) as sim:
        with ServoBus(config, clock=clock) as bus:
            bus.enable()
            bus.cycle(np.zeros(8))
            sim.delay_replies(can_id, 0.1)
            host = bus._bus
            host.send(can.Message(arbitration_id=can_id, is_extended_id=False, data=mit.encode_command(mit.MitCommand(), mit.SERVO_MODELS["DM8009"])))  # fmt: skip
            assert host.recv(0.0) is None  # held back
            clock.t += 0.05
            sim.poll()
            assert host.recv(0.0) is None  # not due yet
            clock.t += 0.06
            sim.poll()
            assert host.recv(0.0) is not None  # due: sent at this poll
            assert sim.is_enabled(can_id)
            clock.t += (
                10.0  # past the firmware watchdog (the start-up wrote the config's 5 s) with no command
            )
            sim.poll()
            assert not sim.is_enabled(can_id)
            assert sim.status(can_id) is mit.ServoStatus.COMMS_LOST


def test_unthreaded_servo_error_is_surfaced_by_check(config: ServoConfig) -> None:
    class Broken(PDInertiaDynamics):
        def step(self, commands):
            raise RuntimeError("physics exploded")

    clock = SteppedClock()
    with SimServos(config, dynamics=Broken.for_config(config), clock=clock, threaded=False) as sim:
        clock.t += 0.01
        sim.poll()  # the error is kept, as the thread keeps it, not raised into the caller
        with pytest.raises(Exception, match="physics exploded"):
            sim.check()


def test_unthreaded_needs_a_virtual_bus(config: ServoConfig) -> None:
    class NotVirtual(can.BusABC):
        def __init__(self) -> None:
            super().__init__(channel="not-virtual")

        def send(self, msg, timeout=None):
            pass

        def _recv_internal(self, timeout):
            return None, False

    with pytest.raises(ValueError, match="virtual bus"):
        SimServos(config, bus=NotVirtual(), threaded=False)


def test_unthreaded_shutdown_leaves_the_channel(config: ServoConfig) -> None:
    sim = SimServos(config, threaded=False)
    channel = can.interfaces.virtual.channels[config.bus.channel]
    assert len(channel) == 1
    sim.shutdown()
    assert len(channel) == 0


def test_poll_is_for_unthreaded_servos(config: ServoConfig) -> None:
    with SimServos(config) as sim, pytest.raises(RuntimeError, match="threaded=False"):
        sim.poll()


def test_unthreaded_servos_let_the_loops_interrupts_through(config: ServoConfig) -> None:
    # A SIGTERM handler raises SystemExit wherever the main thread is, inside the servos' answer included:
    # it must reach the loop (a normal stop), and the servos must still answer the torque-off after it.
    class Interrupting(PDInertiaDynamics):
        armed = False

        def step(self, commands):
            if self.armed:
                self.armed = False
                raise SystemExit(143)
            return super().step(commands)

    clock = SteppedClock()
    dyn = Interrupting.for_config(config)
    with (
        SimServos(config, dynamics=dyn, clock=clock, threaded=False) as sim,
        ServoBus(config, clock=clock) as bus,
    ):
        bus.enable()
        clock.t += 0.01
        dyn.armed = True
        with pytest.raises(SystemExit):
            sim.poll()
        sim.check()  # not dead
        fb = bus.disable()
        assert not fb.missing
