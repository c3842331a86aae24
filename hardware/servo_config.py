"""The joint map: which CAN servo drives which joint, and how; loaded from a TOML file.

``servos.toml`` next to this module describes the 8-joint snake (j1 head .. j8 tail, CAN ids 1..8, reply
ids 0x11..0x18, limits +-pi/2 rad). Joint space is what the policy and the MuJoCo model use; servo space is what the servo's
encoder reads. They are related per joint by ``servo = sign * joint + offset_rad``.

File layout (every table but ``[[joints]]`` is optional; ``[defaults]`` fills fields a joint leaves out)::

    [bus]       interface, channel, bitrate, host_id, reply_timeout_s, late_reply_s
    [safety]    max_step_rad, max_missed_replies, max_reply_age_s, host_watchdog_s, max_invalid_ticks, position_margin_rad,
                max_velocity_rad_s, max_saturation_s, saturation_fraction, temperature_warn_c, temperature_stop_c, servo_timeout_s,
                register_check_every
    [models.NAME]  p_max, v_max, t_max, kp_max, kd_max, reply_format, kp_limit, kd_limit, v_limit, t_limit
                (adds or overrides a preset)
    [defaults]  model, sign, offset_rad, lower_rad, upper_rad, kp, kd, reply_id, kp_limit, kd_limit,
                velocity_limit_rad_s, torque_limit_nm
    [[joints]]  name, can_id, and any field of [defaults]

Routing: a reply is credited to a joint only if it arrives on that joint's reply id *and* names the
joint's servo id (the id byte; its low nibble for Damiao, which is all that layout holds). The checks
below make that unambiguous: joints sharing a reply id must be of one reply layout with distinguishable
ids, no reply id may be another servo's command id (that servo would take the reply for a command), and
0x7FF is the Damiao register id.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: same API from the tomli backport
    import tomli as tomllib

from snaketrack.hardware.damiao_registers import REGISTER_FRAME_ID
from snaketrack.hardware.mit_protocol import SERVO_MODELS, ReplyFormat, ServoModel
from snaketrack.hardware.servo_errors import ConfigError
from snaketrack.task import TASK

DEFAULT_CONFIG_NAME = "servos.toml"
"""The packaged joint map of the snake, loaded when no path is given."""

INTERFACES = ("virtual", "socketcan")
"""python-can interfaces this layer is tested with."""

MAX_MISSED_REPLIES_LIMIT = 1000
"""Largest ``safety.max_missed_replies`` accepted: above it a silent servo would go unnoticed for many
seconds at any control rate (a typo, not a setting)."""


@dataclass(frozen=True)
class BusConfig:
    """Which CAN bus to open and how long to wait on it."""

    interface: str = "virtual"
    """python-can interface: "virtual" (in-process, tests and demo) or "socketcan" (a real robot)."""
    channel: str = "snaketrack"
    """Channel name: any name for virtual (buses on the same name see each other), "can0" for socketcan."""
    bitrate: int = 1_000_000
    """Bit/s. SocketCAN takes it from ``ip link set can0 type can bitrate ...``, not from here."""
    host_id: int = 0x00
    """The host's CAN id: where Damiao and classic servos reply when a joint sets no ``reply_id``."""
    reply_timeout_s: float = 0.005
    """How long one control tick waits for all replies (s). Must be below the control period."""
    late_reply_s: float | None = None
    """How long after an exchange's reply timeout a missing reply may still turn up (s); None: half of
    ``reply_timeout_s``. Until then no reply of that joint is trusted (each is dropped and counted in
    ``BusStats.late_replies``): the MIT protocol has no sequence number, and a late reply to the previous
    command would otherwise be taken as fresh. A reply later than that is indistinguishable from a fresh
    one; keep it above the worst reply latency of the bus. At 100 Hz with the 5 ms timeout the window ends
    before the next tick, so a lost reply costs one tick."""

    @property
    def late_reply_window_s(self) -> float:
        """``late_reply_s`` with its default applied (s)."""
        return self.reply_timeout_s / 2 if self.late_reply_s is None else self.late_reply_s


