"""The live status of a running deploy loop on the terminal, and the warning when it cannot keep its period.

Timing words, the same in the status line, the warning, the summary and ``snaketrack inspect``:

* a **late tick** started more than ``LoopConfig.late_tolerance_s`` after its deadline (the machine was
  busy, the camera slow): its command went out that much later;
* a **skipped period**: the loop was more than a whole period late, so it dropped that deadline rather
  than burst to catch up (a realtime run then takes longer than its simulated time);
* an **overrun**: the tick's own work (compute and the wait for the servos' replies) took longer than the
  period. A loop can be late on most ticks with no overrun: the time went elsewhere (another process, the
  camera wait, the recorder's writer).

:class:`StatusLine` prints, about once a second of wall time, the tick rate over that second, the late
ticks (over the second and since the start), the skipped periods, the distance to the target (simulated
robot) and the mode (policy or search). On a terminal it rewrites one line; otherwise (a log file) it
prints a line every ``log_every_s``. In a realtime run, a second in which more than ``warn_fraction`` of the
ticks were late logs a warning that the loop cannot keep its period (once, then again only after a
second that kept it).
"""

from __future__ import annotations

import logging
import sys
import time
from typing import TextIO

log = logging.getLogger(__name__)


class StatusLine:
    """Call :meth:`update` after every run tick with the loop (a ``DeployLoop``); :meth:`close` at the end.

    ``stream``: where the line goes (default stderr). ``realtime``: warn when the period is not kept.
    ``clock``: wall-clock seconds (tests pass their own)."""

    def __init__(
        self,
        period_s: float,
        *,
        realtime: bool,
        stream: TextIO | None = None,
        interval_s: float = 1.0,
        log_every_s: float = 10.0,
        warn_fraction: float = 0.2,
        clock=time.perf_counter,
    ) -> None:
        self.period_s = period_s
        self.realtime = realtime
        self.stream = sys.stderr if stream is None else stream
        self.interval_s = interval_s
        self.log_every_s = log_every_s
        self.warn_fraction = warn_fraction
        self._clock = clock
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0: float | None = None
        self._last_t = 0.0
        self._last_printed = -float("inf")
        self._last_ticks = 0
        self._last_late = 0
        self._warned = False
        self._width = 0
        self.warnings = 0
        """Warnings logged that the loop could not keep its period."""
        self.last_text = ""
        """The last status line (for tests)."""

    def update(self, loop) -> None:
        """Look at the loop's stats; print (and warn) when a second has passed since the last look."""
        now = self._clock()
        if self._t0 is None:
            self._t0 = self._last_t = now
            return
        if now - self._last_t < self.interval_s:
            return
        st = loop.stats
        window = now - self._last_t
        ticks, late = st.ticks - self._last_ticks, st.late_ticks - self._last_late
        rate = ticks / window if window > 0 else 0.0
        self._last_t, self._last_ticks, self._last_late = now, st.ticks, st.late_ticks
        distance = ""
        tr = getattr(loop.stats, "tracking", {}) or {}
        if "distance" in tr and len(tr["distance"]):
            distance = f"  distance {tr['distance'][-1]:.2f} m"
        mode = "search" if getattr(loop, "mode", 0) else "policy"
        text = (
            f"t {st.ticks * self.period_s:7.1f} s  {rate:5.1f} ticks/s (period {1 / self.period_s:.0f} Hz)  "
            f"late {late}/{ticks} this second, {st.late_ticks} in all  skipped periods "
            f"{getattr(st, 'skipped_periods', 0)}  overruns {st.overruns}{distance}  mode {mode}"
        )
        self.last_text = text
        self._show(text, now)
        if self.realtime and ticks:
            if late > self.warn_fraction * ticks:
                if not self._warned:
                    self._warned = True
                    self.warnings += 1
                    log.warning(
                        "the loop cannot keep its %.0f ms period: %d of the last %d ticks were late and it ran "
                        "%.1f ticks/s instead of %.0f; the machine is busy or the camera slow, so commands go "
                        "out late (stop other work, or lower --camera-size)",
                        1e3 * self.period_s, late, ticks, rate, 1 / self.period_s,
                    )  # fmt: skip
            else:
                self._warned = False

    def _show(self, text: str, now: float) -> None:
        try:
            if self._tty:
                pad = max(0, self._width - len(text))
                self.stream.write("\r" + text + " " * pad)
                self._width = len(text)
                self.stream.flush()
            elif now - self._last_printed >= self.log_every_s:
                self._last_printed = now
                self.stream.write(text + "\n")
                self.stream.flush()
        except (OSError, ValueError):  # a closed or broken stream: the status is not worth a fault
            pass

    def close(self) -> None:
        """End the rewritten line (a terminal), so that what follows starts on a line of its own."""
        if self._tty and self._width:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass
            self._width = 0
