"""The scaling registers re-read during a run: the schedule, the comparison, and what a check leaves alone."""

from __future__ import annotations

import numpy as np
import pytest

from snaketrack.hardware import damiao_registers as regs
from snaketrack.hardware.register_watch import SCALING_REGISTERS, ScalingWatch
from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.servo_errors import ConfigError, ConfigMismatch, EmergencyStop
from snaketrack.hardware.sim_servos import SimServos


def test_the_schedule_cycles_the_three_registers_every_n_asks(config: ServoConfig) -> None:
    watch = ScalingWatch(config, every=2)
    assert watch.joint_names == config.joint_names and watch.active
    due = [watch.due() for _ in range(6)]
    assert due == [False, True, False, True, False, True]
    seen = []
    for _ in range(4):
        seen.append(watch.register)
        assert watch.compare({}) is None
    assert seen == [*SCALING_REGISTERS, SCALING_REGISTERS[0]]
    watch.missed_reply()  # a missed batch reads the same register again
    assert watch.register is SCALING_REGISTERS[1] and watch.missed == 1 and watch.checks == 4
    assert not ScalingWatch(config, every=0).active and not ScalingWatch(config, every=0).due()


def test_compare_names_the_joint_and_register(config: ServoConfig) -> None:
    watch = ScalingWatch(config, every=1)
    p_max = config.joints[0].model.p_max
    assert watch.compare({n: np.float32(p_max) for n in config.joint_names}) is None  # float32 in the servo
    problem = watch.compare({"j1": config.joints[0].model.v_max, "j6": 2 * config.joints[5].model.v_max})
    assert isinstance(problem, ConfigMismatch) and problem.joint == "j6" and problem.register == "VMAX"
    assert "register VMAX changed during the run" in str(problem) and "servos write j6 VMAX" in str(problem)


@pytest.mark.parametrize("bad", [-1, 1.5, True, "1"])
def test_register_check_every_must_be_a_whole_number(config: ServoConfig, bad) -> None:
    with pytest.raises(ConfigError, match="register_check_every"):
        config.replace(safety={"register_check_every": bad})


def test_a_changed_pmax_trips_the_guard_within_three_checks(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus:
        guard = SafetyGuard(bus, handle_signals=False, watchdog=False)
        guard.enable()
        for _ in range(3):
            guard.cycle(np.zeros(8))
            assert guard.check_registers()
        sim.set_register(7, regs.Register.PMAX, 25.0)
        with pytest.raises(ConfigMismatch, match="joint j7: register PMAX changed during the run: 25.0"):
            for _ in range(3):
                guard.cycle(np.zeros(8))
                guard.check_registers()
        assert guard.estopped and not any(sim.is_enabled(i) for i in sim.can_ids)
        with pytest.raises(EmergencyStop):
            guard.cycle(np.zeros(8))
        guard.shutdown()


def test_a_register_check_does_not_reset_the_stale_feedback_count(config: ServoConfig) -> None:
    # A servo that answers register reads but drops its state replies is still stale: the register
    # exchange asks for no state, so it neither resets the missed-exchange count nor the reply age.
    with SimServos(config) as sim, ServoBus(config) as bus:
        bus.enable()
        sim.drop_replies(2, count=1)
        fb = bus.cycle(np.zeros(8))
        assert fb.missed[1] == 1
        age = fb.age_s[1]
        bus.read_registers(["j2"], regs.Register.PMAX)
        assert bus.feedback.missed[1] == 1 and bus.feedback.age_s[1] >= age


def test_checks_stop_after_ten_missed_batches_in_a_row(config: ServoConfig, caplog) -> None:
    watch = ScalingWatch(config, every=1)
    for _ in range(9):
        watch.missed_reply()
    assert watch.compare({}) is None and watch.missed_in_a_row == 0  # an answered batch resets the count
    for _ in range(10):
        assert watch.due()
        watch.missed_reply()
    assert watch.gave_up and not watch.active and not watch.due() and watch.missed == 19
    assert "the mid-run PMAX/VMAX/TMAX check is off for this run" in caplog.text