@dataclass(frozen=True)
class SafetyConfig:
    """Host-side safety limits (see :mod:`snaketrack.hardware.safety`)."""

    max_step_rad: float = 0.05
    """Largest change of a joint target from one tick to the next (rad/tick); 5 rad/s at 100 Hz."""
    max_missed_replies: int = 2
    """The stale-feedback bound: a joint that gave no valid reply in more than this many exchanges in a row
    (no reply, a late, malformed or unsent one) is stale: torque off, :class:`StaleFeedback`. Counted in
    exchanges, not seconds: a host that stalls between two ticks still sends and reads when it resumes, so
    it misses nothing, while a silent servo misses every exchange. The deploy loop runs two exchanges a tick
    (the fresh-feedback read and the command), so 2 tolerates one lost reply (which can cost two exchanges:
    see ``BusConfig.late_reply_s``) and stops on a silent servo in the next tick. An integer >= 0."""
    max_reply_age_s: float = 1.0
    """Backstop only (s): a joint whose last valid reply is older than this is stale too. The bound is
    ``max_missed_replies``; this catches a joint whose few missed exchanges are far apart (a loop running
    much slower than the servos' timeouts assume). Keep it generous: this host was seen to stall for
    0.2-3 s under load, and a wall-clock bound near a control period would stop runs a slow host could have
    finished (``inf`` turns it off). Must exceed ``bus.reply_timeout_s``."""
    host_watchdog_s: float = 0.2
    """Torque off if the control loop does not call ``cycle()`` for this long (s) while enabled."""
    max_invalid_ticks: int = 5
    """Consecutive ticks a joint's target may be NaN/inf (the last target is held) before torque off."""
    position_margin_rad: float = 0.2
    """A measured joint position beyond its limits by more than this (rad) stops: :class:`JointOutOfRange`."""
    max_velocity_rad_s: float = 20.0
    """A measured joint speed above this (rad/s) stops: :class:`JointOverspeed`. The host commands at most
    ``max_step_rad`` per tick (5 rad/s at 100 Hz)."""
    max_saturation_s: float = 0.5
    """A measured torque at its limit (``saturation_fraction`` of the joint's ``torque_limit_nm``) for
    longer than this (s) stops: :class:`TorqueSaturated`."""
    saturation_fraction: float = 0.95
    """Share of the joint's torque limit that counts as "at the limit"."""
    temperature_warn_c: float = 60.0
    """A servo temperature (the hotter of MOSFET and rotor) at or above this (degC) logs a warning."""
    temperature_stop_c: float = 75.0
    """... and at or above this (degC) stops: :class:`OverTemperature`."""
    servo_timeout_s: float = 0.1
    """The servos' own watchdog, written at start-up where the family has one (Damiao TIMEOUT register): a
    servo that hears no command for this long (s) goes limp by itself, even if the host died."""
    register_check_every: int = 1
    """Damiao servos: re-read one scaling register (PMAX, VMAX, TMAX in turn) of every joint once every this
    many control ticks, in the slack after the tick's command, and stop on a value that differs from the
    joint map (:mod:`~snaketrack.hardware.register_watch`); 0: never. 1 reads a changed register within 3
    ticks for 16 more frames a tick. An integer >= 0."""


@dataclass(frozen=True)
class JointConfig:
    """One joint and the servo that drives it."""

    name: str
    """Joint name as in the MuJoCo model: "j1" (head) .. "j8" (tail)."""
    can_id: int
    """The servo's CAN id (commands are sent to it; replies name it)."""
    model: ServoModel
    """Field ranges and reply layout of the servo."""
    sign: int = 1
    """+1 or -1: servo direction relative to the joint's positive direction."""
    offset_rad: float = 0.0
    """Servo position (rad) at joint position zero."""
    lower_rad: float = -TASK.joint_limit_rad
    """Lowest joint position the host will command (rad, joint space)."""
    upper_rad: float = TASK.joint_limit_rad
    """Highest joint position the host will command (rad, joint space)."""
    kp: float = 20.0
    """Position gain sent with every command (N m/rad)."""
    kd: float = 0.5
    """Velocity gain sent with every command (N m s/rad)."""
    reply_id: int | None = None
    """CAN id this servo replies on (Damiao MST_ID); None: the family's default, ``bus.host_id`` for
    Damiao and classic servos, the servo's own id for CubeMars (0x00 + drive id). See ``ServoConfig.reply_id_of``."""
    kp_limit: float | None = None
    """Largest kp the safety guard sends (N m/rad); None: the model's ``kp_limit``."""
    kd_limit: float | None = None
    """Largest kd the safety guard sends (N m s/rad); None: the model's ``kd_limit``."""
    velocity_limit_rad_s: float | None = None
    """Largest velocity feed-forward magnitude the safety guard sends (rad/s); None: the model's ``v_limit``."""
    torque_limit_nm: float | None = None
    """Largest torque feed-forward magnitude the safety guard sends, and the measured torque that counts as
    saturated (N m); None: the model's ``t_limit``."""

    def __post_init__(self) -> None:
        for name, fallback in (
            ("kp_limit", self.model.kp_limit),
            ("kd_limit", self.model.kd_limit),
            ("velocity_limit_rad_s", self.model.v_limit),
            ("torque_limit_nm", self.model.t_limit),
        ):
            if getattr(self, name) is None:
                object.__setattr__(self, name, float(fallback))

    def to_servo(self, joint_rad: float) -> float:
        """Joint position (rad) -> servo position (rad)."""
        return self.sign * joint_rad + self.offset_rad

    def to_joint(self, servo_rad: float) -> float:
        """Servo position (rad) -> joint position (rad)."""
        return self.sign * (servo_rad - self.offset_rad)


