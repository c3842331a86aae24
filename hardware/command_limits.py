"""Per-joint limits on the commanded gains and feed-forwards (pure, no I/O).

The codec keeps every field inside the servo's *range* (DM8009: kp 500 N m/rad, 54 N m); these are the
joint map's *limits* (``JointConfig.kp_limit``, ``kd_limit``, ``velocity_limit_rad_s``, ``torque_limit_nm``),
far below the ranges. A value beyond its limit is clamped to it, counted per field, and logged (a warning
the first time a joint's field is clamped, then at debug level, so that a policy pinned at a limit cannot
flood the log at 100 Hz).
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass

import numpy as np

from snaketrack.hardware.servo_errors import InvalidCommand

log = logging.getLogger(__name__)

FIELDS = ("kp", "kd", "velocity_rad_s", "torque_nm")
"""The limited command fields, as ``ServoBus.cycle`` names its keyword arguments."""


@dataclass(frozen=True)
class ClampEvent:
    """One command field of one joint clamped to its limit."""

    joint: str
    field: str
    """One of :data:`FIELDS`."""
    requested: float
    sent: float


class CommandLimits:
    """Clamps kp, kd (to [0, limit]) and velocity / torque feed-forward (to [-limit, limit]) per joint.
    Arrays: shape (num_joints,), joint order; units N m/rad, N m s/rad, rad/s, N m."""

    def __init__(
        self,
        joint_names: tuple[str, ...],
        kp_limit: np.ndarray,
        kd_limit: np.ndarray,
        velocity_limit_rad_s: np.ndarray,
        torque_limit_nm: np.ndarray,
    ) -> None:
        self.joint_names = tuple(joint_names)
        self.limits = {
            "kp": np.array(kp_limit, dtype=float),
            "kd": np.array(kd_limit, dtype=float),
            "velocity_rad_s": np.array(velocity_limit_rad_s, dtype=float),
            "torque_nm": np.array(torque_limit_nm, dtype=float),
        }
        self.counts: Counter[str] = Counter()
        """Clamped values per field since construction (one per joint and tick)."""
        self.last_events: tuple[ClampEvent, ...] = ()
        """The clamps of the last :meth:`apply`."""
        self._warned: set[tuple[str, str]] = set()

    @classmethod
    def from_config(cls, config) -> CommandLimits:
        """The limits of a :class:`~snaketrack.hardware.servo_config.ServoConfig`."""
        return cls(
            config.joint_names,
            config.limit_array("kp_limit"),
            config.limit_array("kd_limit"),
            config.limit_array("velocity_limit_rad_s"),
            config.limit_array("torque_limit_nm"),
        )

    @property
    def total(self) -> int:
        """All clamps counted so far."""
        return sum(self.counts.values())

    def check(self, **fields: np.ndarray | None) -> dict[str, np.ndarray | None]:
        """``fields`` as float arrays, unchanged; raises :class:`InvalidCommand` (naming the field and the
        joints) for an unknown field, a wrong shape or a NaN/inf value. Counts and logs nothing: a refused
        command leaves no trace in any state."""
        out: dict[str, np.ndarray | None] = {}
        for name, values in fields.items():
            if name not in self.limits:
                raise KeyError(f"unknown command field {name!r}; limited fields: {FIELDS}")
            if values is None:
                out[name] = None
                continue
            n = len(self.joint_names)
            try:
                a = np.asarray(values, dtype=float)
            except (TypeError, ValueError) as exc:
                raise InvalidCommand(f"{name} must be {n} numbers in joint order: {exc}") from exc
            if a.shape != (n,):
                raise InvalidCommand(
                    f"{name} must have shape ({n},) in joint order {self.joint_names}, got {a.shape}; "
                    f"nothing was sent"
                )
            finite = np.isfinite(a)
            if not finite.all():
                bad = [j for j, ok in zip(self.joint_names, finite, strict=True) if not ok]
                raise InvalidCommand(
                    f"{name} is NaN or inf for {', '.join(bad)}; nothing was sent", joint=bad[0]
                )
            out[name] = a
        return out

    def apply(self, **fields: np.ndarray | None) -> dict[str, np.ndarray | None]:
        """``fields`` (any of :data:`FIELDS`; None passes through) with every value limited. Raises
        :class:`InvalidCommand` as :meth:`check` does, before anything is counted."""
        checked = self.check(**fields)
        out: dict[str, np.ndarray | None] = {}
        events: list[ClampEvent] = []
        for name, a in checked.items():
            if a is None:
                out[name] = None
                continue
            limit = self.limits[name]
            low = np.zeros_like(limit) if name in ("kp", "kd") else -limit
            clamped = np.clip(a, low, limit)
            for i in np.flatnonzero(clamped != a):
                events.append(ClampEvent(self.joint_names[i], name, float(a[i]), float(clamped[i])))
            out[name] = clamped
        for e in events:
            self.counts[e.field] += 1
            key = (e.joint, e.field)
            level = logging.DEBUG if key in self._warned else logging.WARNING
            self._warned.add(key)
            log.log(
                level,
                "joint %s: %s %.6g clamped to %.6g (its limit in servos.toml)",
                e.joint,
                e.field,
                e.requested,
                e.sent,
            )
        self.last_events = tuple(events)
        return out
