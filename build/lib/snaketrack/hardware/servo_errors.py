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

    def __init__(self, message: str, *, joint: str | None = None, status: int | None = None) -> None:
        super().__init__(message, joint=joint)
        self.status = status
        """The raw status code the servo reported (see ``mit_protocol.ServoStatus``)."""


class MalformedFrame(ServoError):
    """A received frame could not be decoded: wrong length or wrong layout."""


class UnknownServoId(MalformedFrame):
    """A reply names a servo id that is not in the joint map (wiring or configuration mismatch)."""


class BusSendError(ServoError):
    """The CAN interface refused to send a frame (bus-off, TX buffer full, interface down)."""


class BusClosed(ServoError):
    """The bus was used after :meth:`shutdown`."""


class EmergencyStop(ServoError):
    """The emergency stop is latched (by the user, the host watchdog or a fault); torque is off."""


class NotEnabled(ServoError):
    """Joint commands were sent while the servos are disabled; call ``enable()`` first."""
