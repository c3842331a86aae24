"""The start-up handshake, per servo family: set the servos' own watchdog, check their settings, or refuse.

:meth:`ServoBus.start_up <snaketrack.hardware.servo_bus.ServoBus.start_up>` runs :func:`run_start_up`
before the first enable. Every servo is disabled first and stays disabled if anything is wrong.

Damiao (register protocol, :mod:`~snaketrack.hardware.damiao_registers`), in batches over all Damiao joints:

1. write TIMEOUT = ``safety.servo_timeout_s`` / 50 us (RAM only: nothing is written to flash) and check the
   echo: the servo now goes limp by itself when the host stops sending, even if the host process died;
2. read ESC_ID (must be the joint's ``can_id``), MST_ID (its reply id), CTRL_MODE (1, MIT) and PMAX, VMAX,
   TMAX (the model's ``p_max``/``v_max``/``t_max``, to float32 precision): a servo whose mapping ranges
   differ would mis-scale every frame; a mismatch raises :class:`ConfigMismatch` naming the register.

CubeMars AK (MIT mode) has no register access over CAN: its CAN timeout, mapping ranges and control mode
are set with CubeMars' R-Link tool (upper computer) and cannot be read back. What is checked: the servo
answers a status query (the disable frame) on its reply id (0x00 + drive id) with its own id byte and error
code 0, and its position is inside the joint's limits plus the safety margin mapped to servo space (a servo
with other mapping ranges usually fails this). Set its timeout in R-Link to ``safety.servo_timeout_s``.

Classic (original mini cheetah) servos: the same status check; the firmware has no watchdog to set.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from snaketrack.hardware import damiao_registers as regs
from snaketrack.hardware import mit_protocol as mit
from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.servo_errors import ConfigMismatch, ServoError, ServoFault, ServoTimeout

log = logging.getLogger(__name__)


def _f32(x: float) -> float:
    """``x`` rounded to float32, as a servo stores it."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


class StartUpBus(Protocol):
    """What the handshake needs of a servo bus (:class:`~snaketrack.hardware.servo_bus.ServoBus` has it):
    the joint map, torque-off with the feedback it got, and Damiao register access. A Protocol, so that this
    module does not import the bus that runs it."""

    config: ServoConfig

    @property
    def joint_names(self) -> tuple[str, ...]: ...

    def disable(self, timeout: float | None = None, *, joints: Sequence[str | int] | None = None): ...

    def read_registers(
        self, joints: Sequence[str | int] | None, register: int, timeout: float | None = None
    ) -> dict[str, int | float]: ...

    def write_registers(
        self,
        joints: Sequence[str | int] | None,
        register: int,
        value: int | float,
        timeout: float | None = None,
    ) -> dict[str, int | float]: ...


def expected_registers(config: ServoConfig, index: int) -> dict[regs.Register, int | float]:
    """What joint ``index``'s Damiao servo must hold, by register."""
    joint = config.joints[index]
    return {
        regs.Register.ESC_ID: joint.can_id,
        regs.Register.MST_ID: config.reply_id_of(joint),
        regs.Register.CTRL_MODE: regs.CTRL_MODE_MIT,
        regs.Register.PMAX: _f32(joint.model.p_max),
        regs.Register.VMAX: _f32(joint.model.v_max),
        regs.Register.TMAX: _f32(joint.model.t_max),
    }


def matches(expected: int | float, got: int | float) -> bool:
    if isinstance(expected, int):
        return int(got) == expected
    return math.isclose(float(got), expected, rel_tol=1e-6, abs_tol=1e-6)


def fix_hint(register: regs.Register, name: str, expected: int | float) -> str:
    if register in (regs.Register.PMAX, regs.Register.VMAX, regs.Register.TMAX):
        return (
            f"set the model's ranges in servos.toml ([models.NAME]) to the servo's, or write the servo's "
            f"(`snaketrack servos write {name} {register.name} {expected} --save`)"
        )
    if register is regs.Register.CTRL_MODE:
        return f"switch the servo to MIT mode (`snaketrack servos write {name} CTRL_MODE 1 --save`)"
    return f"fix the joint's can_id / reply_id in servos.toml or the servo's {register.name}"


