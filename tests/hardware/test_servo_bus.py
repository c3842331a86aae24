"""ServoBus against simulated servos on the virtual bus: enable, cycle, mapping, limits, logging, 100 Hz."""

from __future__ import annotations

import dataclasses
import time

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.servo_errors import BusClosed, InvalidCommand, NotEnabled, ServoError
from snaketrack.hardware.sim_servos import SimServos


def _servo_positions_sent(sim: SimServos, can_id: int) -> list[float]:
    return [c.position for i, c in sim.commands_log if i == can_id]


def test_enable_cycle_disable(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus:
        fb = bus.enable()
        assert fb.ok and bus.enabled
        assert all(s is mit.ServoStatus.ENABLED for s in fb.status)
        assert all(sim.is_enabled(i) for i in sim.can_ids)
        fb = bus.cycle(np.zeros(8))
        assert fb.ok and fb.position_rad.shape == (8,) and fb.velocity_rad_s.shape == (8,)
        assert (fb.age_s < 0.1).all()
        fb = bus.disable()
        assert all(s is mit.ServoStatus.DISABLED for s in fb.status)
        assert not any(sim.is_enabled(i) for i in sim.can_ids)
        with pytest.raises(NotEnabled):
            bus.cycle(np.zeros(8))


def test_servos_track_targets(config: ServoConfig) -> None:
    targets = np.linspace(-0.4, 0.4, 8)
    with SimServos(config), ServoBus(config) as bus:
        bus.enable()
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            fb = bus.cycle(targets)
            if np.allclose(fb.position_rad, targets, atol=0.02):
                break
            time.sleep(0.005)
        assert np.allclose(fb.position_rad, targets, atol=0.02)


def test_sign_and_offset_reach_the_servo(config: ServoConfig) -> None:
    joints = list(config.joints)
    joints[2] = dataclasses.replace(joints[2], sign=-1, offset_rad=0.25)
    cfg = dataclasses.replace(config, joints=tuple(joints))
    with SimServos(cfg) as sim, ServoBus(cfg) as bus:
        bus.enable()
        assert bus.cycle(np.full(8, 0.5)).ok
        res = mit.SERVO_MODELS["DM4310"].position.resolution
        assert _servo_positions_sent(sim, 3)[-1] == pytest.approx(-0.5 + 0.25, abs=res)
        assert _servo_positions_sent(sim, 1)[-1] == pytest.approx(0.5, abs=res)


def test_targets_are_clamped_to_joint_limits(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus:
        bus.enable()
        assert bus.cycle(np.array([10.0, -10.0, 1e300, -1e300, 2.0, -2.0, 0.0, 1.5])).ok
        sent = {i: _servo_positions_sent(sim, i)[-1] for i in sim.can_ids}
        res = mit.SERVO_MODELS["DM4310"].position.resolution
        assert sent[1] == pytest.approx(np.pi / 2, abs=res) and sent[2] == pytest.approx(-np.pi / 2, abs=res)
        assert sent[3] == pytest.approx(np.pi / 2, abs=res) and sent[4] == pytest.approx(-np.pi / 2, abs=res)
        assert all(abs(p) <= np.pi / 2 + res for p in sent.values())


def test_non_finite_or_misshapen_targets_send_nothing(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus:
        bus.enable()
        before = bus.stats.frames_sent
        for bad in ([np.nan] * 8, [0.0] * 7 + [np.inf], [0.0] * 7, [[0.0] * 8], "abc"):
            with pytest.raises(InvalidCommand):
                bus.cycle(bad)
        with pytest.raises(InvalidCommand):
            bus.cycle(np.zeros(8), kp=[np.nan] * 8)
        assert bus.stats.frames_sent == before
        assert not sim.commands_log


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(targets=arrays(np.float64, 8, elements=st.floats(allow_nan=True, allow_infinity=True, width=64)))
def test_no_wild_target_reaches_a_servo_out_of_range(config: ServoConfig, targets: np.ndarray) -> None:
    # Through the safety layer, as the deploy loop drives it: whatever the policy outputs, every command a
    # servo decodes lies within the joint limits and within one rate-limit step of the last one.
    cfg = config.replace_bus(channel=f"{config.bus.channel}-{abs(hash(targets.tobytes()))}")
    with (
        SimServos(cfg) as sim,
        ServoBus(cfg) as bus,
        SafetyGuard(bus, handle_signals=False, watchdog=False) as g,
    ):
        g.enable()
        for _ in range(3):
            g.cycle(targets)
        res = mit.SERVO_MODELS["DM4310"].position.resolution
        for can_id in sim.can_ids:
            sent = np.array(_servo_positions_sent(sim, can_id))
            assert (np.abs(sent) <= np.pi / 2 + res).all()
            assert (np.abs(np.diff(sent)) <= cfg.safety.max_step_rad + 2 * res).all()


def test_shutdown_twice_and_use_after_shutdown(config: ServoConfig) -> None:
    sim = SimServos(config)
    bus = ServoBus(config)
    bus.enable()
    bus.shutdown()
    bus.shutdown()
    assert bus.closed
    assert not any(sim.is_enabled(i) for i in sim.can_ids)  # shutdown turned the torque off
    with pytest.raises(BusClosed):
        bus.enable()
    with pytest.raises(BusClosed):
        bus.cycle(np.zeros(8))
    sim.shutdown()
    sim.shutdown()


def test_set_zero_needs_disabled_servos(config: ServoConfig) -> None:
    with SimServos(config), ServoBus(config) as bus:
        bus.enable()
        for _ in range(50):
            bus.cycle(np.full(8, 0.3))
            time.sleep(0.005)
        with pytest.raises(ServoError, match="disable"):
            bus.set_zero()
        bus.disable()
        fb = bus.set_zero()
        assert np.allclose(fb.position_rad, 0.0, atol=0.01)


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_raw_traffic_log(config: ServoConfig, tmp_path, suffix: str) -> None:
    path = tmp_path / f"traffic{suffix}"
    with SimServos(config), ServoBus(config, log_path=path) as bus:
        bus.enable()
        bus.cycle(np.zeros(8))
    frames = list(can.LogReader(path))
    commands = [m for m in frames if m.arbitration_id in range(1, 9)]
    registers = [m for m in frames if m.arbitration_id == 0x7FF]
    replies = [m for m in frames if m.arbitration_id in range(0x11, 0x19)]
    assert len(commands) + len(registers) + len(replies) == len(frames)
    # Start-up: a disable, a TIMEOUT write and six register reads per servo; then enable, one tick and the
    # disable from shutdown (once: nothing else turns the torque off again).
    assert len(registers) == 7 * 8 and len(commands) == 4 * 8 and len(replies) == 11 * 8
    assert [bytes(m.data) for m in commands[:8]] == [mit.DISABLE_FRAME] * 8
    assert [bytes(m.data) for m in commands[8:16]] == [mit.ENABLE_FRAME] * 8
    assert [m.arbitration_id for m in commands[16:24]] == list(range(1, 9))
    assert [bytes(m.data) for m in commands[-8:]] == [mit.DISABLE_FRAME] * 8
    # In time order, each servo's frames alternate request, reply: no reply is logged before its request.
    stamps = [m.timestamp for m in frames]
    assert stamps == sorted(stamps)
    for servo in range(1, 9):
        own = [
            m
            for m in frames
            if m.arbitration_id in (servo, 0x10 + servo) or (m.arbitration_id == 0x7FF and m.data[0] == servo)
        ]
        kinds = ["reply" if m.arbitration_id == 0x10 + servo else "request" for m in own]
        assert kinds == ["request", "reply"] * 11


@pytest.mark.slow
def test_eight_servos_paced_at_100_hz_lose_no_exchange(config: ServoConfig) -> None:
    # 2.5 s of ticks scheduled at 100 Hz. The reply timeout is generous (0.9 s, conftest) so that the test
    # checks the protocol (every command answered, every reply decoded), not how this machine's scheduler
    # treats the simulated servos' thread under load: an 8 ms timeout failed once while two trainings ran.
    # The rate the layer sustains is measured side by side with bare python-can in bench/bench_can.py.
    cfg = config
    period, ticks = 0.01, 250
    with SimServos(cfg) as sim, ServoBus(cfg) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        incomplete = []
        start = time.monotonic()
        for k in range(ticks):
            t = k * period
            targets = 0.6 * np.sin(2 * np.pi * 0.5 * t - 0.7 * np.arange(8))
            fb = guard.cycle(targets)
            if not fb.ok:
                incomplete.append((k, fb.missing, fb.errors))
            time.sleep(max(0.0, start + (k + 1) * period - time.monotonic()))
        sim.check()
    assert incomplete == []
    assert bus.stats.replies == 8 * (ticks + 2 + 8)  # + enable + disable + start-up (disable, 7 registers)
    assert bus.stats.missing_replies == bus.stats.malformed == 0
    # Every servo received one command per tick.
    assert [len(_servo_positions_sent(sim, i)) for i in sim.can_ids] == [ticks] * 8
