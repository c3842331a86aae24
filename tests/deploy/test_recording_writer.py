"""The recorder's writer thread: the loop hands a tick over in microseconds, the values are snapshots, and
closing the file loses nothing that was queued, even when the writer is far behind."""

from __future__ import annotations

import time

import numpy as np

from snaketrack.deploy.deploy_cli import DeployArgs, build_and_run
from snaketrack.deploy.inspect_cli import read_recording
from snaketrack.deploy.recording import Recorder


def test_values_are_copied_and_all_ticks_survive_a_slow_writer(tmp_path, monkeypatch):
    rec = Recorder(tmp_path / "slow.rrd", {"what": "test"}, simulated=False, batch_ticks=5)
    write_tick = rec._write_tick

    def slow_write(*args):
        time.sleep(0.01)  # 10 ms a tick: the writer falls far behind the caller
        write_tick(*args)

    monkeypatch.setattr(rec, "_write_tick", slow_write)
    action = np.zeros(8)
    frame = np.full((50, 80, 3), 40, np.uint8)
    handoff = []
    for k in range(30):
        action[:] = k  # the caller reuses its array: the recording must keep each tick's value
        t = time.perf_counter()
        rec.log_tick(k, 0.05 * k, {"/policy/action": action, "/loop/phase": 1.0}, frame, np.zeros(32))
        handoff.append(time.perf_counter() - t)
    assert rec.pending > 10  # still writing: the hand-off did not wait for it
    rec.fault(29, 1.45, "stop: test")
    rec.close({"ticks": 30})
    assert np.median(handoff) < 0.002
    info, cols, faults, stored = read_recording(tmp_path / "slow.rrd")
    run = cols["tick"] >= 0
    assert list(cols["tick"][run]) == list(range(30))
    np.testing.assert_array_equal(cols["/policy/action"][run][:, 0], np.arange(30))
    assert [text for _, _, text in faults] == ["stop: test"] and stored == {"ticks": 30}


def test_loop_logs_off_its_thread(tmp_path):
    args = DeployArgs(bus="sim", realtime=False, camera_size=(320, 200), ramp_s=0.5, duration=3.0,
                      policy="baseline", record=tmp_path / "run.rrd")  # fmt: skip
    summary, code = build_and_run(args)
    assert code == 0
    _, cols, _, _ = read_recording(args.record)
    run = (cols["/loop/phase"][:, 0] == 1) & (cols["tick"] >= 0)
    assert run.sum() == 60
    # the hand-off is part of the compute; the image, 3D scene and rerun calls are not
    assert np.median(cols["/loop/log_ms"][run, 0]) < 0.3
    assert np.all(cols["/loop/log_queue"][run, 0] >= 0)
    # compute stops at the command's frames out; the tick adds the wait for the replies
    tick, compute = cols["/loop/tick_ms"][run, 0], cols["/loop/compute_ms"][run, 0]
    np.testing.assert_allclose(tick - compute, cols["/loop/reply_wait_ms"][run, 0], atol=1e-6)
    assert np.all(cols["/loop/reply_wait_ms"][run, 0] > 0)