def run_start_up(
    bus: StartUpBus, timeout: float, joints: list[int] | None = None
) -> dict[str, dict[str, float | int]]:
    """The handshake of the module docstring for the joints at indices ``joints`` (None: all). Returns
    what was read, by joint name and register name. Raises :class:`ConfigMismatch`,
    :class:`ServoTimeout` or :class:`ServoFault` (servos disabled first)."""
    chosen = list(range(bus.config.num_joints)) if joints is None else list(joints)
    report: dict[str, dict[str, float | int]] = {bus.joint_names[i]: {} for i in chosen}
    try:
        bus.disable(timeout, joints=chosen)
        _damiao(bus, timeout, report, chosen)
        _status_only(bus, timeout, report, chosen)
    except ServoError:
        bus.disable(timeout, joints=chosen)
        raise
    log.info("servo start-up passed: %s", report)
    return report


def _damiao(
    bus: StartUpBus, timeout: float, report: dict[str, dict[str, float | int]], chosen: list[int]
) -> None:
    joints = [i for i in chosen if bus.config.joints[i].model.reply_format is mit.ReplyFormat.DAMIAO]
    if not joints:
        return
    names = [bus.joint_names[i] for i in joints]
    counts = regs.timeout_counts(bus.config.safety.servo_timeout_s)
    echoed = bus.write_registers(names, regs.Register.TIMEOUT, counts, timeout)
    for name, value in echoed.items():
        report[name]["TIMEOUT"] = value
        if int(value) != counts:
            raise ConfigMismatch(
                f"joint {name}: register TIMEOUT reads {value} after writing {counts} "
                f"({bus.config.safety.servo_timeout_s} s): the servo's own watchdog is not set; refusing to enable",
                joint=name,
                register="TIMEOUT",
            )
    for register in regs.HANDSHAKE_REGISTERS:
        values = bus.read_registers(names, register, timeout)
        for i, name in zip(joints, names, strict=True):
            got = values[name]
            report[name][register.name] = got
            expected = expected_registers(bus.config, i)[register]
            if not matches(expected, got):
                raise ConfigMismatch(
                    f"joint {name}: register {register.name} is {got} in the servo but {expected} in the joint "
                    f"map ({bus.config.joints[i].model.name}); refusing to enable: "
                    f"{fix_hint(register, name, expected)}",
                    joint=name,
                    register=register.name,
                )


def _status_only(
    bus: StartUpBus, timeout: float, report: dict[str, dict[str, float | int]], chosen: list[int]
) -> None:
    joints = [i for i in chosen if bus.config.joints[i].model.reply_format is not mit.ReplyFormat.DAMIAO]
    if not joints:
        return
    fb = bus.disable(timeout, joints=joints)
    margin = bus.config.safety.position_margin_rad
    for i in joints:
        joint = bus.config.joints[i]
        if not fb.fresh[i]:
            raise ServoTimeout(
                f"joint {joint.name} ({joint.model.name}, id {joint.can_id}) did not answer a status query on "
                f"reply id 0x{bus.config.reply_id_of(joint):X} within {timeout} s; check power and its CAN id "
                f"(set with CubeMars' R-Link tool)",
                joint=joint.name,
            )
        code = fb.error_code[i]
        if code:
            raise ServoFault(
                f"joint {joint.name} reports error {mit.AkFault.describe(code)} at start-up; fix the cause "
                f"and power-cycle the servo",
                joint=joint.name,
                error_code=code,
            )
        q = float(fb.position_rad[i])
        report[joint.name]["position_rad"] = q
        if not joint.lower_rad - margin <= q <= joint.upper_rad + margin or not np.isfinite(q):
            raise ConfigMismatch(
                f"joint {joint.name} reads {q:.3f} rad at start-up, outside its limits "
                f"[{joint.lower_rad:.3f}, {joint.upper_rad:.3f}] +- {margin} rad: a mis-set zero, or mapping "
                f"ranges other than the {joint.model.name}'s (CubeMars keeps them in the driver; check them "
                f"in R-Link); refusing to enable",
                joint=joint.name,
                register="position",
            )
