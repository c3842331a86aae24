"""The Damiao register protocol as a pure codec: register requests to CAN payload bytes and back. No I/O.

Damiao servos keep their settings in numbered registers (RID), read and written with frames on the
standard id 0x7FF (Damiao's DM_CAN.py / dmcan sources, the damiao-motor register table)::

    read    [id_lo, id_hi, 0x33, rid, 0, 0, 0, 0]
    write   [id_lo, id_hi, 0x55, rid, v0, v1, v2, v3]      (RAM only: lost at power-off)
    save    [id_lo, id_hi, 0xAA, 0, 0, 0, 0, 0]            (all registers to flash; servo disabled)

``id`` is the servo's command id (ESC_ID). The servo answers on its reply id (MST_ID) with the same first
four bytes and the register's value, ``[id_lo, id_hi, 0x33 | 0x55, rid, v0..v3]``; a save is answered
``[id_lo, id_hi, 0xAA, 0x01, 0, 0, 0, 0]`` (byte 3: 1 = saved). Values are 4 bytes little-endian: uint32 for
the integer registers (RID 7..10, 13..16, 35..36, as DM_CAN.py decodes them), float32 for the rest.

A register reply and a state reply arrive on the same id and are both 8 bytes; byte 2 tells them apart
only while the host knows a register request is outstanding, which is why the servo bus reads registers in
their own exchanges (never during a control tick).

The registers this layer uses (:data:`HANDSHAKE_REGISTERS`): MST_ID and ESC_ID (routing), TIMEOUT (the
servo's own watchdog, in units of 50 us; 0 = off), CTRL_MODE (1 = MIT), PMAX / VMAX / TMAX (the mapping
ranges every frame is scaled with).
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

from snaketrack.hardware.servo_errors import MalformedFrame

REGISTER_FRAME_ID = 0x7FF
"""Standard CAN id of every register request (all servos listen on it)."""

TIMEOUT_UNIT_S = 50e-6
"""Seconds per count of the TIMEOUT register."""

CTRL_MODE_MIT = 1
"""CTRL_MODE value of the MIT mode (2 position-velocity, 3 velocity, 4 force-position)."""


class RegisterOp(enum.IntEnum):
    """Byte 2 of a register frame."""

    READ = 0x33
    WRITE = 0x55
    SAVE = 0xAA


class Register(enum.IntEnum):
    """Damiao register ids (RID), names as in Damiao's DM_CAN.py."""

    UV_Value = 0
    KT_Value = 1
    OT_Value = 2
    OC_Value = 3
    ACC = 4
    DEC = 5
    MAX_SPD = 6
    MST_ID = 7
    ESC_ID = 8
    TIMEOUT = 9
    CTRL_MODE = 10
    Damp = 11
    Inertia = 12
    hw_ver = 13
    sw_ver = 14
    SN = 15
    NPP = 16
    Rs = 17
    LS = 18
    Flux = 19
    Gr = 20
    PMAX = 21
    VMAX = 22
    TMAX = 23
    I_BW = 24
    KP_ASR = 25
    KI_ASR = 26
    KP_APR = 27
    KI_APR = 28
    OV_Value = 29
    GREF = 30
    Deta = 31
    V_BW = 32
    IQ_c1 = 33
    VL_c1 = 34
    can_br = 35
    sub_ver = 36

    @property
    def is_integer(self) -> bool:
        """True for the uint32 registers; the rest hold float32."""
        return is_integer_register(int(self))

    @classmethod
    def parse(cls, text: str) -> Register:
        """A register by name (case-insensitive) or number; raises ValueError listing the names."""
        by_name = {r.name.lower(): r for r in cls}
        key = text.strip().lower()
        if key in by_name:
            return by_name[key]
        try:
            return cls(int(key, 0))
        except ValueError:
            raise ValueError(
                f"unknown Damiao register {text!r}; use a number or one of {', '.join(r.name for r in cls)}"
            ) from None


HANDSHAKE_REGISTERS = (
    Register.ESC_ID,
    Register.MST_ID,
    Register.CTRL_MODE,
    Register.PMAX,
    Register.VMAX,
    Register.TMAX,
)
"""Read back at start-up and compared with the joint map (TIMEOUT is written, then read back)."""