@dataclass(frozen=True)
class ServoConfig:
    """The whole servo layer's configuration: bus, safety limits, joints in joint order (head to tail)."""

    joints: tuple[JointConfig, ...]
    bus: BusConfig = BusConfig()
    safety: SafetyConfig = SafetyConfig()

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def num_joints(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def lower_rad(self) -> np.ndarray:
        """Lower joint limits (rad), shape (num_joints,). A fresh array on every call."""
        return np.array([j.lower_rad for j in self.joints])

    @property
    def upper_rad(self) -> np.ndarray:
        """Upper joint limits (rad), shape (num_joints,). A fresh array on every call."""
        return np.array([j.upper_rad for j in self.joints])

    @property
    def signs(self) -> np.ndarray:
        """Per-joint sign (+1/-1), shape (num_joints,)."""
        return np.array([float(j.sign) for j in self.joints])

    @property
    def offsets_rad(self) -> np.ndarray:
        """Per-joint servo offset (rad), shape (num_joints,)."""
        return np.array([j.offset_rad for j in self.joints])

    def reply_id_of(self, joint: JointConfig) -> int:
        """The CAN id ``joint``'s servo replies on (its ``reply_id``, or its family's default)."""
        if joint.reply_id is not None:
            return joint.reply_id
        if joint.model.reply_format is ReplyFormat.CUBEMARS:
            return joint.can_id
        return self.bus.host_id

    @property
    def reply_ids(self) -> tuple[int, ...]:
        """Each joint's reply id, joint order."""
        return tuple(self.reply_id_of(j) for j in self.joints)

    def limit_array(self, name: str) -> np.ndarray:
        """One per-joint limit (``kp_limit``, ``kd_limit``, ``velocity_limit_rad_s``, ``torque_limit_nm``) as
        an array, shape (num_joints,)."""
        return np.array([float(getattr(j, name)) for j in self.joints])

    def joint_to_servo(self, joint_rad: np.ndarray) -> np.ndarray:
        """Joint positions (rad, joint order) -> servo positions (rad). Shape (num_joints,)."""
        return self.signs * np.asarray(joint_rad, dtype=float) + self.offsets_rad

    def servo_to_joint(self, servo_rad: np.ndarray) -> np.ndarray:
        """Servo positions (rad) -> joint positions (rad, joint order). Shape (num_joints,)."""
        return self.signs * (np.asarray(servo_rad, dtype=float) - self.offsets_rad)

    def replace(
        self, *, bus: dict[str, Any] | None = None, safety: dict[str, Any] | None = None
    ) -> ServoConfig:
        """A validated copy with some fields of :class:`BusConfig` and :class:`SafetyConfig` changed, e.g.
        ``replace(bus={"channel": "test-1", "reply_timeout_s": 0.1}, safety={"max_reply_age_s": 0.3})``."""
        return dataclasses.replace(
            self,
            bus=dataclasses.replace(self.bus, **(bus or {})),
            safety=dataclasses.replace(self.safety, **(safety or {})),
        )

    def replace_bus(self, **changes: Any) -> ServoConfig:
        """A copy with some :class:`BusConfig` fields changed, e.g. ``replace_bus(channel="test-1")``."""
        return self.replace(bus=changes)

    def replace_safety(self, **changes: Any) -> ServoConfig:
        """A copy with some :class:`SafetyConfig` fields changed."""
        return self.replace(safety=changes)


def _validate(cfg: ServoConfig) -> None:
    if not cfg.joints:
        raise ConfigError("the joint map has no joints: add [[joints]] tables")
    names = [j.name for j in cfg.joints]
    ids = [j.can_id for j in cfg.joints]
    if len(set(names)) != len(names):
        raise ConfigError(f"joint names must be unique, got {names}")
    if len(set(ids)) != len(ids):
        raise ConfigError(f"CAN ids must be unique, got {ids}")
    if cfg.bus.interface not in INTERFACES:
        raise ConfigError(f"bus.interface must be one of {INTERFACES}, got {cfg.bus.interface!r}")
    if not 0 <= cfg.bus.host_id <= 0x7FF:
        raise ConfigError(f"bus.host_id must be an 11-bit CAN id, got {cfg.bus.host_id}")
    if cfg.bus.host_id in ids:
        raise ConfigError(f"bus.host_id 0x{cfg.bus.host_id:X} is also a servo's CAN id; pick another")
    if not 0 < cfg.bus.reply_timeout_s < 1:
        raise ConfigError(f"bus.reply_timeout_s must be in (0, 1) s, got {cfg.bus.reply_timeout_s}")
    s = cfg.safety
    if not (
        s.max_step_rad > 0 and s.max_reply_age_s > 0 and s.host_watchdog_s > 0 and s.max_invalid_ticks >= 0
    ):
        raise ConfigError(f"safety limits must be positive, got {s}")
    if isinstance(s.max_missed_replies, bool) or not isinstance(s.max_missed_replies, int | np.integer):
        raise ConfigError(
            f"safety.max_missed_replies must be a whole number of exchanges (an integer >= 0), got "
            f"{s.max_missed_replies!r}"
        )
    if not 0 <= s.max_missed_replies <= MAX_MISSED_REPLIES_LIMIT:
        raise ConfigError(
            f"safety.max_missed_replies must be in 0..{MAX_MISSED_REPLIES_LIMIT} exchanges, got "
            f"{s.max_missed_replies} (0: any missed reply stops; 2: one tick of the deploy loop)"
        )
    if (
        isinstance(s.register_check_every, bool)
        or not isinstance(s.register_check_every, int | np.integer)
        or s.register_check_every < 0
    ):
        raise ConfigError(
            f"safety.register_check_every must be a whole number of ticks (an integer >= 0; 0: never), got "
            f"{s.register_check_every!r}"
        )
    if s.max_reply_age_s <= cfg.bus.reply_timeout_s:
        raise ConfigError(
            f"safety.max_reply_age_s ({s.max_reply_age_s} s) must exceed bus.reply_timeout_s "
            f"({cfg.bus.reply_timeout_s} s): one late reply would otherwise make every joint stale"
        )
    if not (
        s.position_margin_rad >= 0
        and s.max_velocity_rad_s > 0
        and s.max_saturation_s > 0
        and 0 < s.saturation_fraction <= 1
        and s.temperature_warn_c <= s.temperature_stop_c
        and s.servo_timeout_s > 0
    ):
        raise ConfigError(
            f"safety: position_margin_rad >= 0, max_velocity_rad_s > 0, max_saturation_s > 0, "
            f"saturation_fraction in (0, 1], "
            f"temperature_warn_c <= temperature_stop_c and servo_timeout_s > 0 are required, got {s}"
        )
    if s.servo_timeout_s <= cfg.bus.reply_timeout_s:
        raise ConfigError(
            f"safety.servo_timeout_s ({s.servo_timeout_s} s) must exceed bus.reply_timeout_s "
            f"({cfg.bus.reply_timeout_s} s): a tick that waits out a missing reply would trip every servo"
        )
    if cfg.bus.late_reply_s is not None and not 0 <= cfg.bus.late_reply_s < 1:
        raise ConfigError(f"bus.late_reply_s must be in [0, 1) s, got {cfg.bus.late_reply_s}")
    _validate_routing(cfg)
    for j in cfg.joints:
        where = f"joint {j.name!r}"
        if not 1 <= j.can_id <= 0x7FF:
            raise ConfigError(f"{where}: can_id must be in 1..0x7FF, got {j.can_id}")
        if j.sign not in (1, -1):
            raise ConfigError(f"{where}: sign must be 1 or -1, got {j.sign}")
        values = (j.offset_rad, j.lower_rad, j.upper_rad, j.kp, j.kd)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"{where}: offset, limits and gains must be finite numbers")
        if not j.lower_rad < j.upper_rad:
            raise ConfigError(f"{where}: lower_rad {j.lower_rad} must be below upper_rad {j.upper_rad}")
        for limit in (j.lower_rad, j.upper_rad):
            if abs(j.to_servo(limit)) > j.model.p_max:
                raise ConfigError(
                    f"{where}: limit {limit} rad maps to servo position {j.to_servo(limit):.3f} rad, outside "
                    f"the {j.model.name}'s +-{j.model.p_max} rad; narrow the limits or change offset_rad"
                )
        if not (0 <= j.kp <= j.model.kp_max and 0 <= j.kd <= j.model.kd_max):
            raise ConfigError(f"{where}: kp/kd must be within [0, {j.model.kp_max}] / [0, {j.model.kd_max}]")
        for name, rng in (
            ("kp_limit", j.model.kp_max),
            ("kd_limit", j.model.kd_max),
            ("velocity_limit_rad_s", j.model.v_max),
            ("torque_limit_nm", j.model.t_max),
        ):
            value = getattr(j, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and 0 < value <= rng):
                raise ConfigError(
                    f"{where}: {name} must be in (0, {rng}] (the {j.model.name}'s range), got {value}"
                )
        if j.kp > j.kp_limit or j.kd > j.kd_limit:
            raise ConfigError(
                f"{where}: kp {j.kp} / kd {j.kd} exceed kp_limit {j.kp_limit} / kd_limit {j.kd_limit}; raise the "
                f"limits or lower the gains"
            )


