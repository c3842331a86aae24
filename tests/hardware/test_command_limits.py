"""Limits on every commanded field: the issue's numbers go out at the configured limits, with the clamp
logged and counted."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.command_limits import CommandLimits
from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import ServoConfig, load_servo_config
from snaketrack.hardware.servo_errors import InvalidCommand
from snaketrack.hardware.sim_servos import SimServos

DM8009 = mit.SERVO_MODELS["DM8009"]


def test_shipped_limits() -> None:
    cfg = load_servo_config()
    assert cfg.limit_array("kp_limit").tolist() == [50.0] * 8
    assert cfg.limit_array("kd_limit").tolist() == [2.0] * 8
    assert cfg.limit_array("velocity_limit_rad_s").tolist() == [8.0] * 8
    assert cfg.limit_array("torque_limit_nm").tolist() == [20.0] * 8


def test_limits_clamp_each_field_and_count(caplog) -> None:
    limits = CommandLimits(("a", "b"), [50.0, 10.0], [2.0, 1.0], [8.0, 4.0], [20.0, 5.0])
    with caplog.at_level(logging.DEBUG, logger="snaketrack.hardware.command_limits"):
        out = limits.apply(
            kp=np.array([1e4, 5.0]),
            kd=np.array([-1.0, 0.5]),
            velocity_rad_s=np.array([-1e3, 3.0]),
            torque_nm=np.array([1e3, -6.0]),
        )
        limits.apply(kp=np.array([1e4, 5.0]), kd=None, velocity_rad_s=None, torque_nm=None)
    assert out["kp"].tolist() == [50.0, 5.0]
    assert out["kd"].tolist() == [0.0, 0.5]
    assert out["velocity_rad_s"].tolist() == [-8.0, 3.0]
    assert out["torque_nm"].tolist() == [20.0, -5.0]
    assert dict(limits.counts) == {"kp": 2, "kd": 1, "velocity_rad_s": 1, "torque_nm": 2}
    assert limits.total == 6
    # A warning the first time a joint's field is clamped, debug after that.
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 5 and "joint a: kp 10000 clamped to 50" in warnings[0].getMessage()
    assert [r.levelno for r in caplog.records].count(logging.DEBUG) == 1
    assert [(e.joint, e.field) for e in limits.last_events] == [("a", "kp")]


def test_non_finite_values_are_refused_before_anything_is_counted() -> None:
    limits = CommandLimits(("a", "b"), [50.0, 50.0], [2.0, 2.0], [8.0, 8.0], [20.0, 20.0])
    with pytest.raises(InvalidCommand, match="torque_nm is NaN or inf for b"):
        # kp is beyond its limit on joint a: a refused command must not count that clamp either
        limits.apply(kp=np.array([1e4, 1.0]), torque_nm=np.array([0.0, np.inf]))
    with pytest.raises(InvalidCommand, match=r"kd must have shape \(2,\)"):
        limits.apply(kd=np.array([1.0]))
    assert limits.total == 0 and limits.last_events == ()


def test_the_issue_command_goes_out_at_the_configured_limits(config: ServoConfig, caplog) -> None:
    # Issue 16: guard.cycle(kp=1e4, kd=99, torque_nm=1e3, velocity_rad_s=1e3) went out as kp 500, kd 5.0,
    # 54 N m, 45 rad/s (the DM8009's ranges) with no error.
    n = config.num_joints
    with (
        SimServos(config) as sim,
        ServoBus(config) as bus,
        SafetyGuard(bus, handle_signals=False, watchdog=False) as guard,
        caplog.at_level(logging.WARNING, logger="snaketrack.hardware.command_limits"),
    ):
        guard.enable()
        sim.commands_log.clear()
        guard.cycle(
            np.zeros(n),
            kp=np.full(n, 1e4),
            kd=np.full(n, 99.0),
            torque_nm=np.full(n, 1e3),
            velocity_rad_s=np.full(n, 1e3),
        )
        decoded = [c for _, c in sim.commands_log]
        assert len(decoded) == n
        for c in decoded:
            assert c.kp == pytest.approx(50.0, abs=DM8009.kp.resolution)
            assert c.kd == pytest.approx(2.0, abs=DM8009.kd.resolution)
            assert c.torque == pytest.approx(20.0, abs=DM8009.torque.resolution)
            assert c.velocity == pytest.approx(8.0, abs=DM8009.velocity.resolution)
        assert guard.clamp_counts == {"kp": n, "kd": n, "torque_nm": n, "velocity_rad_s": n}
        assert len(caplog.records) == 4 * n
        assert "joint j1: kp 10000 clamped to 50" in caplog.records[0].getMessage()
        # Within the limits nothing is touched or counted.
        guard.cycle(np.zeros(n), kp=np.full(n, 30.0), torque_nm=np.full(n, -3.0))
        assert sum(guard.clamp_counts.values()) == 4 * n
        assert sim.commands_log[-1][1].kp == pytest.approx(30.0, abs=DM8009.kp.resolution)
        assert sim.commands_log[-1][1].torque == pytest.approx(-3.0, abs=DM8009.torque.resolution)
