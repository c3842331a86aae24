"""The MIT ("mini cheetah") servo protocol as a pure codec: values to CAN payload bytes and back. No I/O.

Used by CubeMars AK, Damiao DM and other servos. Frames (reference.md section 8; ``mit_servo.dbc``):

Command, host -> servo, CAN id = the servo's id, 8 bytes, big-endian bit-packed::

    bits 63..48  position  16 bit   [-p_max, p_max]   rad
    bits 47..36  velocity  12 bit   [-v_max, v_max]   rad/s
    bits 35..24  kp        12 bit   [0, kp_max]       N m/rad
    bits 23..12  kd        12 bit   [0, kd_max]       N m s/rad
    bits 11..0   torque    12 bit   [-t_max, t_max]   N m (feed-forward)

Reply, servo -> host, CAN id = the host id, in one of two layouts (:class:`ReplyFormat`):

* ``damiao``, 8 bytes: ``[status << 4 | id & 0xF, pos 16, vel 12, torque 12, T_mos degC, T_rotor degC]``
* ``classic`` (CubeMars / original mini cheetah), 6 bytes: ``[id, pos 16, vel 12, torque 12]``, no status

Special frames (8 bytes, to the servo's id): ``FF*7 FC`` enable, ``FF*7 FD`` disable, ``FF*7 FE`` set the
current position as zero, ``FF*7 FB`` clear a latched fault (Damiao).

Each field maps a float linearly onto an unsigned integer over the field's range and the firmware
*truncates* (C cast) without clamping, so an out-of-range position wraps to the opposite sign: +13 rad on a
+-12.5 rad servo would command about -12 rad. This codec therefore clamps every value into its field's
range before packing, and rejects NaN/inf (:class:`InvalidCommand`) since there is no safe number to send
for them. It also keeps a command from ever spelling a special frame: a legal command with every field at
its maximum and torque near maximum is byte-for-byte ``FF*7 FC`` (enable); the kd code is capped at
0xFFE (one step, 0.0012 N m s/rad below kd_max), which keeps bytes 5 and 6 from both being 0xFF.

Per-servo field ranges are :class:`ServoModel` presets; check them against your firmware's settings
(Damiao stores PMAX/VMAX/TMAX in the servo; CubeMars firmware versions differ) and override them in the
joint map if they differ.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from snaketrack.hardware.servo_errors import InvalidCommand, MalformedFrame

FRAME_LENGTH = 8
"""Bytes in a command and in every special frame."""

_SPECIAL_PREFIX = b"\xff" * 7
_KD_CODE_CAP = 0xFFE
"""Highest kd code this codec sends, so that no command spells a special frame (see module docstring)."""


class ReplyFormat(str, enum.Enum):
    """Layout of a servo's reply frame."""

    DAMIAO = "damiao"
    """8 bytes: status nibble and id nibble, position, velocity, torque, MOSFET and rotor temperatures."""
    CLASSIC = "classic"
    """6 bytes: id, position, velocity, torque (CubeMars AK in MIT mode, original mini cheetah)."""


class ServoStatus(enum.IntEnum):
    """Status nibble of a Damiao reply (reference.md section 8). ``UNKNOWN``: the layout carries none."""

    UNKNOWN = -1
    DISABLED = 0x0
    ENABLED = 0x1
    OVER_VOLTAGE = 0x8
    UNDER_VOLTAGE = 0x9
    OVER_CURRENT = 0xA
    MOS_OVER_TEMP = 0xB
    COIL_OVER_TEMP = 0xC
    COMMS_LOST = 0xD
    OVERLOAD = 0xE

    @property
    def is_fault(self) -> bool:
        """True for the codes that mean the servo has stopped itself (0x8..0xE)."""
        return self.value >= 0x8

    @classmethod
    def from_code(cls, code: int) -> ServoStatus:
        """The status for a 4-bit code; raises :class:`MalformedFrame` for codes the firmware does not use."""
        try:
            return cls(code)
        except ValueError:
            raise MalformedFrame(f"unknown servo status code 0x{code:X}") from None