def _validate_routing(cfg: ServoConfig) -> None:
    ids = {j.can_id for j in cfg.joints}
    groups: dict[int, list[JointConfig]] = {}
    for j in cfg.joints:
        rid = cfg.reply_id_of(j)
        where = f"joint {j.name!r}"
        if not 0 <= rid <= 0x7FF:
            raise ConfigError(f"{where}: reply_id must be an 11-bit CAN id, got {rid}")
        if rid == REGISTER_FRAME_ID:
            raise ConfigError(f"{where}: reply_id 0x7FF is the Damiao register id; pick another")
        if rid in ids and rid != j.can_id:
            raise ConfigError(
                f"{where}: reply_id 0x{rid:X} is another servo's command id: that servo would take every reply "
                f"for a command; pick another"
            )
        if j.model.reply_format is not ReplyFormat.DAMIAO and j.can_id > 0xFF:
            raise ConfigError(f"{where}: {j.model.reply_format.value} replies name the servo in one byte; "
                              f"can_id must be <= 0xFF, got 0x{j.can_id:X}")  # fmt: skip
        groups.setdefault(rid, []).append(j)
    for rid, members in groups.items():
        formats = {m.model.reply_format for m in members}
        names = [m.name for m in members]
        if len(formats) > 1:
            raise ConfigError(
                f"joints {names} share reply id 0x{rid:X} but reply in different layouts "
                f"({sorted(f.value for f in formats)}): a reply could be credited to the wrong joint; give each "
                f"servo its own reply id (Damiao MST_ID)"
            )
        keys = [m.can_id & 0xF if m.model.reply_format is ReplyFormat.DAMIAO else m.can_id for m in members]
        if len(set(keys)) != len(keys):
            raise ConfigError(
                f"joints {names} share reply id 0x{rid:X} and their replies cannot be told apart (Damiao replies "
                f"name a servo by the low 4 bits of its id; these collide: {[m.can_id for m in members]}); give "
                f"each servo its own reply id"
            )


