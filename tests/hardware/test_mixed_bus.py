"""Damiao and CubeMars AK servos on one bus: every reply is credited only to the joint whose reply id and
servo id it carries, including adversarial ids that share the low 4 bits (issue 16: an AK reply was
credited to a Damiao joint whose id shared the low nibble, a joint reporting -2.0 rad from another frame)."""

from __future__ import annotations

import math
from collections import deque

import can
import numpy as np
import pytest

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import parse_servo_config
from snaketrack.hardware.servo_errors import (
    ConfigError,
    MalformedFrame,
    ServoError,
    ServoTimeout,
    UnknownServoId,
)
from snaketrack.hardware.sim_servos import PDInertiaDynamics, SimServos

DM4310 = mit.SERVO_MODELS["DM4310"]
AK80_6 = mit.SERVO_MODELS["AK80-6"]

# Adversarial ids: 0x03, 0x13, 0x23, 0x43 share the low nibble 3; 0x05 and 0x15 share 5.
JOINTS = [
    {"name": "d3", "can_id": 0x03, "model": "DM4310", "reply_id": 0x103},
    {"name": "d13", "can_id": 0x13, "model": "DM4310", "reply_id": 0x113},
    {"name": "d5", "can_id": 0x05, "model": "DM4310", "reply_id": 0x105},
    {"name": "a23", "can_id": 0x23, "model": "AK80-6"},  # replies on 0x23 (0x00 + drive id)
    {"name": "a15", "can_id": 0x15, "model": "AK80-6"},
    {"name": "a43", "can_id": 0x43, "model": "AK80-6"},
]
START = np.array([-0.6, -0.35, -0.1, 0.15, 0.4, 0.65])
"""Each servo's own position (rad): a reply credited to another joint shows up as a wrong number."""


@pytest.fixture
def mixed(make_config):
    return make_config(parse_servo_config({"defaults": {"kd": 0.5}, "joints": JOINTS}))


def _sim(cfg) -> SimServos:
    return SimServos(cfg, dynamics=PDInertiaDynamics.for_config(cfg, initial_position_rad=START))


class InjectingBus:
    """The host's bus, with frames slipped in ahead of the real replies of the next exchange (after its
    first send, so that the drain before the exchange does not eat them)."""

    def __init__(self, inner: can.BusABC) -> None:
        self.inner = inner
        self._armed: list[can.Message] = []
        self._ready: deque[can.Message] = deque()

    def arm(self, frames: list[can.Message]) -> None:
        self._armed = list(frames)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.inner.send(msg, timeout=timeout)
        if self._armed:
            self._ready.extend(self._armed)
            self._armed = []

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self._ready:
            return self._ready.popleft()
        return self.inner.recv(timeout=timeout)

    def shutdown(self) -> None:
        self.inner.shutdown()


def _frame(arbitration_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False)


def test_mixed_bus_credits_each_reply_to_its_own_joint(mixed) -> None:
    assert mixed.reply_ids == (0x103, 0x113, 0x105, 0x23, 0x15, 0x43)
    with _sim(mixed) as sim, ServoBus(mixed) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        sim.set_temperature(0x23, t_rotor=51.0)
        fb = guard.enable()
        assert fb.ok, fb.errors
        res = max(DM4310.position.resolution, AK80_6.position.resolution)
        for _ in range(3):
            fb = guard.cycle(START)
            assert fb.ok, fb.errors
            assert np.allclose(fb.position_rad, START, atol=0.01)
        assert np.allclose(bus.feedback.position_rad, START, atol=0.01 + res)
        # Temperatures and error codes as each layout carries them.
        assert fb.t_mos_c[:3].tolist() == [35.0] * 3 and np.isnan(fb.t_mos_c[3:]).all()
        assert fb.t_rotor_c.tolist() == [40.0, 40.0, 40.0, 51.0, 40.0, 40.0]
        assert fb.error_code == (None, None, None, 0, 0, 0)
        assert (
            fb.status[:3] == (mit.ServoStatus.ENABLED,) * 3
            and fb.status[3:] == (mit.ServoStatus.UNKNOWN,) * 3
        )
        assert bus.stats.malformed == 0 and bus.stats.late_replies == 0


