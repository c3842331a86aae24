"""One test per injected fault: a named error is raised or reported, no out-of-range command is sent, and
no call hangs (every call returns within a bound far above its timeout)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.can_backend import open_bus
from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import Feedback, ServoBus
from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.servo_errors import (
    BusSendError,
    EmergencyStop,
    MalformedFrame,
    ServoError,
    ServoFault,
    ServoTimeout,
    StaleFeedback,
    UnknownServoId,
)
from snaketrack.hardware.sim_servos import FlakyBus, ServoCommands, ServoStates, SimServos

HANG_BOUND_S = 30.0
"""No call may take this long: far above the longest wait involved (the start-up handshake before the first
enable: about ten exchanges of at most the 0.9 s reply timeout each). A hang would be unbounded."""


def _timed(fn, *args, **kwargs):
    start = time.monotonic()
    try:
        return fn(*args, **kwargs)
    finally:
        assert time.monotonic() - start < HANG_BOUND_S, f"{fn.__name__} hung"


def _assert_commands_in_range(sim: SimServos, config: ServoConfig) -> None:
    res = mit.SERVO_MODELS["DM4310"].position.resolution
    for can_id, cmd in sim.commands_log:
        joint = next(j for j in config.joints if j.can_id == can_id)
        lo, hi = sorted((joint.to_servo(joint.lower_rad), joint.to_servo(joint.upper_rad)))
        assert lo - res <= cmd.position <= hi + res


def _errors_of(fb: Feedback, kind: type) -> list[ServoError]:
    return [e for e in fb.errors if isinstance(e, kind)]


def _all_limp(sim: SimServos) -> bool:
    return not any(sim.is_enabled(i) for i in sim.can_ids)


def test_dropped_reply_is_reported_and_tolerated(config: ServoConfig) -> None:
    window = config.bus.late_reply_window_s + 0.05  # counted from the end (the deadline) of the exchange
    with SimServos(config) as sim, ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        sim.drop_replies(3, count=1)
        fb = _timed(guard.cycle, np.zeros(8))
        assert fb.missing == ("j3",)
        (err,) = _errors_of(fb, ServoTimeout)
        assert err.joint == "j3"
        time.sleep(window)  # once a late reply can no longer come, the next one is fresh
        assert _timed(guard.cycle, np.zeros(8)).ok
        assert bus.stats.late_replies == 0
        _assert_commands_in_range(sim, config)


def test_a_reply_right_after_a_drop_is_not_trusted(config: ServoConfig) -> None:
    # Back to back, the next exchange starts while the dropped reply could still arrive: j3's next reply
    # might be it, so it is dropped and counted, and the one after is trusted again. (A wide window, so
    # that a pause of this machine between the ticks cannot close it.)
    cfg = config.replace_bus(late_reply_s=0.45)  # tick 2 waits out j3: tick 3 starts after the window
    with SimServos(cfg) as sim, ServoBus(cfg) as bus:
        bus.enable()
        sim.drop_replies(3, count=1)
        assert _timed(bus.cycle, np.zeros(8)).missing == ("j3",)
        fb = _timed(bus.cycle, np.zeros(8))
        assert fb.missing == ("j3",) and bus.stats.late_replies == 1
        assert _timed(bus.cycle, np.zeros(8)).ok


def test_persistent_drops_become_stale_feedback_and_torque_off(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        sim.drop_replies(2, count=1000)
        with pytest.raises(StaleFeedback) as info:
            for _ in range(100):
                _timed(guard.cycle, np.zeros(8))
        assert info.value.joint == "j2"
        assert guard.estopped and _all_limp(sim)
        with pytest.raises(EmergencyStop):
            guard.cycle(np.zeros(8))


def test_delayed_reply_is_not_taken_for_the_next_tick(config: ServoConfig) -> None:
    # Firmware watchdog off: the pause below is longer than it.
    timeout = config.bus.reply_timeout_s
    with SimServos(config, watchdog_timeout_s=None) as sim, ServoBus(config) as bus:
        bus.enable()
        sim.delay_replies(4, delay_s=timeout + 0.3, count=1)  # later than the reply timeout
        fb = _timed(bus.cycle, np.zeros(8))
        assert fb.missing == ("j4",) and _errors_of(fb, ServoTimeout)[0].joint == "j4"
        time.sleep(config.bus.late_reply_window_s + 0.35)  # the late reply is waiting; its window has passed
        fb = _timed(bus.cycle, np.zeros(8))
        assert fb.ok and bus.stats.late_frames == 1 and bus.stats.late_replies == 1
        _assert_commands_in_range(sim, config)


def test_late_reply_arriving_during_the_next_exchange_is_not_fresh(config: ServoConfig) -> None:
    # j4's reply to tick 1 arrives 0.15 s after tick 1's deadline: normally in the middle of tick 2 (which
    # starts at once), after j4's prompt reply to tick 2. Neither is credited to tick 2; tick 3 is fresh.
    # (Should this machine pause 0.15 s between the ticks, the late reply is drained before tick 2's send
    # instead, and tick 2 is fresh: also right. Either way no reply to tick 1 is taken for tick 2's.)
    cfg = config.replace_bus(late_reply_s=0.4)
    timeout = cfg.bus.reply_timeout_s
    with SimServos(cfg, watchdog_timeout_s=None) as sim, ServoBus(cfg) as bus:
        bus.enable()
        sim.delay_replies(4, delay_s=timeout + 0.15, count=1)
        assert _timed(bus.cycle, np.zeros(8)).missing == ("j4",)
        fb = _timed(bus.cycle, np.zeros(8))
        outcome = (bus.stats.late_frames, bus.stats.late_replies, fb.missing)
        assert outcome in {(0, 2, ("j4",)), (1, 1, ())}, outcome
        time.sleep(0.3)  # past the window whichever way it went
        late = bus.stats.late_replies
        fb = _timed(bus.cycle, np.zeros(8))
        assert fb.ok and bus.stats.late_replies == late


@pytest.mark.parametrize(
    ("kind", "error"),
    [
        ("short", MalformedFrame),
        ("long", MalformedFrame),
        ("bad_status", MalformedFrame),
        ("unknown_id", UnknownServoId),
        ("foreign_id", UnknownServoId),
    ],
)
def test_malformed_reply_is_reported(config: ServoConfig, kind: str, error: type) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        before = bus.feedback.position_rad.copy()
        sim.send_malformed(5, kind)
        fb = _timed(guard.cycle, np.zeros(8))
        assert _errors_of(fb, error), fb.errors
        assert fb.missing == ("j5",)  # the spoilt frame is not taken as j5's (or anyone's) state
        assert fb.position_rad[4] == before[4]
        assert bus.stats.malformed == 1
        # A frame on a foreign id cannot be told to be j5's: j5 may still owe a late reply; wait that out.
        time.sleep(config.bus.late_reply_window_s + 0.05)  # from the end (the deadline) of that exchange
        assert _timed(guard.cycle, np.zeros(8)).ok
        _assert_commands_in_range(sim, config)


def test_silent_servo_fails_enable_and_leaves_everything_limp(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus:
        sim.silence(5)
        with pytest.raises(ServoTimeout, match="j5") as info:
            _timed(bus.enable)
        assert info.value.joint == "j5"
        assert not bus.enabled and _all_limp(sim)


def test_servo_going_silent_while_running_trips_the_guard(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        guard.cycle(np.zeros(8))
        sim.silence(8)
        with pytest.raises(StaleFeedback, match="j8"):
            for _ in range(100):
                _timed(guard.cycle, np.full(8, 0.2))
        # Torque off reached every servo still listening; the silent one goes limp by its own watchdog.
        assert not any(sim.is_enabled(i) for i in sim.can_ids if i != 8)
        _assert_commands_in_range(sim, config)


def test_servo_reporting_a_fault_trips_the_guard(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        sim.inject_fault(6, mit.ServoStatus.OVER_CURRENT)
        with pytest.raises(ServoFault) as info:
            _timed(guard.cycle, np.zeros(8))
        assert info.value.joint == "j6" and info.value.status == 0xA
        assert guard.estopped and _all_limp(sim)
        # Enabling again fails while the fault is latched, then works once it is cleared.
        guard.reset_estop()
        with pytest.raises(ServoFault, match="OVER_CURRENT"):
            guard.enable()
        sim.inject_fault(6, None)
        bus.clear_faults()
        assert guard.enable().ok


def test_send_errors_are_raised_as_bus_send_error(config: ServoConfig) -> None:
    flaky = FlakyBus(open_bus(config.bus))
    with SimServos(config) as sim, ServoBus(config, bus=flaky) as bus:
        with SafetyGuard(bus, handle_signals=False) as guard:
            guard.enable()
            flaky.fail_sends(1, can_ids={2})
            fb = _timed(bus.cycle, np.zeros(8))
            assert [e.joint for e in _errors_of(fb, BusSendError)] == ["j2"] and fb.missing == ("j2",)
            flaky.fail_sends(3)
            with pytest.raises(BusSendError):
                _timed(guard.cycle, np.zeros(8))
            assert guard.estopped and _all_limp(sim)  # the disable frames still went out after the failures
    flaky.shutdown()
    assert bus.stats.send_errors == 4


def test_firmware_watchdog_goes_limp_and_latches_comms_lost(config: ServoConfig) -> None:
    # The start-up writes safety.servo_timeout_s into each servo's TIMEOUT register; the simulated firmware
    # runs its watchdog from it.
    cfg = config.replace_safety(servo_timeout_s=1.5)
    with SimServos(cfg) as sim, ServoBus(cfg) as bus:
        bus.enable()
        assert all(sim.register(i, 9) == 30_000 for i in sim.can_ids)  # 1.5 s in 50 us counts
        bus.cycle(np.zeros(8))
        deadline = time.monotonic() + HANG_BOUND_S  # the host stops sending
        while not _all_limp(sim) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert all(sim.status(i) is mit.ServoStatus.COMMS_LOST for i in sim.can_ids) and _all_limp(sim)
        with SafetyGuard(bus, handle_signals=False) as guard:
            guard.filter.reset(np.zeros(8))
            with pytest.raises(ServoFault, match="COMMS_LOST"):
                guard.cycle(np.zeros(8))
        assert bus.enable().ok  # enabling again clears the latch
        assert all(sim.status(i) is mit.ServoStatus.ENABLED for i in sim.can_ids)


def test_host_watchdog_turns_torque_off_when_the_loop_stalls(config: ServoConfig) -> None:
    cfg = config.replace_safety(host_watchdog_s=0.1)
    with SimServos(cfg, watchdog_timeout_s=None) as sim, ServoBus(cfg) as bus:
        with SafetyGuard(bus, handle_signals=False) as guard:
            guard.enable()
            guard.cycle(np.zeros(8))
            deadline = time.monotonic() + HANG_BOUND_S
            while not guard.estopped and time.monotonic() < deadline:
                time.sleep(0.01)
            assert guard.estopped and "host watchdog" in guard.estop_reason

            def limp_and_disabled() -> bool:
                return _all_limp(sim) and all(sim.status(i) is mit.ServoStatus.DISABLED for i in sim.can_ids)

            # the stop is latched first; the disable frames reach the servos' thread a moment later
            while not limp_and_disabled() and time.monotonic() < deadline:
                time.sleep(0.005)
            assert limp_and_disabled()
            with pytest.raises(EmergencyStop):
                guard.cycle(np.zeros(8))


class _BrokenDynamics:
    dt_s = 0.001

    def state(self) -> ServoStates:
        z = np.zeros(8)
        return ServoStates(z, z, z)

    def step(self, commands: ServoCommands) -> ServoStates:
        raise RuntimeError("physics exploded")


def test_dynamics_hook_failure_is_a_dead_servo_not_a_hang(config: ServoConfig) -> None:
    with SimServos(config, dynamics=_BrokenDynamics()) as sim, ServoBus(config) as bus:
        time.sleep(0.02)  # the first wake-up steps the physics and fails
        with pytest.raises(ServoError, match="physics exploded"):
            sim.check()
        with pytest.raises(ServoTimeout):
            _timed(bus.enable)