class FrameKind(enum.Enum):
    """What a host -> servo frame asks for."""

    COMMAND = "command"
    ENABLE = "enable"
    DISABLE = "disable"
    SET_ZERO = "set_zero"
    CLEAR_FAULT = "clear_fault"


ENABLE_FRAME = _SPECIAL_PREFIX + b"\xfc"
"""Enter motor mode: the servo starts following commands."""
DISABLE_FRAME = _SPECIAL_PREFIX + b"\xfd"
"""Leave motor mode: torque off, the servo goes limp."""
SET_ZERO_FRAME = _SPECIAL_PREFIX + b"\xfe"
"""Make the current position the servo's zero."""
CLEAR_FAULT_FRAME = _SPECIAL_PREFIX + b"\xfb"
"""Clear a latched fault (Damiao); the servo stays disabled until enabled again."""

_SPECIAL_FRAMES = {
    ENABLE_FRAME: FrameKind.ENABLE,
    DISABLE_FRAME: FrameKind.DISABLE,
    SET_ZERO_FRAME: FrameKind.SET_ZERO,
    CLEAR_FAULT_FRAME: FrameKind.CLEAR_FAULT,
}


@dataclass(frozen=True)
class FieldRange:
    """One bit-packed field: a float in [lo, hi] stored in ``bits`` bits."""

    lo: float
    hi: float
    bits: int

    @property
    def max_code(self) -> int:
        """Largest unsigned value the field holds."""
        return (1 << self.bits) - 1

    @property
    def resolution(self) -> float:
        """Value of one code step, in the field's unit."""
        return (self.hi - self.lo) / self.max_code

    def clamp(self, x: float) -> float:
        """``x`` limited to [lo, hi]. ``x`` must not be NaN."""
        return min(max(x, self.lo), self.hi)


def float_to_uint(x: float, field: FieldRange) -> int:
    """Encode ``x`` (finite) into the field's code, clamping to the range, truncating like the firmware."""
    if not math.isfinite(x):
        raise InvalidCommand(f"cannot encode {x!r}: not a finite number")
    code = int((field.clamp(x) - field.lo) * field.max_code / (field.hi - field.lo))
    # Float rounding at the top end must not spill over into the neighbouring field.
    return min(max(code, 0), field.max_code)


def uint_to_float(code: int, field: FieldRange) -> float:
    """Decode a field's code back to its value (exact inverse of the linear map)."""
    return code * (field.hi - field.lo) / field.max_code + field.lo


@dataclass(frozen=True)
class ServoModel:
    """Field ranges of one servo type. Units: rad, rad/s, N m, N m/rad, N m s/rad."""

    name: str
    p_max: float
    """Position range is [-p_max, p_max] rad (servo output shaft)."""
    v_max: float
    """Velocity range is [-v_max, v_max] rad/s."""
    t_max: float
    """Torque range is [-t_max, t_max] N m."""
    kp_max: float = 500.0
    """kp range is [0, kp_max] N m/rad."""
    kd_max: float = 5.0
    """kd range is [0, kd_max] N m s/rad."""
    reply_format: ReplyFormat = ReplyFormat.DAMIAO
    """Layout of this servo's replies."""

    def __post_init__(self) -> None:
        for name in ("p_max", "v_max", "t_max", "kp_max", "kd_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ServoModel {self.name!r}: {name} must be a positive number, got {value!r}")
        object.__setattr__(self, "reply_format", ReplyFormat(self.reply_format))

    @property
    def position(self) -> FieldRange:
        return FieldRange(-self.p_max, self.p_max, 16)

    @property
    def velocity(self) -> FieldRange:
        return FieldRange(-self.v_max, self.v_max, 12)

    @property
    def kp(self) -> FieldRange:
        return FieldRange(0.0, self.kp_max, 12)

    @property
    def kd(self) -> FieldRange:
        return FieldRange(0.0, self.kd_max, 12)

    @property
    def torque(self) -> FieldRange:
        return FieldRange(-self.t_max, self.t_max, 12)

    @property
    def reply_length(self) -> int:
        """Bytes in this servo's reply frame."""
        return 8 if self.reply_format is ReplyFormat.DAMIAO else 6


