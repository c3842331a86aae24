"""The recording's write-ahead journal: what a killed run's recording lacks, read back tick by tick."""

from __future__ import annotations

import numpy as np

from snaketrack.deploy.tick_journal import MAGIC, TickJournal, journal_path, read_journal


def test_records_read_back_and_a_cut_record_is_ignored(tmp_path) -> None:
    path = journal_path(tmp_path / "run.rrd")
    assert path.name == "run.rrd.journal"
    j = TickJournal(path, ("/a", "/b"))
    j.append(0, 0.0, {"/a": 1.5, "/unknown": 3.0})
    j.append(1, 0.05, {"/a": np.arange(3.0), "/b": np.array([7.0])})
    j.close()
    whole = path.read_bytes()
    path.write_bytes(whole[:-5])  # the kill cut the last record short
    records = read_journal(path)
    assert [(k, t) for k, t, _ in records] == [(0, 0.0)]
    np.testing.assert_array_equal(records[0][2]["/a"], [1.5])
    path.write_bytes(whole)
    (_, _, first), (k, t, second) = read_journal(path)
    assert set(first) == {"/a"} and (k, t) == (1, 0.05)
    np.testing.assert_array_equal(second["/a"], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(second["/b"], [7.0])
    assert whole.startswith(MAGIC)
    j.remove()
    assert not path.exists()
