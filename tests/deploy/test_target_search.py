"""Target search in the simulated robot (lockstep): the target is teleported out of view to the left, to
the right and behind; the loop must enter the search mode, record it, find the target again and hand
back to the controller; a target that cannot be found stops the loop safely after the search time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from deploykit import disable_ids, fast_args

from snaketrack.deploy.deploy_cli import build_and_run
from snaketrack.deploy.inspect_cli import read_recording
from snaketrack.deploy.search import MODE_SEARCH, SearchConfig, TargetSearch

TELEPORT_TICK = 40
"""Run tick at which the target jumps (2 s into the run)."""


def _teleport_then_stop_after_recovery(distance_m: float, bearing_rad: float, after_recovery_ticks: int = 20):
    seen = {}

    def on_tick(loop, k, phase):
        if phase != 1:
            return
        if loop.stats.ticks == TELEPORT_TICK:
            loop.sim.place_target_relative(distance_m, bearing_rad)
        if loop.search.recoveries and "recovered" not in seen:
            seen["recovered"] = loop.stats.ticks
        if "recovered" in seen and loop.stats.ticks >= seen["recovered"] + after_recovery_ticks:
            raise KeyboardInterrupt  # an operator's Ctrl-C: a normal stop

    return on_tick, seen


@pytest.mark.parametrize("side, bearing_deg", [("left", 130), ("right", -130), ("behind", 180)])
def test_lost_target_is_searched_for_and_found(tmp_path, side, bearing_deg):
    on_tick, seen = _teleport_then_stop_after_recovery(4.0, math.radians(bearing_deg))
    args = fast_args(tmp_path, policy="baseline", duration=60.0, search_timeout_s=40.0)
    summary, code = build_and_run(args, on_tick=on_tick)
    assert code == 0 and "SIGINT" in summary["stop_reason"], summary["stop_reason"]
    assert summary["searches"] >= 1 and summary["recoveries"] >= 1, summary
    assert "recovered" in seen
    assert disable_ids(args.can_log) == set(range(1, 9))
    _, cols, faults, _ = read_recording(args.recording)
    run = cols["/loop/phase"][:, 0] == 1
    mode = cols["/loop/mode"][run, 0]
    assert (mode == MODE_SEARCH).sum() == summary["search_ticks"] > 0
    assert mode[-1] == 0  # back to the controller
    # the search starts 1 s (20 ticks) after the target was last seen (tick TELEPORT_TICK - 1), not before
    first_search = int(np.argmax(mode == MODE_SEARCH))
    assert first_search >= TELEPORT_TICK - 1 + 20
    texts = [t for _, _, t in faults]
    assert any("searching, turning" in t for t in texts) and any("found again" in t for t in texts)


def test_search_times_out_into_a_safe_stop(tmp_path):
    def on_tick(loop, k, phase):
        if phase == 1 and loop.stats.ticks == TELEPORT_TICK:
            loop.sim.place_target_relative(500.0, math.pi)  # far beyond the camera's sight

    args = fast_args(tmp_path, policy="baseline", duration=60.0, search_timeout_s=3.0)
    summary, code = build_and_run(args, on_tick=on_tick)
    assert code == 0 and not summary["fault"] and "target not found after searching" in summary["stop_reason"]
    assert summary["recoveries"] == 0 and summary["search_ticks"] == 60  # 3 s of search at 20 Hz
    assert summary["torque_off_tick"] - summary["stop_tick"] <= 2
    assert disable_ids(args.can_log) == set(range(1, 9))


def test_search_turns_toward_the_side_last_seen():
    search = TargetSearch(SearchConfig(after_s=0.1, timeout_s=1.0))
    row = np.zeros(32)
    row[28:31] = 0.5  # right of centre
    assert search.update(row, 0.0) == (0, None)
    mode, event = search.update(np.zeros(32), 0.05)
    assert mode == 0 and event is None
    mode, event = search.update(np.zeros(32), 0.15)
    assert mode == MODE_SEARCH and "turning right" in event
    turn = search.act(0.15)
    assert turn.shape == (8,) and np.isfinite(turn).all()
    assert turn.mean() == pytest.approx(0.4, abs=0.35)  # the bias C (+ right) under the travelling wave
    with pytest.raises(Exception, match="target not found"):
        search.update(np.zeros(32), 1.2)
