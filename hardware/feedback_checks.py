"""Checks on what the servos report, each with a named error (pure, no I/O; the guard stops on them).

* position beyond the joint's limits plus ``safety.position_margin_rad``: :class:`JointOutOfRange`
  (the host never commands beyond the limits; a measured excursion means a collision, a slipping zero, a
  wrong sign/offset or mapping range);
* speed above ``safety.max_velocity_rad_s``: :class:`JointOverspeed`;
* torque at ``saturation_fraction`` of the joint's ``torque_limit_nm`` or more, continuously for longer
  than ``safety.max_saturation_s``: :class:`TorqueSaturated` (a stall against an obstacle or a limit);
* temperature (the hotter of MOSFET and rotor) at ``temperature_warn_c``: one warning per joint and
  episode of heat (re-armed when it cools 5 degC below); at ``temperature_stop_c``: :class:`OverTemperature`.

Only fresh replies are checked; stale joints are the guard's stale-feedback check's job.
"""

from __future__ import annotations

import logging

import numpy as np

from snaketrack.hardware.servo_bus import Feedback
from snaketrack.hardware.servo_config import SafetyConfig
from snaketrack.hardware.servo_errors import (
    JointOutOfRange,
    JointOverspeed,
    OverTemperature,
    ServoError,
    TorqueSaturated,
)

log = logging.getLogger(__name__)

WARN_HYSTERESIS_C = 5.0
"""A temperature warning re-arms once the servo is this much (degC) below ``temperature_warn_c``."""


class FeedbackMonitor:
    """Runs the checks of the module docstring on each :class:`Feedback`. Arrays: shape (num_joints,)."""

    def __init__(
        self,
        config: SafetyConfig,
        lower_rad: np.ndarray,
        upper_rad: np.ndarray,
        torque_limit_nm: np.ndarray,
    ) -> None:
        self.config = config
        self.lower_rad = np.array(lower_rad, dtype=float)
        self.upper_rad = np.array(upper_rad, dtype=float)
        self.torque_limit_nm = np.array(torque_limit_nm, dtype=float)
        n = self.lower_rad.shape[0]
        self._saturated_since = np.full(n, np.nan)
        self._warned = np.zeros(n, dtype=bool)
        self.temperature_warnings = 0
        """Warnings logged so far."""

    def reset(self) -> None:
        """Forget saturation timers (e.g. after enable)."""
        self._saturated_since[:] = np.nan

    def check(self, fb: Feedback) -> ServoError | None:
        """The first problem found in ``fb``, or None. Logs temperature warnings."""
        fresh = np.asarray(fb.fresh, dtype=bool)
        c = self.config
        q = np.asarray(fb.position_rad)
        out = fresh & (
            (q < self.lower_rad - c.position_margin_rad) | (q > self.upper_rad + c.position_margin_rad)
        )
        if out.any():
            i = int(np.flatnonzero(out)[0])
            name = fb.joint_names[i]
            return JointOutOfRange(
                f"joint {name} measured at {q[i]:.3f} rad, beyond its limits [{self.lower_rad[i]:.3f}, "
                f"{self.upper_rad[i]:.3f}] rad + {c.position_margin_rad} rad margin: check for a collision, "
                f"the joint's zero, sign and offset",
                joint=name,
            )
        dq = np.abs(np.asarray(fb.velocity_rad_s))
        fast = fresh & (dq > c.max_velocity_rad_s)
        if fast.any():
            i = int(np.flatnonzero(fast)[0])
            name = fb.joint_names[i]
            return JointOverspeed(
                f"joint {name} measured at {dq[i]:.2f} rad/s, above safety.max_velocity_rad_s "
                f"{c.max_velocity_rad_s} rad/s: a runaway or a mis-set velocity range (VMAX)",
                joint=name,
            )
        tau = np.abs(np.asarray(fb.torque_nm))
        at_limit = fresh & (tau >= c.saturation_fraction * self.torque_limit_nm)
        now = fb.timestamp_s
        self._saturated_since = np.where(
            at_limit, np.where(np.isnan(self._saturated_since), now, self._saturated_since), np.nan
        )
        held = at_limit & (now - self._saturated_since > c.max_saturation_s)
        if held.any():
            i = int(np.flatnonzero(held)[0])
            name = fb.joint_names[i]
            return TorqueSaturated(
                f"joint {name} at {tau[i]:.2f} N m (its limit {self.torque_limit_nm[i]:.2f} N m) for more than "
                f"{c.max_saturation_s} s: blocked or stalled; clear the obstacle before enabling again",
                joint=name,
            )
        temp = np.asarray(fb.temperature_c)
        known = fresh & np.isfinite(temp)
        hot = known & (temp >= c.temperature_stop_c)
        if hot.any():
            i = int(np.flatnonzero(hot)[0])
            name = fb.joint_names[i]
            return OverTemperature(
                f"joint {name} at {temp[i]:.0f} degC (stop at {c.temperature_stop_c} degC): let it cool down "
                f"before enabling again",
                joint=name,
                temperature_c=float(temp[i]),
            )
        warm = known & (temp >= c.temperature_warn_c) & ~self._warned
        for i in np.flatnonzero(warm):
            self.temperature_warnings += 1
            log.warning(
                "joint %s at %.0f degC (warning at %s degC, stop at %s degC)",
                fb.joint_names[i],
                temp[i],
                c.temperature_warn_c,
                c.temperature_stop_c,
            )
        self._warned |= warm
        cooled = known & (temp < c.temperature_warn_c - WARN_HYSTERESIS_C)
        self._warned &= ~cooled
        return None
