"""A closed recording has rerun's footer (rerun's own verify accepts it) and no journal beside it; a footer
that cannot be added leaves the streamed file as it was."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from snaketrack.deploy.recording import Recorder, add_footer
from snaketrack.deploy.tick_journal import journal_path, read_journal


def test_close_adds_the_footer_and_removes_the_journal(tmp_path) -> None:
    path = tmp_path / "run.rrd"
    rec = Recorder(path, {"joint_names": [f"j{i}" for i in range(1, 9)]}, simulated=False, background=False)
    for k in range(30):
        rec.log_tick(k, 0.05 * k, {"/loop/phase": 1.0, "/joints/measured": np.full(8, 0.1 * k)})
    journal = journal_path(path)
    records = read_journal(journal)  # written ahead, before the recorder's batches went out
    assert [k for k, _, _ in records] == list(range(30))
    np.testing.assert_allclose(records[-1][2]["/joints/measured"], np.full(8, 2.9))
    rec.close({"exit_code": 0})
    assert rec.footer_error is None and not journal.exists()
    verify = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True,
                            text=True, timeout=300)  # fmt: skip
    assert verify.returncode == 0, verify.stderr[-2000:]


def test_a_footer_that_cannot_be_added_keeps_the_file(tmp_path) -> None:
    path = tmp_path / "broken.rrd"
    path.write_bytes(b"RRF2" + bytes(100))
    problem = add_footer(path, timeout_s=120)
    assert problem is not None and "rerun rrd optimize exited" in problem
    assert path.read_bytes() == b"RRF2" + bytes(100)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.rrd"]