SERVO_MODELS: dict[str, ServoModel] = {
    # Damiao's default PMAX/VMAX/TMAX for the DM-J4310-2EC (stored in the servo, settable with its tool).
    "DM4310": ServoModel("DM4310", p_max=12.5, v_max=30.0, t_max=10.0, reply_format=ReplyFormat.DAMIAO),
    # Damiao DM-J8009P-2EC (default PMAX/VMAX/TMAX): 40 N m peak, enough for the simulated snake's 20 N m servos.
    "DM8009": ServoModel("DM8009", p_max=12.5, v_max=45.0, t_max=54.0, reply_format=ReplyFormat.DAMIAO),
    # CubeMars AK80-6 in MIT mode (AK series manual; older T-Motor firmware used other ranges).
    "AK80-6": ServoModel("AK80-6", p_max=12.5, v_max=76.0, t_max=12.0, reply_format=ReplyFormat.CLASSIC),
}
"""Field-range presets by model name, as used in ``servos.toml``."""


@dataclass(frozen=True)
class MitCommand:
    """One MIT command. The servo applies ``kp (position - q) + kd (velocity - dq) + torque``."""

    position: float = 0.0
    """Target position (rad, servo space)."""
    velocity: float = 0.0
    """Target velocity (rad/s)."""
    kp: float = 0.0
    """Position gain (N m/rad)."""
    kd: float = 0.0
    """Velocity gain (N m s/rad)."""
    torque: float = 0.0
    """Feed-forward torque (N m)."""


@dataclass(frozen=True)
class MitReply:
    """One decoded servo reply. Units: rad, rad/s, N m, degC."""

    servo_id: int
    """The id the reply names: the full id byte (classic) or its low nibble (damiao)."""
    position: float
    velocity: float
    torque: float
    status: ServoStatus = ServoStatus.UNKNOWN
    t_mos: float | None = None
    """MOSFET temperature (degC), damiao layout only."""
    t_rotor: float | None = None
    """Rotor temperature (degC), damiao layout only."""


def clamp_command(cmd: MitCommand, model: ServoModel) -> MitCommand:
    """``cmd`` with every field limited to the model's range. Raises :class:`InvalidCommand` on NaN/inf."""
    values = (cmd.position, cmd.velocity, cmd.kp, cmd.kd, cmd.torque)
    if not all(math.isfinite(v) for v in values):
        raise InvalidCommand(f"command has a non-finite field: {cmd}")
    return MitCommand(
        position=model.position.clamp(cmd.position),
        velocity=model.velocity.clamp(cmd.velocity),
        kp=model.kp.clamp(cmd.kp),
        kd=model.kd.clamp(cmd.kd),
        torque=model.torque.clamp(cmd.torque),
    )


def encode_command(cmd: MitCommand, model: ServoModel) -> bytes:
    """The 8 payload bytes of ``cmd``, clamped into ``model``'s ranges. Raises :class:`InvalidCommand`."""
    p = float_to_uint(cmd.position, model.position)
    v = float_to_uint(cmd.velocity, model.velocity)
    kp = float_to_uint(cmd.kp, model.kp)
    kd = min(float_to_uint(cmd.kd, model.kd), _KD_CODE_CAP)
    t = float_to_uint(cmd.torque, model.torque)
    return bytes(
        (
            p >> 8,
            p & 0xFF,
            v >> 4,
            ((v & 0xF) << 4) | (kp >> 8),
            kp & 0xFF,
            kd >> 4,
            ((kd & 0xF) << 4) | (t >> 8),
            t & 0xFF,
        )
    )


