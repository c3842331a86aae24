"""``snaketrack servos``: the bench tool for the robot's CAN servos (scan, registers, zero, faults, enable).

Everything goes through :class:`~snaketrack.hardware.servo_bus.ServoBus` with the joint map
(``servos.toml``, or ``--config``), so routing and decoding are the deploy loop's. ``--interface sim``
starts the simulated servos of :mod:`~snaketrack.hardware.sim_servos` in this process, on a private
virtual channel, so that every command can be tried without a robot. Anything that moves a
joint or writes flash asks for confirmation first (``--yes`` answers for you; without a terminal and
without ``--yes`` it refuses). Exit codes: 0 done, 1 a servo error or a refused confirmation, 2 bad input (a CAN interface that cannot
be opened included: nothing was sent).

Register access is Damiao only: CubeMars AK servos in MIT mode have no register protocol over CAN (their
CAN timeout, ranges and id are set with CubeMars' R-Link tool).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import can

from snaketrack.hardware import damiao_registers as regs
from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import INTERFACES, ServoConfig, load_servo_config
from snaketrack.hardware.servo_errors import BusUnavailable, ConfigError, ServoError

PROG = "snaketrack servos"

EPILOG = """examples:
  snaketrack servos scan                         who answers (configured ids; torque off, no motion)
  snaketrack servos --interface sim scan         the same on simulated servos (no robot needed)
  snaketrack servos --interface socketcan --channel can0 scan --ids 1-32
  snaketrack servos read j3 PMAX                 a Damiao register, by name or number
  snaketrack servos write j3 TIMEOUT 2000        RAM only (lost at power-off); asks first
  snaketrack servos write j3 CTRL_MODE 1 --save  ... and store every register in flash
  snaketrack servos zero j3                      the current position becomes zero; asks first
  snaketrack servos clear-faults all
  snaketrack servos enable j3 --hold 2           runs the start-up check, enables, disables again
  snaketrack servos disable all

JOINT is a joint name from servos.toml (j1..j8), its CAN id (3, 0x13), or "all" where allowed.
Exit codes: 0 done; 1 a servo error, a configured servo silent in a scan, or a confirmation refused;
2 bad input (a CAN interface that cannot be opened included).
"""

SIM_INTERFACE = "sim"
"""--interface value that starts the simulated servos in-process (hardware/sim_servos.py)."""


class UsageError(Exception):
    """Bad input: printed with the program name, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Scan the CAN bus, read and write servo registers, set zero, clear faults, enable or\n"
        "disable one servo. Works on a real bus (socketcan), on simulated servos started here (sim),\n"
        "and on a virtual bus other simulated servos answer (virtual).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", type=Path, help="joint map TOML (default: the packaged servos.toml)")
    p.add_argument(
        "--interface",
        choices=(*INTERFACES, SIM_INTERFACE),
        help="python-can interface (default: the config's); sim: start simulated servos in this process",
    )
    p.add_argument("--channel", help="CAN channel, e.g. can0 (default: the config's)")
    p.add_argument("--timeout", type=float, default=0.5, help="seconds to wait for replies (default 0.5)")
    p.add_argument("--yes", "-y", action="store_true", help="answer yes to every confirmation")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("scan", help="list who answers: status query to each id (torque off, no motion)")
    s.add_argument("--ids", help="also query these CAN ids, e.g. 1-32 or 1,2,0x13 (default: the config's)")

    s = sub.add_parser("read", help="read a Damiao register")
    s.add_argument("joint")
    s.add_argument("register", help="name (PMAX, TIMEOUT, CTRL_MODE, ...) or number")

    s = sub.add_parser("write", help="write a Damiao register (RAM; --save also writes flash)")
    s.add_argument("joint")
    s.add_argument("register")
    s.add_argument("value", help="a number (integer registers take integers)")
    s.add_argument("--save", action="store_true", help="then store every register in flash")

    s = sub.add_parser("zero", help="make the current position the servo's zero (moves the joint's zero)")
    s.add_argument("joint", help='a joint or "all"')

    s = sub.add_parser("clear-faults", help="clear latched faults (the servo stays disabled)")
    s.add_argument("joint", help='a joint or "all"')

    s = sub.add_parser("enable", help="start-up check, enable, report, disable again")
    s.add_argument("joint", help='a joint or "all"')
    s.add_argument("--hold", type=float, default=0.0, help="seconds to stay enabled before disabling")

    s = sub.add_parser("disable", help="torque off (limp)")
    s.add_argument("joint", help='a joint or "all"')
    return p


