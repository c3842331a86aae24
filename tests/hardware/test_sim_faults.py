"""One test per injected fault: a named error is raised or reported, no out-of-range command is sent, and
no call hangs (every call returns within a bound far above its timeout)."""

from __future__ import annotations

import math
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


class _HostClock:
    """The host's clock (bus and guard) as a stepped clock: it stands still during an exchange and jumps
    when the test says the host stalled. The simulated servos keep the wall clock and answer as usual."""

    def __init__(self) -> None:
        self.t = 1000.0

    def now(self) -> float:
        return self.t

    def stall(self, seconds: float) -> None:
        self.t += seconds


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


def test_silent_servo_is_stale_after_max_missed_replies_exchanges(config: ServoConfig) -> None:
    # The host's clock stands still, so no reply ever gets old: the count of missed exchanges trips.
    clock = _HostClock()
    assert config.safety.max_missed_replies == 2
    with (
        SimServos(config) as sim,
        ServoBus(config, clock=clock.now) as bus,
        SafetyGuard(bus, handle_signals=False, clock=clock.now) as guard,
    ):
        guard.enable()
        assert guard.cycle(np.zeros(8)).missed.tolist() == [0] * 8
        sim.silence(3)
        for missed in (1, 2):  # tolerated: at most max_missed_replies in a row
            fb = _timed(guard.cycle, np.zeros(8))
            assert fb.missing == ("j3",) and fb.missed.tolist() == [0, 0, missed, 0, 0, 0, 0, 0]
        with pytest.raises(
            StaleFeedback, match=r"3 exchanges in a row from j3 \(safety.max_missed_replies = 2\)"
        ):
            _timed(guard.cycle, np.zeros(8))
        assert guard.estopped
        assert not any(sim.is_enabled(i) for i in sim.can_ids if i != 3)


def test_a_reply_after_misses_resets_the_count(config: ServoConfig) -> None:
    clock = _HostClock()
    with (
        SimServos(config) as sim,
        ServoBus(config, clock=clock.now) as bus,
        SafetyGuard(bus, handle_signals=False, clock=clock.now) as guard,
    ):
        guard.enable()
        for _ in range(3):  # two misses, then an answer, three times over: never three in a row
            sim.drop_replies(5, count=2)
            assert _timed(guard.cycle, np.zeros(8)).missed[4] == 1
            assert _timed(guard.cycle, np.zeros(8)).missed[4] == 2
            clock.stall(
                2.0
            )  # past the late-reply window (deadline 0.9 s + 0.45 s): the next reply is trusted
            fb = _timed(guard.cycle, np.zeros(8))
            assert fb.ok and fb.missed[4] == 0
        assert not guard.estopped


def test_a_lockstep_bus_bounds_its_wait_in_wall_clock_seconds(config: ServoConfig) -> None:
    # A lockstep clock stands still during an exchange: real_wait_s bounds the wait instead, and the stepped
    # deadline still decides nothing by itself (a reply that comes within the wait is credited).
    clock = _HostClock()
    with pytest.raises(ServoError, match="real_wait_s"):
        ServoBus(config, clock=clock.now, real_wait_s=0.0)
    with SimServos(config) as sim, ServoBus(config, clock=clock.now, real_wait_s=0.3) as bus:
        bus.enable()
        assert _timed(bus.cycle, np.zeros(8)).ok
        sim.silence(6)
        fb = _timed(bus.cycle, np.zeros(8))
        assert fb.missing == ("j6",) and fb.missed[5] == 1


def test_host_stall_between_ticks_is_not_stale(config: ServoConfig) -> None:
    # The host stalls 3 s between ticks (as this machine's whole process did under load), longer than the
    # suite's 2.5 s reply-age backstop: the servos still answer every exchange, so nothing is stale.
    clock = _HostClock()
    assert config.safety.max_reply_age_s < 3.0
    with (
        SimServos(config) as sim,
        ServoBus(config, clock=clock.now) as bus,
        SafetyGuard(bus, handle_signals=False, clock=clock.now, watchdog=False) as guard,
    ):
        guard.enable()
        for _ in range(5):
            clock.stall(3.0)
            fb = _timed(guard.cycle, np.full(8, 0.1))
            assert fb.ok and fb.missed.max() == 0
        assert not guard.estopped and not _all_limp(sim)