def decode_command(data: bytes | bytearray, model: ServoModel) -> MitCommand:
    """Inverse of :func:`encode_command` (what a servo does). Raises :class:`MalformedFrame` on a bad length."""
    if len(data) != FRAME_LENGTH:
        raise MalformedFrame(f"command frame has {len(data)} bytes, expected {FRAME_LENGTH}")
    p = (data[0] << 8) | data[1]
    v = (data[2] << 4) | (data[3] >> 4)
    kp = ((data[3] & 0xF) << 8) | data[4]
    kd = (data[5] << 4) | (data[6] >> 4)
    t = ((data[6] & 0xF) << 8) | data[7]
    return MitCommand(
        position=uint_to_float(p, model.position),
        velocity=uint_to_float(v, model.velocity),
        kp=uint_to_float(kp, model.kp),
        kd=uint_to_float(kd, model.kd),
        torque=uint_to_float(t, model.torque),
    )


def classify_frame(data: bytes | bytearray) -> FrameKind:
    """What a host -> servo payload asks for. Raises :class:`MalformedFrame` if it is not 8 bytes."""
    if len(data) != FRAME_LENGTH:
        raise MalformedFrame(f"frame has {len(data)} bytes, expected {FRAME_LENGTH}")
    return _SPECIAL_FRAMES.get(bytes(data), FrameKind.COMMAND)


def _clamp_temperature(x: float | None) -> int:
    if x is None or not math.isfinite(x):
        return 0
    return int(min(max(x, 0.0), 255.0))


def encode_reply(reply: MitReply, model: ServoModel) -> bytes:
    """The payload a servo of ``model`` sends for ``reply`` (the simulated servos use this)."""
    p = float_to_uint(reply.position, model.position)
    v = float_to_uint(reply.velocity, model.velocity)
    t = float_to_uint(reply.torque, model.torque)
    body = (p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF)
    if model.reply_format is ReplyFormat.CLASSIC:
        if not 0 <= reply.servo_id <= 0xFF:
            raise ValueError(f"servo id {reply.servo_id} does not fit a byte")
        return bytes((reply.servo_id, *body))
    status = 0 if reply.status is ServoStatus.UNKNOWN else int(reply.status)
    head = (status << 4) | (reply.servo_id & 0xF)
    return bytes((head, *body, _clamp_temperature(reply.t_mos), _clamp_temperature(reply.t_rotor)))


def decode_reply(data: bytes | bytearray, model: ServoModel) -> MitReply:
    """Decode a reply of ``model``'s layout. Raises :class:`MalformedFrame` on a wrong length or status."""
    expected = model.reply_length
    if len(data) != expected:
        raise MalformedFrame(
            f"{model.name} reply has {len(data)} bytes, expected {expected} ({model.reply_format.value} layout)"
        )
    p = (data[1] << 8) | data[2]
    v = (data[3] << 4) | (data[4] >> 4)
    t = ((data[4] & 0xF) << 8) | data[5]
    position = uint_to_float(p, model.position)
    velocity = uint_to_float(v, model.velocity)
    torque = uint_to_float(t, model.torque)
    if model.reply_format is ReplyFormat.CLASSIC:
        return MitReply(data[0], position, velocity, torque)
    return MitReply(
        servo_id=data[0] & 0xF,
        position=position,
        velocity=velocity,
        torque=torque,
        status=ServoStatus.from_code(data[0] >> 4),
        t_mos=float(data[6]),
        t_rotor=float(data[7]),
    )


def reply_servo_id(data: bytes | bytearray, model: ServoModel) -> int:
    """The servo id a reply names, without decoding the rest. Raises :class:`MalformedFrame` if empty."""
    if not data:
        raise MalformedFrame("empty reply frame")
    return data[0] if model.reply_format is ReplyFormat.CLASSIC else data[0] & 0xF
