"""--viewer URL: the run streams to a running rerun server beside writing its file."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from deploykit import fast_args

from snaketrack.deploy.deploy_cli import build_and_run
from snaketrack.deploy.inspect_cli import read_recording
from snaketrack.deploy.preflight import PreflightError


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_run_streams_to_a_running_viewer_and_writes_its_file(tmp_path) -> None:
    port, received = _free_port(), tmp_path / "received.rrd"
    # a headless rerun gRPC server that saves what it receives (as a viewer on another machine would show it)
    # in a session of its own: `python -m rerun` runs the viewer binary as its child, and the whole group
    # is stopped at the end, so that no server outlives the test
    server = subprocess.Popen([sys.executable, "-m", "rerun", "--serve-grpc", "--port", str(port), "--save", str(received)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.1)
        args = fast_args(
            tmp_path, policy="baseline", duration=1.0, viewer=f"rerun+http://127.0.0.1:{port}/proxy"
        )
        summary, code = build_and_run(args)
        assert code == 0 and summary["ticks"] == 20
        _, cols, _, stored = read_recording(args.recording)
        assert stored is not None and int((cols["/loop/phase"][:, 0] == 1).sum()) == 20
        deadline = time.monotonic() + 30  # the server writes what it got
        while time.monotonic() < deadline and (not received.exists() or received.stat().st_size < 10_000):
            time.sleep(0.2)
        assert received.stat().st_size > 10_000
    finally:
        _stop_group(server)


def _stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM to `proc`'s process group, SIGKILL after 10 s; then reap it."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    except ProcessLookupError:
        proc.wait(timeout=10)


@pytest.mark.parametrize("viewer", ["http://127.0.0.1:9876", "rerun+http://127.0.0.1:9876/", "localhost"])
def test_a_viewer_that_is_no_url_is_refused_before_anything_runs(tmp_path, viewer) -> None:
    with pytest.raises(PreflightError, match="--viewer"):
        build_and_run(fast_args(tmp_path, viewer=viewer))
    assert not (tmp_path / "run.rrd").exists() and not (tmp_path / "can.log").exists()


def test_a_viewer_url_nobody_listens_on_is_refused_before_anything_runs(tmp_path) -> None:
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    with pytest.raises(PreflightError, match="nothing listens there; start a viewer first"):
        build_and_run(fast_args(tmp_path, viewer=url))
    assert sorted(p.name for p in tmp_path.iterdir()) == []