def test_adversarial_frames_are_never_credited(mixed) -> None:
    d3_bytes = mit.encode_reply(mit.MitReply(0x03, -2.0, 0.0, 0.0, status=mit.ServoStatus.ENABLED), DM4310)
    a23_bytes = mit.encode_reply(mit.MitReply(0x23, 2.0, 0.0, 0.0, t_rotor=30.0), AK80_6)
    a13_bytes = mit.encode_reply(mit.MitReply(0x13, 2.0, 0.0, 0.0, t_rotor=30.0), AK80_6)
    d5_bytes = mit.encode_reply(mit.MitReply(0x05, -2.0, 0.0, 0.0, status=mit.ServoStatus.ENABLED), DM4310)
    classic3 = bytes((0x03,)) + d3_bytes[1:6]
    adversaries = [
        _frame(0x000, a23_bytes),  # an AK reply on the old shared host id: nobody replies there
        _frame(0x23, d3_bytes),  # "enabled, id 3" (Damiao) on AK 0x23's id: byte 0x13 is not 0x23
        _frame(0x15, a13_bytes),  # AK id 0x13 on AK 0x15's id: full byte compared, not the nibble
        _frame(0x103, d5_bytes),  # Damiao nibble 5 on Damiao 3's id
        _frame(0x103, classic3),  # a 6-byte classic reply where an 8-byte Damiao one belongs
        _frame(0x113, a23_bytes),  # AK bytes on Damiao 0x13's id: nibble 3 matches, status 2 is no status
    ]
    expected = [
        UnknownServoId,
        UnknownServoId,
        UnknownServoId,
        UnknownServoId,
        MalformedFrame,
        MalformedFrame,
    ]
    inner = can.Bus(
        interface="virtual", channel=mixed.bus.channel, ignore_config=True, receive_own_messages=False
    )
    injecting = InjectingBus(inner)
    with _sim(mixed), ServoBus(mixed, bus=injecting) as bus:
        assert bus.enable().ok
        injecting.arm(adversaries)
        fb = bus.cycle(START)
        injecting.shutdown()
    assert fb.fresh.all()  # the genuine replies still arrived and were credited
    assert np.allclose(fb.position_rad, START, atol=0.01)  # no joint took -2.0 or 2.0 from a stranger
    assert [type(e) for e in fb.errors] == expected, fb.errors
    assert bus.stats.malformed == len(adversaries)


def test_a_servo_replying_on_another_joints_id_is_refused_at_start_up(mixed) -> None:
    # Damiao 0x03 with its MST_ID set to Damiao 0x13's reply id: its register replies name servo 3 on 0x113,
    # which only servo 0x13 replies on. Nothing is enabled.
    with _sim(mixed) as sim, ServoBus(mixed) as bus:
        sim.reply_on(0x03, 0x113)
        with pytest.raises(ServoTimeout, match="from d3 ") as info:
            bus.enable()
        assert info.value.joint == "d3"
        assert "register reply for servo id 3 on 0x113" in str(info.value)
        assert not bus.enabled and not any(sim.is_enabled(i) for i in sim.can_ids)


@pytest.mark.parametrize(
    ("joints", "match"),
    [
        # The layout: Damiao and AK replying on one id, ids sharing the low 4 bits.
        (
            [
                {"name": "d", "can_id": 1, "model": "DM4310"},
                {"name": "a", "can_id": 0x11, "model": "AK80-6", "reply_id": 0},
            ],
            "different layouts",
        ),
        # An AK's default reply id (its own id) equal to a Damiao's reply id.
        (
            [
                {"name": "d", "can_id": 3, "model": "DM4310", "reply_id": 0x13},
                {"name": "a", "can_id": 0x13, "model": "AK80-6"},
            ],
            "command id",
        ),
        # A reply id that is another servo's command id: that servo would take each reply for a command.
        (
            [{"name": "d", "can_id": 1, "reply_id": 2}, {"name": "e", "can_id": 2, "reply_id": 0x12}],
            "command id",
        ),
        ([{"name": "d", "can_id": 1, "reply_id": 0x7FF}, {"name": "e", "can_id": 2}], "register id"),
        # Two Damiao servos on one reply id whose nibbles collide.
        (
            [{"name": "d", "can_id": 3, "reply_id": 0x20}, {"name": "e", "can_id": 0x13, "reply_id": 0x20}],
            "low 4 bits",
        ),
        ([{"name": "a", "can_id": 0x123, "model": "AK80-6"}, {"name": "e", "can_id": 2}], "one byte"),
    ],
)
def test_ambiguous_routing_is_refused(joints, match) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_servo_config({"joints": joints})


def test_reply_id_defaults_per_family() -> None:
    cfg = parse_servo_config(
        {
            "bus": {"host_id": 0x7E},
            "joints": [{"name": "d", "can_id": 1}, {"name": "a", "can_id": 9, "model": "AK80-9"}],
        }
    )
    assert cfg.reply_ids == (0x7E, 9)
    assert math.isclose(cfg.joints[1].model.t_max, 18.0)


def test_clear_faults_never_reaches_a_cubemars_servo(mixed) -> None:
    # An AK reads FF*7 FB as a command with every field at full scale; only Damiao servos get it.
    with _sim(mixed) as sim, ServoBus(mixed) as bus:
        fb = bus.clear_faults()
        assert fb.fresh.tolist() == [True, True, True, False, False, False] and not fb.errors
        assert not sim.commands_log
        with pytest.raises(ServoError, match="power-cycle"):
            bus.clear_faults(joints=["a23"])
