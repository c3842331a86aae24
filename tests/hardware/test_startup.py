"""The start-up handshake: the Damiao register codec (exact bytes), the servo-side watchdog written, the
settings read back, and a mismatch refused with the register named; CubeMars' status check."""

from __future__ import annotations

import numpy as np
import pytest

from snaketrack.hardware import damiao_registers as regs
from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.safety import SafetyGuard
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import ServoConfig, parse_servo_config
from snaketrack.hardware.servo_errors import ConfigMismatch, MalformedFrame, ServoError
from snaketrack.hardware.sim_servos import PDInertiaDynamics, SimServos

R = regs.Register


def test_register_frames_exact_bytes() -> None:
    assert regs.encode_read(1, R.PMAX).hex(" ") == "01 00 33 15 00 00 00 00"
    assert regs.encode_write(1, R.TIMEOUT, 2000).hex(" ") == "01 00 55 09 d0 07 00 00"  # 0.1 s
    assert regs.encode_write(0x102, R.PMAX, 12.5).hex(" ") == "02 01 55 15 00 00 48 41"  # float32 LE
    assert regs.encode_save(8).hex(" ") == "08 00 aa 00 00 00 00 00"
    reply = regs.decode(bytes.fromhex("03 00 33 0a 01 00 00 00"))
    assert reply == regs.RegisterFrame(3, regs.RegisterOp.READ, 10, 1)
    assert regs.decode(bytes.fromhex("03 00 33 16 00 00 34 42")).value == 45.0  # VMAX
    assert (
        regs.encode_reply(regs.RegisterFrame(8, regs.RegisterOp.SAVE, 1, 0)).hex(" ")
        == "08 00 aa 01 00 00 00 00"
    )
    assert regs.timeout_counts(0.1) == 2000 and regs.timeout_counts(0) == 0
    assert [r for r in range(40) if regs.is_integer_register(r)] == [7, 8, 9, 10, 13, 14, 15, 16, 35, 36]
    assert regs.Register.parse("pmax") is R.PMAX and regs.Register.parse("0x9") is R.TIMEOUT
    with pytest.raises(ValueError, match="unknown Damiao register"):
        regs.Register.parse("PMX")
    with pytest.raises(MalformedFrame):
        regs.decode(bytes.fromhex("03 00 44 0a 01 00 00 00"))
    with pytest.raises(ValueError):
        regs.encode_write(1, R.CTRL_MODE, 1.5)


def test_start_up_writes_the_servo_watchdog_and_reads_back(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus:
        report = bus.start_up()
        assert bus.started_up
        counts = regs.timeout_counts(config.safety.servo_timeout_s)
        assert all(sim.register(i, R.TIMEOUT) == counts for i in sim.can_ids)
        assert sim.flash_writes == 0  # RAM only
        assert report["j3"] == {
            "TIMEOUT": counts, "ESC_ID": 3, "MST_ID": 0x13, "CTRL_MODE": 1, "PMAX": 12.5, "VMAX": 45.0, "TMAX": 54.0,
        }  # fmt: skip
        assert bus.enable().ok  # does not run the handshake twice
        assert bus.stats.exchanges == 1 + 7 + 1


@pytest.mark.parametrize(
    ("register", "value", "match"),
    [
        (R.PMAX, 25.0, "register PMAX is 25.0 in the servo but 12.5"),
        (R.VMAX, 30.0, "register VMAX is 30.0"),
        (R.TMAX, 10.0, "register TMAX is 10.0"),
        (R.CTRL_MODE, 2, "register CTRL_MODE is 2 in the servo but 1"),
        (R.MST_ID, 0x40, "register MST_ID is 64 in the servo but 22"),
        (R.ESC_ID, 9, "register ESC_ID is 9"),
    ],
)
def test_mismatch_is_refused_naming_the_register(config: ServoConfig, register, value, match) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus, SafetyGuard(bus, handle_signals=False) as guard:
        sim.set_register(6, register, value)
        sim.commands_log.clear()
        with pytest.raises(ConfigMismatch, match=match) as info:
            guard.enable()
        assert info.value.joint == "j6" and info.value.register == register.name
        assert "refusing to enable" in str(info.value)
        assert not bus.enabled and not bus.started_up
        assert not any(sim.is_enabled(i) for i in sim.can_ids)
        assert not sim.commands_log  # no command was ever sent


def test_register_read_write_save(config: ServoConfig) -> None:
    with SimServos(config) as sim, ServoBus(config) as bus:
        assert bus.read_registers(["j1", "j2"], R.sw_ver) == {"j1": 5, "j2": 5}
        assert bus.write_registers(["j4"], R.OT_Value, 90.0) == {"j4": 90.0}
        assert sim.register(4, R.OT_Value) == 90.0
        assert bus.save_registers(["j4"]) == {"j4": 1}
        assert sim.flash_writes == 1
        bus.enable()
        with pytest.raises(ServoError, match="disable"):
            bus.write_registers(["j4"], R.OT_Value, 80.0)


def test_register_access_to_a_cubemars_joint_is_refused(make_config) -> None:
    cfg = make_config(parse_servo_config({"joints": [{"name": "a", "can_id": 0x21, "model": "AK80-6"}]}))
    with SimServos(cfg), ServoBus(cfg) as bus:
        with pytest.raises(ServoError, match="R-Link"):
            bus.read_registers(["a"], R.PMAX)


def test_cubemars_start_up_checks_status_and_position(make_config) -> None:
    cfg = make_config(
        parse_servo_config(
            {
                "joints": [
                    {"name": "a", "can_id": 0x21, "model": "AK80-6"},
                    {"name": "d", "can_id": 2, "reply_id": 0x12},
                ]
            }
        )
    )
    with SimServos(cfg) as sim, ServoBus(cfg) as bus:
        report = bus.start_up()
        assert report["a"] == {"position_rad": pytest.approx(0.0, abs=0.001)}
        assert set(report["d"]) == {"TIMEOUT", "ESC_ID", "MST_ID", "CTRL_MODE", "PMAX", "VMAX", "TMAX"}
        sim.inject_error_code(0x21, 5)
        with pytest.raises(ServoError, match="ENCODER"):
            bus.start_up()
    # A servo whose mapping ranges or zero differ reads far outside the joint: refused.
    dyn = PDInertiaDynamics.for_config(cfg, initial_position_rad=np.array([3.0, 0.0]))
    with SimServos(cfg, dynamics=dyn), ServoBus(cfg) as bus:
        with pytest.raises(ConfigMismatch, match="reads 3.000 rad at start-up"):
            bus.enable()


def test_pmax_mismatch_would_mis_scale_every_frame(config: ServoConfig) -> None:
    # Why the read-back matters: a servo encoding with PMAX 25 reports half the angle the host decodes.
    with SimServos(config) as sim, ServoBus(config) as bus:
        sim.set_register(1, R.PMAX, 25.0)
        with pytest.raises(ConfigMismatch):
            bus.enable()
        fb = bus.enable(start_up=False)  # forced past the check, as the old code did silently
        assert fb.ok
        state = sim.states.position_rad[0]
        host = mit.SERVO_MODELS["DM8009"]
        servo = mit.ServoModel("DM8009-25", p_max=25.0, v_max=45.0, t_max=54.0)
        wire = mit.encode_reply(mit.MitReply(1, state, 0.0, 0.0, status=mit.ServoStatus.ENABLED), servo)
        assert mit.decode_reply(wire, host).position == pytest.approx(state / 2, abs=0.001)
