"""Feedback checks with a safe stop and a named reason: position beyond the limits, torque held at its
limit, temperature (warn, then stop), a CubeMars error code."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from snaketrack.hardware.feedback_checks import FeedbackMonitor
from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import Feedback, ServoBus
from snaketrack.hardware.servo_config import SafetyConfig, ServoConfig, parse_servo_config
from snaketrack.hardware.servo_errors import (
    EmergencyStop,
    JointOutOfRange,
    JointOverspeed,
    OverTemperature,
    ServoFault,
    TorqueSaturated,
)
from snaketrack.hardware.sim_servos import PDInertiaDynamics, SimServos

LIMIT = np.pi / 2


def _feedback(t: float, *, q=0.0, dq=0.0, tau=0.0, temp=40.0, fresh=True) -> Feedback:
    a = lambda x: np.full(2, x, dtype=float)  # noqa: E731
    return Feedback(
        joint_names=("a", "b"),
        position_rad=a(q),
        velocity_rad_s=a(dq),
        torque_nm=a(tau),
        status=(),
        age_s=a(0.0),
        fresh=np.full(2, fresh),
        errors=(),
        timestamp_s=t,
        t_mos_c=a(np.nan),
        t_rotor_c=a(temp),
    )


def _monitor(**safety) -> FeedbackMonitor:
    cfg = SafetyConfig(**safety)
    return FeedbackMonitor(cfg, np.full(2, -LIMIT), np.full(2, LIMIT), np.full(2, 20.0))


def test_position_beyond_limits_plus_margin() -> None:
    m = _monitor(position_margin_rad=0.2)
    assert m.check(_feedback(0.0, q=LIMIT + 0.19)) is None
    err = m.check(_feedback(0.0, q=-(LIMIT + 0.21)))
    assert isinstance(err, JointOutOfRange) and err.joint == "a" and "-1.781 rad" in str(err)
    assert m.check(_feedback(0.0, q=5.0, fresh=False)) is None  # only fresh replies are judged


def test_speed_above_the_limit() -> None:
    m = _monitor(max_velocity_rad_s=20.0)
    assert m.check(_feedback(0.0, dq=-20.0)) is None
    err = m.check(_feedback(0.0, dq=-20.5))
    assert isinstance(err, JointOverspeed) and err.joint == "a" and "20.50 rad/s" in str(err)


def test_torque_held_at_its_limit_longer_than_allowed() -> None:
    # Controlled clock: the feedback timestamps. 95% of 20 N m = 19 N m counts as saturated.
    m = _monitor(max_saturation_s=0.5, saturation_fraction=0.95)
    assert m.check(_feedback(10.0, tau=19.5)) is None
    assert m.check(_feedback(10.4, tau=-19.5)) is None
    assert m.check(_feedback(10.45, tau=18.0)) is None  # dropped below: the timer restarts
    assert m.check(_feedback(10.5, tau=19.0)) is None
    assert m.check(_feedback(11.0, tau=19.0)) is None  # exactly 0.5 s: not longer
    err = m.check(_feedback(11.01, tau=19.0))
    assert isinstance(err, TorqueSaturated) and err.joint == "a" and "19.00 N m" in str(err)


def test_temperature_warns_once_then_stops(caplog) -> None:
    m = _monitor(temperature_warn_c=60.0, temperature_stop_c=75.0)
    with caplog.at_level(logging.WARNING, logger="snaketrack.hardware.feedback_checks"):
        assert m.check(_feedback(0.0, temp=59.0)) is None
        assert m.check(_feedback(0.1, temp=61.0)) is None
        assert m.check(_feedback(0.2, temp=70.0)) is None
        assert m.check(_feedback(0.3, temp=54.0)) is None  # cooled 5 degC below: re-armed
        assert m.check(_feedback(0.4, temp=62.0)) is None
    assert m.temperature_warnings == 4  # 2 joints x 2 episodes
    assert "joint a at 61 degC" in caplog.records[0].getMessage()
    err = m.check(_feedback(0.5, temp=75.0))
    assert isinstance(err, OverTemperature) and err.temperature_c == 75.0


def test_guard_stops_on_an_out_of_range_joint(config: ServoConfig) -> None:
    # j2's servo starts 0.4 rad beyond its +pi/2 limit (a slipped zero); the host never commands there.
    start = np.zeros(8)
    start[1] = LIMIT + 0.4
    dyn = PDInertiaDynamics.for_config(config, initial_position_rad=start)
    with SimServos(config, dynamics=dyn) as sim, ServoBus(config) as bus:
        with SafetyGuard(bus, handle_signals=False) as guard:
            guard.enable()
            with pytest.raises(JointOutOfRange, match="j2") as info:
                guard.cycle(np.zeros(8))
            assert info.value.joint == "j2" and guard.estopped
            assert "JointOutOfRange" in guard.estop_reason
            assert not any(sim.is_enabled(i) for i in sim.can_ids)
            with pytest.raises(EmergencyStop):
                guard.cycle(np.zeros(8))


def test_guard_warns_then_stops_on_temperature(config: ServoConfig, caplog) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        sim.set_temperature(5, t_rotor=66.0)
        with caplog.at_level(logging.WARNING, logger="snaketrack.hardware.feedback_checks"):
            fb = guard.cycle(np.zeros(8))
        assert fb.temperature_c[4] == 66.0 and not guard.estopped
        assert any("joint j5 at 66 degC" in r.getMessage() for r in caplog.records)
        sim.set_temperature(5, t_mos=80.0)
        with pytest.raises(OverTemperature, match="j5 at 80 degC") as info:
            guard.cycle(np.zeros(8))
        assert info.value.temperature_c == 80.0 and guard.estopped
        assert not any(sim.is_enabled(i) for i in sim.can_ids)


def test_cubemars_error_code_trips_the_guard(make_config) -> None:
    cfg = make_config(
        parse_servo_config(
            {
                "joints": [
                    {"name": "a", "can_id": 0x21, "model": "AK80-6"},
                    {"name": "b", "can_id": 0x22, "model": "AK80-6"},
                ]
            }
        )
    )
    with SimServos(cfg) as sim, ServoBus(cfg) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        guard.enable()
        guard.cycle(np.zeros(2))
        sim.inject_error_code(0x22, 2)
        with pytest.raises(ServoFault, match="OVER_CURRENT") as info:
            guard.cycle(np.zeros(2))
        assert info.value.joint == "b" and info.value.error_code == 2
        guard.reset_estop()
        with pytest.raises(ServoFault, match="did not enable: error OVER_CURRENT"):
            guard.enable()
        sim.inject_error_code(0x22, 0)
        assert guard.enable().ok
