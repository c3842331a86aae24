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


def _wire_positions(path, config: ServoConfig) -> list[np.ndarray]:
    """The joint-space targets of every full tick of command frames in the CAN log at ``path`` (rad)."""
    import can

    by_id = {j.can_id: j for j in config.joints}
    ticks, current = [], {}
    for msg in can.LogReader(path):
        joint = by_id.get(msg.arbitration_id)
        if msg.is_rx or joint is None or mit.classify_frame(bytes(msg.data)) is not mit.FrameKind.COMMAND:
            continue
        cmd = mit.decode_command(bytes(msg.data), joint.model)
        current[joint.name] = joint.sign * (cmd.position - joint.offset_rad)
        if len(current) == config.num_joints:
            ticks.append(np.array([current[n] for n in config.joint_names]))
            current = {}
    return ticks


@pytest.mark.parametrize("field", ["kp", "kd", "velocity_rad_s", "torque_nm"])
def test_a_refused_command_moves_no_state(config: ServoConfig, tmp_path, field: str) -> None:
    # 20 calls refused for a NaN/inf gain or feed-forward, then one accepted tick: the accepted tick moves
    # each joint at most max_step_rad on the wire (it moved one from -0.0002 to 1.0496 rad, 0.05 allowed).
    cfg = config.replace(safety={"max_step_rad": 0.05})
    path = tmp_path / "wire.log"
    with SimServos(cfg), ServoBus(cfg, log_path=path) as bus:
        guard = SafetyGuard(bus, handle_signals=False, watchdog=False)
        start = guard.enable().position_rad.copy()
        before = guard.filter.previous
        bad = np.full(8, 1.0)
        bad[2] = np.nan if field in ("kp", "kd") else np.inf
        over = np.full(8, 1e4)  # beyond every limit: a clamp a refused command must not count
        for _ in range(20):
            with pytest.raises(InvalidCommand, match=f"{field} is NaN or inf for j3; nothing was sent"):
                guard.cycle(np.full(8, 1.05), **{field: bad}, **({"kp": over} if field != "kp" else {}))
        assert np.array_equal(guard.filter.previous, before)
        assert guard.clamp_counts == {} and guard.filter.last_invalid.tolist() == [False] * 8
        guard.cycle(np.full(8, 1.05))
        guard.shutdown()
    wire = _wire_positions(path, cfg)
    step = np.abs(wire[-1] - np.clip(start, cfg.lower_rad, cfg.upper_rad))
    assert len(wire) == 1 and step.max() <= 0.05 + 2 * cfg.joints[0].model.position.resolution


def test_refused_commands_do_not_feed_the_host_watchdog(config: ServoConfig) -> None:
    import time

    cfg = config.replace(safety={"host_watchdog_s": 0.3})
    now = [0.0]  # the guard's clock (s), moved by hand: 20 refused calls over 1 s
    with SimServos(cfg) as sim, ServoBus(cfg) as bus:
        guard = SafetyGuard(bus, handle_signals=False, clock=lambda: now[0])
        guard.enable()
        for _ in range(20):
            now[0] += 0.05
            with pytest.raises((InvalidCommand, EmergencyStop)):
                guard.cycle(np.zeros(8), kd=np.full(8, np.nan))
        give_up = time.monotonic() + 5.0
        while not guard.estopped and time.monotonic() < give_up:
            time.sleep(0.01)
        assert guard.estopped and guard.estop_reason.startswith("host watchdog: no cycle() for")
        # the disable frames are on the bus; the simulated servos' thread acts on them when it runs next
        give_up = time.monotonic() + 5.0
        while any(sim.is_enabled(i) for i in sim.can_ids) and time.monotonic() < give_up:
            time.sleep(0.01)
        assert not any(sim.is_enabled(i) for i in sim.can_ids)
        guard.shutdown()
