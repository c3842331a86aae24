"""The safety layer: target filter (pure), emergency stop, torque off on exceptions; the dynamics hook."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.safety import SafetyGuard, TargetFilter
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.servo_errors import EmergencyStop, InvalidCommand, ServoError
from snaketrack.hardware.sim_servos import PDInertiaDynamics, ServoCommands, ServoStates, SimServos

LIMIT = np.pi / 2


def _filter(max_step: float = 0.1, max_invalid: int = 2) -> TargetFilter:
    f = TargetFilter(np.full(3, -LIMIT), np.full(3, LIMIT), max_step, max_invalid)
    f.reset(np.zeros(3))
    return f


def test_filter_rate_limits_and_clamps() -> None:
    f = _filter()
    assert np.allclose(f.apply([1.0, -1.0, 0.05]), [0.1, -0.1, 0.05])
    assert np.allclose(f.apply([1.0, -1.0, 0.05]), [0.2, -0.1 - 0.1, 0.05])
    for _ in range(30):
        out = f.apply([10.0, -10.0, 0.0])
    assert np.allclose(out, [LIMIT, -LIMIT, 0.0])


def test_filter_holds_nan_then_trips() -> None:
    f = _filter(max_invalid=2)
    f.apply([0.05, 0.05, 0.05])
    out = f.apply([np.nan, 0.1, np.inf])
    assert np.allclose(out, [0.05, 0.1, 0.05]) and f.last_invalid.tolist() == [True, False, True]
    f.apply([np.nan, 0.1, 0.0])  # j3 recovers: its count restarts
    with pytest.raises(InvalidCommand, match="j1"):
        f.apply([np.nan, 0.1, np.nan])


def test_filter_needs_reset_and_right_shape() -> None:
    f = TargetFilter(np.full(3, -1.0), np.full(3, 1.0), 0.1, 1)
    with pytest.raises(ServoError, match="reset"):
        f.apply([0.0, 0.0, 0.0])
    f.reset([5.0, 0.0, 0.0])
    assert f.previous.tolist() == [1.0, 0.0, 0.0]  # starts inside the limits
    with pytest.raises(InvalidCommand):
        f.apply([0.0, 0.0])


@given(
    start=arrays(np.float64, 3, elements=st.floats(-3, 3)),
    ticks=st.lists(
        arrays(np.float64, 3, elements=st.floats(allow_nan=True, allow_infinity=True)), max_size=20
    ),
)
def test_filter_output_is_always_in_range_and_rate_limited(start, ticks) -> None:
    f = TargetFilter(np.full(3, -LIMIT), np.full(3, LIMIT), 0.05, max_invalid_ticks=100)
    f.reset(start)
    previous = f.previous
    for t in ticks:
        out = f.apply(t)
        assert np.isfinite(out).all()
        assert (np.abs(out) <= LIMIT).all()
        assert (np.abs(out - previous) <= 0.05 + 1e-12).all()
        previous = out


def test_estop_latches_until_reset(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        guard.cycle(np.zeros(8))
        guard.estop("operator pressed stop")
        guard.estop("again")  # idempotent: keeps the first reason
        assert guard.estop_reason == "operator pressed stop"
        assert not any(sim.is_enabled(i) for i in sim.can_ids)
        with pytest.raises(EmergencyStop, match="operator pressed stop"):
            guard.cycle(np.zeros(8))
        with pytest.raises(EmergencyStop):
            guard.enable()
        guard.reset_estop()
        assert guard.enable().ok


def test_persistent_nan_targets_turn_the_torque_off(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        with pytest.raises(InvalidCommand):
            for _ in range(config.safety.max_invalid_ticks + 2):
                guard.cycle(np.full(8, np.nan))
        assert guard.estopped and not any(sim.is_enabled(i) for i in sim.can_ids)


def test_exception_in_the_loop_turns_the_torque_off(config: ServoConfig) -> None:
    sim = SimServos(config)
    with pytest.raises(ZeroDivisionError):
        with ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
            guard.enable()
            guard.cycle(np.zeros(8))
            assert all(sim.is_enabled(i) for i in sim.can_ids)
            _ = 1 / 0
    assert not any(sim.is_enabled(i) for i in sim.can_ids)
    assert all(sim.status(i) is mit.ServoStatus.DISABLED for i in sim.can_ids)
    sim.shutdown()


def test_signal_handlers_are_restored(config: ServoConfig) -> None:
    import signal

    before = signal.getsignal(signal.SIGTERM)
    with SimServos(config), ServoBus(config) as bus, SafetyGuard(bus) as guard:
        assert signal.getsignal(signal.SIGTERM) == guard._on_signal
    assert signal.getsignal(signal.SIGTERM) == before


class _RecordingDynamics(PDInertiaDynamics):
    """The default physics, recording what the hook is handed."""

    def __init__(self) -> None:
        super().__init__(8, dt_s=0.002)
        self.seen: list[ServoCommands] = []

    def step(self, commands: ServoCommands) -> ServoStates:
        self.seen.append(commands)
        return super().step(commands)


def test_dynamics_hook_gets_servo_space_mit_commands(config: ServoConfig) -> None:
    import dataclasses
    import time

    joints = list(config.joints)
    joints[0] = dataclasses.replace(joints[0], sign=-1)
    cfg = dataclasses.replace(config, joints=tuple(joints))
    dyn = _RecordingDynamics()
    with SimServos(cfg, dynamics=dyn), ServoBus(cfg) as bus:
        bus.enable()
        for _ in range(40):
            fb = bus.cycle(np.full(8, 0.2))
            time.sleep(0.005)
    active = [c for c in dyn.seen if c.kp.all()]
    last = active[-1]
    assert last.position_rad.shape == (8,) and last.t_max_nm.tolist() == [54.0] * 8
    res = mit.SERVO_MODELS["DM4310"].position.resolution
    assert last.position_rad[0] == pytest.approx(-0.2, abs=res)  # sign applied: servo space
    assert last.position_rad[1] == pytest.approx(0.2, abs=res)
    assert last.kp[1] == pytest.approx(20.0, abs=mit.SERVO_MODELS["DM4310"].kp.resolution)
    assert fb.position_rad[0] > 0.05 and fb.position_rad[1] > 0.05  # joint space again in the feedback
    # Once disabled (by shutdown) the hook sees limp servos: no gains, no torque.
    final = dyn.seen[-1]
    assert not final.kp.any() and not final.kd.any() and not final.torque_nm.any()


def test_torque_off_goes_out_once(config: ServoConfig, tmp_path) -> None:
    # The deploy loop's end: guard.torque_off(), then the guard's and the bus's shutdown. Issue 16: the
    # disable frames went out twice at the end of every run.
    import can

    path = tmp_path / "end.log"
    with SimServos(config) as sim, ServoBus(config, log_path=path) as bus:
        guard = SafetyGuard(bus, handle_signals=False)
        guard.enable()
        guard.cycle(np.zeros(8))
        fb = guard.torque_off()
        assert fb is not None and fb.ok and bus.torque_off_confirmed
        sent = bus.stats.frames_sent
        assert guard.torque_off() is fb  # confirmed already: the same feedback, nothing sent
        assert bus.stats.frames_sent == sent
        guard.shutdown()
        guard.shutdown()
        assert not any(sim.is_enabled(i) for i in sim.can_ids)
    disables = [m for m in can.LogReader(path) if bytes(m.data) == mit.DISABLE_FRAME]
    assert len(disables) == 8 + 8  # the start-up's first status query, and the one torque-off


def test_an_unconfirmed_torque_off_is_sent_again_on_exit(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus:
        guard = SafetyGuard(bus, handle_signals=False)
        guard.enable()
        sim.drop_replies(4, count=1)
        fb = guard.torque_off()
        assert fb.missing == ("j4",) and not bus.torque_off_confirmed
        sent = bus.stats.frames_sent
        guard.shutdown()  # tries again: j4 never confirmed
        assert bus.stats.frames_sent == sent + 8
        assert not any(sim.is_enabled(i) for i in sim.can_ids)
