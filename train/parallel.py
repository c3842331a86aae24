"""Independent runs over worker processes, results in the order the inputs came.

Used where every item is a deterministic simulation (``snaketrack eval --jobs``, the recipe's selection,
``scripts/sim_to_sim.py``), so the results are the same for any number of processes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any


def ordered_map(
    fn: Callable[[Any], Any], items: Iterable, jobs: int, start_method: str = "forkserver"
) -> Iterator:
    """``fn(item)`` for each item, yielded in the items' order. `jobs` <= 1 (or one item): lazily, in this
    process; else every item is submitted at once to `jobs` worker processes (`fn` and the items must
    pickle) and each result is yielded when it and those before it are done."""
    items = list(items)
    if jobs <= 1 or len(items) <= 1:
        yield from map(fn, items)
        return
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    with ProcessPoolExecutor(min(jobs, len(items)), mp_context=get_context(start_method)) as pool:
        for future in [pool.submit(fn, item) for item in items]:
            yield future.result()
