"""The live status line and the warning when the loop cannot keep its period; the summary's timing words."""

from __future__ import annotations

import io
import logging
from array import array
from types import SimpleNamespace

from snaketrack.deploy.deploy_cli import format_summary, wall_clock_words
from snaketrack.deploy.loop import LoopStats
from snaketrack.deploy.status_line import StatusLine


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _loop(stats: LoopStats, distance: float | None = None, mode: int = 0):
    if distance is not None:
        stats.tracking = {"distance": array("d", [distance])}
    return SimpleNamespace(stats=stats, mode=mode)


def test_a_busy_second_is_reported_and_warned_once(caplog) -> None:
    clock, out = _Clock(), io.StringIO()
    status = StatusLine(0.05, realtime=True, stream=out, log_every_s=0.0, clock=clock)
    st = LoopStats()
    loop = _loop(st, distance=4.02)
    status.update(loop)  # starts the first window
    with caplog.at_level(logging.WARNING, logger="snaketrack.deploy.status_line"):
        for _ in range(3):  # 2x slower than real time: 10 ticks a second, 8 of them late
            clock.t += 1.0
            st.ticks += 10
            st.late_ticks += 8
            st.skipped_periods += 10
            status.update(loop)
    assert (
        status.last_text.split()
        == (
            "t 1.5 s 10.0 ticks/s (period 20 Hz) late 8/10 this second, 24 in all skipped periods 30 overruns 0 "
            "distance 4.02 m mode policy"
        ).split()
    )
    assert status.warnings == 1 and len(out.getvalue().splitlines()) == 3
    warning = [r.getMessage() for r in caplog.records]
    assert warning == [
        "the loop cannot keep its 50 ms period: 8 of the last 10 ticks were late and it ran 10.0 ticks/s "
        "instead of 20; the machine is busy or the camera slow, so commands go out late (stop other work, "
        "or lower --camera-size)"
    ]
    clock.t += 1.0
    st.ticks += 20  # a second that kept the period re-arms the warning
    status.update(loop)
    clock.t += 1.0
    st.ticks += 10
    st.late_ticks += 9
    status.update(loop)
    assert status.warnings == 2


def test_lockstep_runs_do_not_warn_and_a_log_file_gets_a_line_every_ten_seconds() -> None:
    clock, out = _Clock(), io.StringIO()
    status = StatusLine(0.05, realtime=False, stream=out, clock=clock)
    st = LoopStats()
    loop = _loop(st, mode=1)
    status.update(loop)
    for _ in range(25):
        clock.t += 1.0
        st.ticks += 100
        st.late_ticks += 100
        status.update(loop)
    assert status.warnings == 0
    lines = out.getvalue().splitlines()
    assert len(lines) == 3 and all(line.endswith("mode search") for line in lines)


def test_a_realtime_run_that_fell_behind_says_so() -> None:
    s = {"realtime": True, "sim_s": 120.0, "wall_s": 241.0, "ramp_ticks": 20, "period_s": 0.05, "ticks": 2400,
         "late_ticks": 2080, "overruns": 0, "skipped_periods": 2380}  # fmt: skip
    assert wall_clock_words(s) == (
        "paced by the wall clock, but 2.0x slower than real time: the loop could not keep its period"
    )
    text = format_summary(s)
    assert "late ticks 2080 of 2400 (started more than 5 ms after their deadline" in text
    assert (
        "skipped periods 2380 (more than a whole period late), overruns 0 (work longer than the 50 ms" in text
    )
    assert "the time went elsewhere than the tick's own work" in text
    assert wall_clock_words({**s, "wall_s": 121.5}) == "paced by the wall clock"
