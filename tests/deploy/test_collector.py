"""The paced garbage collector: off automatic collection in the run phase, every generation collected on
its schedule, the interpreter's settings restored."""

from __future__ import annotations

import gc
import weakref

import pytest

from snaketrack.deploy.collector import CollectorConfig, PacedCollector


class Node:
    def __init__(self) -> None:
        self.other = self


@pytest.fixture
def collector_restored():
    was = gc.isenabled()
    yield
    gc.unfreeze()
    gc.enable() if was else gc.disable()


def test_start_freezes_and_disables_stop_restores(collector_restored) -> None:
    gc.enable()
    pc = PacedCollector()
    pc.start()
    assert not gc.isenabled() and gc.get_freeze_count() > 0
    pc.stop()
    assert gc.isenabled() and gc.get_freeze_count() == 0
    pc.stop()  # twice: nothing more
    assert gc.isenabled()


def test_stop_keeps_collection_off_when_it_was_off(collector_restored) -> None:
    gc.disable()
    pc = PacedCollector()
    pc.start()
    pc.stop()
    assert not gc.isenabled()
    PacedCollector().stop()  # never started: no change
    assert not gc.isenabled()


def test_cycles_made_in_the_run_are_freed_by_the_schedule(collector_restored) -> None:
    pc = PacedCollector(CollectorConfig(middle_every=3, full_every=7))
    pc.start()
    try:
        ref = weakref.ref(Node())  # a reference cycle: only the cyclic collector frees it
        assert ref() is not None
        for _ in range(7):
            pc.collect()
        assert ref() is None
    finally:
        pc.stop()


def test_generations_follow_the_schedule(collector_restored, monkeypatch) -> None:
    seen = []
    monkeypatch.setattr(gc, "collect", lambda generation=2: seen.append(generation) or 0)
    pc = PacedCollector(CollectorConfig(middle_every=2, full_every=6))
    for _ in range(6):
        pc.collect()
    assert seen == [0, 1, 0, 1, 0, 2]


@pytest.mark.parametrize("field", ["middle_every", "full_every"])
@pytest.mark.parametrize("value", [0, -1, 1.5, "10"])
def test_config_is_checked(field, value) -> None:
    with pytest.raises(ValueError, match=field):
        CollectorConfig(**{field: value})
