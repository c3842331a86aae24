"""Python's garbage collector, kept out of the control window.

The cyclic collector runs whenever allocations pass a threshold, wherever the program happens to be. In a
300-tick lockstep run of the deploy loop on the simulated robot it ran 91 young collections (0.15 ms on
average, up to 1.7 ms), 9 middle ones (1.7 ms on average, up to 3.4 ms) and one full one (26 ms, through
the 80,000 objects that start-up leaves: onnxruntime, MuJoCo, rerun), each inside whatever tick it hit:
that was the tail of the compute time (p50 3.0 ms, p99 7.6 ms in that run).

:class:`PacedCollector` therefore, for the run phase only: collects once and freezes what start-up allocated
(``gc.freeze``: the collector no longer traverses it), turns automatic collection off, and collects in each
tick's slack, after the commands are out and the tick is logged, the young generation every tick and the
older ones every ``middle_every`` / ``full_every`` ticks. Reference cycles made during the run are still
freed within ``full_every`` ticks, so memory stays bounded. :meth:`stop` restores the collector as it was.
"""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass


@dataclass(frozen=True)
class CollectorConfig:
    """When the paced collector runs (in ticks of the control loop)."""

    middle_every: int = 10
    """Ticks between collections of generation 1 (the young generation is collected every tick)."""
    full_every: int = 200
    """Ticks between full collections (10 s at 20 Hz)."""

    def __post_init__(self):
        for name in ("middle_every", "full_every"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


class PacedCollector:
    """Automatic garbage collection off between :meth:`start` and :meth:`stop`; :meth:`collect` once per
    tick, in the tick's slack. Safe to :meth:`stop` twice or without :meth:`start`."""

    def __init__(self, config: CollectorConfig = CollectorConfig()) -> None:
        self.config = config
        self._ticks = 0
        self._was_enabled: bool | None = None

    def start(self) -> None:
        """Collect everything, freeze the survivors (start-up's objects), turn automatic collection off."""
        self._was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        self._ticks = 0

    def collect(self) -> float:
        """Collect the generations due this tick; returns the seconds it took."""
        t = time.perf_counter()
        self._ticks += 1
        cfg = self.config
        if self._ticks % cfg.full_every == 0:
            gc.collect(2)
        elif self._ticks % cfg.middle_every == 0:
            gc.collect(1)
        else:
            gc.collect(0)
        return time.perf_counter() - t

    def stop(self) -> None:
        """Unfreeze and turn automatic collection back on (if it was on at :meth:`start`)."""
        if self._was_enabled is None:
            return
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()
        self._was_enabled = None