_JOINT_FIELDS = {
    "model", "sign", "offset_rad", "lower_rad", "upper_rad", "kp", "kd", "reply_id", "kp_limit", "kd_limit",
    "velocity_limit_rad_s", "torque_limit_nm",
}  # fmt: skip
_MODEL_FIELDS = {
    "p_max", "v_max", "t_max", "kp_max", "kd_max", "reply_format", "kp_limit", "kd_limit", "v_limit", "t_limit",
}  # fmt: skip


def _check_keys(table: dict[str, Any], allowed: set[str], where: str) -> None:
    unknown = set(table) - allowed
    if unknown:
        raise ConfigError(f"{where}: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")


_NUMBER_FIELDS = {"can_id", "reply_id"}
"""Joint fields without a numeric default that must still be numbers."""
_INTEGER_FIELDS = {
    "can_id", "reply_id", "sign", "host_id", "bitrate", "max_missed_replies", "max_invalid_ticks",
    "register_check_every",
}  # fmt: skip
"""Fields that take whole numbers only (ids, counts)."""


def _check_types(table: dict[str, Any], cls: type, where: str) -> None:
    """Raise ConfigError naming the field when a value's type does not fit the field: a number where the field
    holds a number (``reply_timeout_s = "fast"``, ``can_id = "four"``), text where it holds text."""
    defaults = {f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}
    for key, value in table.items():
        default = defaults.get(key)
        wants_number = key in _NUMBER_FIELDS or (
            isinstance(default, int | float) and not isinstance(default, bool)
        )
        if wants_number and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise ConfigError(f"{where}: {key} = {value!r} should be a number")
        if key in _INTEGER_FIELDS and not isinstance(value, bool) and not isinstance(value, int):
            raise ConfigError(
                f"{where}: {key} must be a whole number (an integer, e.g. 5 or 0x15), got {value!r}"
            )
        if isinstance(default, str) and not isinstance(value, str):
            raise ConfigError(f"{where}: {key} = {value!r} should be text")


