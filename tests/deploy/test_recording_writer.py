"""The recorder's writer thread: the values are snapshots, and closing the file loses nothing that was
queued, even when the writer is far behind. (How fast the hand-off is: bench/bench_deploy.py.)"""

from __future__ import annotations

import threading

import numpy as np
from deploykit import fast_args

from snaketrack.deploy.deploy_cli import build_and_run
from snaketrack.deploy.inspect_cli import read_recording
from snaketrack.deploy.recording import Recorder


def test_values_are_copied_and_all_ticks_survive_a_blocked_writer(tmp_path, monkeypatch):
    rec = Recorder(
        tmp_path / "slow.rrd", {"what": "test"}, simulated=False, batch_ticks=5, drain_timeout_s=60
    )
    write_tick = rec._write_tick
    release = threading.Event()

    def blocked_write(*args):
        release.wait(timeout=60)  # the writer stays behind until every tick has been handed over
        write_tick(*args)

    monkeypatch.setattr(rec, "_write_tick", blocked_write)
    action = np.zeros(8)
    frame = np.full((50, 80, 3), 40, np.uint8)
    for k in range(30):
        action[:] = k  # the caller reuses its array: the recording must keep each tick's value
        rec.log_tick(k, 0.05 * k, {"/policy/action": action, "/loop/phase": 1.0}, frame, np.zeros(32))
    assert rec.pending >= 29  # the hand-off did not wait for the writer
    release.set()
    rec.fault(29, 1.45, "stop: test")
    rec.close({"ticks": 30})
    info, cols, faults, stored = read_recording(tmp_path / "slow.rrd")
    assert list(cols["tick"]) == list(range(30))
    np.testing.assert_array_equal(cols["/policy/action"][:, 0], np.arange(30))
    np.testing.assert_allclose(cols["time_s"], 0.05 * np.arange(30))
    assert [text for _, _, text in faults] == ["stop: test"] and stored == {"ticks": 30}


def test_loop_logs_off_its_thread(tmp_path):
    args = fast_args(tmp_path, duration=3.0, policy="baseline")
    summary, code = build_and_run(args)
    assert code == 0
    _, cols, _, _ = read_recording(args.recording)
    run = cols["/loop/phase"][:, 0] == 1
    assert run.sum() == 60
    assert np.all(cols["/loop/log_queue"][run, 0] >= 0) and np.all(cols["/loop/log_ms"][run, 0][1:] > 0)
    # compute stops at the command's frames out; the tick adds the wait for the replies
    tick, compute = cols["/loop/tick_ms"][run, 0], cols["/loop/compute_ms"][run, 0]
    np.testing.assert_allclose(tick - compute, cols["/loop/reply_wait_ms"][run, 0], atol=1e-6)
    assert np.all(cols["/loop/reply_wait_ms"][run, 0] > 0)


def test_writer_waits_while_held_and_goes_on_when_released(tmp_path, monkeypatch):
    rec = Recorder(tmp_path / "held.rrd", {"what": "test"}, simulated=False, drain_timeout_s=60)
    written = []
    write_tick = rec._write_tick
    wrote = threading.Event()

    def recording_write(*args):
        written.append(args[0])
        write_tick(*args)
        wrote.set()

    monkeypatch.setattr(rec, "_write_tick", recording_write)
    monkeypatch.setattr("snaketrack.deploy.recording.HOLD_MAX_S", 60.0)
    rec.hold()
    rec.log_tick(0, 0.0, {"/loop/phase": 1.0})
    assert not wrote.wait(0.3) and written == []  # held: the item waits in the queue
    rec.release()
    assert wrote.wait(30) and written == [0]
    rec.close({})


def test_a_hold_never_released_delays_the_writer_by_at_most_hold_max(tmp_path, monkeypatch):
    monkeypatch.setattr("snaketrack.deploy.recording.HOLD_MAX_S", 0.05)
    rec = Recorder(tmp_path / "stuck.rrd", {"what": "test"}, simulated=False, drain_timeout_s=60)
    rec.hold()
    for k in range(3):
        rec.log_tick(k, 0.05 * k, {"/loop/phase": 1.0})
    rec.close({})  # drains: each item waited at most HOLD_MAX_S
    _, cols, _, _ = read_recording(tmp_path / "stuck.rrd")
    assert list(cols["tick"]) == [0, 1, 2]


def test_loop_records_collection_in_the_slack(tmp_path, monkeypatch):
    # The collector's own durations are replaced by a count (no clock in this test): tick k's /loop/gc_ms is
    # what the collection after tick k - 1 returned, and there is one collection per run tick.
    from snaketrack.deploy.collector import PacedCollector

    calls = []

    def counted_collect(self):
        calls.append(len(calls) + 1)
        return calls[-1] * 1e-3  # "seconds": 1 ms, 2 ms, ...

    monkeypatch.setattr(PacedCollector, "collect", counted_collect)
    args = fast_args(tmp_path, duration=2.0, policy="baseline")
    summary, code = build_and_run(args)
    assert code == 0
    _, cols, _, _ = read_recording(args.recording)
    run = cols["/loop/phase"][:, 0] == 1
    gc_ms = cols["/loop/gc_ms"][run, 0]
    assert len(calls) == run.sum() == 40
    np.testing.assert_allclose(gc_ms, [0.0, *calls[:-1]])  # tick k logs the collection after tick k - 1
