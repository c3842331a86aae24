"""The MIT ("mini cheetah") servo protocol as a pure codec: values to CAN payload bytes and back. No I/O.

Used by CubeMars AK, Damiao DM and other servos. Frames (docs/reference.md section 8; ``mit_servo.dbc``):

Command, host -> servo, CAN id = the servo's id, 8 bytes, big-endian bit-packed::

    bits 63..48  position  16 bit   [-p_max, p_max]   rad
    bits 47..36  velocity  12 bit   [-v_max, v_max]   rad/s
    bits 35..24  kp        12 bit   [0, kp_max]       N m/rad
    bits 23..12  kd        12 bit   [0, kd_max]       N m s/rad
    bits 11..0   torque    12 bit   [-t_max, t_max]   N m (feed-forward)

Reply, servo -> host, in one of three layouts (:class:`ReplyFormat`), on the servo's reply id (see
``JointConfig.reply_id``):

* ``damiao``, 8 bytes: ``[status << 4 | id & 0xF, pos 16, vel 12, torque 12, T_mos degC, T_rotor degC]``,
  on the servo's MST_ID register (Damiao's own samples warn against one master id 0 for all servos)
* ``cubemars``, 8 bytes (AK series driver manual V1.0.8, "MIT power mode driver board sending data"):
  ``[id, pos 16, vel 12, current 12, temperature degC, error code]`` on identifier 0x00 + drive id; the
  "current" field is the torque in N m over the torque range (TMotorCANControl decodes it the same way);
  error codes are :class:`AkFault`
* ``classic`` (original mini cheetah, bgkatz/motorcontrol), 6 bytes: ``[id, pos 16, vel 12, torque 12]``,
  no status, on the host id (CAN_MASTER)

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
import functools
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
    CUBEMARS = "cubemars"
    """8 bytes: id, position, velocity, current (torque), temperature, error code (CubeMars AK series)."""
    CLASSIC = "classic"
    """6 bytes: id, position, velocity, torque (original mini cheetah firmware)."""

    @property
    def reply_length(self) -> int:
        """Bytes in a reply of this layout."""
        return 6 if self is ReplyFormat.CLASSIC else 8


class AkFault(enum.IntEnum):
    """Error code, byte 7 of a CubeMars AK reply (AK series manual V1.0.8; TMotorCANControl's list)."""

    NONE = 0
    OVER_TEMPERATURE = 1
    OVER_CURRENT = 2
    OVER_VOLTAGE = 3
    UNDER_VOLTAGE = 4
    ENCODER = 5
    PHASE_CURRENT_UNBALANCE = 6
    """The manual adds: the hardware may be damaged."""

    @classmethod
    def describe(cls, code: int) -> str:
        """The code's name, or ``UNKNOWN_0xNN`` for a code the manual does not list."""
        try:
            return cls(code).name
        except ValueError:
            return f"UNKNOWN_0x{code:02X}"


class ServoStatus(enum.IntEnum):
    """Status nibble of a Damiao reply (docs/reference.md section 8). ``UNKNOWN``: the layout carries none."""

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

    @functools.cached_property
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
    lo, hi, top = field.lo, field.hi, field.max_code
    # field.clamp(x) inlined: this runs for every field of every frame, twice a control tick.
    code = int((min(max(x, lo), hi) - lo) * top / (hi - lo))
    # Float rounding at the top end must not spill over into the neighbouring field.
    return min(max(code, 0), top)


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
    kp_limit: float | None = None
    """Default largest kp the host sends (N m/rad); None: kp_max / 5. A joint may set its own."""
    kd_limit: float | None = None
    """Default largest kd the host sends (N m s/rad); None: kd_max / 2."""
    v_limit: float | None = None
    """Default largest velocity feed-forward the host sends (rad/s); None: v_max / 3."""
    t_limit: float | None = None
    """Default largest torque (feed-forward sent, and measured before a saturation stop) (N m); None: t_max."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "reply_format", ReplyFormat(self.reply_format))
        for name, fallback in (
            ("kp_limit", self.kp_max / 5),
            ("kd_limit", self.kd_max / 2),
            ("v_limit", self.v_max / 3),
            ("t_limit", self.t_max),
        ):
            if getattr(self, name) is None:
                object.__setattr__(self, name, float(fallback))
        for name in (
            "p_max",
            "v_max",
            "t_max",
            "kp_max",
            "kd_max",
            "kp_limit",
            "kd_limit",
            "v_limit",
            "t_limit",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"ServoModel {self.name!r}: {name} must be a positive number, got {value!r}")
        for limit, rng in (
            ("kp_limit", "kp_max"),
            ("kd_limit", "kd_max"),
            ("v_limit", "v_max"),
            ("t_limit", "t_max"),
        ):
            if getattr(self, limit) > getattr(self, rng):
                raise ValueError(
                    f"ServoModel {self.name!r}: {limit} {getattr(self, limit)} exceeds the field range {rng} "
                    f"{getattr(self, rng)}"
                )

    @functools.cached_property
    def position(self) -> FieldRange:
        return FieldRange(-self.p_max, self.p_max, 16)

    @functools.cached_property
    def velocity(self) -> FieldRange:
        return FieldRange(-self.v_max, self.v_max, 12)

    @functools.cached_property
    def kp(self) -> FieldRange:
        return FieldRange(0.0, self.kp_max, 12)

    @functools.cached_property
    def kd(self) -> FieldRange:
        return FieldRange(0.0, self.kd_max, 12)

    @functools.cached_property
    def torque(self) -> FieldRange:
        return FieldRange(-self.t_max, self.t_max, 12)

    @property
    def reply_length(self) -> int:
        """Bytes in this servo's reply frame."""
        return self.reply_format.reply_length


SERVO_MODELS: dict[str, ServoModel] = {
    # Damiao's default PMAX/VMAX/TMAX for the DM-J4310-2EC (stored in the servo, settable with its tool);
    # limits: 7 N m peak torque, 200 rpm (21 rad/s) no-load.
    "DM4310": ServoModel(
        "DM4310",
        p_max=12.5,
        v_max=30.0,
        t_max=10.0,
        reply_format=ReplyFormat.DAMIAO,
        kp_limit=100.0,
        kd_limit=2.5,
        v_limit=10.0,
        t_limit=7.0,
    ),
    # Damiao DM-J8009P-2EC (default PMAX/VMAX/TMAX): 40 N m peak, enough for the simulated snake's 20 N m servos.
    "DM8009": ServoModel(
        "DM8009",
        p_max=12.5,
        v_max=45.0,
        t_max=54.0,
        reply_format=ReplyFormat.DAMIAO,
        kp_limit=100.0,
        kd_limit=2.5,
        v_limit=10.0,
        t_limit=40.0,
    ),
    # CubeMars AK80-6 in MIT mode (AK series manual V1.0.8 and TMotorCANControl: P 12.5, V 76, T 12).
    "AK80-6": ServoModel(
        "AK80-6",
        p_max=12.5,
        v_max=76.0,
        t_max=12.0,
        reply_format=ReplyFormat.CUBEMARS,
        kp_limit=100.0,
        kd_limit=2.5,
        v_limit=10.0,
        t_limit=12.0,
    ),
    # CubeMars AK80-9 (TMotorCANControl: P 12.5, V 50, T 18).
    "AK80-9": ServoModel(
        "AK80-9",
        p_max=12.5,
        v_max=50.0,
        t_max=18.0,
        reply_format=ReplyFormat.CUBEMARS,
        kp_limit=100.0,
        kd_limit=2.5,
        v_limit=10.0,
        t_limit=18.0,
    ),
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
    """Rotor (motor winding) temperature (degC): damiao and cubemars layouts."""
    error_code: int | None = None
    """Error code (:class:`AkFault`), cubemars layout only."""


def encode_command(cmd: MitCommand, model: ServoModel) -> bytes:
    """The 8 payload bytes of ``cmd``, clamped into ``model``'s ranges. Raises :class:`InvalidCommand`."""
    return encode_command_values(cmd.position, cmd.velocity, cmd.kp, cmd.kd, cmd.torque, model)


def encode_command_values(
    position: float, velocity: float, kp: float, kd: float, torque: float, model: ServoModel
) -> bytes:
    """:func:`encode_command` of ``MitCommand(position, velocity, kp, kd, torque)``, without building the
    command object (the servo bus encodes every joint twice a tick)."""
    p = float_to_uint(position, model.position)
    v = float_to_uint(velocity, model.velocity)
    kp = float_to_uint(kp, model.kp)
    kd = min(float_to_uint(kd, model.kd), _KD_CODE_CAP)
    t = float_to_uint(torque, model.torque)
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
    return encode_reply_values(
        reply.servo_id, reply.position, reply.velocity, reply.torque, reply.status, reply.t_mos, reply.t_rotor,
        reply.error_code, model,
    )  # fmt: skip


def encode_reply_values(
    servo_id: int,
    position: float,
    velocity: float,
    torque: float,
    status: ServoStatus,
    t_mos: float | None,
    t_rotor: float | None,
    error_code: int | None,
    model: ServoModel,
) -> bytes:
    """:func:`encode_reply` of ``MitReply(servo_id, position, ...)``, without building the reply object (the
    simulated servos answer every command, 16 times a tick)."""
    p = float_to_uint(position, model.position)
    v = float_to_uint(velocity, model.velocity)
    t = float_to_uint(torque, model.torque)
    body = (p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF)
    if model.reply_format is not ReplyFormat.DAMIAO:
        if not 0 <= servo_id <= 0xFF:
            raise ValueError(f"servo id {servo_id} does not fit a byte")
        if model.reply_format is ReplyFormat.CLASSIC:
            return bytes((servo_id, *body))
        code = error_code or 0
        if not 0 <= code <= 0xFF:
            raise ValueError(f"error code {code} does not fit a byte")
        return bytes((servo_id, *body, _clamp_temperature(t_rotor), code))
    head = ((0 if status is ServoStatus.UNKNOWN else int(status)) << 4) | (servo_id & 0xF)
    return bytes((head, *body, _clamp_temperature(t_mos), _clamp_temperature(t_rotor)))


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
    if model.reply_format is ReplyFormat.CUBEMARS:
        return MitReply(data[0], position, velocity, torque, t_rotor=float(data[6]), error_code=data[7])
    return MitReply(
        servo_id=data[0] & 0xF,
        position=position,
        velocity=velocity,
        torque=torque,
        status=ServoStatus.from_code(data[0] >> 4),
        t_mos=float(data[6]),
        t_rotor=float(data[7]),
    )


def names_servo(data: bytes | bytearray, model: ServoModel, can_id: int) -> bool:
    """True if a reply payload of ``model``'s layout has the right length and names servo ``can_id``: the
    id byte for the cubemars and classic layouts, its low nibble (all the layout holds) for damiao."""
    if len(data) != model.reply_length:
        return False
    if model.reply_format is ReplyFormat.DAMIAO:
        return data[0] & 0xF == can_id & 0xF
    return data[0] == can_id