def parse_ids(text: str) -> list[int]:
    """``"1-32"``, ``"1,2,0x13"`` or a mix -> sorted CAN ids. Raises :class:`UsageError`."""
    ids: set[int] = set()
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(x, 0) for x in part.split("-", 1))
                ids.update(range(lo, hi + 1))
            elif part:
                ids.add(int(part, 0))
    except ValueError:
        raise UsageError(f"--ids {text!r}: use numbers and ranges, e.g. 1-32 or 1,2,0x13") from None
    bad = [i for i in ids if not 1 <= i <= 0x7FE]
    if bad or not ids:
        raise UsageError(f"--ids {text!r}: CAN ids must be in 1..0x7FE")
    return sorted(ids)


def resolve_joints(config: ServoConfig, text: str, *, allow_all: bool) -> list[str]:
    """Joint names for a JOINT argument: a name, a CAN id, or "all". Raises :class:`UsageError`."""
    if text == "all":
        if not allow_all:
            raise UsageError('this command takes one joint, not "all"')
        return list(config.joint_names)
    if text in config.joint_names:
        return [text]
    try:
        can_id = int(text, 0)
    except ValueError:
        can_id = None
    for j in config.joints:
        if j.can_id == can_id:
            return [j.name]
    raise UsageError(
        f"no joint {text!r} in the joint map; use a name ({', '.join(config.joint_names)}), a CAN id "
        f'({", ".join(str(j.can_id) for j in config.joints)}) or "all"'
    )


def _confirm(args: argparse.Namespace, question: str, ask: Callable[[str], str]) -> bool:
    if args.yes:
        return True
    try:
        answer = ask(f"{question} [y/N] ")
    except (EOFError, OSError):
        print(f"{PROG}: no answer (no terminal?); pass --yes to confirm", file=sys.stderr)
        return False
    return answer.strip().lower() in ("y", "yes")


def _value(register: regs.Register, text: str) -> int | float:
    try:
        value: int | float = int(text, 0) if register.is_integer else float(text)
        regs.encode_value(int(register), value)
    except ValueError:
        kind = "an integer" if register.is_integer else "a number"
        raise UsageError(f"register {register.name} takes {kind}, got {text!r}") from None
    return value


def _print_feedback(bus: ServoBus, names: list[str]) -> None:
    fb = bus.feedback
    for name in names:
        i = bus.joint_index(name)
        state = "answered" if fb.fresh[i] else "NO REPLY"
        extra = []
        if fb.status[i] is not mit.ServoStatus.UNKNOWN:
            extra.append(f"status {fb.status[i].name}")
        if fb.error_code[i] is not None:
            extra.append(f"error {mit.AkFault.describe(fb.error_code[i])}")
        print(
            f"{name}: {state}, {fb.position_rad[i]:+.3f} rad, {fb.temperature_c[i]:.0f} degC, "
            + ", ".join(extra)
        )


def _scan(bus: ServoBus, config: ServoConfig, args: argparse.Namespace) -> int:
    ids = sorted({j.can_id for j in config.joints} | set(parse_ids(args.ids) if args.ids else ()))
    frames = [can.Message(arbitration_id=i, data=mit.DISABLE_FRAME, is_extended_id=False) for i in ids]
    got = bus.send_and_collect(frames, args.timeout)
    print(
        f"queried {len(ids)} ids ({ids[0]}..{ids[-1]}) with the status query (torque off); {len(got)} frames:"
    )
    answered: set[str] = set()
    for msg in got:
        text = bus.describe_frame(msg)
        print(f"  0x{msg.arbitration_id:03X} [{len(msg.data)}] {bytes(msg.data).hex(' '):<23}  {text}")
        name = text.split(" ", 1)[0]
        if name in config.joint_names:
            answered.add(name)
    silent = [n for n in config.joint_names if n not in answered]
    if silent:
        print(f"no answer from {', '.join(silent)} (check power, CAN id and reply id)")
    return 0 if not silent else 1


