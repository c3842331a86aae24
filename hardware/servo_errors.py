"""Exceptions of the CAN servo layer, one hierarchy under :class:`ServoError`.

Catch :class:`ServoError` to handle everything the servo layer raises. Per-servo problems found during a
control tick (a missing reply, a malformed frame, a fault status) are *reported* by
:meth:`ServoBus.cycle <snaketrack.hardware.servo_bus.ServoBus.cycle>` in ``Feedback.errors`` as instances
of these classes, and *raised* by the safety layer (:mod:`snaketrack.hardware.safety`) according to its
policy, after it has turned the torque off.
"""

from __future__ import annotations


class ServoError(Exception):
    """Base class of every error of the servo layer."""

    def __init__(self, message: str, *, joint: str | None = None) -> None:
        super().__init__(message)
        self.joint = joint
        """Name of the joint concerned ("j1".."j8"), or None when the error is not about one joint."""


class ConfigError(ServoError, ValueError):
    """The servo configuration (TOML joint map) is invalid. The message names the field to fix."""


class InvalidCommand(ServoError, ValueError):
    """A command value was rejected before anything was sent (NaN, inf, wrong shape)."""


class ServoTimeout(ServoError, TimeoutError):
    """A servo did not answer within the timeout (dropped, delayed or silent)."""


class StaleFeedback(ServoError):
    """A servo's last valid reply is older than the safety layer allows."""


class ServoFault(ServoError):
    """A servo reported a fault status (over-current, over-temperature, comms lost, ...)."""

    def __init__(
        self,
        message: str,
        *,
        joint: str | None = None,
        status: int | None = None,
        error_code: int | None = None,
    ) -> None:
        super().__init__(message, joint=joint)
        self.status = status
        """The raw status code the servo reported (see ``mit_protocol.ServoStatus``), or None."""
        self.error_code = error_code
        """The error code a CubeMars servo reported (see ``mit_protocol.AkFault``), or None."""


class JointOutOfRange(ServoError):
    """A joint's measured position is beyond its limits plus ``safety.position_margin_rad``."""


class JointOverspeed(ServoError):
    """A joint's measured speed exceeded ``safety.max_velocity_rad_s`` (a runaway, a slipping load, or a
    servo whose velocity range differs from the joint map)."""


class TorqueSaturated(ServoError):
    """A joint's measured torque stayed at its limit for longer than ``safety.max_saturation_s``."""


class OverTemperature(ServoError):
    """A servo's temperature reached ``safety.temperature_stop_c`` (a warning is logged at
    ``safety.temperature_warn_c`` first)."""

    def __init__(self, message: str, *, joint: str | None = None, temperature_c: float | None = None) -> None:
        super().__init__(message, joint=joint)
        self.temperature_c = temperature_c
        """The temperature that tripped the stop (degC)."""


class ConfigMismatch(ServoError):
    """A servo's own settings (a register read back at start-up, or a scaling register re-read during a run)
    differ from the joint map; enabling is refused, or the run stops, because every frame would be
    mis-scaled or mis-routed. The message names the register."""

    def __init__(self, message: str, *, joint: str | None = None, register: str | None = None) -> None:
        super().__init__(message, joint=joint)
        self.register = register
        """Name of the register that differs (e.g. "PMAX"), or None."""


class MalformedFrame(ServoError):
    """A received frame could not be decoded: wrong length or wrong layout."""


class UnknownServoId(MalformedFrame):
    """A reply names a servo id that is not in the joint map (wiring or configuration mismatch)."""


class BusSendError(ServoError):
    """The CAN interface refused to send a frame (bus-off, TX buffer full, interface down)."""


class BusUnavailable(ServoError):
    """The CAN interface could not be opened (down, missing, no permission): bad input to a command, nothing
    was sent (exit code 2). The message says what to check."""


class BusClosed(ServoError):
    """The bus was used after :meth:`shutdown`."""


class EmergencyStop(ServoError):
    """The emergency stop is latched (by the user, the host watchdog or a fault); torque is off."""


class NotEnabled(ServoError):
    """Joint commands were sent while the servos are disabled; call ``enable()`` first."""
