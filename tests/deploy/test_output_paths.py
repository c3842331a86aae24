"""Output paths: refused before anything is written, and default names that two runs never share."""

from __future__ import annotations

import multiprocessing
import os

import pytest

from snaketrack.deploy.output_paths import check_output_path, reserve_unique_path
from snaketrack.usage import UsageError


def test_an_existing_file_is_refused_unless_overwrite_and_left_as_it_was(tmp_path) -> None:
    path = tmp_path / "run.rrd"
    path.write_bytes(b"old")
    stamp = path.stat().st_mtime_ns
    with pytest.raises(
        UsageError, match=r"--recording .*run.rrd already exists; not overwriting it. Pass --overwrite"
    ):
        check_output_path(path, "--recording", overwrite=False, suffixes=(".rrd",))
    assert check_output_path(path, "--recording", overwrite=True, suffixes=(".rrd",)) == path
    assert path.read_bytes() == b"old" and path.stat().st_mtime_ns == stamp
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]  # the probe file is gone


@pytest.mark.parametrize(
    ("name", "match"),
    [("folder.rrd", "is a directory"), ("run.mp4", "unknown file type '.mp4'"), ("RUN.RRD", None),
     ("file.txt/run.rrd", "is a file, not a folder"), ("new/deeper/run.rrd", None)],
)  # fmt: skip
def test_what_can_and_cannot_be_written(tmp_path, name, match) -> None:
    (tmp_path / "folder.rrd").mkdir()
    (tmp_path / "file.txt").write_text("x")
    if match is None:
        check_output_path(tmp_path / name, "--recording", overwrite=False, suffixes=(".rrd",))
        assert not (tmp_path / "new").exists()  # nothing is created by the check
    else:
        with pytest.raises(UsageError, match=match):
            check_output_path(tmp_path / name, "--recording", overwrite=False, suffixes=(".rrd",))


def test_a_read_only_file_system_is_refused() -> None:
    with pytest.raises(UsageError, match=r"cannot be written \(.* in /proc\)"):
        check_output_path("/proc/run.rrd", "--recording", overwrite=False)


def _reserve(folder: str, queue) -> None:
    queue.put(str(reserve_unique_path(os.path.join(folder, "logs", "deploy_sim_20261213T120000.rrd"))))


def test_runs_started_in_the_same_second_get_different_names(tmp_path) -> None:
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_reserve, args=(str(tmp_path), queue)) for _ in range(4)]
    for p in procs:
        p.start()
    names = sorted(os.path.basename(queue.get(timeout=60)) for _ in procs)
    for p in procs:
        p.join(timeout=60)
    assert names == [
        "deploy_sim_20261213T120000-2.rrd", "deploy_sim_20261213T120000-3.rrd",
        "deploy_sim_20261213T120000-4.rrd", "deploy_sim_20261213T120000.rrd",
    ]  # fmt: skip
