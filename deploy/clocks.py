"""The loop's clocks: ``now() -> s`` and ``sleep_until(s)``.

- :class:`RealClock` on the robot (and in a realtime ``--bus sim`` run): monotonic wall-clock seconds.
- :class:`SteppedClock` in lockstep simulation and in tests: simulated seconds that move only when the loop
  sleeps, so a run is deterministic and no test depends on how busy the machine is.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """What the deploy loop (and the simulated servos in lockstep) read time from."""

    def now(self) -> float:
        """Seconds on this clock."""

    def sleep_until(self, t: float) -> None:
        """Return once the clock has reached `t` (s)."""


class SteppedClock:
    """Simulated seconds that move only when the loop says so (``sleep_until``). Thread-safe reads."""

    def __init__(self, start_s: float = 0.0):
        self._t = float(start_s)

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        self._t = max(self._t, float(t))


class RealClock:
    """``time.monotonic`` seconds; ``sleep_until`` sleeps (never past a 1 s step, so a wrong deadline
    cannot hang the loop)."""

    @staticmethod
    def now() -> float:
        return time.monotonic()

    @staticmethod
    def sleep_until(t: float) -> None:
        remaining = t - time.monotonic()
        if remaining > 0:
            time.sleep(min(remaining, 1.0))