def parse_servo_config(data: dict[str, Any]) -> ServoConfig:
    """Build a :class:`ServoConfig` from parsed TOML. Raises :class:`ConfigError` naming the bad field."""
    _check_keys(data, {"bus", "safety", "models", "defaults", "joints"}, "top level")
    bus_fields = {f.name for f in dataclasses.fields(BusConfig)}
    safety_fields = {f.name for f in dataclasses.fields(SafetyConfig)}
    _check_keys(data.get("bus", {}), bus_fields, "[bus]")
    _check_keys(data.get("safety", {}), safety_fields, "[safety]")
    _check_types(data.get("bus", {}), BusConfig, "[bus]")
    _check_types(data.get("safety", {}), SafetyConfig, "[safety]")
    models = dict(SERVO_MODELS)
    for name, table in data.get("models", {}).items():
        _check_keys(table, _MODEL_FIELDS, f"[models.{name}]")
        base = dataclasses.asdict(models[name]) if name in models else {}
        base.update(table, name=name)
        try:
            models[name] = ServoModel(**base)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"[models.{name}]: {exc}") from exc
    defaults = data.get("defaults", {})
    _check_keys(defaults, _JOINT_FIELDS, "[defaults]")
    _check_types(defaults, JointConfig, "[defaults]")
    joints = []
    for i, table in enumerate(data.get("joints", [])):
        _check_keys(table, _JOINT_FIELDS | {"name", "can_id"}, f"[[joints]] #{i + 1}")
        _check_types(table, JointConfig, f"[[joints]] #{i + 1}")
        fields = {**defaults, **table}
        model_name = fields.pop("model", "DM4310")
        if model_name not in models:
            raise ConfigError(
                f"[[joints]] #{i + 1}: unknown servo model {model_name!r}; known: {sorted(models)}"
            )
        try:
            joints.append(JointConfig(model=models[model_name], **fields))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"[[joints]] #{i + 1}: {exc}") from exc
    try:
        return ServoConfig(
            joints=tuple(joints),
            bus=BusConfig(**data.get("bus", {})),
            safety=SafetyConfig(**data.get("safety", {})),
        )
    except (TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(
            f"servo map: {type(exc).__name__}: {exc}; check the values' types against servos.toml"
        ) from exc


def load_servo_config(path: str | Path | None = None) -> ServoConfig:
    """Load a joint map from ``path``, or the packaged ``servos.toml`` when ``path`` is None."""
    if path is None:
        text = resources.files("snaketrack.hardware").joinpath(DEFAULT_CONFIG_NAME).read_text()
    else:
        text = _read_text(Path(path))
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path or DEFAULT_CONFIG_NAME}: {exc}") from exc
    if path is None:
        return parse_servo_config(data)
    try:
        return parse_servo_config(data)
    except ConfigError as exc:  # name the file: the message is about one of its fields
        raise ConfigError(f"servo map {path}: {exc}") from None


def _read_text(path: Path) -> str:
    """The joint map file's text; :class:`ConfigError` saying what is wrong with the path otherwise."""
    if path.is_dir():
        raise ConfigError(f"servo map {path} is a directory; give the path of a servos.toml file")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"servo map {path} does not exist; give the path of a servos.toml file") from None
    except OSError as exc:
        raise ConfigError(f"servo map {path} cannot be read: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"servo map {path} is not a text TOML file (byte 0x{data[exc.start]:02X} at offset {exc.start} is "
            f"not UTF-8); give the path of a servos.toml (`snaketrack servos --help` shows the layout)"
        ) from None