def is_integer_register(rid: int) -> bool:
    """True if register ``rid`` holds a uint32 (RID 7..10, 13..16, 35..36), False for float32."""
    return 7 <= rid <= 10 or 13 <= rid <= 16 or 35 <= rid <= 36


@dataclass(frozen=True)
class RegisterFrame:
    """One decoded register frame (request or reply)."""

    can_id: int
    """The servo's command id (ESC_ID) the frame names, bytes 0..1."""
    op: RegisterOp
    rid: int
    """Register id; for a save reply, byte 3 (1 = saved)."""
    value: int | float
    """The register's value (uint32 or float32 per :func:`is_integer_register`); 0 for read requests."""


def _id_bytes(can_id: int) -> tuple[int, int]:
    if not 0 <= can_id <= 0x7FF:
        raise ValueError(f"servo id {can_id} is not an 11-bit CAN id")
    return can_id & 0xFF, can_id >> 8


def encode_value(rid: int, value: int | float) -> bytes:
    """The 4 value bytes of register ``rid`` (little-endian uint32 or float32). Raises ValueError."""
    if is_integer_register(rid):
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"register {rid} holds an integer, got {value!r}")
        number = int(value)
        if not 0 <= number <= 0xFFFFFFFF:
            raise ValueError(f"register {rid} holds a uint32, got {value!r}")
        return struct.pack("<I", number)
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"register {rid} value must be finite, got {value!r}")
    return struct.pack("<f", number)


def decode_value(rid: int, data: bytes | bytearray) -> int | float:
    """Inverse of :func:`encode_value` for the 4 value bytes."""
    if len(data) != 4:
        raise MalformedFrame(f"register value has {len(data)} bytes, expected 4")
    if is_integer_register(rid):
        return struct.unpack("<I", bytes(data))[0]
    return struct.unpack("<f", bytes(data))[0]


def encode_read(can_id: int, rid: int) -> bytes:
    """Payload asking servo ``can_id`` for register ``rid`` (send on :data:`REGISTER_FRAME_ID`)."""
    lo, hi = _id_bytes(can_id)
    return bytes((lo, hi, RegisterOp.READ, rid, 0, 0, 0, 0))


def encode_write(can_id: int, rid: int, value: int | float) -> bytes:
    """Payload writing ``value`` into register ``rid`` of servo ``can_id`` (RAM only)."""
    lo, hi = _id_bytes(can_id)
    return bytes((lo, hi, RegisterOp.WRITE, rid)) + encode_value(rid, value)


def encode_save(can_id: int) -> bytes:
    """Payload asking servo ``can_id`` to store all registers in flash (the servo must be disabled)."""
    lo, hi = _id_bytes(can_id)
    return bytes((lo, hi, RegisterOp.SAVE, 0, 0, 0, 0, 0))


def encode_reply(frame: RegisterFrame) -> bytes:
    """The payload a servo sends for ``frame`` (the simulated servos use this)."""
    lo, hi = _id_bytes(frame.can_id)
    if frame.op is RegisterOp.SAVE:
        return bytes((lo, hi, RegisterOp.SAVE, int(frame.rid), 0, 0, 0, 0))
    return bytes((lo, hi, frame.op, frame.rid)) + encode_value(frame.rid, frame.value)


def is_register_frame(data: bytes | bytearray) -> bool:
    """True if ``data`` has the shape of a register frame (8 bytes, a known op in byte 2). A state reply
    can have this shape too; see the module docstring."""
    return len(data) == 8 and data[2] in (RegisterOp.READ, RegisterOp.WRITE, RegisterOp.SAVE)


def decode(data: bytes | bytearray) -> RegisterFrame:
    """Decode a register request or reply. Raises :class:`MalformedFrame` if it is not one."""
    if not is_register_frame(data):
        raise MalformedFrame(f"not a Damiao register frame: {bytes(data).hex(' ')}")
    op = RegisterOp(data[2])
    can_id = data[0] | (data[1] << 8)
    if op is RegisterOp.SAVE:
        return RegisterFrame(can_id, op, data[3], 0)
    return RegisterFrame(can_id, op, data[3], decode_value(data[3], data[4:8]))


def timeout_counts(seconds: float) -> int:
    """TIMEOUT register value for a servo-side watchdog of ``seconds`` (0 switches it off)."""
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"servo timeout must be >= 0 s, got {seconds!r}")
    return round(seconds / TIMEOUT_UNIT_S)
