"""``snaketrack servos`` against the simulated servos on python-can's virtual bus: each subcommand, the
confirmations, and exit code 2 with a message on bad input."""

from __future__ import annotations

import dataclasses

import pytest

from snaketrack.hardware import damiao_registers as regs
from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.servo_config import ServoConfig, load_servo_config
from snaketrack.hardware.servos_cli import build_parser, main, parse_ids
from snaketrack.hardware.sim_servos import SimServos


@pytest.fixture
def sim(config: ServoConfig):
    with SimServos(config) as servos:
        yield servos


def _cli(config: ServoConfig, *argv: str) -> int:
    return main(["--channel", config.bus.channel, "--timeout", "0.9", *argv])


def test_scan_lists_every_servo(config, sim, capsys) -> None:
    assert _cli(config, "scan") == 0
    out = capsys.readouterr().out
    assert "queried 8 ids" in out
    for i in range(1, 9):
        assert f"0x01{i} [8]" in out and f"j{i} (DM8009, id {i})" in out
    assert "status DISABLED" in out and "35/40 degC" in out


def test_scan_shows_strangers_and_the_silent(config, sim, capsys) -> None:
    # One more servo on the bus (id 9, replying on 0x19) that the joint map does not know; j4 silent.
    extra = dataclasses.replace(config.joints[0], name="x", can_id=9, reply_id=0x19)
    other = dataclasses.replace(config, joints=(extra,))
    sim.silence(4)
    with SimServos(other):
        assert _cli(config, "scan", "--ids", "9-10") == 1
    out = capsys.readouterr().out
    assert "0x019 [8]" in out and "which is no joint's reply id" in out
    assert "no answer from j4" in out


def test_read_and_write_registers(config, sim, capsys) -> None:
    assert _cli(config, "read", "j3", "PMAX") == 0
    assert "j3 PMAX = 12.5" in capsys.readouterr().out
    assert _cli(config, "--yes", "write", "3", "TIMEOUT", "4000") == 0
    assert sim.register(3, regs.Register.TIMEOUT) == 4000 and sim.flash_writes == 0
    assert _cli(config, "-y", "write", "j3", "OT_Value", "95.5", "--save") == 0
    out = capsys.readouterr().out
    assert "j3 OT_Value = 95.5 (RAM)" in out and "j3: saved to flash" in out
    assert sim.flash_writes == 1


def test_confirmation_refused_or_missing_does_nothing(config, sim, monkeypatch, capsys) -> None:
    monkeypatch.setattr("builtins.input", lambda prompt: "n")
    assert _cli(config, "write", "j3", "TIMEOUT", "4000") == 1
    assert sim.register(3, regs.Register.TIMEOUT) != 4000
    assert "not confirmed; nothing done" in capsys.readouterr().err

    def no_terminal(prompt):
        raise EOFError

    monkeypatch.setattr("builtins.input", no_terminal)
    assert _cli(config, "zero", "j2") == 1
    assert "pass --yes" in capsys.readouterr().err
    asked = []
    monkeypatch.setattr("builtins.input", lambda prompt: asked.append(prompt) or "y")
    assert _cli(config, "enable", "j2") == 0
    assert "enable j2? (torque on" in asked[0]


def test_zero_enable_disable_clear_faults(config, sim, capsys) -> None:
    assert _cli(config, "-y", "zero", "all") == 0
    assert _cli(config, "-y", "enable", "j5") == 0
    out = capsys.readouterr().out
    assert "j5: answered" in out and "status ENABLED" in out and "disabled j5 again" in out
    assert not any(sim.is_enabled(i) for i in sim.can_ids)
    # The tool uses the packaged joint map: its start-up wrote servos.toml's 0.1 s servo timeout.
    assert sim.register(5, regs.Register.TIMEOUT) == regs.timeout_counts(
        load_servo_config().safety.servo_timeout_s
    )
    sim.inject_fault(6, mit.ServoStatus.OVER_CURRENT)
    sim.inject_fault(6, None)
    assert sim.status(6) is mit.ServoStatus.OVER_CURRENT
    assert _cli(config, "clear-faults", "j6") == 0
    assert sim.status(6) is mit.ServoStatus.DISABLED
    assert _cli(config, "disable", "all") == 0
    assert "j8: answered" in capsys.readouterr().out


def test_servo_errors_exit_1(config, sim, capsys) -> None:
    sim.silence(2)
    assert _cli(config, "read", "j2", "PMAX") == 1
    assert "no reply to the register PMAX request from j2" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["read", "j9", "PMAX"], "no joint 'j9'"),
        (["read", "all", "PMAX"], 'not "all"'),
        (["read", "j1", "PMX"], "unknown Damiao register 'PMX'"),
        (["-y", "write", "j1", "CTRL_MODE", "1.5"], "takes an integer"),
        (["-y", "write", "j1", "PMAX", "abc"], "takes a number"),
        (["scan", "--ids", "0-3"], "CAN ids must be in"),
        (["scan", "--ids", "x"], "use numbers and ranges"),
        (["--timeout", "0", "scan"], "--timeout"),
        (["--config", "/nonexistent.toml", "scan"], "does not exist"),
    ],
)
def test_bad_input_exits_2_with_a_message(config, argv, message, capsys) -> None:
    assert main(["--channel", config.bus.channel, *argv]) == 2
    assert message in capsys.readouterr().err


def test_argparse_errors_exit_2(capsys) -> None:
    assert main(["frobnicate"]) == 2
    assert main([]) == 2
    assert "invalid choice" in capsys.readouterr().err
    parser = build_parser()
    assert parser.prog == "snaketrack servos" and "examples:" in parser.epilog
    assert parse_ids("1-3,0x13") == [1, 2, 3, 0x13]


def test_interface_sim_runs_every_command_end_to_end(capsys) -> None:
    # --interface sim: the simulated servos start inside the command, on a private channel; no bus set-up
    sim = ["--interface", "sim", "--timeout", "0.9"]
    assert main([*sim, "scan"]) == 0
    out = capsys.readouterr().out
    assert "queried 8 ids (1..8)" in out and "no answer" not in out
    assert all(f"j{i} (DM8009, id {i}), -0.000 rad" in out for i in range(1, 9))
    assert main([*sim, "read", "j3", "PMAX"]) == 0
    assert capsys.readouterr().out == "j3 PMAX = 12.5\n"
    assert main([*sim, "--yes", "write", "j3", "TIMEOUT", "2000"]) == 0
    assert capsys.readouterr().out == "j3 TIMEOUT = 2000 (RAM)\n"
    assert main([*sim, "--yes", "zero", "j3"]) == 0
    assert capsys.readouterr().out.startswith("j3: answered, -0.000 rad")
    assert main([*sim, "clear-faults", "all"]) == 0
    assert capsys.readouterr().out.count("answered") == 8
    assert main([*sim, "--yes", "enable", "j2"]) == 0
    assert "j2: answered" in (out := capsys.readouterr().out) and "status ENABLED" in out
    assert "disabled j2 again" in out


def test_an_unopenable_bus_is_bad_input_as_in_deploy(capsys) -> None:
    assert main(["--interface", "socketcan", "--channel", "nocan7", "scan"]) == 2
    err = capsys.readouterr().err
    assert "cannot open CAN bus socketcan:nocan7" in err and "ip link set nocan7 up" in err