def run(args: argparse.Namespace, ask: Callable[[str], str] | None = None) -> int:
    """Execute parsed ``args``; ``ask`` prompts for a confirmation (default ``input``). Returns the exit
    code; raises :class:`UsageError` / ServoError."""
    ask = ask or input
    try:
        config = load_servo_config(args.config)
    except (ConfigError, OSError) as exc:
        raise UsageError(str(exc)) from exc
    simulated = args.interface == SIM_INTERFACE
    if simulated:  # a private channel: nothing else hears these servos
        config = config.replace_bus(interface="virtual", channel=args.channel or f"servos-sim-{os.getpid()}")
    else:
        changes = {k: v for k, v in (("interface", args.interface), ("channel", args.channel)) if v}
        if changes:
            config = config.replace_bus(**changes)
    if not 0 < args.timeout <= 10:
        raise UsageError(f"--timeout must be in (0, 10] s, got {args.timeout}")
    cmd = args.command
    names = (
        resolve_joints(config, args.joint, allow_all=cmd not in ("read", "write")) if cmd != "scan" else []
    )
    register = None
    value: int | float = 0
    if cmd in ("read", "write"):
        try:
            register = regs.Register.parse(args.register)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        if cmd == "write":
            value = _value(register, args.value)
    if cmd == "enable" and not 0 <= args.hold <= 60:
        raise UsageError(f"--hold must be in [0, 60] s, got {args.hold}")
    questions = {
        "write": f"write {register.name if register else ''} = {value} into {', '.join(names)}"
        + (" and save every register to FLASH" if getattr(args, "save", False) else " (RAM)")
        + "?",
        "zero": f"make the current position the zero of {', '.join(names)}? (moves where the joint thinks 0 is)",
        "enable": f"enable {', '.join(names)}? (torque on: the joint may move)",
    }
    if cmd in questions and not _confirm(args, questions[cmd], ask):
        print(f"{PROG}: not confirmed; nothing done", file=sys.stderr)
        return 1
    timeout = args.timeout
    with contextlib.ExitStack() as stack:
        if simulated:
            from snaketrack.hardware.sim_servos import SimServos

            stack.enter_context(SimServos(config))
        bus = stack.enter_context(ServoBus(config))
        return _run_command(bus, config, args, names, register, value, timeout)


def _run_command(
    bus: ServoBus,
    config: ServoConfig,
    args: argparse.Namespace,
    names: list[str],
    register: regs.Register | None,
    value: int | float,
    timeout: float,
) -> int:
    """Run one parsed command on an open bus; returns the exit code."""
    cmd = args.command
    if cmd == "scan":
        return _scan(bus, config, args)
    if cmd == "read":
        for name, got in bus.read_registers(names, register, timeout).items():
            print(f"{name} {register.name} = {got}")
        return 0
    if cmd == "write":
        for name, got in bus.write_registers(names, register, value, timeout).items():
            print(f"{name} {register.name} = {got} (RAM)")
        if args.save:
            for name, ok in bus.save_registers(names, timeout).items():
                print(f"{name}: {'saved to flash' if ok == 1 else f'save answered {ok}'}")
        return 0
    if cmd == "zero":
        bus.set_zero(timeout, joints=names)
    elif cmd == "clear-faults":
        if args.joint == "all":  # the Damiao servos: the others have no clear-fault frame
            names = [j.name for j in config.joints if j.model.reply_format is mit.ReplyFormat.DAMIAO]
        bus.clear_faults(timeout, joints=names)
    elif cmd == "disable":
        bus.disable(timeout, joints=names)
    elif cmd == "enable":
        bus.enable(timeout, joints=names)
        _print_feedback(bus, names)
        if args.hold:
            time.sleep(args.hold)
        bus.disable(timeout, joints=names)
        print(f"disabled {', '.join(names)} again")
        return 0
    _print_feedback(bus, names)
    return 0 if all(bus.feedback.fresh[bus.joint_index(n)] for n in names) else 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``snaketrack servos``. Returns the exit code (2 on bad input, with a message)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed its message
        return int(exc.code) if isinstance(exc.code, int) else 2
    try:
        return run(args)
    except (UsageError, BusUnavailable) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except can.CanError as exc:
        print(f"{PROG}: the CAN bus failed: {exc}", file=sys.stderr)
        return 1
    except ServoError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