def test_host_stall_with_a_lost_reply_is_one_missed_exchange(config: ServoConfig) -> None:
    # The exchange a stall interrupts may lose a reply. By seconds that reply is 3 s old: a wall-clock bound
    # stops here whenever the stall outlasts it (the deploy loop's old 2.5 control periods, 125 ms, did
    # under load). By exchanges it is one miss. The backstop is off here to show the count alone; at its
    # default (1 s) it would stop this case too.
    cfg = config.replace_safety(max_reply_age_s=math.inf)
    clock = _HostClock()
    with (
        SimServos(cfg) as sim,
        ServoBus(cfg, clock=clock.now) as bus,
        SafetyGuard(bus, handle_signals=False, clock=clock.now, watchdog=False) as guard,
    ):
        guard.enable()
        for _ in range(3):
            clock.stall(3.0)
            sim.drop_replies(3, count=1)
            fb = _timed(guard.cycle, np.zeros(8))
            assert fb.missing == ("j3",) and fb.age_s[2] >= 3.0 and fb.missed[2] == 1
            clock.stall(3.0)
            fb = _timed(guard.cycle, np.zeros(8))
            assert fb.ok and fb.missed.max() == 0
        assert not guard.estopped


class _DescheduledHost:
    """The host's bus, read by a host that is descheduled once the commands are out: once every reply is
    waiting in its queue, the host's clock jumps past the exchange's deadline before it reads them."""

    def __init__(self, inner, clock: _HostClock, replies: int = 8) -> None:
        self.inner, self.clock, self.replies = inner, clock, replies
        self.stall_s = 0.0
        self._sent = False

    def send(self, msg, timeout=None) -> None:
        self.inner.send(msg, timeout)
        self._sent = True

    def recv(self, timeout=None):
        stall, self._sent = self._sent and self.stall_s, False  # the first read after the commands went out
        if stall:
            deadline = time.monotonic() + HANG_BOUND_S / 3
            while self.inner.queue.qsize() < self.replies and time.monotonic() < deadline:
                time.sleep(0.005)
            self.clock.stall(self.stall_s)
        return self.inner.recv(timeout)

    def shutdown(self) -> None:
        self.inner.shutdown()

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def test_replies_waiting_when_a_stalled_host_reads_them_are_not_missed(config: ServoConfig) -> None:
    # The host sends, is descheduled past the deadline, then finds every reply waiting: they answer this
    # exchange's command (no joint owed an earlier reply), so they count, and nothing is stale.
    clock = _HostClock()
    host = _DescheduledHost(open_bus(config.bus), clock)
    with SimServos(config), ServoBus(config, bus=host, clock=clock.now) as bus:
        with SafetyGuard(bus, handle_signals=False, clock=clock.now, watchdog=False) as guard:
            guard.enable()
            host.stall_s = 3.0  # far past the 0.9 s reply timeout
            for _ in range(4):
                fb = _timed(guard.cycle, np.zeros(8))
                assert fb.ok and fb.missed.max() == 0
            assert bus.stats.read_late == 32 and bus.stats.late_replies == 0 and not guard.estopped
    host.shutdown()


def test_a_reply_read_late_from_a_joint_that_owes_one_is_not_trusted(config: ServoConfig) -> None:
    # j3 missed its last reply, which may still come: read after the deadline, a reply of j3 cannot be told
    # from that late one, so it is dropped (the other joints' are credited).
    cfg = config.replace_bus(late_reply_s=0.95)
    clock = _HostClock()
    host = _DescheduledHost(open_bus(cfg.bus), clock)
    with SimServos(cfg) as sim, ServoBus(cfg, bus=host, clock=clock.now) as bus:
        bus.enable()
        sim.drop_replies(3, count=1)
        assert _timed(bus.cycle, np.zeros(8)).missing == ("j3",)
        # Read past the next exchange's 0.9 s deadline, inside j3's window (the first deadline + 0.95 s).
        host.stall_s = 1.2
        fb = _timed(bus.cycle, np.zeros(8))
        assert fb.missing == ("j3",) and fb.missed[2] == 2 and bus.stats.late_replies == 1
        assert bus.stats.read_late == 7
    host.shutdown()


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
